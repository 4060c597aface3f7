"""Compile (or load from numba's disk cache) every planner kernel: ``python -m planners.warmup``.

``make install`` and the Docker build run this, so a fresh server answers at once
instead of compiling on its first jobs; the service's pool calls
:func:`warm_up` before it takes jobs (then it only loads the cached machine code).

Every algorithm plans a small map at clearance 0 and at a clearance, with integer and
non-integer endpoints, and ``exact`` also answers with both ways of linking endpoints to
its prepared graph: each of those takes other compiled paths (the clearance graph, the
generic line of sight, the endpoint sweep). The report counts the kernels loaded from
the cache and those compiled now; a second run right after must compile none (the
tests check that).
"""

from __future__ import annotations

import json
import logging
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .api import plan
from .problem import Problem
from .registry import ALGORITHMS
from .termination import Termination

__all__ = ["compile_stats", "main", "warm_up"]

log = logging.getLogger("gridplan.warmup")

_GRID = np.array(
    [
        [0, 0, 0, 0, 0, 0, 0, 0],
        [0, 1, 1, 0, 0, 1, 0, 0],
        [0, 0, 0, 0, 0, 1, 0, 0],
        [0, 0, 0, 1, 0, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 1, 0],
        [0, 1, 0, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 1, 0, 0, 0],
        [0, 0, 0, 0, 0, 0, 0, 0],
    ],
    dtype=bool,
)
_CASES: tuple[tuple[float, tuple[float, float], tuple[float, float]], ...] = (
    (0.0, (0, 0), (7, 7)),
    (0.0, (0.25, 0.5), (6.5, 7.0)),
    (0.3, (0, 0), (7, 7)),
    (0.3, (0.1, 0.0), (6.6, 6.7)),
)
"""(clearance, start, goal): the compiled paths a real job may take."""


def _dispatchers() -> list[Any]:
    """Every numba dispatcher defined in the planners modules."""
    from .geometry.kernels import bisect_left

    dispatcher = type(bisect_left)  # numba's CPUDispatcher, without importing numba here
    out = []
    for name, mod in list(sys.modules.items()):
        if not name.startswith("planners.") or mod is None:
            continue
        for obj in vars(mod).values():
            if isinstance(obj, dispatcher) and obj.__module__ == name:
                out.append(obj)
    return out


def compile_stats() -> dict[str, int]:
    """Signatures loaded from numba's disk cache and signatures compiled in this process."""
    hits = misses = 0
    for d in _dispatchers():
        st = d.stats
        hits += sum(st.cache_hits.values())
        misses += sum(st.cache_misses.values())
    return {"loaded": hits, "compiled": misses}


def warm_up(say: Callable[[str], None] | None = None, *, everything: bool = False) -> list[str]:
    """Plan the warm-up cases with every algorithm; returns the algorithms that work.

    ``everything`` also runs the distance matrices, tours, the multi-agent solvers and the vehicle
    planner (``python -m planners.warmup``, i.e. ``make install`` and the Docker build, so that the
    disk cache holds them). A worker process warms the planners only: the rest loads from the disk
    cache on its first job (about a second) instead of lengthening every worker's start."""
    say = say or log.info
    from .anyangle import visgraph

    available = []
    for name in ALGORITHMS:
        t0 = time.perf_counter()
        ok = True
        for d, s, g in _CASES:
            say(f"warming {name} at clearance {d:g} from {list(s)} to {list(g)}")
            try:
                plan(Problem.create(_GRID, s, g, d), name, seed=0, termination=Termination(timeout_s=60.0, max_iterations=3))
            except ImportError:
                ok = False
                break
            except Exception:
                log.exception("warm-up of %s failed", name)
                ok = False
                break
        if ok:
            available.append(name)
            say(f"warmed {name} in {time.perf_counter() - t0:.2f} s")
    for d, s, g in _CASES:  # the endpoint sweep, which small maps skip
        problem = Problem.create(_GRID, s, g, d)
        graph = visgraph.prepared(problem.geometry)
        graph.shortest(np.array(s, float), np.array(g, float), sweep=True)
    _warm_costs(say)
    _warm_discs(say)
    _warm_repair(say)
    if everything:
        _warm_the_rest(say)
        _warm_other_paths(say)
    return available


def _warm_other_paths(say: Callable[[str], None]) -> None:
    """Paths the cases above do not take, each of which compiled its kernels in a first real
    request (seconds, found by running the test suite on a cache filled by this warm-up): grids
    as the service holds them (read-only: numba compiles another specialisation), MPSO* and MGA*
    on their other roadmaps (what large maps use), a CBS conflict with its MDDs, the endpoint
    test of the visibility graph without the sweep, and two fallbacks: Theta*'s when its work
    budget runs out, ``exact``'s upper-bound path when its deadline passes."""
    from .anyangle import visgraph
    from .anyangle.visibility import GridArrays, upper_bound_path
    from .grid import thetastar
    from .mapf.api import solve as solve_mapf
    from .mapf.instance import Instance

    frozen = _GRID.copy()
    frozen.flags.writeable = False
    _warm_costs(say, frozen)
    say("warming the other paths: roadmaps, CBS conflicts, fallbacks")
    for d, s, g in _CASES:
        for name, roadmaps in (("mpso", ("cells", "corners", "route")), ("mga", ("cells", "corners", "mesh"))):
            for roadmap in roadmaps:
                plan(Problem.create(_GRID, s, g, d), name, seed=0, params={"roadmap": roadmap},
                     termination=Termination(timeout_s=60.0, max_iterations=3))  # fmt: skip
        problem = Problem.create(_GRID, s, g, d)
        visgraph.prepared(problem.geometry).shortest(np.array(s, float), np.array(g, float), sweep=False)
        upper_bound_path(GridArrays(problem.geometry), np.array(s, float), np.array(g, float))
        budget = thetastar.WORK_BUDGET_MIN, thetastar.WORK_BUDGET_PER_CELL
        thetastar.WORK_BUDGET_MIN, thetastar.WORK_BUDGET_PER_CELL = 0, 0.0  # out of budget at once: the fallback
        try:
            plan(problem, "thetastar", seed=0)
        finally:
            thetastar.WORK_BUDGET_MIN, thetastar.WORK_BUDGET_PER_CELL = budget
    solve_mapf(Instance.create(np.zeros((3, 3), dtype=bool), [[0, 1], [2, 1]], [[2, 1], [0, 1]]), "cbs")  # a head-on swap


def _warm_costs(say: Callable[[str], None], grid: NDArray[np.bool_] | None = None) -> None:
    """A cost layer (§1c) on ``grid`` (default the warm-up map): its distance field, the
    cost-minimising A* and shortcut pass."""
    from .costs import Costs, inflation_layer, path_clearance
    from .geometry import Geometry
    from .grid import gridgraph, landmarks

    grid = _GRID if grid is None else grid
    say("warming the cost layer" + ("" if grid.flags.writeable else " on a read-only grid"))
    costs = Costs(inflation_layer(grid, robot_radius=0.3, inflation_radius=2.0, cost_scaling_factor=1.0), 1.0)
    for d, s, g in _CASES:
        for name in ("astar", "thetastar"):
            result = plan(Problem.create(grid, s, g, d), name, seed=0, costs=costs)
            if result.path is not None:
                path_clearance(result.path, grid)
    # the landmark table's Dijkstra (built for large graphs only, so the plans above skip it)
    valid, mask = gridgraph.graph_moves(Geometry(grid, 0.0))
    landmarks.cost_distances(mask, grid.shape[1], np.ascontiguousarray(costs.factors).ravel(), int(np.flatnonzero(valid)[0]))


def _warm_discs(say: Callable[[str], None]) -> None:
    """Round robots (§1b): the disc test's batches (points, pieced segments) via the planners that take a disc."""
    from .disc import DISC_ALGORITHMS

    say("warming the round-robot planners")
    for s, g in (((0, 0), (7, 7)), ((0.2, 0.1), (6.5, 6.6))):
        for name in DISC_ALGORITHMS:
            plan(Problem.create(_GRID, s, g, robot_radius=0.35), name, seed=0)


def _warm_repair(say: Callable[[str], None]) -> None:
    """A map version's mesh repaired from its parent's (what a worker does on a PATCH)."""
    from .anyangle.polyanya import build_mesh, repair_mesh
    from .geometry import Geometry

    say("warming the mesh repair")
    grid = np.random.default_rng(0).random((40, 40)) < 0.3  # small polygons: a change repairs, not rebuilds
    changed = grid.copy()
    changed[20, 18:22] = ~changed[20, 18:22]
    repair_mesh(build_mesh(Geometry(grid)), Geometry(changed))


def _warm_the_rest(say: Callable[[str], None]) -> None:
    """The kernels beyond the single-path planners: matrices, tours, many agents, vehicles."""
    from .matrix import distance_matrix  # the one-to-many searches (exact and grid)

    say("warming the distance matrices")
    for d, s, g in _CASES:
        geo = Problem.create(_GRID, s, g, d).geometry
        distance_matrix(geo, [s, g, (3.0, 4.0)], paths=True, threads=1)
        if s[0] == round(s[0]):
            distance_matrix(geo, [s, g], [(3, 4)], algorithm="astar", threads=1)
    from .tour import order_tour, polish  # tour orders: exact, and local search beyond 12 waypoints

    say("warming the tour orders")
    pts = np.random.default_rng(0).random((16, 2))
    d = np.hypot(*(pts[:, None] - pts[None]).T)
    order_tour(d, 5, 0, optimize=True)
    order_tour(d, 14, None, optimize=True, deadline_s=0.2)
    # the kicks of the iterated local search: order_tour reaches them only with time left after VROOM,
    # which this small budget may not leave (a first 50-waypoint tour then compiled them: 3 s)
    polish(d, list(range(14)), None, seconds=0.01)
    from .mapf import warmup as mapf_warmup  # many agents: PIBT, LaCAM*, CBS, the space-time search

    say("warming the multi-agent solvers")
    mapf_warmup()
    from .vehicles import plan_vehicle  # car-like robots: both curve families, disc and polygon footprints

    say("warming the vehicle planner")
    open_grid = np.zeros((24, 24), dtype=bool)
    open_grid[10:14, 8:16] = True
    for model in ("dubins", "reeds_shepp"):
        plan_vehicle(open_grid, (2.0, 2.0, 0.0), (20.0, 20.0, 1.5), model=model, min_turning_radius=3.0, robot_radius=1.0,
                     deadline_s=10.0)  # fmt: skip
        plan_vehicle(open_grid, (2.0, 20.0, 0.0), (20.0, 2.0, None), model=model, min_turning_radius=3.0,
                     footprint=[[1.0, 0.6], [-1.0, 0.6], [-1.0, -0.6], [1.0, -0.6]], deadline_s=10.0)  # fmt: skip
        plan_vehicle(open_grid, (2.0, 2.0, 0.0), (20.0, 20.0, 1.5), model=model, min_turning_radius=3.0, robot_radius=1.0,
                     deadline_s=10.0, cost_factors=np.full(open_grid.shape, 1.5))  # fmt: skip


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    from .support.jitcache import configure

    folder = configure()
    t0 = time.perf_counter()
    available = warm_up(lambda msg: print(msg, flush=True), everything=True)
    stats = compile_stats()
    print(json.dumps({"available": available, "seconds": round(time.perf_counter() - t0, 2), "numba_cache_dir": folder, **stats}), flush=True)
    return 0 if available else 1


if __name__ == "__main__":
    raise SystemExit(main())
