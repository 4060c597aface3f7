"""Round robots on the shared ROS maps (issue 23 item 1): ``python -m bench.disc [--pairs N] [--maps a,b]``.

Also the ``robots`` section of ``make bench`` (``python -m bench --only robots``), which adds
the small-map check of ``exact``'s optimum against the independent reference of
``tests/planners/disc_reference.py``. With ``r = 0.22 m`` on each map:

* **refusals**: poses drawn in free cells whose exact distance to every blocked square is
  ``>= r`` (brute force, :meth:`DiscGeometry.clearance_of`) that ``Problem.create`` refuses (must be 0);
* **exact**: for random pairs of such poses, the optimum, the polyline's excess over it,
  and the square model's optimum at ``clearance = r`` (the old meaning), with timings
  (p50 / p95; the first query of a map also builds its corner circles, reported apart);
* **thetastar** / **astar** for the disc: length over the optimum, timings;
* **matrix**: an all-to-all distance matrix of such poses, each row by one A* per pair or
  as :mod:`planners.disc.many` decides (its first A*s, then one Dijkstra when cheaper),
  alternating in this process; the two matrices must be equal.

Prints one JSON object per map.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from planners import Problem, plan
from planners.disc import many
from planners.disc.exact import prepared
from planners.disc.geometry import DiscGeometry
from planners.errors import PlanningError
from planners.formats.maps import parse_ros_map

from .record import Config, Recorder, SectionSpec, TargetSpec

ROS = next(
    (d / "shared" / "data" / "ros" for d in Path(__file__).resolve().parents if (d / "shared" / "data" / "ros").is_dir()),
    Path("/work/shared/data/ros"),
)  # the first shared/data/ros above this file (a worktree's or the checkout's)
RADIUS_M = 0.22


def _load(name: str) -> tuple[np.ndarray, float]:
    folder = ROS / name
    yaml_path = next(folder.glob("*.yaml"))
    image = next(p for p in folder.iterdir() if p.suffix in (".pgm", ".png"))
    data = parse_ros_map(yaml_path.read_text(), image.read_bytes())
    assert data.resolution is not None  # a map_server map has one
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


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else round(1e3 * seconds, 2)


def run_map(name: str, pairs: int, seed: int = 1) -> dict[str, Any]:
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
    out: dict[str, Any] = {"map": name, "cells": f"{grid.shape[1]}x{grid.shape[0]}", "radius_cells": round(r, 3),
                              "poses_tested": int(min(150, len(poses))), "refused": refused}  # fmt: skip
    t0 = time.perf_counter()
    plan(base, "exact")
    out["first_exact_s"] = round(time.perf_counter() - t0, 3)  # builds the corner circles
    excess: list[float] = []
    vs_square: list[float] = []
    theta_ratio: list[float] = []
    astar_ratio: list[float] = []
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
        **{f"{alg}_ms_p50": _ms(_pct(ts, 50)) for alg, ts in times.items()},
        **{f"{alg}_ms_p95": _ms(_pct(ts, 95)) for alg, ts in times.items()},
    )
    return out


def reference_check(n: int, seed: int = 23) -> tuple[int, float, float]:
    """Small random maps: (compared, largest |optimum − reference|, largest polyline excess)."""
    from tests.planners import disc_reference as ref

    rng = np.random.default_rng(seed)
    done, worst, excess = 0, 0.0, 0.0
    while done < n:
        size = int(rng.integers(4, 8))
        r = float(rng.uniform(0.05, 1.1))
        grid = rng.random((size, size + 1)) < rng.uniform(0.1, 0.35)
        if 2 * r >= size:
            continue
        ends = []
        for _ in range(2):
            for _ in range(100):
                q = rng.uniform([-0.5 + r, -0.5 + r], [size + 0.5 - r, size - 0.5 - r])
                if ref.point_clearance(grid, q[None])[0] >= r + 1e-6:
                    ends.append((float(q[0]), float(q[1])))
                    break
        if len(ends) < 2:
            continue
        want = ref.reference_disc_optimum(grid, r, ends[0], ends[1])
        res = plan(Problem.create(grid, ends[0], ends[1], robot_radius=r), "exact")
        got = res.optimum if res.ok and res.optimum is not None else math.inf
        worst = max(worst, 0.0 if got == want else abs(got - want))
        if res.ok and res.length is not None and got > 0:
            excess = max(excess, res.length / got - 1.0)
        done += 1
    return done, worst, excess


def matrix_row(name: str, n: int, seed: int = 3) -> tuple[str, str, str, str]:
    """Seconds of an ``n`` x ``n`` disc matrix on map ``name``: one A* per pair, and as ``many`` decides."""
    from planners.matrix import distance_matrix

    grid, res = _load(name)
    geo = DiscGeometry(grid, RADIUS_M / res)
    pts = _poses(grid, geo, n, np.random.default_rng(seed))
    prepared(geo)
    times: dict[bool, list[float]] = {False: [], True: []}
    out: dict[bool, np.ndarray] = {}
    probe = many.PROBE
    try:
        for adaptive in (False, True, False, True):
            many.PROBE = probe if adaptive else 10**9
            t0 = time.perf_counter()
            out[adaptive] = distance_matrix(geo, pts).lengths
            times[adaptive].append(time.perf_counter() - t0)
    finally:
        many.PROBE = probe
    a, b = out[False], out[True]
    fin = np.isfinite(a)
    equal = bool(np.array_equal(fin, np.isfinite(b)) and np.allclose(a[fin], b[fin], rtol=0, atol=1e-9))
    pair_s, row_s = min(times[False]), min(times[True])
    return f"{pair_s:.2f} s", f"{row_s:.2f} s", f"{pair_s / row_s:.2f}×", "yes" if equal else "NO"


def run_robots(cfg: Config, rec: Recorder) -> None:
    """``make bench``'s ``robots`` section (round robots; see the module docstring)."""
    pairs = 8 if cfg.quick else 30
    rec.text(
        f"Round robots (DESIGN §1b), r = {RADIUS_M} m on the shared ROS maps; {pairs} random pairs of free poses a map "
        "(exact distance ≥ r to every blocked square); 150 such poses a map given to `Problem.create`. "
        "`exact` reports the optimum (segments and arcs) and a polyline around its arcs; disc ÷ square is that optimum "
        "over `exact` with `clearance = r` (the square model). In this process, 2 shared cores."
    )
    t = rec.table("Round robots on ROS maps", ["Map", "r (cells)", "Refused", "Polyline excess (max)", "Disc ÷ square (median, min)",
                                               "exact p50 / p95", "thetastar p50 / p95", "thetastar ÷ optimum", "astar ÷ optimum"])  # fmt: skip
    refused, excess = 0, 0.0
    for name in ("turtlebot3_world", "nav2_depot", "nav2_warehouse"):
        m = run_map(name, pairs)
        refused += int(m["refused"])
        excess = max(excess, float(m["polyline_excess_max"] or 0.0))
        t.add(name, m["radius_cells"], m["refused"], f"{float(m['polyline_excess_max'] or 0):.1e}",
              f"{m['disc_over_square_median']:.3f}, {m['disc_over_square_min']:.3f}",
              f"{m['exact_ms_p50']} / {m['exact_ms_p95']} ms", f"{m['thetastar_ms_p50']} / {m['thetastar_ms_p95']} ms",
              f"{m['thetastar_over_optimum_median']:.3f}", f"{m['astar_over_optimum_median']:.3f}")  # fmt: skip
    n_points = 12 if cfg.quick else 40
    mt = rec.table(f"A round robot's distance matrix, {n_points} x {n_points} poses all-to-all (in this process, 2 threads)",
                   ["Map", "One A* per pair", "A* then one Dijkstra per row when cheaper", "Ratio", "Equal"])  # fmt: skip
    for name in ("turtlebot3_world", "nav2_depot", "nav2_warehouse"):
        mt.add(name, *matrix_row(name, n_points))
    mt.note("Each way twice, alternating; the faster of its two runs. Equal: every distance within 1e-9, nulls the same.")
    partial = f"quick: {pairs} pairs a map" if cfg.quick else None
    rec.target("robots-refusals", f"{refused} of 450 free poses refused", refused == 0, partial)
    n, worst, ref_excess = reference_check(10 if cfg.quick else 40)
    rec.target("robots-optimum", f"largest |optimum − reference| {worst:.1e} on {n} small maps", worst <= 1e-6, partial)
    top = max(excess, ref_excess)
    rec.target("robots-polyline", f"largest polyline excess over the optimum {100 * top:.4f} %", top <= 1e-3, partial)


SECTIONS = [
    SectionSpec(
        "discs",
        "18. Round robots (issue 23 item 1)",
        run_robots,
        (300, 90),
        (
            TargetSpec("robots-refusals", "issue 23: 0 refusals of a pose whose distance to every blocked cell is ≥ the radius (shared ROS maps, r = 0.22 m)"),
            TargetSpec("robots-optimum", "issue 23: exact's reported optimum within 1e-6 of an independent reference on small maps"),
            TargetSpec("robots-polyline", "issue 23: exact's polyline ≤ 0.1 % longer than the optimum"),
        ),
    )
]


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
