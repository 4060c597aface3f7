"""Hybrid-A* for car-like robots (issue 26) on a 344k-cell ROS map: time, validity, length.

Run by hand: ``python -m bench.vehicles [--queries N] [--seed S]``. The map is a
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
from pathlib import Path

import numpy as np

from planners import Problem, plan
from planners.formats.maps import parse_ros_map
from planners.vehicles import plan_vehicle
from planners.vehicles.footprint import CollisionMap
from tests.planners.vehicles_reference import reference_problems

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


def queries(grid: np.ndarray, n: int, seed: int) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--queries", type=int, default=40)
    ap.add_argument("--seed", type=int, default=26)
    ap.add_argument("--deadline", type=float, default=2.0)
    args = ap.parse_args()
    grid = load_map()
    print(f"map: warehouse crop {grid.shape[1]} x {grid.shape[0]} = {grid.size} cells, {100 * grid.mean():.1f} % blocked; R = {R} cells, robot radius {ROBOT} cells, 72 headings")
    qs = queries(grid, args.queries, args.seed)
    plan_vehicle(grid, qs[0][0], qs[0][1], model="dubins", min_turning_radius=R, robot_radius=ROBOT)  # warm-up (jit cache, EDT)
    plan_vehicle(grid, qs[0][0], qs[0][1], model="reeds_shepp", min_turning_radius=R, robot_radius=ROBOT)
    base_hi, base_lo = [], []
    for s, g in qs:
        hi = plan(Problem.create(grid, s[:2], g[:2], clearance=ROBOT), "exact")
        lo = plan(Problem.create(grid, s[:2], g[:2], clearance=ROBOT / math.sqrt(2)), "exact")
        base_hi.append(hi.length if hi.path is not None else math.nan)
        base_lo.append(lo.length if lo.path is not None else math.nan)
    for model in ("dubins", "reeds_shepp"):
        times, ratio_hi, ratio_lo, exps = [], [], [], []
        bad_paths, found, stopped = 0, 0, 0
        for (s, g), bh, bl in zip(qs, base_hi, base_lo):
            t = time.perf_counter()
            res = plan_vehicle(grid, s, g, model=model, min_turning_radius=R, robot_radius=ROBOT, deadline_s=args.deadline)
            times.append(time.perf_counter() - t)
            exps.append(res.expansions)
            if res.stopped:
                stopped += 1
            if not res.found:
                continue
            found += 1
            assert res.poses is not None and res.reverse is not None
            if reference_problems(grid, res.poses, res.reverse, model=model, radius=R, start=s, goal=g, robot_radius=ROBOT):
                bad_paths += 1
            if math.isfinite(bh):
                ratio_hi.append(res.length / bh)
            if math.isfinite(bl):
                ratio_lo.append(res.length / bl)
        ms = [1000 * t for t in times]
        print(
            f"{model:12s} found {found}/{len(qs)} (stopped {stopped}), invalid under the independent checker {bad_paths}; "
            f"time ms p50 {pct(ms, 50):.0f} p95 {pct(ms, 95):.0f} max {max(ms):.0f}; expansions p50 {pct(exps, 50):.0f}; "
            f"length / exact(clearance r) median {statistics.median(ratio_hi) if ratio_hi else math.nan:.3f} "
            f"p95 {pct(ratio_hi, 95):.3f}; / exact(r/sqrt2 lower bound) median {statistics.median(ratio_lo) if ratio_lo else math.nan:.3f}"
        )


if __name__ == "__main__":
    main()
