"""Fleet questions in one request (issue 22): ``POST /plans`` against the planner's own time.

One ``gridplan serve`` (temporary SQLite, default local pool). 1,000 random start/goal pairs
(free cells, seeded) on a map, sent as one ``POST /plans`` (``exact``), median of a few runs;
beside it the same plans called in this process (``planners.plan`` on the map's problem with
each pair's endpoints, one core) and one ``POST /plan`` per pair for a sample. Only the
``/plans`` part of the issue exists yet: the matrix, tours and the warehouse-scale targets
are not measured here.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from planners import PlanningError, Problem, plan
from planners.formats.presets import get_preset

from .record import Config, Recorder, SectionSpec
from .service import Server, _uptime
from .stats import fmt_s

__all__ = ["SECTIONS", "run_fleet"]

PAIRS = 1000


def _pairs(problem: Problem, n: int, seed: int = 1) -> list[tuple[list[float], list[float]]]:
    """``n`` pairs of free cells (both endpoints valid for the problem), seeded."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~np.asarray(problem.grid, dtype=bool))
    out: list[tuple[list[float], list[float]]] = []
    while len(out) < n:
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        s, g = [float(a[1]), float(a[0])], [float(b[1]), float(b[0])]
        try:
            problem.with_endpoints(s, g)
        except PlanningError:  # a blocked or pinched point: draw again
            continue
        out.append((s, g))
    return out


def run_fleet(cfg: Config, rec: Recorder) -> None:
    rec.text(f"Load at start: `{_uptime()}` (2 cores, shared).")
    preset = "paper-env1"
    problem = get_preset(preset)
    n = 200 if cfg.quick else PAIRS
    pairs = _pairs(problem, n)
    body: dict[str, Any] = {"map": {"preset": preset}, "pairs": [{"start": s, "goal": g} for s, g in pairs]}
    runs = 3 if cfg.quick else 5
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-fleet-") as d:
        srv = Server(Path(d), name="fleet")
        srv.start()
        try:
            with httpx.Client(base_url=srv.base, timeout=120) as c:
                c.post("/plans", json=body, params={"wait": 60})  # warm
                e2e, jobs = [], []
                for _ in range(runs):
                    t0 = time.perf_counter()
                    job = c.post("/plans", json=body, params={"wait": 60}).json()
                    e2e.append(time.perf_counter() - t0)
                    jobs.append(job)
                singles = []
                for s, g in pairs[:100]:
                    t0 = time.perf_counter()
                    c.post("/plan", json={"map": {"preset": preset}, "start": s, "goal": g, "algorithm": "exact"})
                    singles.append(time.perf_counter() - t0)
        finally:
            srv.stop()
    inproc = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for s, g in pairs:
            plan(problem.with_endpoints(s, g), "exact")
        inproc.append(time.perf_counter() - t0)
    ok = all(j.get("status") == "succeeded" and len(j.get("results") or []) == n for j in jobs)
    med, base = statistics.median(e2e), statistics.median(inproc)
    single = statistics.median(singles)
    t = rec.table(
        f"POST /plans: {n} exact pairs on {preset} in one request (median of {runs})",
        ["What", "Time", "Per pair", "÷ in-process"],
    )
    t.add("POST /plans, client-seen", fmt_s(med), fmt_s(med / n), f"{med / base:.2f}×")
    t.add("  the job (total_s)", fmt_s(statistics.median(j["timings"]["total_s"] for j in jobs)), "", "")
    t.add("  its planning_s", fmt_s(statistics.median(j["timings"]["planning_s"] for j in jobs)), "", "")
    t.add("planners.plan in this process (one core)", fmt_s(base), fmt_s(base / n), "1×")
    t.add("one POST /plan per pair (sequential, 100 sampled)", fmt_s(single * n), fmt_s(single), f"{single * n / base:.1f}×")
    t.note("Every job succeeded with one result per pair." if ok else "A job did not succeed or lacked results.")
    rec.text(f"Load at end: `{_uptime()}`.")


SECTIONS = [
    SectionSpec(
        "fleet",
        "13. Fleet: many plans in one request (issue 22; only `POST /plans` so far)",
        run_fleet,
        (120, 60),
    )
]
