"""Hostile and large request bodies against a real server: does the event loop stay free?

Two scenarios against one fresh ``gridplan serve`` (API keys on, two keys):

* **bomb**: one gzip body (a quarter of a megabyte) that inflates to 256 MB of
  ``{"grid": [[0,0,...]]}``, sent with a key to ``POST /maps`` (and once without a key).
  Meanwhile ``GET /healthz`` is probed every 10 ms and another key plans A* on
  ``paper-env1`` back to back; the API process's RSS is sampled every 20 ms.
* **legal**: a 4096 × 4096 map as gzip JSON (``json.dumps`` of the rows, what a Python
  client sends), to ``POST /maps`` and inline in ``POST /plan?wait=0``: the time until it
  is accepted (201/200, 202), with the same ``/healthz`` probe.

Idle figures (``/healthz`` and the other key's plan) are measured in the same run, in idle
windows before and between the loads and pooled, so the ratios hold on a noisy shared machine.

Run on its own: ``python -m bench.hostile_bodies [bomb] [legal]`` (prints the figures and
the verdicts). For the ``hostile`` bench section: :func:`run_bodies` (every figure from one
server run), :func:`verdicts` (the targets decided), :func:`report`, and the parts
:func:`keyed_server`, :func:`measure_bomb`, :func:`measure_legal`.
"""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import httpx
import numpy as np

from .service import ROOT, Server

__all__ = [
    "BOMB_INFLATED_BYTES",
    "LEGAL_SIDE",
    "Probe",
    "bomb_body",
    "keyed_server",
    "legal_grid",
    "legal_grid_body",
    "measure_bomb",
    "measure_legal",
    "report",
    "rss_mb",
    "run_bodies",
    "verdicts",
]

BOMB_INFLATED_BYTES = 256 * 1024 * 1024
LEGAL_SIDE = 4096
HEALTHZ_P99_MAX_S = 0.100
PLAN_P99_MAX_RATIO = 2.0
RSS_PEAK_MAX_MB = 1536.0
RSS_BACK_WITHIN_MB = 200.0
LEGAL_ACCEPT_MAX_S = 3.0
PLAN = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}
GZIP_JSON = {"Content-Type": "application/json", "Content-Encoding": "gzip"}


def bomb_body(inflated: int = BOMB_INFLATED_BYTES) -> bytes:
    """``{"grid": [[0,0,...,0]]}`` of ``inflated`` bytes, gzip level 9 (compressed piecewise)."""
    head, tail = b'{"grid": [[', b"0]]}"
    zeros = (inflated - len(head) - len(tail)) // 2
    comp = zlib.compressobj(9, zlib.DEFLATED, 16 + zlib.MAX_WBITS)
    out = [comp.compress(head)]
    piece = b"0," * (1 << 20)
    for _ in range(zeros // (1 << 20)):
        out.append(comp.compress(piece))
    out.append(comp.compress(b"0," * (zeros % (1 << 20))))
    out.append(comp.compress(tail))
    out.append(comp.flush())
    return b"".join(out)


def legal_grid(side: int = LEGAL_SIDE) -> np.ndarray:
    """A side x side warehouse: outer wall, rows of shelves; (8, 8) and (side-9, side-9) are free."""
    occ = np.zeros((side, side), dtype=bool)
    occ[:4, :] = occ[-4:, :] = occ[:, :4] = occ[:, -4:] = True
    for top in range(100, side - 200, 60):
        for left in range(100, side - 300, 320):
            occ[top : top + 12, left : left + 260] = True
    return occ


def legal_grid_body(grid: np.ndarray, plan: bool) -> bytes:
    """The grid as gzip JSON (``json.dumps`` separators): ``POST /maps``, or inline in a ``POST /plan``."""
    rows = json.dumps(grid.astype(np.uint8).tolist())
    if plan:
        n = grid.shape[0]
        text = '{"map": {"grid": ' + rows + f'}}, "start": [8, 8], "goal": [{n - 9}, {n - 9}], "algorithm": "astar"}}'
    else:
        text = '{"grid": ' + rows + "}"
    return gzip.compress(text.encode(), compresslevel=6)


def _pct(values: list[float], q: float) -> float | None:
    if not values:
        return None
    if len(values) == 1:
        return values[0]
    return float(np.percentile(values, q))


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


@dataclass
class Probe:
    """Background loops against the server while a load runs: ``/healthz`` every ``period_s``,
    another key's plan back to back (optional), and the API process's RSS."""

    base: str
    pid: int
    plan_headers: dict[str, str] | None = None
    period_s: float = 0.010
    healthz: list[float] = field(default_factory=list)
    plans: list[float] = field(default_factory=list)
    rss: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)
    _threads: list[threading.Thread] = field(default_factory=list)

    def _loop(self, body: Callable[[httpx.Client], None], period: float) -> None:
        with httpx.Client(base_url=self.base, timeout=120) as c:
            while not self._stop.is_set():
                t0 = time.perf_counter()
                try:
                    body(c)
                except (httpx.HTTPError, AssertionError) as exc:
                    self.failures.append(repr(exc))
                left = period - (time.perf_counter() - t0)
                if left > 0:
                    self._stop.wait(left)

    def _health(self, c: httpx.Client) -> None:
        t0 = time.perf_counter()
        r = c.get("/healthz")
        self.healthz.append(time.perf_counter() - t0)
        assert r.status_code == 200, r.status_code

    def _plan(self, c: httpx.Client) -> None:
        t0 = time.perf_counter()
        r = c.post("/plan", params={"wait": 60}, json=PLAN, headers=self.plan_headers)
        self.plans.append(time.perf_counter() - t0)
        assert r.status_code == 200, (r.status_code, r.text[:200])

    def _memory(self, c: httpx.Client) -> None:
        self.rss.append(rss_mb(self.pid))

    def __enter__(self) -> Self:
        loops: list[tuple[Callable[[httpx.Client], None], float]] = [(self._health, self.period_s), (self._memory, 0.02)]
        if self.plan_headers is not None:
            loops.append((self._plan, 0.0))
        for fn, period in loops:
            t = threading.Thread(target=self._loop, args=(fn, period), daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(130)

    def figures(self) -> dict[str, Any]:
        return {
            "healthz_n": len(self.healthz),
            "healthz_p50_s": _pct(self.healthz, 50),
            "healthz_p99_s": _pct(self.healthz, 99),
            "healthz_max_s": max(self.healthz, default=None),
            "plan_n": len(self.plans),
            "plan_p50_s": _pct(self.plans, 50),
            "plan_p99_s": _pct(self.plans, 99),
            "rss_peak_mb": max(self.rss, default=None),
            "failures": self.failures[:5],
        }


def _make_key(db: Path, name: str) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRIDPLAN_")}
    env["GRIDPLAN_DATABASE_URL"] = f"sqlite:///{db}"
    out = subprocess.run(
        [sys.executable, "-m", "service", "keys", "create", name],
        cwd=ROOT, env=env, capture_output=True, text=True, check=True,
    )
    return out.stdout.strip()


@contextmanager
def keyed_server(tmp: Path, env: dict[str, str] | None = None) -> Iterator[tuple[Server, dict[str, dict[str, str]]]]:
    """A fresh server with two API keys (``bulk`` sends the load, ``alice`` the probes' plans)."""
    from service.storage import migrate

    srv = Server(tmp, {"GRIDPLAN_WORKERS": "1", **(env or {})}, name="bodies")
    migrate.upgrade(f"sqlite:///{srv.db_path}")
    keys = {n: {"Authorization": f"Bearer {_make_key(srv.db_path, n)}"} for n in ("bulk", "alice")}
    srv.start()
    try:
        yield srv, keys
    finally:
        srv.stop()


def _idle(srv: Server, keys: dict[str, dict[str, str]], seconds: float) -> Probe:
    assert srv.proc is not None
    with Probe(srv.base, srv.proc.pid, keys["alice"]) as p:
        time.sleep(seconds)
    return p


def _pooled(*probes: Probe) -> dict[str, Any]:
    """One probe's figures from the samples of several idle windows (before and after the loads:
    the machine is shared, so an idle figure from one moment alone says little)."""
    assert probes
    both = Probe(probes[0].base, probes[0].pid)
    for p in probes:
        both.healthz += p.healthz
        both.plans += p.plans
        both.rss += p.rss
        both.failures += p.failures
    return both.figures()


def _send(
    srv: Server, path: str, body: bytes, headers: dict[str, str], params: dict[str, Any] | None = None
) -> tuple[int, str, float, dict[str, Any]]:
    t0 = time.perf_counter()
    with httpx.Client(base_url=srv.base, timeout=600) as c:
        r = c.post(path, content=body, headers={**GZIP_JSON, **headers}, params=params)
    took = time.perf_counter() - t0
    try:
        answer = r.json()
    except ValueError:
        answer = {"code": "?"}
    return r.status_code, answer.get("code", "") if r.status_code >= 400 else "", took, answer


def _final_status(srv: Server, job_id: str, headers: dict[str, str], timeout_s: float = 120.0) -> str:
    """The stored job's final status (an accepted job must not be lost: worker_lost, interrupted)."""
    deadline = time.monotonic() + timeout_s
    with httpx.Client(base_url=srv.base, timeout=30) as c:
        while time.monotonic() < deadline:
            job = c.get(f"/jobs/{job_id}", headers=headers).json()
            if job["status"] in ("succeeded", "failed", "cancelled"):
                error = (job.get("error") or {}).get("code")
                return str(job["status"]) + (f" ({error})" if error else "")
            time.sleep(0.1)
    return "still active"


def measure_bomb(srv: Server, keys: dict[str, dict[str, str]], bomb: bytes, *, with_key: bool = True, settle_s: float = 3.0) -> dict[str, Any]:
    """One bomb to ``POST /maps`` under the probes: its answer, and the server's figures."""
    assert srv.proc is not None
    pid = srv.proc.pid
    before = rss_mb(pid)
    with Probe(srv.base, pid, keys["alice"]) as p:
        time.sleep(0.5)
        status, code, took, _ = _send(srv, "/maps", bomb, keys["bulk"] if with_key else {})
        time.sleep(0.5)
    time.sleep(settle_s)
    return {"status": status, "code": code, "answer_s": took, "rss_before_mb": before,
            "rss_after_mb": rss_mb(pid), **p.figures()}


def measure_legal(srv: Server, keys: dict[str, dict[str, str]], body: bytes, *, plan: bool) -> dict[str, Any]:
    """One legal 4096² gzip JSON map (``POST /maps``, or inline in ``POST /plan?wait=0``) under the probe."""
    assert srv.proc is not None
    with Probe(srv.base, srv.proc.pid) as p:
        time.sleep(0.3)
        path, params = ("/plan", {"wait": 0}) if plan else ("/maps", None)
        status, code, took, answer = _send(srv, path, body, keys["bulk"], params)
        time.sleep(0.3)
    job = _final_status(srv, answer["id"], keys["bulk"]) if plan and status in (200, 202) else None
    return {"status": status, "code": code, "answer_s": took, "job": job, **p.figures()}


def run_bodies(
    tmp: Path, *, legal_side: int = LEGAL_SIDE, bomb_bytes: int = BOMB_INFLATED_BYTES, parts: tuple[str, ...] = ("bomb", "legal")
) -> dict[str, Any]:
    """Every figure of this module from one server run: idle, bomb (with and without a key), legal maps."""
    out: dict[str, Any] = {}
    bomb = bomb_body(bomb_bytes)
    grid = legal_grid(legal_side)
    maps_body, plan_body = legal_grid_body(grid, plan=False), legal_grid_body(grid, plan=True)
    out["sizes"] = {"bomb_gzip_bytes": len(bomb), "bomb_inflated_bytes": bomb_bytes,
                    "legal_maps_gzip_bytes": len(maps_body), "legal_plan_gzip_bytes": len(plan_body)}
    with keyed_server(tmp) as (srv, keys):
        assert srv.proc is not None
        time.sleep(1.0)
        out["rss_baseline_mb"] = rss_mb(srv.proc.pid)
        idle = [_idle(srv, keys, 4.0)]
        if "bomb" in parts:
            out["bomb_key"] = measure_bomb(srv, keys, bomb, with_key=True)
            idle.append(_idle(srv, keys, 4.0))
            out["bomb_nokey"] = measure_bomb(srv, keys, bomb, with_key=False)
            idle.append(_idle(srv, keys, 4.0))
        out["idle"] = _pooled(*idle)
        if "legal" in parts:
            out["legal_maps"] = measure_legal(srv, keys, maps_body, plan=False)
            out["legal_plan"] = measure_legal(srv, keys, plan_body, plan=True)
        out["rss_final_mb"] = rss_mb(srv.proc.pid)
    return out


def verdicts(fig: dict[str, Any]) -> dict[str, bool]:
    """The issue's targets, decided from :func:`run_bodies`' figures."""
    idle_plan = fig["idle"]["plan_p99_s"] or 0.0
    ok: dict[str, bool] = {}
    b = fig.get("bomb_key")
    if b is not None:
        ok["bomb_healthz_p99"] = (b["healthz_p99_s"] or 1e9) <= HEALTHZ_P99_MAX_S
        ok["bomb_plan_p99"] = (b["plan_p99_s"] or 1e9) <= PLAN_P99_MAX_RATIO * idle_plan
        ok["bomb_rss_peak"] = (b["rss_peak_mb"] or 1e9) <= RSS_PEAK_MAX_MB
        ok["bomb_rss_back"] = b["rss_after_mb"] - fig["rss_baseline_mb"] <= RSS_BACK_WITHIN_MB
        ok["bomb_refused_413"] = b["status"] == 413
    for name in [n for n in ("legal_maps", "legal_plan") if n in fig]:
        f = fig[name]
        ok[f"{name}_accepted_3s"] = f["status"] in (200, 201, 202) and f["answer_s"] <= LEGAL_ACCEPT_MAX_S
        ok[f"{name}_healthz_p99"] = (f["healthz_p99_s"] or 1e9) <= HEALTHZ_P99_MAX_S
        if f.get("job") is not None:
            ok[f"{name}_job_not_lost"] = not any(w in f["job"] for w in ("worker_lost", "interrupted", "still"))
    probes = [fig[n]["failures"] for n in ("idle", "bomb_key", "bomb_nokey", "legal_maps", "legal_plan") if n in fig]
    ok["no_probe_failed"] = not any(probes)
    return ok


def _ms(s: float | None) -> str:
    return "-" if s is None else f"{s * 1000:.1f} ms"


def report(fig: dict[str, Any]) -> str:
    """The figures as plain text lines."""
    lines = [f"sizes: {fig['sizes']}", f"RSS baseline {fig['rss_baseline_mb']:.0f} MB"]
    i = fig["idle"]
    lines.append(f"idle: /healthz p50 {_ms(i['healthz_p50_s'])} p99 {_ms(i['healthz_p99_s'])} (n={i['healthz_n']}); "
                 f"plan p50 {_ms(i['plan_p50_s'])} p99 {_ms(i['plan_p99_s'])} (n={i['plan_n']})")
    for name in [n for n in ("bomb_key", "bomb_nokey") if n in fig]:
        b = fig[name]
        lines.append(
            f"{name}: {b['status']} {b['code']} after {b['answer_s']:.2f} s; /healthz p99 {_ms(b['healthz_p99_s'])} "
            f"max {_ms(b['healthz_max_s'])} (n={b['healthz_n']}); plan p99 {_ms(b['plan_p99_s'])} (n={b['plan_n']}); "
            f"RSS before {b['rss_before_mb']:.0f} MB, peak {b['rss_peak_mb']:.0f} MB, after {b['rss_after_mb']:.0f} MB"
            + (f"; failures {b['failures']}" if b["failures"] else "")
        )
    for name in [n for n in ("legal_maps", "legal_plan") if n in fig]:
        f = fig[name]
        lines.append(f"{name}: {f['status']} {f['code']} after {f['answer_s']:.2f} s; /healthz p99 {_ms(f['healthz_p99_s'])} "
                     f"max {_ms(f['healthz_max_s'])} (n={f['healthz_n']}); RSS peak {f['rss_peak_mb']:.0f} MB"
                     + (f"; job {f['job']}" if f.get("job") else ""))
    lines.append(f"RSS at the end {fig['rss_final_mb']:.0f} MB")
    lines += [f"  {'ok  ' if v else 'MISS'} {k}" for k, v in verdicts(fig).items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m bench.hostile_bodies [bomb] [legal]`` (both by default)."""
    parts = tuple(argv if argv is not None else sys.argv[1:]) or ("bomb", "legal")
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-bodies-") as d:
        fig = run_bodies(Path(d), parts=parts)
    print(report(fig))
    print(json.dumps(fig, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
