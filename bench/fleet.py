"""Fleet questions in one request (issue 22): ``POST /plans``, ``POST /matrix``, ``POST /tour``.

One ``gridplan serve`` (temporary SQLite, default local pool) per part.

* ``/plans``: 1,000 random start/goal pairs (free cells, seeded) on a map in one request
  (``exact``), median of a few runs; beside it the same plans called in this process
  (``planners.plan``, one core) and one ``POST /plan`` per pair for a sample.
* ``/matrix``: 100 x 100 random free cells on 1024² maps (the generated street and game maps of
  :mod:`bench.bigmaps`) and the 512² MovingAI 8room map, client-seen; 200 sampled cells checked
  against ``planners.plan(..., "exact")`` of that pair (1e-6, ``null`` exactly where it answers
  a closed environment). One 1000 x 1000 matrix on the street map.
* ``/tour``: 50 random waypoints, ``order: optimize``, client-seen; its length against farthest
  insertion and OR-Tools' guided local search given 30 s on the same matrix; a fixed order's
  length against the sum of its legs' single exact plans.
"""

from __future__ import annotations

import gzip
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from planners import PlanningError, Problem, plan
from planners.formats.presets import get_preset

from .bigmaps import game_map, street_map
from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import Server, _uptime
from .stats import fmt_s

MOVINGAI = Path(__file__).resolve().parents[2] / "shared" / "data" / "movingai"
MATRIX_100_MAX_S = 1.0
MATRIX_1000_MAX_S = 60.0
TOUR_50_MAX_S = 2.0
TOUR_GLS_MAX = 1.02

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
    _run_plans(cfg, rec)
    _run_matrix(cfg, rec)
    _run_tour(cfg, rec)
    rec.text(f"Load at end: `{_uptime()}`.")


def _run_plans(cfg: Config, rec: Recorder) -> None:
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


def _movingai_text(grid: np.ndarray) -> str:
    rows = ["".join("@" if b else "." for b in row) for row in grid]
    return f"type octile\nheight {grid.shape[0]}\nwidth {grid.shape[1]}\nmap\n" + "\n".join(rows) + "\n"


def _store(c: httpx.Client, grid: np.ndarray) -> str:
    """Upload a map as MovingAI text, gzip-compressed (a 1024² map is past the plain body limit); its id."""
    body = gzip.compress(json.dumps({"format": "movingai", "text": _movingai_text(grid)}).encode())
    r = c.post("/maps", content=body, headers={"Content-Type": "application/json", "Content-Encoding": "gzip"})
    r.raise_for_status()
    return str(r.json()["id"])


def _finished(c: httpx.Client, resp: httpx.Response) -> dict[str, Any]:
    """The job of a submit answer, polled to its end when the answer was 202 (past the longest ``?wait=``)."""
    job: dict[str, Any] = resp.json()
    while resp.status_code == 202 or job.get("status") in ("queued", "running"):
        time.sleep(0.2)
        resp = c.get(f"/jobs/{job['id']}")
        job = resp.json()
    return job


def _free_points(grid: np.ndarray, n: int, seed: int) -> list[list[float]]:
    free = np.argwhere(~grid)
    rng = np.random.default_rng(seed)
    return [[float(x), float(y)] for y, x in free[rng.choice(len(free), n, replace=False)]]


def _matrix_maps(cfg: Config) -> list[tuple[str, np.ndarray]]:
    out = [("street-1024 (seed 0)", street_map(1024, 0)), ("game-1024 (seed 0)", game_map(1024, 0))]
    if (MOVINGAI / "8room_000.map").is_file():
        from planners.formats.movingai import load_map

        out.append(("MovingAI 8room_000 (512²)", load_map(MOVINGAI / "8room_000.map")))
    return out[:1] if cfg.quick else out


def _check_cells(grid: np.ndarray, pts: list[list[float]], dist: list[list[float | None]], k: int) -> tuple[int, float, int]:
    """(cells checked, worst |matrix - single exact plan|, nulls that disagree) on ``k`` sampled cells."""
    base = Problem.create(grid, pts[0], pts[0])
    rng = np.random.default_rng(5)
    worst, wrong = 0.0, 0
    n = len(pts)
    for _ in range(k):
        i, j = int(rng.integers(n)), int(rng.integers(n))
        res = plan(base.with_endpoints(pts[i], pts[j]), "exact")
        got = dist[i][j]
        if res.length is None:
            wrong += got is not None
        elif got is None:
            wrong += 1
        else:
            worst = max(worst, abs(got - res.length))
    return k, worst, wrong


def _run_matrix(cfg: Config, rec: Recorder) -> None:
    n = 40 if cfg.quick else 100
    t = rec.table(
        f"POST /matrix: {n} x {n} random free cells, all-to-all sources x targets (client-seen, median of 3)",
        ["Map", "Client-seen", "Job planning_s", "Per row", "Cells checked", "Worst |Δ| vs single exact", "Wrong nulls"],
    )
    rows_100: list[tuple[str, float]] = []
    ok_cells = True
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-matrix-") as d:
        srv = Server(Path(d), name="matrix")
        srv.start()
        try:
            with httpx.Client(base_url=srv.base, timeout=600) as c:
                for name, grid in _matrix_maps(cfg):
                    pts = _free_points(grid, n, 11)
                    body = {"map": {"id": _store(c, grid)}, "sources": pts, "targets": pts}
                    c.post("/matrix", json=body, params={"wait": 60})  # warm: the mesh, the worker's map
                    times, jobs = [], []
                    for _ in range(3):
                        t0 = time.perf_counter()
                        jobs.append(c.post("/matrix", json=body, params={"wait": 60}).json())
                        times.append(time.perf_counter() - t0)
                    job = jobs[-1]
                    if job.get("status") != "succeeded":
                        t.add(name, "failed", job.get("error"), "", "", "", "")
                        ok_cells = False
                        continue
                    med = statistics.median(times)
                    rows_100.append((name, med))
                    k, worst, wrong = _check_cells(grid, pts, job["result"]["distances"], 40 if cfg.quick else 200)
                    ok_cells &= worst <= 1e-6 and wrong == 0
                    planning = statistics.median(j["timings"]["planning_s"] for j in jobs)
                    t.add(name, fmt_s(med), fmt_s(planning), fmt_s(planning / n), k, f"{worst:.1e}", wrong)
                big_row: tuple[str, float] | None = None
                if not cfg.quick:
                    name, grid = _matrix_maps(cfg)[0]
                    pts = _free_points(grid, 1000, 12)
                    body = {"map": {"id": _store(c, grid)}, "sources": pts, "targets": pts, "timeout_s": 120}
                    t0 = time.perf_counter()
                    job = _finished(c, c.post("/matrix", json=body, params={"wait": 60}))
                    took = time.perf_counter() - t0
                    if job.get("status") == "succeeded":
                        big_row = (f"1000 x 1000 on {name}", took)
                        k, worst, wrong = _check_cells(grid, pts, job["result"]["distances"], 100)
                        ok_cells &= worst <= 1e-6 and wrong == 0
                        t.add(f"{name}, 1000 x 1000", fmt_s(took), fmt_s(job["timings"]["planning_s"]),
                              fmt_s(job["timings"]["planning_s"] / 1000), k, f"{worst:.1e}", wrong)  # fmt: skip
                    else:
                        t.add(f"{name}, 1000 x 1000", "failed", str(job.get("error")), "", "", "", "")
        finally:
            srv.stop()
    t.note("Per row: the job's planning time over its rows (one one-to-many search per source, two threads).")
    partial = "quick run: 40 x 40 on one map" if cfg.quick else None
    rec.target_within("matrix-100", "POST /matrix 100 x 100, client-seen", rows_100, MATRIX_100_MAX_S, fmt_s, partial)
    rec.target_within("matrix-1000", "POST /matrix 1000 x 1000, client-seen", [big_row] if big_row else [], MATRIX_1000_MAX_S, fmt_s)
    rec.target("matrix-exact", "every sampled cell within 1e-6 of the single exact plan, null exactly where it has none"
               if ok_cells else "a sampled cell differed from its single exact plan (see the table)", ok_cells, partial)  # fmt: skip


def _gls_length(d: np.ndarray, n: int, end: int | None, seconds: float) -> float | None:
    """OR-Tools routing, guided local search for ``seconds`` on the matrix: the yardstick of the tour target."""
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:  # pragma: no cover - the bench extra installs it
        return None
    from planners.tour import tour_length

    size = n + 2
    dd = np.zeros((size, size))
    dd[: n + 1, : n + 1] = d[: n + 1, : n + 1]
    dd[: n + 1, n + 1] = 0.0 if end is None else d[: n + 1, end]
    dd[n + 1, :] = 0.0
    cost = np.rint(dd * 1e6 / max(1.0, float(dd.max()))).astype(np.int64).tolist()
    manager = pywrapcp.RoutingIndexManager(size, 1, [0], [n + 1])
    routing = pywrapcp.RoutingModel(manager)
    cb = routing.RegisterTransitCallback(lambda i, j: int(cost[manager.IndexToNode(i)][manager.IndexToNode(j)]))
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    sol = routing.SolveWithParameters(params)
    order, i = [], routing.Start(0)
    while not routing.IsEnd(i):
        node = manager.IndexToNode(i)
        if 1 <= node <= n:
            order.append(node)
        i = sol.Value(routing.NextVar(i))
    return tour_length(d, [0, *order, *([] if end is None else [end])])


def _run_tour(cfg: Config, rec: Recorder) -> None:
    from planners.geometry import Geometry
    from planners.matrix import distance_matrix
    from planners.tour import farthest_insertion, tour_length

    n = 50
    gls_s = 5.0 if cfg.quick else 30.0
    t = rec.table(
        f"POST /tour: {n} random waypoints, order optimize (client-seen); lengths ÷ OR-Tools GLS {gls_s:g} s on the same matrix",
        ["Map, shape", "Client-seen", "Method", "÷ GLS", "Farthest insertion ÷ GLS", "Fixed order: |Σ legs - Σ single plans|"],
    )
    times: list[tuple[str, float]] = []
    ratios: list[tuple[str, float]] = []
    fi_ok = True
    maps = [("street-1024 (seed 0)", street_map(1024, 0))]
    if (MOVINGAI / "8room_000.map").is_file() and not cfg.quick:
        from planners.formats.movingai import load_map

        maps.append(("MovingAI 8room_000 (512²)", load_map(MOVINGAI / "8room_000.map")))
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-tour-") as d:
        srv = Server(Path(d), name="tour")
        srv.start()
        try:
            with httpx.Client(base_url=srv.base, timeout=600) as c:
                for name, grid in maps:
                    map_id = _store(c, grid)
                    geo = Geometry(grid)
                    for shape in ("open", "roundtrip"):
                        pts = _free_points(grid, n + 1, 21 if shape == "open" else 22)
                        body = {"map": {"id": map_id}, "start": pts[0], "waypoints": pts[1:], "order": "optimize",
                                "roundtrip": shape == "roundtrip", "timeout_s": 60}  # fmt: skip
                        c.post("/tour", json={**body, "waypoints": pts[1:4]}, params={"wait": 60})  # warm the map
                        t0 = time.perf_counter()
                        job = c.post("/tour", json=body, params={"wait": 60}).json()
                        took = time.perf_counter() - t0
                        if job.get("status") != "succeeded":
                            t.add(f"{name}, {shape}", "failed", str(job.get("error") or job.get("code")), "", "", "")
                            continue
                        res = job["result"]
                        dm = distance_matrix(geo, pts).lengths
                        end = 0 if shape == "roundtrip" else None
                        gls = _gls_length(dm, n, end, gls_s)
                        fi = tour_length(dm, [0, *[k + 1 for k in farthest_insertion(dm, n, end)], *([0] if end == 0 else [])])
                        fi_ok &= res["length"] <= fi + 1e-6
                        times.append((f"{name}, {shape}", took))
                        if gls:
                            ratios.append((f"{name}, {shape}", res["length"] / gls))
                        fixed = c.post("/tour", json={**body, "order": "fixed", "waypoints": pts[1:11]}, params={"wait": 60}).json()
                        legs = fixed["result"]["legs"]
                        base = Problem.create(grid, pts[0], pts[0])
                        single = sum(plan(base.with_endpoints(leg["path"][0], leg["path"][-1]), "exact").length or 0.0 for leg in legs)
                        delta = abs(fixed["result"]["length"] - single)
                        t.add(f"{name}, {shape}", fmt_s(took), res["method"], f"{res['length'] / gls:.4f}" if gls else "—",
                              f"{fi / gls:.4f}" if gls else "—", f"{delta:.1e}")  # fmt: skip
        finally:
            srv.stop()
    rec.target_within("tour-50", "POST /tour with 50 waypoints, client-seen", times, TOUR_50_MAX_S, fmt_s)
    rec.target_within("tour-gls", "tour length ÷ OR-Tools GLS 30 s", ratios, TOUR_GLS_MAX, lambda x: f"{x:.4f}",
                      "quick run: GLS 5 s" if cfg.quick else None)  # fmt: skip
    rec.target("tour-fi", "never longer than farthest insertion" if fi_ok else "longer than farthest insertion on a run", fi_ok)


SECTIONS = [
    SectionSpec(
        "fleet",
        "13. Fleet: batches, distance matrices and tours in one request (issue 22)",
        run_fleet,
        (420, 150),
        (
            TargetSpec("matrix-100", f"issue 22: POST /matrix 100 x 100 on a 1024² map ≤ {MATRIX_100_MAX_S:g} s end to end"),
            TargetSpec("matrix-1000", f"issue 22: POST /matrix 1000 x 1000 ≤ {MATRIX_1000_MAX_S:g} s"),
            TargetSpec("matrix-exact", "issue 22: every cell within 1e-6 of the single exact plan, null exactly where no path"),
            TargetSpec("tour-50", f"issue 22: POST /tour with 50 waypoints ≤ {TOUR_50_MAX_S:g} s end to end"),
            TargetSpec("tour-gls", "issue 22: optimised tour within 2 % of OR-Tools guided local search given 30 s"),
            TargetSpec("tour-fi", "issue 22: optimised tour never longer than farthest insertion"),
        ),
    )
]
