"""Hybrid-A* for car-like robots (issue 26) on a 344k-cell ROS map: time, validity, length.

The ``vehicles`` section of ``make bench`` (``python -m bench --only vehicles``); by hand:
``python -m bench.vehicles [--queries N] [--seed S]``. The map is a
587 x 587 crop (344,569 cells) of the Nav2 warehouse map; the vehicle has a turning
radius of 8 cells (0.4 m at 0.05 m per cell) and a disc footprint of 3 cells, 72
headings. For every seeded query (two free poses at least 40 cells apart, random yaws)
both models plan with a 2 s deadline after a warm-up; each path is re-checked by the
independent checker of tests/planners/vehicles_reference.py. Lengths are compared with
the same query without kinematics: the exact any-angle planner at clearance ``r``
(square dilation: a little longer than the disc's optimum) and at ``r / sqrt(2)`` (its
squares lie inside the disc's dilation: a lower bound on every disc path).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planners import Problem, plan
from planners.formats.maps import parse_ros_map
from planners.vehicles import MODELS, plan_vehicle
from planners.vehicles.footprint import CollisionMap
from tests.planners.vehicles_reference import reference_problems

from .record import Config, Recorder, SectionSpec, TargetSpec
from .stats import fmt_s

Pose = tuple[float, float, float]

DATA = Path("/work/shared/data/ros/nav2_warehouse")
R = 8.0
ROBOT = 3.0


def load_map() -> np.ndarray:
    md = parse_ros_map((DATA / "warehouse.yaml").read_text(), (DATA / "warehouse.pgm").read_bytes())
    g = np.asarray(md.grid)
    h, w = g.shape
    best, best_free = None, -1.0
    for y0 in range(0, h - 587 + 1, 97):  # the crop with the most free cells
        for x0 in range(0, w - 587 + 1, 97):
            c = g[y0 : y0 + 587, x0 : x0 + 587]
            f = 1.0 - float(c.mean())
            if f > best_free:
                best, best_free = c, f
    assert best is not None
    return np.ascontiguousarray(best)


def queries(grid: np.ndarray, n: int, seed: int) -> list[tuple[Pose, Pose]]:
    cm = CollisionMap.build(grid)
    rng = np.random.default_rng(seed)
    h, w = grid.shape
    free = np.argwhere((cm.dist >= ROBOT + 2.0) & (grid == 0))
    free = free[(free[:, 0] > ROBOT + 1) & (free[:, 0] < h - ROBOT - 2) & (free[:, 1] > ROBOT + 1) & (free[:, 1] < w - ROBOT - 2)]
    out = []
    while len(out) < n:
        a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
        if math.hypot(*(a - b)) < 40:
            continue
        out.append(((float(a[1]), float(a[0]), float(rng.uniform(-math.pi, math.pi))), (float(b[1]), float(b[0]), float(rng.uniform(-math.pi, math.pi)))))
    return out


def pct(v: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(v), q)) if v else math.nan


@dataclass
class ModelRun:
    """One model over every query: wall times (s), found, stopped, checker failures, length ratios."""

    model: str
    times: list[float] = field(default_factory=list)
    found: int = 0
    stopped: int = 0
    invalid: int = 0
    ratio_hi: list[float] = field(default_factory=list)
    ratio_lo: list[float] = field(default_factory=list)
    expansions: list[int] = field(default_factory=list)


def baselines(grid: np.ndarray, qs: list[tuple[Pose, Pose]]) -> tuple[list[float], list[float]]:
    """The exact any-angle lengths without kinematics at clearance r (square) and r / sqrt 2 (a lower bound)."""
    base_hi, base_lo = [], []
    for s, g in qs:
        hi = plan(Problem.create(grid, s[:2], g[:2], clearance=ROBOT), "exact")
        lo = plan(Problem.create(grid, s[:2], g[:2], clearance=ROBOT / math.sqrt(2)), "exact")
        base_hi.append(hi.length if hi.path is not None and hi.length is not None else math.nan)
        base_lo.append(lo.length if lo.path is not None and lo.length is not None else math.nan)
    return base_hi, base_lo


def run_model(grid: np.ndarray, qs: list[tuple[Pose, Pose]], model: str, base: tuple[list[float], list[float]], deadline: float) -> ModelRun:
    """Every query with one model; each path re-checked by the independent checker."""
    out = ModelRun(model)
    for (s, g), bh, bl in zip(qs, *base, strict=True):
        t = time.perf_counter()
        res = plan_vehicle(grid, s, g, model=model, min_turning_radius=R, robot_radius=ROBOT, deadline_s=deadline)
        out.times.append(time.perf_counter() - t)
        out.expansions.append(res.expansions)
        out.stopped += res.stopped is not None
        if res.poses is None or res.reverse is None:
            continue
        out.found += 1
        if reference_problems(grid, res.poses, res.reverse, model=model, radius=R, start=s, goal=g, robot_radius=ROBOT):
            out.invalid += 1
        if math.isfinite(bh):
            out.ratio_hi.append(res.length / bh)
        if math.isfinite(bl):
            out.ratio_lo.append(res.length / bl)
    return out


def _aisle() -> tuple[np.ndarray, Pose]:
    """A hall with a dead-end aisle 5 cells wide going up from its top wall (as in the planner tests)."""
    g = np.zeros((50, 60), bool)
    g[:22, :] = True
    g[:22, 28:33] = False
    g[:3, :] = True
    return g, (30.0, 6.0, -math.pi / 2)


def parking(deadline: float) -> list[tuple[str, str, str, float, bool]]:
    """Leaving and entering the end of a dead-end aisle nose first (R 6, disc 1.5): (case, model, outcome, s, valid)."""
    grid, parked = _aisle()
    cases = [("back out of the aisle", parked, (45.0, 38.0, 0.0)), ("park nose out", (10.0, 38.0, 0.0), (parked[0], parked[1], math.pi / 2))]
    rows = []
    for name, s, g in cases:
        for model in MODELS:
            t = time.perf_counter()
            res = plan_vehicle(grid, s, g, model=model, min_turning_radius=6.0, robot_radius=1.5, deadline_s=deadline)
            wall = time.perf_counter() - t
            if res.poses is not None and res.reverse is not None:
                ok = not reference_problems(grid, res.poses, res.reverse, model=model, radius=6.0, start=s, goal=g, robot_radius=1.5)
                rows.append((name, model, f"solved, {int(res.reverse.sum())} reversing poses", wall, ok))
            else:
                rows.append((name, model, res.stopped or "closed_environment", wall, True))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--queries", type=int, default=40)
    ap.add_argument("--seed", type=int, default=26)
    ap.add_argument("--deadline", type=float, default=2.0)
    args = ap.parse_args()
    grid = load_map()
    print(f"map: warehouse crop {grid.shape[1]} x {grid.shape[0]} = {grid.size} cells, {100 * grid.mean():.1f} % blocked; R = {R} cells, robot radius {ROBOT} cells, 72 headings")
    qs = queries(grid, args.queries, args.seed)
    warm(grid, qs)
    base = baselines(grid, qs)
    for model in MODELS:
        m = run_model(grid, qs, model, base, args.deadline)
        ms = [1000 * t for t in m.times]
        print(
            f"{model:12s} found {m.found}/{len(qs)} (stopped {m.stopped}), invalid under the independent checker {m.invalid}; "
            f"time ms p50 {pct(ms, 50):.0f} p95 {pct(ms, 95):.0f} max {max(ms):.0f}; expansions p50 {pct(m.expansions, 50):.0f}; "
            f"length / exact(clearance r) median {statistics.median(m.ratio_hi) if m.ratio_hi else math.nan:.3f} "
            f"p95 {pct(m.ratio_hi, 95):.3f}; / exact(r/sqrt2 lower bound) median {statistics.median(m.ratio_lo) if m.ratio_lo else math.nan:.3f}"
        )
    for name, model, outcome, wall, ok in parking(10.0):
        print(f"{name}: {model} {outcome} in {wall:.2f} s{'' if ok else ' (INVALID)'}")


def warm(grid: np.ndarray, qs: list[tuple[Pose, Pose]]) -> None:
    """Load the kernels from the disk cache and build the map's distance transform before timing."""
    for model in MODELS:
        plan_vehicle(grid, qs[0][0], qs[0][1], model=model, min_turning_radius=R, robot_radius=ROBOT)


P95_MAX_S = 0.2
LENGTH_MAX = 1.1


def run_vehicles(cfg: Config, rec: Recorder) -> None:
    """``make bench``'s ``vehicles`` section: the targets of issue 26 on the 344k-cell crop, and the parking case."""
    n = 12 if cfg.quick else 120
    grid = load_map()
    qs = queries(grid, n, 26)
    warm(grid, qs)
    base = baselines(grid, qs)
    rec.text(
        f"Nav2 warehouse map, crop {grid.shape[1]} × {grid.shape[0]} = {grid.size:,} cells ({100 * grid.mean():.1f} % blocked) at "
        f"0.05 m per cell; turning radius {R:g} cells (0.4 m), disc footprint {ROBOT:g} cells (0.15 m), 72 headings, Smac's penalties; "
        f"{n} seeded queries (free poses ≥ 40 cells apart, random yaws), 2 s deadline, `plan_vehicle` in this process after a warm-up. "
        "Every path re-checked by the independent checker (tests/planners/vehicles_reference.py). Lower bound: the exact any-angle "
        "length at clearance r/√2 (its squares lie inside the disc's dilation), without kinematics."
    )
    t = rec.table("Hybrid-A* per model", ["Model", "Found", "Stopped", "Checker failures", "p50", "p95", "Max",
                                           "Length ÷ lower bound (median)", "Length ÷ exact at clearance r (median)"])  # fmt: skip
    runs = [run_model(grid, qs, model, base, 2.0) for model in MODELS]
    for m in runs:
        t.add(m.model, f"{m.found}/{n}", m.stopped, m.invalid, fmt_s(pct(m.times, 50)), fmt_s(pct(m.times, 95)), fmt_s(max(m.times)),
              f"{statistics.median(m.ratio_lo):.3f}" if m.ratio_lo else "—", f"{statistics.median(m.ratio_hi):.3f}" if m.ratio_hi else "—")  # fmt: skip
    partial = f"quick: {n} queries" if cfg.quick else None
    invalid = sum(m.invalid for m in runs)
    rec.target("vehicles-valid", f"{invalid} of {sum(m.found for m in runs)} paths failed the independent checker (both models)", invalid == 0, partial)
    rec.target_within("vehicles-p95", "p95 per model", [(m.model, pct(m.times, 95)) for m in runs], P95_MAX_S, fmt_s, partial)
    medians = [(m.model, statistics.median(m.ratio_lo)) for m in runs if m.ratio_lo]
    rec.target_within("vehicles-length", "median length ÷ lower bound", medians, LENGTH_MAX, lambda v: f"{v:.3f}", partial)
    t = rec.table("Dead-end aisle (R 6 cells, disc 1.5 cells, 10 s deadline)", ["Case", "Model", "Outcome", "Wall", "Checker"])
    rows = parking(10.0)
    for name, model, outcome, wall, ok in rows:
        t.add(name, model, outcome, fmt_s(wall), "ok" if ok else "FAILED")
    rs_ok = all(o.startswith("solved") and ok for _, m, o, _, ok in rows if m == "reeds_shepp")
    dub_none = all(not o.startswith("solved") for _, m, o, _, _ in rows if m == "dubins")
    rec.target("vehicles-parking", f"Reeds–Shepp {'solved' if rs_ok else 'did not solve'} both aisle cases; Dubins "
               f"{'had no path in either' if dub_none else 'found a path'}", rs_ok and dub_none)  # fmt: skip
    _service_rows(grid, qs[: 10 if cfg.quick else 30], rec)


RES = 0.05


def _service_rows(grid: np.ndarray, qs: list[tuple[Pose, Pose]], rec: Recorder) -> None:
    """``POST /plan`` with ``algorithm: hybrid`` in metres on the crop stored as a ROS map: client-seen
    time against the job's own planning time, every path re-checked (in cells) by the independent checker."""
    import tempfile

    import httpx

    from planners.formats.maps import grid_to_world

    from .service import Server

    occupancy = {"info": {"width": grid.shape[1], "height": grid.shape[0], "resolution": RES, "origin": [0.0, 0.0, 0.0]},
                 "data": (grid.reshape(-1).astype(int) * 100).tolist()}  # fmt: skip
    t = rec.table(f"POST /plan, algorithm hybrid, through the service (units metres: R {R * RES:g} m, disc {ROBOT * RES:g} m; "
                  f"{len(qs)} queries per model, wait 30 s)", ["Model", "Succeeded", "Checker failures", "Client-seen p50", "Client-seen p95",
                                                              "Job planning_s p50", "Poses per path (median)"])  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-vehicles-") as d:
        srv = Server(Path(d), name="vehicles")
        srv.start()
        try:
            with httpx.Client(base_url=srv.base, timeout=120) as c:
                map_id = c.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": occupancy}).json()["id"]
                for model in MODELS:
                    seen, planning, poses, ok, bad = [], [], [], 0, 0
                    for i, (s, g) in enumerate([qs[0], *qs]):
                        (sx, sy), (gx, gy) = grid_to_world([s[:2], g[:2]], RES, (0.0, 0.0, 0.0))
                        body = {"map": {"id": map_id}, "units": "metres", "algorithm": "hybrid", "timeout_s": 2,
                                "start": [float(sx), float(sy), s[2]], "goal": [float(gx), float(gy), g[2]],
                                "kinematics": {"model": model, "min_turning_radius": R * RES}, "robot_radius": ROBOT * RES}  # fmt: skip
                        t0 = time.perf_counter()
                        r = c.post("/plan", json=body, params={"wait": 30})
                        wall = time.perf_counter() - t0
                        if i == 0:
                            continue  # the worker's first vehicle job loads the kernels
                        seen.append(wall)
                        job = r.json() if r.status_code in (200, 422) else {}
                        res = job.get("result") if job.get("status") == "succeeded" else None
                        if job.get("timings", {}).get("planning_s") is not None:
                            planning.append(job["timings"]["planning_s"])
                        if res:
                            ok += 1
                            poses.append(len(res["poses"]))
                            cells_s, cells_g = job["start"], job["goal"]
                            bad += bool(reference_problems(grid, res["poses"], res["reverse"], model=model, radius=R,
                                                           start=(*cells_s, job["start_yaw"]), goal=(*cells_g, job["goal_yaw"]), robot_radius=ROBOT))  # fmt: skip
                    t.add(model, f"{ok}/{len(qs)}", bad, fmt_s(pct(seen, 50)), fmt_s(pct(seen, 95)), fmt_s(pct(planning, 50)),
                          f"{statistics.median(poses):.0f}" if poses else "—")  # fmt: skip
        finally:
            srv.stop()


SECTIONS = [
    SectionSpec(
        "vehicles",
        "15. Vehicles: Hybrid-A* with a turning radius and a footprint (issue 26)",
        run_vehicles,
        (240, 90),
        (
            TargetSpec("vehicles-valid", "issue 26: 0 paths over the curvature bound or with the footprint touching a blocked cell (independent checker, both models)"),
            TargetSpec("vehicles-p95", f"issue 26: p95 ≤ {P95_MAX_S * 1000:.0f} ms on a 344k-cell map, 72 headings, 0.4 m radius at 0.05 m per cell"),
            TargetSpec("vehicles-length", f"issue 26: median length ≤ {LENGTH_MAX}× the same query without kinematics (a lower bound)"),
            TargetSpec("vehicles-parking", "issue 26: Reeds–Shepp solves the dead-end parking manoeuvres where Dubins has no path or times out"),
        ),
    )
]


if __name__ == "__main__":
    main()
