"""Section 7: issue 11's targets: prepared ``exact``, Theta* with clearance, astar vs pyastar2d.

Maps: seeded 1024² stand-ins for MovingAI's street and game maps (:mod:`bench.bigmaps`;
the real ones are not shared here) and the shared 512² ``8room_000``. Per map, in one
process and one run:

* the baseline: ``scipy.sparse.csgraph.dijkstra`` from the start over the 8-connected
  graph (graph build excluded), median of 3;
* ``exact`` *prep + first*: the per-process cache cleared, one ``plan()`` that builds the
  map's navigation mesh (:mod:`planners.anyangle.polyanya`) and answers; *warm*: the median over
  the queries afterwards;
* the mesh's polygons, convex corners, build time and bytes (the preparation memory);
* the same on seeded 4096² street and game maps (full runs only), without the scipy
  baseline (its 8-connected graph alone would take gigabytes): the target there is absolute;
* ``thetastar`` and ``astar`` on the same query at clearance 0 and 4 cells;
* ``astar`` against ``pyastar2d`` (when installed) at clearance 0, median of 3.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.sparse.csgraph import dijkstra

from planners import Problem, Termination, plan
from planners.anyangle import polyanya

from .bigmaps import endpoints, game_map, street_map
from .cases import MOVINGAI_DIR
from .peers import grid_graph_8
from .record import Config, Recorder, TargetSpec
from .stats import fmt_s, fmt_x, median

__all__ = ["TARGETS", "run_exact"]

TARGETS = (
    TargetSpec("exact-warm-1024", "issue 11: `exact` warm median ≤ 0.03× scipy's Dijkstra on 1024² (street and game)"),
    TargetSpec("exact-first-1024", "issue 11: `exact` preparation + first query ≤ 2× scipy's Dijkstra on 1024²"),
    TargetSpec("exact-4096", "issue 11: `exact` warm median ≤ 100 ms on 4096²"),
    TargetSpec("mesh-memory-4096", "issue 11: preparation memory per map and clearance ≤ 1 GB at 4096²"),
    TargetSpec("thetastar-astar", "issue 11: `thetastar` ≤ 3× `astar` at clearance 0 and at 4 cells"),
    TargetSpec("astar-pyastar2d", "issue 11: `astar` ≤ 1.5× pyastar2d"),
)
WARM_RATIO_MAX = 0.03
FIRST_RATIO_MAX = 2.0
WARM_4096_MAX_S = 0.100
MESH_MAX_BYTES = 2**30
THETA_RATIO_MAX = 3.0
PYASTAR_RATIO_MAX = 1.5



QUERIES = 6
BASELINE_MAX_CELLS = 1024 * 1024
"""Larger maps get no scipy baseline (nor Theta*/A* rows): only exact's absolute times."""


def _maps(quick: bool) -> list[tuple[str, np.ndarray]]:
    out = [("street-1024 (seed 0)", street_map(1024, 0)), ("game-1024 (seed 0)", game_map(1024, 0))]
    if not quick:
        try:
            from planners.formats.movingai import load_map

            out.append(("8room_000 (512²)", np.asarray(load_map(MOVINGAI_DIR / "8room_000.map"), dtype=bool)))
        except Exception as exc:  # noqa: BLE001 - the map is optional
            print(f"bench/exact: 8room_000 not loaded: {exc!r}")
        out += [("street-4096 (seed 0)", street_map(4096, 0)), ("game-4096 (seed 0)", game_map(4096, 0))]
    return out


def _queries(grid: np.ndarray, n: int, seed: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The corner-to-corner query, then random pairs of the largest component's cells (seeded)."""
    from scipy import ndimage

    s, g = endpoints(grid)
    labels, _ = ndimage.label(~grid)
    ys, xs = np.nonzero(labels == labels[s[1], s[0]])
    rng = np.random.default_rng(seed)
    out = [(s, g)]
    while len(out) < n:
        i, j = rng.integers(len(xs), size=2)
        a, b = (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
        if math.dist(a, b) > grid.shape[0] / 3:
            out.append((a, b))
    return out


def _timed(fn, reps: int = 3) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run_exact(cfg: Config, rec: Recorder) -> None:
    try:
        import pyastar2d
    except ImportError:  # pragma: no cover - optional peer
        pyastar2d = None
    rec.text(
        "Measured on the shared 2-core machine while other work ran (ratios are within one run). "
        "The 1024² maps are generated (`bench/bigmaps.py`: street blocks; cellular-automaton caves), "
        "not MovingAI's own street/game maps, which are not available here."
    )
    t_exact = rec.table(
        "exact (Polyanya on the prepared mesh) vs scipy's Dijkstra (same run)",
        ["Map", "Polygons", "Corners", "Mesh build", "Mesh MB", "scipy dijkstra", "prep + first", "(prep + first) / scipy",
         "warm median", "warm / scipy", "warm max", "proven optimal"],
    )
    t_theta = rec.table(
        "thetastar vs astar (corner-to-corner query)",
        ["Map", "Clearance", "astar", "thetastar", "thetastar / astar", "len theta / astar", "Note"],
    )
    t_pya = rec.table("astar vs pyastar2d (corner-to-corner query, clearance 0)", ["Map", "astar", "pyastar2d", "astar / pyastar2d"])
    # Load the compiled kernels first (a server's workers do it at warm-up): the first
    # map's "prep + first" is the map's preparation, not this process's JIT loading.
    warm_grid = np.zeros((8, 8), dtype=bool)
    warm_grid[2:6, 3] = True
    plan(Problem.create(warm_grid, (0, 4), (7, 4)), "exact")
    warm_x: list[tuple[str, float]] = []
    first_x: list[tuple[str, float]] = []
    warm_big: list[tuple[str, float]] = []
    mesh_big: list[tuple[str, float]] = []
    theta_x: list[tuple[str, float]] = []
    pya_x: list[tuple[str, float]] = []
    for name, grid in _maps(cfg.quick):
        if rec.budget.expired():
            break
        qs = _queries(grid, 2 if cfg.quick else QUERIES, 11)
        s, g = qs[0]
        base = math.nan
        if grid.size <= BASELINE_MAX_CELLS:
            graph8 = grid_graph_8(grid)
            idx = s[1] * grid.shape[1] + s[0]
            base = _timed(lambda: dijkstra(graph8, indices=idx))  # noqa: B023 - called at once
            del graph8
        polyanya.clear_cache()
        t0 = time.perf_counter()
        p0 = Problem.create(grid, s, g)
        first = plan(p0, "exact", termination=Termination(timeout_s=600))
        prep_first = time.perf_counter() - t0
        mesh = polyanya.prepare(p0.geometry)
        warm, proven = [], [first.proven_optimal]
        for a, b in qs:
            p = p0.with_endpoints(a, b)
            t0 = time.perf_counter()
            r = plan(p, "exact")
            warm.append(time.perf_counter() - t0)
            proven.append(r.proven_optimal)
        t_exact.add(
            name, mesh.n_polygons, mesh.n_corners, fmt_s(mesh.build_s), f"{mesh.nbytes / 2**20:.1f}",
            fmt_s(base) if math.isfinite(base) else "—", fmt_s(prep_first),
            fmt_x(prep_first / base) if math.isfinite(base) else "—", fmt_s(median(warm)),
            fmt_x(median(warm) / base) if math.isfinite(base) else "—", fmt_s(max(warm)), f"{sum(proven)}/{len(proven)}",
        )
        if math.isfinite(base) and grid.shape == (1024, 1024):
            warm_x.append((name, median(warm) / base))
            first_x.append((name, prep_first / base))
        elif grid.size > BASELINE_MAX_CELLS:
            warm_big.append((name, median(warm)))
            mesh_big.append((name, float(mesh.nbytes)))
        polyanya.clear_cache()
        del p0, mesh
        if grid.size > BASELINE_MAX_CELLS:
            continue  # Theta*, A* and pyastar2d rows: the 1024² and 512² maps
        for d in (0.0, 4.0):
            try:
                a, b = endpoints(grid, d)
                p = Problem.create(grid, a, b, d)
            except Exception as exc:  # noqa: BLE001
                t_theta.add(name, d, "—", "—", "—", "—", f"no query: {exc}")
                continue
            ra = plan(p, "astar", termination=Termination(timeout_s=120))
            ta = _timed(lambda: plan(p, "astar", termination=Termination(timeout_s=120)), 5)  # noqa: B023
            rt = plan(p, "thetastar", termination=Termination(timeout_s=120))
            tt = _timed(lambda: plan(p, "thetastar", termination=Termination(timeout_s=120)), 5)  # noqa: B023
            ratio = (rt.length / ra.length) if (rt.length and ra.length) else None
            t_theta.add(name, d, fmt_s(ta), fmt_s(tt), fmt_x(tt / ta), fmt_x(ratio, 4), rt.message or rt.status.value)
            theta_x.append((f"{name} at {d:g} cells", tt / ta))
        if pyastar2d is not None:
            weights = np.where(grid, np.inf, 1.0).astype(np.float32)
            p = Problem.create(grid, s, g)
            ta = _timed(lambda: plan(p, "astar"))  # noqa: B023 - called at once
            tp = _timed(lambda: pyastar2d.astar_path(weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True))  # noqa: B023
            t_pya.add(name, fmt_s(ta), fmt_s(tp), fmt_x(ta / tp))
            pya_x.append((name, ta / tp))
    partial = "quick run" if cfg.quick else None
    rec.target_within("exact-warm-1024", "exact warm median / scipy dijkstra", warm_x, WARM_RATIO_MAX, fmt_x, partial)
    rec.target_within("exact-first-1024", "exact (prep + first) / scipy dijkstra", first_x, FIRST_RATIO_MAX, fmt_x, partial)
    rec.target_within("exact-4096", "exact warm median", warm_big, WARM_4096_MAX_S, fmt_s, partial)
    rec.target_within("mesh-memory-4096", "navigation mesh bytes", mesh_big, MESH_MAX_BYTES, lambda b: f"{b / 2**20:.0f} MB", partial)
    rec.target_within("thetastar-astar", "thetastar / astar", theta_x, THETA_RATIO_MAX, fmt_x, partial)
    rec.target_within("astar-pyastar2d", "astar / pyastar2d", pya_x, PYASTAR_RATIO_MAX, fmt_x, partial)
