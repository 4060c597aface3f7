"""Issue 10: what API keys cost per request, and one interactive plan behind another key's batch.

* Auth overhead, measured so the figure means something:
  - in process, the authenticator alone on a real SQLite file: a known key (what nearly
    every request pays: checksum, SHA-256, a dict lookup) against a re-read of the live
    keys (one SELECT on a thread, paid once per ``TTL_S`` per process, whatever keys come);
  - over HTTP, in ONE server run: the real app plus two probe routes that differ only in
    the key check (:mod:`bench.auth_ab`), requested in interleaved pairs in random order.
    The figure is the median of the per-pair differences, with a bootstrap 95% interval;
    the two medians and a real route (``GET /jobs/{unknown}`` with a key) give the scale.
* Fair shares: the latency of one interactive A* plan by one key while another key's 500
  batch jobs wait, against its idle latency and one batch job's planning time.
"""

from __future__ import annotations

import asyncio
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median, quantiles

import httpx

from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import ROOT, Server, _uptime
from .stats import fmt_s

__all__ = ["SECTIONS", "run_auth"]

PLAN = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}
BATCH = {
    "map": {"preset": "paper-env1"},
    "algorithm": "mga",
    "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
    "timeout_s": 0.5,  # each batch job runs to its 0.5 s deadline: 500 of them keep the pool busy for minutes
    "priority": "batch",
}


def _ms(s: float) -> str:
    return f"{s * 1000:.3f} ms"


def _in_process(tmp: Path, n: int) -> tuple[float, float]:
    """Median seconds of one authenticated check: (cache hit, cache miss = indexed lookup)."""
    from service.guards.auth import Authenticator
    from service.guards.keys import create_key
    from service.settings import Settings
    from service.storage import migrate
    from service.storage.engine import make_engine
    from service.storage.writer import Store

    url = f"sqlite:///{tmp / 'auth.db'}"
    migrate.upgrade(url)
    engine = make_engine(url)
    with engine.begin() as conn:
        key = create_key(conn, "bench")
    store = Store(engine)
    auth = Authenticator(Settings(database_url=url), store)
    header = f"Bearer {key}"

    async def run() -> tuple[float, float]:
        await auth.caller(header)
        hits = []
        for _ in range(n):
            t0 = time.perf_counter()
            await auth.caller(header)
            hits.append(time.perf_counter() - t0)
        misses = []
        for _ in range(min(n, 300)):
            auth.forget()
            t0 = time.perf_counter()
            await auth.caller(header)
            misses.append(time.perf_counter() - t0)
        return median(hits), median(misses)

    try:
        return asyncio.run(run())
    finally:
        engine.dispose()


class ABServer(Server):
    """:mod:`bench.auth_ab` (the service plus the two probe routes) instead of ``serve``."""

    def command(self) -> list[str]:
        return ["-m", "bench.auth_ab", "--port", str(self.port)]


def _ab(base: str, key: str, n: int) -> dict[str, list[float]]:
    """Seconds per request of each probe and a real keyed route, in interleaved rounds
    (each round's order shuffled, so drift and ordering hit all of them alike)."""
    auth = {"Authorization": f"Bearer {key}"}
    reqs = {
        "plain": ("/_bench/plain", {}, 200),
        "keyed": ("/_bench/keyed", auth, 200),
        "jobs": ("/jobs/none", auth, 404),
    }
    out: dict[str, list[float]] = {k: [] for k in reqs}
    rng = random.Random(10)
    with httpx.Client(base_url=base, timeout=30) as c:
        for i in range(n + 100):  # the first 100 rounds warm up
            order = list(reqs)
            rng.shuffle(order)
            for name in order:
                path, headers, status = reqs[name]
                t0 = time.perf_counter()
                r = c.get(path, headers=headers)
                dt = time.perf_counter() - t0
                assert r.status_code == status, (name, r.status_code, r.text)
                if i >= 100:
                    out[name].append(dt)
    return out


def _median_ci(diffs: list[float], rounds: int = 2000) -> tuple[float, float, float]:
    """The median of paired differences and a bootstrap 95% interval for it."""
    rng = random.Random(0)
    boots = sorted(median(rng.choices(diffs, k=len(diffs))) for _ in range(rounds))
    return median(diffs), boots[int(0.025 * rounds)], boots[int(0.975 * rounds) - 1]


def _make_key(db: Path, name: str) -> str:
    env = {**os.environ, "GRIDPLAN_DATABASE_URL": f"sqlite:///{db}"}
    out = subprocess.run([sys.executable, "-m", "service", "keys", "create", name], cwd=ROOT, env=env,
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


def _wait_done(c: httpx.Client, job_id: str, timeout: float) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = c.get(f"/jobs/{job_id}").json()
        if job["status"] not in ("queued", "running"):
            return job
        time.sleep(0.02)
    raise RuntimeError(f"job {job_id} not done after {timeout} s")


def run_auth(cfg: Config, rec: Recorder) -> None:
    n_http = 1000 if cfg.quick else 3000
    n_batch = 500
    rec.text(f"Load at start: `{_uptime()}` (2 cores shared with other work: figures are from a loaded machine).")
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-auth-") as d:
        tmp = Path(d)
        hit, miss = _in_process(tmp, 5000 if cfg.quick else 20000)
        t = rec.table("Authentication cost per request", ["What", "Median", "Note"])
        t.add("Authenticator, known key", _ms(hit), "checksum, SHA-256 of the key, a dict lookup")
        t.add("Authenticator, live keys re-read", _ms(miss), "one SELECT on a thread, once a second per process")
        t.add("re-read / known key", f"{miss / hit:.0f}x", "what holding the live keys in memory saves per request")
        srv = ABServer(tmp, {"GRIDPLAN_WORKERS": "1"}, name="keyed")
        srv.db_path.parent.mkdir(parents=True, exist_ok=True)
        from service.storage import migrate

        migrate.upgrade(f"sqlite:///{srv.db_path}")
        keys = {n: _make_key(srv.db_path, n) for n in ("bulk", "alice")}
        srv.start()
        try:
            ab = _ab(srv.base, keys["alice"], n_http)
        finally:
            srv.stop()
        diff, lo, hi = _median_ci([k - p for k, p in zip(ab["keyed"], ab["plain"], strict=True)])
        spread = quantiles([k - p for k, p in zip(ab["keyed"], ab["plain"], strict=True)], n=4)
        t.add("GET /_bench/plain (no key check)", _ms(median(ab["plain"])), f"median of {n_http}, one server run")
        t.add("GET /_bench/keyed (the same + the key check)", _ms(median(ab["keyed"])), "interleaved with the above")
        t.add(
            "key check over HTTP: median paired difference",
            _ms(diff),
            f"bootstrap 95% interval {_ms(lo)} to {_ms(hi)}; pairs' IQR {_ms(spread[0])} to {_ms(spread[2])}",
        )
        t.add("GET /jobs/{unknown} with a key (a real route)", _ms(median(ab["jobs"])), "interleaved: the scale")
        t.add(
            "key check / real route",
            f"{diff / median(ab['jobs']) * 100:.1f} %",
            "share of a cheap real request's latency",
        )
        rec.target("auth_overhead", f"{_ms(hit)} in process, {_ms(diff)} over HTTP (95% ≤ {_ms(hi)})", hi <= 0.0002)

        busy = Server(tmp, {}, name="keyed")
        busy.start()
        try:
            h = {n: {"Authorization": f"Bearer {k}"} for n, k in keys.items()}
            with httpx.Client(base_url=busy.base, timeout=120) as c:
                idle = []
                for i in range(5):
                    t0 = time.perf_counter()
                    r = c.post("/plan", params={"wait": 60}, json={**PLAN, "seed": i}, headers=h["alice"])
                    idle.append(time.perf_counter() - t0)
                    assert r.status_code == 200, r.text
                ids = [c.post("/plan", params={"wait": 0}, json={**BATCH, "seed": 100 + i},
                              headers=h["bulk"]).json()["id"] for i in range(n_batch)]
                t0 = time.perf_counter()
                r = c.post("/plan", params={"wait": 60}, json={**PLAN, "seed": 99}, headers=h["alice"])
                loaded = time.perf_counter() - t0
                assert r.status_code == 200, r.text
                waiting = c.get("/jobs", params={"status": "queued", "limit": 1}, headers=h["bulk"]).json()["total"]
                done = c.get("/jobs", params={"status": "succeeded", "limit": 1}, headers=h["bulk"]).json()["items"]
                plan_s = done[0]["timings"]["planning_s"] if done else BATCH["timeout_s"]
                for j in ids:
                    c.delete(f"/jobs/{j}", headers=h["bulk"])
        finally:
            busy.stop()
        t2 = rec.table("One interactive A* plan (paper-env1) while another key's batch waits",
                       ["Idle latency (median of 5)", "With 500 batch jobs queued", "Batch jobs still queued after it",
                        "One batch job's planning", "Target"])
        target = median(idle) + plan_s
        t2.add(fmt_s(median(idle)), fmt_s(loaded), str(waiting), fmt_s(plan_s), f"≤ {fmt_s(target)}")
        rec.target("interactive_under_batch", fmt_s(loaded), loaded <= target)
    rec.text(f"Load at end: `{_uptime()}`.")


SECTIONS = [
    SectionSpec(
        "auth",
        "10. API keys and fair shares (issue 10)",
        run_auth,
        (240, 150),
        (
            TargetSpec("auth_overhead", "Auth overhead per request ≤ 0.2 ms"),
            TargetSpec("interactive_under_batch", "Interactive plan behind 500 batch jobs ≤ idle latency + one job's planning"),
        ),
    )
]
