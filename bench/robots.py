"""``make bench``'s ``robots`` section (issue 23): paths a robot would drive.

Costs, the Nav2 way (DESIGN §1c): on the shared ROS maps, Nav2's inflation (0.55 m,
``cost_scaling_factor`` 10, the robot's radius 0.22 m as the plan's clearance) weighed as
Smac's ``cost_travel_multiplier`` 2. ``thetastar`` with the layer is compared with the
8-connected optimum of the same objective: ``astar`` with the layer, which the tests check
against an independent Dijkstra (tests/planners/test_costs.py, tests/service/test_costs_api.py).
Every path is re-checked by the independent feasibility reference.

The 8-connected optimum is not the floor of the objective: a path may turn anywhere, and
under §1c a cheap path bends at cell edges or runs along one (paying the cheaper side). To
say how far below it a path can go, the section also finds the cheapest path on a lattice
of points half a cell apart (cell centres, edge midpoints, corners), each segment joining
two points at most :data:`LATTICE_REACH` steps apart in each axis (48 directions; exact §1c
cost and feasibility of each segment), by A* with the straight-line distance as its bound
(every factor is at least 1). On turtlebot3_world, measured once over the 30 pairs: through
cell centres only 0.9825× the 8-connected optimum (0.9823× with about 200 directions);
half-cell lattice 0.9704× (96 directions); quarter-cell 0.9693×. Too slow for the warehouse
(a 6.7 M-point lattice), so it is run on the two smaller maps.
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

LATTICE_REACH = 4
REPEATS = 3
LATTICE_MAX_CELLS = 500_000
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
def _lattice_astar(factors, dirs, sx, sy, gx, gy, xs, ys, bx, by, cov, tol):  # pragma: no cover - compiled
    h, w = factors.shape
    big_h, big_w = 2 * h - 1, 2 * w - 1  # point (i, j) is (i / 2, j / 2) in cells
    g = np.full(big_h * big_w, np.inf)
    done = np.zeros(big_h * big_w, np.bool_)
    s, t = 2 * sy * big_w + 2 * sx, 2 * gy * big_w + 2 * gx
    g[s] = 0.0
    heap = [(math.hypot(gx - sx, gy - sy), s)]
    while heap:
        _, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == t:
            return g[u]
        px, py = (u % big_w) / 2.0, (u // big_w) / 2.0
        for k in range(dirs.shape[0]):
            vi, vj = u % big_w + dirs[k, 0], u // big_w + dirs[k, 1]
            v = vj * big_w + vi
            if not (0 <= vi < big_w and 0 <= vj < big_h) or done[v]:
                continue
            qx, qy = vi / 2.0, vj / 2.0
            c = g[u] + _segment_cost(factors, px, py, qx, qy)
            if c < g[v] and segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol):
                g[v] = c
                heapq.heappush(heap, (c + math.hypot(gx - qx, gy - qy), v))
    return np.inf


def lattice_optimum(p: Problem, costs: Costs, reach: int = LATTICE_REACH) -> float:
    """The cheapest cost over paths between points half a cell apart, segments at most ``reach`` steps long in each axis."""
    geo = p.geometry
    bx, by = geo.bands
    sx, sy = round(p.start[0]), round(p.start[1])
    gx, gy = round(p.goal[0]), round(p.goal[1])
    f = np.ascontiguousarray(costs.factors, dtype=np.float64)
    return float(_lattice_astar(f, directions(reach), sx, sy, gx, gy, geo.xs, geo.ys, bx, by, geo.covered, TOL))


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
        "the radius from every blocked cell (the start and goal among them); the clearance target is judged on those. "
        "First plan: the first `thetastar` with the layer on the map, which builds the graph and, on graphs of 500,000 "
        "nodes or more, the landmark table of the cost search (`planners/grid/landmarks.py`). p50 and p95: of the plans "
        f"after it, over the pairs, each pair's time the median of {REPEATS} runs. "
        f"Lattice optimum: the cheapest path between points half a cell apart (centres, edge midpoints, corners), "
        f"segments at most {LATTICE_REACH} steps long in each axis ({len(directions(LATTICE_REACH))} directions), by A* "
        f"(`bench/robots.py`): how far below the 8-connected optimum a path can go; maps up to {LATTICE_MAX_CELLS:,} cells, "
        "not with `--quick`."
    )
    t = rec.table("thetastar with Nav2 costs", ["Map", "Cells", "Layer build", "First plan", "Pairs", "Cost ÷ 8-connected optimum (median, max)",
                                                "Clearance median (no costs)", "Where the aisle allows 2r: pairs, clearance median",
                                                "Lattice optimum ÷ 8-connected (median)", "Length ÷ without costs (median)", "p50", "p95", "Infeasible"])  # fmt: skip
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
            runs = []
            for _ in range(REPEATS):  # the pair's median of REPEATS: one host hiccup is not its time
                t1 = time.perf_counter()
                th = plan(p, "thetastar", costs=costs)
                runs.append(time.perf_counter() - t1)
            times.append(statistics.median(runs))
            plain = plan(p, "thetastar")
            assert th.path is not None and th.cost is not None and grid_opt.cost is not None and plain.path is not None
            bad += not reference_path_feasible(grid, th.path, ROBOT_M / res)
            ratio.append(th.cost / grid_opt.cost)
            if not cfg.quick and grid.size <= LATTICE_MAX_CELLS:
                dense.append(lattice_optimum(p, costs) / grid_opt.cost)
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
    if floors:
        rec.text(
            "Lattice optimum ÷ 8-connected optimum (median): " + "; ".join(f"{n} {v:.4f}" for n, v in floors) + "."
        )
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
