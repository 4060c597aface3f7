"""``make bench``'s ``robots`` section (issue 23): paths a robot would drive.

Costs, the Nav2 way (DESIGN §1c): on the shared ROS maps, Nav2's inflation (0.55 m,
``cost_scaling_factor`` 10, the robot's radius 0.22 m as the plan's clearance) weighed as
Smac's ``cost_travel_multiplier`` 2. ``thetastar`` with the layer is compared with the
8-connected optimum of the same objective: ``astar`` with the layer, which the tests check
against an independent Dijkstra (tests/planners/test_costs.py, tests/service/test_costs_api.py).
Every path is re-checked by the independent feasibility reference.

The 8-connected optimum is not the floor of the objective: a path may turn anywhere. To say
how far below it any path can go on a map, the section also finds the cheapest path whose
every segment joins two cell centres at most :data:`DENSE_REACH` cells apart in each axis
(80 directions; exact §1c cost of each segment, exact feasibility), by A* with the
straight-line distance as its bound (every factor is at least 1). On turtlebot3_world that
optimum is 0.9825× the 8-connected one (median of the 30 pairs; 0.9823× with reach 8 and
about 200 directions): no path of this objective there reaches the issue's 0.97×.
"""

from __future__ import annotations

import heapq
import math
import statistics
import time
from pathlib import Path

import numba
import numpy as np
import yaml
from scipy import ndimage

from planners import Costs, PlanningError, Problem, inflation_layer, plan
from planners.costs import _segment_cost, center_distances, path_clearance
from planners.formats.maps import parse_ros_map
from planners.geometry import TOL
from planners.geometry.kernels import segment_free
from tests.planners.reference import reference_path_feasible

from .record import Config, Recorder, SectionSpec, TargetSpec
from .stats import fmt_s

ROS = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "ros"
MAPS = (("nav2_depot", "depot.yaml"), ("nav2_warehouse", "warehouse.yaml"), ("turtlebot3_world", "map.yaml"))
ROBOT_M = 0.22
INFLATION_M = 0.55
SCALING = 10.0
WEIGHT = 2.0
MAX_PATH_M = 90.0

DENSE_REACH = 5
COST_RATIO_MAX = 0.97
CLEARANCE_MIN = 2.0
P95_MAX_S = 0.046


def load(name: str, yaml_name: str) -> tuple[np.ndarray, float]:
    text = (ROS / name / yaml_name).read_text()
    md = parse_ros_map(text, (ROS / name / yaml.safe_load(text)["image"]).read_bytes())
    return np.asarray(md.grid, dtype=bool), float(md.resolution or 0.05)


def pct(v: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(v), q))


def directions(reach: int) -> np.ndarray:
    """Every move to a cell at most ``reach`` away in each axis that passes no other lattice point."""
    return np.array([(dx, dy) for dx in range(-reach, reach + 1) for dy in range(-reach, reach + 1)
                     if (dx, dy) != (0, 0) and math.gcd(abs(dx), abs(dy)) == 1], dtype=np.int64)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _dense_astar(factors, dirs, sx, sy, gx, gy, xs, ys, bx, by, cov, tol):  # pragma: no cover - compiled
    h, w = factors.shape
    g = np.full(h * w, np.inf)
    done = np.zeros(h * w, np.bool_)
    s, t = sy * w + sx, gy * w + gx
    g[s] = 0.0
    heap = [(math.hypot(gx - sx, gy - sy), s)]
    while heap:
        _, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == t:
            return g[u]
        uy, ux = u // w, u % w
        for k in range(dirs.shape[0]):
            vx, vy = ux + dirs[k, 0], uy + dirs[k, 1]
            if not (0 <= vx < w and 0 <= vy < h) or done[vy * w + vx]:
                continue
            c = g[u] + _segment_cost(factors, float(ux), float(uy), float(vx), float(vy))
            if c < g[vy * w + vx] and segment_free(
                float(ux), float(uy), float(vx), float(vy), xs, ys, bx, by, cov, tol
            ):
                g[vy * w + vx] = c
                heapq.heappush(heap, (c + math.hypot(gx - vx, gy - vy), vy * w + vx))
    return np.inf


def dense_optimum(p: Problem, costs: Costs, reach: int = DENSE_REACH) -> float:
    """The cheapest cost over paths of segments between cell centres at most ``reach`` apart."""
    geo = p.geometry
    bx, by = geo.bands
    sx, sy = round(p.start[0]), round(p.start[1])
    gx, gy = round(p.goal[0]), round(p.goal[1])
    f = np.ascontiguousarray(costs.factors, dtype=np.float64)
    return float(_dense_astar(f, directions(reach), sx, sy, gx, gy, geo.xs, geo.ys, bx, by, geo.covered, TOL))


def run_costs(cfg: Config, rec: Recorder) -> None:
    """Cost ratio, clearance and time of ``thetastar`` with Nav2's costs on each shared ROS map."""
    pairs = 10 if cfg.quick else 30
    rec.text(
        f"Nav2 inflation on the shared ROS maps: `inflation_radius` {INFLATION_M} m, `cost_scaling_factor` {SCALING:g}, "
        f"robot radius {ROBOT_M} m as the plan's square clearance (section 18 measures round robots), weight {WEIGHT:g} "
        f"(Smac's `cost_travel_multiplier`). {pairs} seeded pairs per map of free cells whose grid path is 20 cells to {MAX_PATH_M:g} m, "
        "in this process after a warm-up. Cost ratio: `thetastar` with the layer ÷ `astar` with it (the 8-connected optimum of "
        "the same objective). Clearance: the smallest Euclidean distance from the path to a blocked cell. Where the aisle "
        "allows 2r: the pairs whose start and goal cells are joined (8-connected) by cells whose centres are at least twice "
        "the radius from every blocked cell (the start and goal among them); the clearance target is judged on those. First plan: the first `thetastar` with the layer on the map, which "
        "builds the graph and, on graphs of 500,000 nodes or more, the landmark table of the cost search "
        "(`planners/grid/landmarks.py`); p50 and p95 are of the plans after it. "
        f"Dense optimum: the cheapest path of segments between cell centres at most {DENSE_REACH} cells apart in each axis "
        f"({len(directions(DENSE_REACH))} directions), by A* over them (`bench/robots.py`); it shows how far below the "
        "8-connected optimum any path can go on the map (not run with `--quick`)."
    )
    t = rec.table("thetastar with Nav2 costs", ["Map", "Cells", "Layer build", "First plan", "Pairs", "Cost ÷ 8-connected optimum (median, max)",
                                                "Clearance median (no costs)", "Where the aisle allows 2r: pairs, clearance median",
                                                "Dense optimum ÷ 8-connected (median)", "Length ÷ without costs (median)", "p50", "p95", "Infeasible"])  # fmt: skip
    ratios: list[tuple[str, float]] = []
    clearances: list[tuple[str, float]] = []
    p95s: list[tuple[str, float]] = []
    floors: list[tuple[str, float]] = []
    for name, yaml_name in MAPS:
        grid, res = load(name, yaml_name)
        t0 = time.perf_counter()
        layer = inflation_layer(
            grid, robot_radius=ROBOT_M, inflation_radius=INFLATION_M, cost_scaling_factor=SCALING, resolution=res
        )
        build_s = time.perf_counter() - t0
        costs = Costs(layer, WEIGHT)
        roomy, _ = ndimage.label(
            center_distances(grid, 4 * ROBOT_M / res) >= CLEARANCE_MIN * ROBOT_M / res, np.ones((3, 3))
        )
        rng = np.random.default_rng(23)
        free = np.argwhere(~grid)
        base: Problem | None = None
        ratio, clr, clr_plain, lengths, times, bad, tries = [], [], [], [], [], 0, 0
        dense: list[float] = []
        first_s: float | None = None
        clr_room: list[float] = []  # pairs joined by cells at least 2r from every obstacle: the aisle allows 2r
        while len(ratio) < pairs and tries < 50 * pairs:
            tries += 1
            (ay, ax), (by, bx) = free[rng.integers(len(free))], free[rng.integers(len(free))]
            try:
                a, b = (float(ax), float(ay)), (float(bx), float(by))
                p = (
                    Problem.create(grid, a, b, ROBOT_M / res, max_cells=None)
                    if base is None
                    else base.with_endpoints(a, b)
                )
            except PlanningError:
                continue
            base = base or p
            if first_s is None:  # warm this map's geometry, its landmark table (large maps) and the kernels once
                t1 = time.perf_counter()
                plan(p, "thetastar", costs=costs)
                first_s = time.perf_counter() - t1
            grid_opt = plan(p, "astar", costs=costs)
            if not grid_opt.ok or grid_opt.length is None or not 20 <= grid_opt.length <= MAX_PATH_M / res:
                continue
            t1 = time.perf_counter()
            th = plan(p, "thetastar", costs=costs)
            times.append(time.perf_counter() - t1)
            plain = plan(p, "thetastar")
            assert th.path is not None and th.cost is not None and grid_opt.cost is not None and plain.path is not None
            bad += not reference_path_feasible(grid, th.path, ROBOT_M / res)
            ratio.append(th.cost / grid_opt.cost)
            if not cfg.quick:
                dense.append(dense_optimum(p, costs) / grid_opt.cost)
            clr.append(path_clearance(th.path, grid) * res)
            if roomy[ay, ax] and roomy[ay, ax] == roomy[by, bx]:
                clr_room.append(clr[-1])
            clr_plain.append(path_clearance(plain.path, grid) * res)
            lengths.append(float(th.length or 0) / float(plain.length or 1))
        t.add(name, f"{grid.size:,}", fmt_s(build_s), fmt_s(first_s or 0.0), len(ratio), f"{statistics.median(ratio):.4f}, {max(ratio):.4f}",
              f"{statistics.median(clr):.3f} m ({statistics.median(clr_plain):.3f} m)",
              f"{len(clr_room)}, " + (f"{statistics.median(clr_room):.3f} m" if clr_room else "-"),
              f"{statistics.median(dense):.4f}" if dense else "-", f"{statistics.median(lengths):.3f}",
              fmt_s(pct(times, 50)), fmt_s(pct(times, 95)), bad)  # fmt: skip
        ratios.append((name, statistics.median(ratio)))
        if clr_room:
            clearances.append((name, statistics.median(clr_room) / ROBOT_M))
        p95s.append((name, pct(times, 95)))
        if dense:
            floors.append((name, statistics.median(dense)))
    above = [n for n, v in floors if v > COST_RATIO_MAX]
    if floors:
        rec.text("Dense optimum ÷ 8-connected optimum (median): " + "; ".join(f"{n} {v:.4f}" for n, v in floors) + ". "
                 + (f"On {', '.join(above)} even this optimum is above {COST_RATIO_MAX} (and it barely moves with more directions: "
                       "see the module docstring): the cost target is out of reach there, not only of thetastar."
                    if above else f"Every map allows {COST_RATIO_MAX}× by this measure."))  # fmt: skip
    partial = f"quick: {pairs} pairs a map" if cfg.quick else None
    rec.target_within(
        "robots-cost", "median cost ÷ 8-connected optimum", ratios, COST_RATIO_MAX, lambda v: f"{v:.4f}", partial
    )
    listed = "; ".join(f"{n} {v:.2f}×" for n, v in clearances)
    rec.target("robots-clearance", f"median smallest clearance ÷ radius over the pairs the aisle allows 2r: {listed} "
               f"(target ≥ {CLEARANCE_MIN:g}×)", all(v >= CLEARANCE_MIN for _, v in clearances) if clearances else None,
               partial)  # fmt: skip
    rec.target_within("robots-cost-p95", "thetastar with costs, warm p95", p95s, P95_MAX_S, fmt_s, partial)


SECTIONS = [
    SectionSpec(
        "robots",
        "16. Robots: Nav2 costs (issue 23)",
        run_costs,
        (180, 60),
        (
            TargetSpec(
                "robots-cost",
                f"issue 23: thetastar with costs ≤ {COST_RATIO_MAX}× the cost of the 8-connected optimum (median of 30 pairs)",
            ),
            TargetSpec(
                "robots-clearance",
                f"issue 23: median smallest clearance ≥ {CLEARANCE_MIN:g}× the radius where the aisle allows",
            ),
            TargetSpec(
                "robots-cost-p95", f"issue 23: warm p95 ≤ {P95_MAX_S * 1000:.0f} ms for paths ≤ {MAX_PATH_M:g} m"
            ),
        ),
    )
]
