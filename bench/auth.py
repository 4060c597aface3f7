"""Issue 10: what API keys cost per request, and one interactive plan behind another key's batch.

* Auth overhead: the authenticator alone (in process, on a real SQLite file: a cached key,
  and a lookup that misses the cache), and over HTTP the median of ``GET /jobs/{unknown}``
  (a 404 that reads one row) with a key against the same server with ``GRIDPLAN_AUTH=off``.
* Fair shares: the latency of one interactive A* plan by one key while another key's 500
  batch jobs wait, against its idle latency and one batch job's planning time.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from statistics import median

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
    from service import migrate
    from service.auth import Authenticator
    from service.db import make_engine
    from service.keys import create_key
    from service.settings import Settings
    from service.store import Store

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
            auth._cache.clear()
            t0 = time.perf_counter()
            await auth.caller(header)
            misses.append(time.perf_counter() - t0)
        return median(hits), median(misses)

    try:
        return asyncio.run(run())
    finally:
        engine.dispose()


def _http_median(base: str, headers: dict[str, str], n: int) -> float:
    with httpx.Client(base_url=base, headers=headers, timeout=30) as c:
        for _ in range(50):
            c.get("/jobs/none")
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            r = c.get("/jobs/none")
            times.append(time.perf_counter() - t0)
            assert r.status_code == 404, r.text
    return median(times)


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
    n_http = 300 if cfg.quick else 1000
    n_batch = 500
    rec.text(f"Load at start: `{_uptime()}` (2 cores shared with other work: figures are from a loaded machine).")
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-auth-") as d:
        tmp = Path(d)
        hit, miss = _in_process(tmp, 5000 if cfg.quick else 20000)
        t = rec.table("Authentication cost per request", ["What", "Median", "Note"])
        t.add("Authenticator, cached key", _ms(hit), "SHA-256 of the key + a dict lookup")
        t.add("Authenticator, cache miss", _ms(miss), "indexed SELECT on a thread (every key, once a second)")
        srv = Server(tmp, {"GRIDPLAN_WORKERS": "1"}, name="keyed")
        srv.db_path.parent.mkdir(parents=True, exist_ok=True)
        from service import migrate

        migrate.upgrade(f"sqlite:///{srv.db_path}")
        keys = {n: _make_key(srv.db_path, n) for n in ("bulk", "alice")}
        srv.start()
        try:
            with_key = _http_median(srv.base, {"Authorization": f"Bearer {keys['alice']}"}, n_http)
        finally:
            srv.stop()
        off = Server(tmp, {"GRIDPLAN_WORKERS": "1", "GRIDPLAN_AUTH": "off"}, name="keyed")  # same database
        off.start()
        try:
            without = _http_median(off.base, {}, n_http)
        finally:
            off.stop()
        t.add("GET /jobs/{unknown} with a key", _ms(with_key), f"median of {n_http}")
        t.add("the same, GRIDPLAN_AUTH=off", _ms(without), f"median of {n_http}")
        t.add("difference over HTTP", _ms(with_key - without), "noise of a loaded machine included")
        rec.target("auth_overhead", f"{_ms(hit)} in process, {_ms(with_key - without)} over HTTP", hit <= 0.0002)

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
