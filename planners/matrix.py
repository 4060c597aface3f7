"""Distance matrices: the shortest distance from every source to every target, one search per row.

``exact`` (the default) runs one one-to-many Polyanya search per source on the map's prepared
mesh (:mod:`planners.anyangle.polyanya.many`): a row costs about one search to its farthest
target, not one per pair. ``astar`` gives the 8-connected grid distances (the MovingAI
metric, :mod:`planners.grid.gridgraph`) with one grid Dijkstra per source stopped at its last
target; its points must be cell centres. Rows run on threads (the kernels release the GIL).

All-to-all (``targets=None``, or the same points given as both) uses the symmetry of
distances: row ``i`` searches only for the points after ``i`` and the rest is mirrored.

A pair has no distance (``inf``) when a point is blocked (not free under the clearance) or the
two lie in different free components; :meth:`Matrix.reason` says which. Every path returned
has been re-checked by the geometry code, as :func:`planners.plan` does.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .anyangle import polyanya
from .anyangle.polyanya.many import TargetSet, distances
from .disc.geometry import DiscGeometry
from .disc.many import DiscRows, disc_component
from .errors import InvalidParameter
from .geometry import Geometry, path_length
from .grid.many import GridRows

__all__ = ["ALGORITHMS", "Matrix", "component_of", "distance_matrix", "pair_owners"]

ALGORITHMS = ("exact", "astar")


@dataclass
class Matrix:
    """``lengths[i, j]`` from source i to target j (``inf``: no path; see :meth:`reason`)."""

    lengths: NDArray[np.float64]
    source_component: NDArray[np.int64]
    """Free-space component of each source (0: the point is blocked)."""
    target_component: NDArray[np.int64]
    paths: list[list[NDArray[np.float64] | None]] | None = None
    stopped: str | None = None
    """Why the rows stopped early (a deadline, a cancel); the unfinished pairs are ``inf``."""
    expansions: int = 0
    elapsed_s: float = 0.0
    rows_s: list[float] = field(default_factory=list)

    def reason(self, i: int, j: int) -> str | None:
        """Why pair (i, j) has no distance: ``source_blocked``, ``target_blocked``, ``not_connected``
        (or ``stopped`` when the search was cut short); None when it has one."""
        if math.isfinite(self.lengths[i, j]):
            return None
        if self.source_component[i] == 0:
            return "source_blocked"
        if self.target_component[j] == 0:
            return "target_blocked"
        if self.source_component[i] != self.target_component[j]:
            return "not_connected"
        return "stopped"


def _points(value: ArrayLike, name: str) -> NDArray[np.float64]:
    pts = np.asarray(value, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
        raise InvalidParameter(f"{name} must be a non-empty list of [x, y] points")
    if not np.isfinite(pts).all():
        raise InvalidParameter(f"{name} must hold finite numbers")
    return pts


def component_of(geo: Geometry | DiscGeometry, point: ArrayLike) -> int:
    """The free-space component label of a point (0: blocked), for the square model or a disc."""
    return disc_component(geo, point) if isinstance(geo, DiscGeometry) else geo.component(point)


def distance_matrix(
    geo: Geometry | DiscGeometry,
    sources: ArrayLike,
    targets: ArrayLike | None = None,
    *,
    algorithm: str = "exact",
    paths: bool = False,
    threads: int | None = None,
    stop: Callable[[], str | None] | None = None,
) -> Matrix:
    """Shortest distances (../shared/DESIGN.md §1, or the grid metric for ``astar``) between point sets.

    Parameters
    ----------
    geo : the map's :class:`Geometry` at its clearance, or a round robot's :class:`DiscGeometry`
        (``exact`` only: an A* per pair, or one Dijkstra per row when the row's first A*s show it
        cheaper, :mod:`planners.disc.many`).
    sources, targets : ``(n, 2)`` and ``(m, 2)`` points in cells; ``targets=None`` (or equal to
        ``sources``) is all-to-all.
    algorithm : ``exact`` (any-angle optimum) or ``astar`` (8-connected; cell centres only).
    paths : also return each pair's path (``[source, ..., target]``).
    threads : rows searched at once (default: the machine's cores).
    stop : polled between chunks of each search; a reason it returns ends the rows early.

    Examples
    --------
    >>> import numpy as np
    >>> geo = Geometry(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=bool))
    >>> m = distance_matrix(geo, [[0, 0], [2, 2]])
    >>> np.round(m.lengths ** 2, 9).tolist()  # round the block's corner: sqrt(10)
    [[0.0, 10.0], [10.0, 0.0]]
    """
    if algorithm not in ALGORITHMS:
        raise InvalidParameter(f"algorithm must be one of {', '.join(ALGORITHMS)} for a matrix, got {algorithm!r}")
    t0 = time.perf_counter()
    src = _points(sources, "sources")
    dst = src if targets is None else _points(targets, "targets")
    symmetric = targets is None or np.array_equal(src, dst)  # the same list twice is all-to-all too
    n, m = len(src), len(dst)
    comp_s = np.array([component_of(geo, p) for p in src], dtype=np.int64)
    comp_t = comp_s if symmetric else np.array([component_of(geo, p) for p in dst], dtype=np.int64)
    row_of: Callable[[int], tuple[NDArray[np.float64], list[NDArray[np.float64] | None] | None, int, str | None]]
    owns = _row_owners(src) if symmetric else None
    if isinstance(geo, DiscGeometry):
        if algorithm != "exact":
            raise InvalidParameter(f"a round robot's matrix is exact only, got algorithm {algorithm!r}")
        row_of = DiscRows(geo, src, dst, (comp_s, comp_t), paths, stop, owns).row
    elif algorithm == "exact":
        tset = TargetSet(polyanya.prepare(geo), dst)

        def row_of(i: int) -> tuple[NDArray[np.float64], list[NDArray[np.float64] | None] | None, int, str | None]:
            skip = None if owns is None else ~owns[i]
            r = distances(tset, src[i], paths=paths, stop=stop, skip=skip)
            return r.lengths, r.paths, r.expansions, r.stopped
    else:
        row_of = GridRows(geo, src, dst, paths, stop, owns).row

    lengths = np.full((n, m), math.inf)
    all_paths: list[list[NDArray[np.float64] | None]] | None = [[None] * m for _ in range(n)] if paths else None
    rows_s = [0.0] * n
    stopped: str | None = None
    expansions = 0  # summed over the rows

    def timed(i: int) -> tuple[int, float, tuple[NDArray[np.float64], list[NDArray[np.float64] | None] | None, int, str | None]]:
        t = time.perf_counter()
        out = row_of(i)
        return i, time.perf_counter() - t, out

    workers = max(1, min(n, threads or os.cpu_count() or 1))
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="gridplan-matrix") as pool:
        for i, took, (row, row_paths, exp, why) in pool.map(timed, range(n)):
            lengths[i] = row
            rows_s[i] = took
            expansions += int(exp)
            stopped = stopped or why
            if all_paths is not None and row_paths is not None:
                all_paths[i] = row_paths
    if owns is not None:
        mirrored = ~owns & ~np.eye(n, dtype=bool)
        lengths[mirrored] = lengths.T[mirrored]
        np.fill_diagonal(lengths, np.where(comp_s > 0, 0.0, math.inf))
        if all_paths is not None:
            for a, b in zip(*np.nonzero(owns), strict=True):
                p = all_paths[a][b]
                all_paths[b][a] = None if p is None else p[::-1].copy()
            for i in range(n):
                all_paths[i][i] = np.array([src[i], src[i]]) if comp_s[i] > 0 else None
    if all_paths is not None:
        _check_paths(geo, lengths, all_paths)
    return Matrix(lengths, comp_s, comp_t, all_paths, stopped, expansions, time.perf_counter() - t0, rows_s)


OWNERS_MAX_POINTS = 2000
"""Up to this many points an all-to-all matrix shares its pairs by :func:`pair_owners` (it holds
``n x n`` ranks); beyond, row ``i`` takes the points after it."""


def _row_owners(points: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which row of an all-to-all matrix computes each pair (the other row mirrors it): by
    :func:`pair_owners` when the points are few enough, else row ``i`` the points after it."""
    n = len(points)
    if n <= OWNERS_MAX_POINTS:
        return pair_owners(points)
    return np.triu(np.ones((n, n), dtype=bool), 1)


def pair_owners(points: ArrayLike) -> NDArray[np.bool_]:
    """``owns[i, j]``: row ``i`` of an all-to-all matrix computes pair ``(i, j)``, row ``j`` mirrors it.

    A row's search runs until its farthest target is settled, and its work grows about with the
    number of targets it passes on the way (on game-1024, the nearest half of 100 random targets
    took 51% of a row's expansions). Each pair therefore goes to the end that ranks the other
    nearer among the points (straight-line distance; ties to the lower index), not to the lower
    index: on random points the rows then reach 0.73-0.78 of the ranks they would all reach,
    against 0.92-0.96 for the upper triangle. Exactly one of ``owns[i, j]`` and ``owns[j, i]``
    holds for ``i != j``; the diagonal is False.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    n = len(pts)
    d = np.hypot(pts[:, None, 0] - pts[None, :, 0], pts[:, None, 1] - pts[None, :, 1])
    rank = np.empty((n, n), dtype=np.int64)
    np.put_along_axis(rank, np.argsort(d, axis=1, kind="stable"), np.arange(n)[None, :], axis=1)
    i, j = np.triu_indices(n, 1)
    by_i = rank[i, j] <= rank[j, i]
    owns = np.zeros((n, n), dtype=bool)
    owns[i[by_i], j[by_i]] = True
    owns[j[~by_i], i[~by_i]] = True
    return owns


def _check_paths(geo: Geometry | DiscGeometry, lengths: NDArray[np.float64], all_paths: list[list[NDArray[np.float64] | None]]) -> None:
    """Re-check every returned path with the geometry code; one that fails is withheld (its pair ``inf``).

    Cannot happen while the searches are right: the same guard as :func:`planners.plan`'s."""
    for i, row in enumerate(all_paths):
        for j, p in enumerate(row):
            if p is not None and not (geo.path_free(p) and abs(path_length(p) - lengths[i, j]) <= 1e-6 * max(1.0, lengths[i, j])):
                row[j] = None  # pragma: no cover
                lengths[i, j] = math.inf  # pragma: no cover
