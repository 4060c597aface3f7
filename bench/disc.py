"""Round robots on the shared ROS maps (issue 23 item 1): ``python -m bench.disc [--pairs N] [--maps a,b]``.

A standalone measurement, not yet a ``make bench`` section. With ``r = 0.22 m`` on each map:

* **refusals**: poses drawn in free cells whose exact distance to every blocked square is
  ``>= r`` (brute force, :meth:`DiscGeometry.clearance_of`) that ``Problem.create`` refuses (must be 0);
* **exact**: for random pairs of such poses, the optimum, the polyline's excess over it,
  and the square model's optimum at ``clearance = r`` (the old meaning), with timings
  (p50 / p95; the first query of a map also builds its corner circles, reported apart);
* **thetastar** / **astar** for the disc: length over the optimum, timings.

Prints one JSON object per map.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from planners import Problem, plan
from planners.disc.geometry import DiscGeometry
from planners.errors import PlanningError
from planners.formats.maps import parse_ros_map

ROS = Path(__file__).resolve().parents[2] / "shared" / "data" / "ros"
RADIUS_M = 0.22


def _load(name: str) -> tuple[np.ndarray, float]:
    folder = ROS / name
    yaml_path = next(folder.glob("*.yaml"))
    image = next(p for p in folder.iterdir() if p.suffix in (".pgm", ".png"))
    data = parse_ros_map(yaml_path.read_text(), image.read_bytes())
    return data.grid, float(data.resolution)


def _poses(grid: np.ndarray, geo: DiscGeometry, n: int, rng: np.random.Generator) -> np.ndarray:
    h, w = grid.shape
    r = geo.radius
    cells = np.argwhere(~grid)[:, ::-1].astype(float)
    pts = cells[rng.integers(len(cells), size=8 * n)] + rng.uniform(-0.5, 0.5, size=(8 * n, 2))
    inb = (pts[:, 0] >= -0.5 + r) & (pts[:, 0] <= w - 0.5 - r) & (pts[:, 1] >= -0.5 + r) & (pts[:, 1] <= h - 0.5 - r)
    pts = pts[inb]
    return pts[geo.clearance_of(pts) >= r][:n]


def _pct(xs: list[float], q: float) -> float | None:
    return None if not xs else float(np.percentile(xs, q))


def run_map(name: str, pairs: int, seed: int = 1) -> dict[str, object]:
    grid, res = _load(name)
    r = RADIUS_M / res
    geo = DiscGeometry(grid, r)
    rng = np.random.default_rng(seed)
    poses = _poses(grid, geo, 150 + 2 * pairs, rng)
    refused = 0
    for p in poses[:150]:
        try:
            Problem.create(grid, tuple(p), tuple(poses[0]), robot_radius=r)
        except PlanningError:
            refused += 1
    base = Problem.create(grid, tuple(poses[0]), tuple(poses[1]), robot_radius=r)
    out: dict[str, object] = {"map": name, "cells": f"{grid.shape[1]}x{grid.shape[0]}", "radius_cells": round(r, 3),
                              "poses_tested": int(min(150, len(poses))), "refused": refused}  # fmt: skip
    t0 = time.perf_counter()
    plan(base, "exact")
    out["first_exact_s"] = round(time.perf_counter() - t0, 3)  # builds the corner circles
    excess, vs_square, theta_ratio, astar_ratio = [], [], [], []
    times: dict[str, list[float]] = {"exact": [], "thetastar": [], "astar": []}
    closed = 0
    for k in range(pairs):
        s, g = tuple(poses[150 + 2 * k]), tuple(poses[151 + 2 * k])
        p = base.with_endpoints(s, g)
        t0 = time.perf_counter()
        ex = plan(p, "exact")
        times["exact"].append(time.perf_counter() - t0)
        if not ex.ok:
            closed += 1
            continue
        assert ex.optimum is not None and ex.length is not None
        excess.append(ex.length / ex.optimum - 1.0 if ex.optimum > 0 else 0.0)
        try:
            sq = plan(Problem.create(grid, s, g, clearance=r), "exact")
            if sq.ok and sq.length:
                vs_square.append(ex.optimum / sq.length)
        except PlanningError:
            pass  # a pose the square robot cannot take (the disc can)
        for alg, ratios in (("thetastar", theta_ratio), ("astar", astar_ratio)):
            t0 = time.perf_counter()
            other = plan(p, alg)
            times[alg].append(time.perf_counter() - t0)
            if other.ok and other.length is not None and ex.optimum > 0:
                ratios.append(other.length / ex.optimum)
    out.update(
        pairs=pairs,
        no_path=closed,
        polyline_excess_max=_pct(excess, 100),
        polyline_excess_median=_pct(excess, 50),
        disc_over_square_median=_pct(vs_square, 50),
        disc_over_square_min=_pct(vs_square, 0),
        thetastar_over_optimum_median=_pct(theta_ratio, 50),
        astar_over_optimum_median=_pct(astar_ratio, 50),
        **{f"{alg}_ms_p50": round(1e3 * (_pct(ts, 50) or math.nan), 2) for alg, ts in times.items()},
        **{f"{alg}_ms_p95": round(1e3 * (_pct(ts, 95) or math.nan), 2) for alg, ts in times.items()},
    )
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--maps", default="turtlebot3_world,nav2_depot,nav2_warehouse")
    args = ap.parse_args()
    for name in args.maps.split(","):
        print(json.dumps(run_map(name, args.pairs)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
