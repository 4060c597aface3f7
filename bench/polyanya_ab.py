"""A/B for issue 11: the Polyanya backend vs scipy's Dijkstra and the prepared visibility graph.

Run from the repo root: ``python -m bench.polyanya_ab [--size 1024] [--no-visgraph]``.
Per map (bench/bigmaps.py street and game, seed 0), in one process:

* scipy ``dijkstra`` from the corner-to-corner start over the 8-connected grid (graph
  build excluded), 3 runs and one more before each warm query (the shared machine's
  load drifts during a run), median: the baseline of the targets;
* Polyanya *prep + first*: Geometry + mesh build + the first query, caches cleared;
  the mesh's build time, polygons, convex corners and bytes;
* Polyanya *warm*: the median over the queries of :func:`bench.exact._queries`;
* with the visibility graph: its build, the warm median of ``exact.shortest_path`` (which
  answers from it) over the same queries, and the
  largest length difference between the two (both claim the exact optimum).
"""

from __future__ import annotations

import argparse
import gc
import time

import numpy as np
from scipy.sparse.csgraph import dijkstra

from planners import polyanya, visgraph
from planners.exact import shortest_path as exact_path
from planners.geometry import Geometry, path_length

from .bigmaps import game_map, street_map
from .exact import QUERIES, _queries
from .peers import grid_graph_8


def _median_time(fn, reps: int = 3) -> float:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _dijkstra_timer(grid: np.ndarray, s: tuple[int, int]):  # type: ignore[no-untyped-def]
    """A function timing one Dijkstra from s (graph built once)."""
    graph = grid_graph_8(grid)
    return lambda: _median_time(lambda: dijkstra(graph, indices=s[1] * grid.shape[1] + s[0]), 1)


def run(size: int, with_visgraph: bool, n_queries: int) -> None:
    # compile / load the kernels outside the timings
    warm_geo = Geometry(np.zeros((8, 8), dtype=bool))
    polyanya.shortest_path(polyanya.build_mesh(warm_geo), (0, 0), (7, 7))
    for name, grid in (("street", street_map(size, 0)), ("game", game_map(size, 0))):
        qs = _queries(grid, n_queries, 11)
        s, _ = qs[0]
        dijkstra_once = _dijkstra_timer(grid, s)
        bases = [dijkstra_once() for _ in range(3)]
        gc.collect()
        polyanya.clear_cache()
        t0 = time.perf_counter()
        geo = Geometry(grid)
        mesh = polyanya.prepare(geo)
        first = polyanya.shortest_path(mesh, qs[0][0], qs[0][1])
        prep_first = time.perf_counter() - t0
        warm, lengths, exps = [], [], []
        for a, b in qs:
            bases.append(dijkstra_once())  # interleaved: the machine's load changes during a run
            t0 = time.perf_counter()
            r = polyanya.shortest_path(mesh, a, b)
            warm.append(time.perf_counter() - t0)
            lengths.append(r.length)
            exps.append(r.expansions)
            assert r.path is not None and geo.path_free(r.path), (name, a, b)
        med = float(np.median(warm))
        base = float(np.median(bases))
        print(f"{name}-{size}: dijkstra {base * 1e3:.1f} ms | mesh {mesh.build_s * 1e3:.0f} ms, "
              f"{mesh.n_polygons} polygons, {mesh.n_corners} corners, {mesh.nbytes / 2**20:.1f} MB | "
              f"prep+first {prep_first * 1e3:.0f} ms = {prep_first / base:.2f}x | warm median {med * 1e3:.2f} ms "
              f"= {med / base:.4f}x (max {max(warm) * 1e3:.2f} ms; expansions median {int(np.median(exps))}) "
              f"| first len {first.length:.3f}")
        if with_visgraph:
            visgraph.clear_cache()
            vg = visgraph.prepared(geo)
            vwarm, diff = [], 0.0
            for (a, b), length in zip(qs, lengths, strict=True):
                t0 = time.perf_counter()
                path = exact_path(geo, np.array(a, float), np.array(b, float)).path  # answers from vg, as plan() does
                vwarm.append(time.perf_counter() - t0)
                diff = max(diff, abs(path_length(path) - length))
            vmed = float(np.median(vwarm))
            print(f"   visgraph: build {vg.build_s:.2f} s, warm median {vmed * 1e3:.2f} ms = {vmed / base:.4f}x; "
                  f"polyanya / visgraph warm {med / vmed:.2f}x; max |length diff| {diff:.2e}")
            visgraph.clear_cache()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--queries", type=int, default=QUERIES + 1)
    ap.add_argument("--no-visgraph", action="store_true")
    args = ap.parse_args()
    run(args.size, not args.no_visgraph, args.queries)


if __name__ == "__main__":
    main()
