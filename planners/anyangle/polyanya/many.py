"""One-to-many Polyanya: one search from a source settles its exact distance to every target.

What a distance matrix stands on (``POST /matrix``): a row is one search, not one per pair. The
targets are located on the mesh once (:class:`TargetSet`) and shared by every row; each search
runs the kernel in its many-target mode (:mod:`.search`, module docstring), which ends when the
last target of the source's component is popped, so a row costs about one search to its
farthest target, however many targets it has.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...geometry import TOL
from ...geometry.kernels import snap
from . import search
from .mesh import Mesh
from .query import Targets, _free, _open_trees, _run, _workspace, polygons_at

__all__ = ["Distances", "TargetSet", "distances"]


class TargetSet:
    """Target points located on one mesh: which polygons hold each, grouped by polygon.

    ``free[j]`` is False for a target that is not a free point (it gets no distance);
    ``component[j]`` is its free-space component (-1 when blocked).
    """

    def __init__(self, mesh: Mesh, points: ArrayLike) -> None:
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        self.mesh = mesh
        self.points = pts
        n = len(pts)
        self.free = np.zeros(n, dtype=bool)
        self.component = np.full(n, -1, dtype=np.int64)
        snapped = pts.copy()
        owners: list[int] = []
        polys: list[int] = []
        for j, (x, y) in enumerate(pts):
            if not _free(mesh, x, y):
                continue
            sx, sy = snap(float(x), mesh.xs, TOL), snap(float(y), mesh.ys, TOL)
            held = polygons_at(mesh, sx, sy)
            if len(held) == 0:  # pragma: no cover - a free point always lies in a polygon
                continue
            self.free[j] = True
            self.component[j] = int(mesh.pcomp[held[0]])
            snapped[j] = sx, sy
            owners.extend([j] * len(held))
            polys.extend(int(p) for p in held)
        self.snapped = snapped
        order = np.argsort(np.asarray(polys, dtype=np.int64), kind="stable")
        by_poly = np.asarray(polys, dtype=np.int64)[order]
        self.tlist = np.asarray(owners, dtype=np.int64)[order]
        self.tstart = np.searchsorted(by_poly, np.arange(mesh.n_polygons + 1)).astype(np.int64)
        self.polygons = np.unique(by_poly).astype(np.int32)
        """Every polygon holding a target (their dead-end trees are opened for each search)."""

    def __len__(self) -> int:
        return len(self.points)

    def in_polygon(self, poly: int) -> NDArray[np.int64]:
        """The targets polygon ``poly`` holds."""
        return self.tlist[self.tstart[poly]:self.tstart[poly + 1]]


@dataclass
class Distances:
    """One source's row: ``lengths[j]`` (inf where no path) and, when asked, ``paths[j]`` (None where none)."""

    lengths: NDArray[np.float64]
    paths: list[NDArray[np.float64] | None] | None = None
    expansions: int = 0
    stopped: str | None = None


def distances(
    targets: TargetSet,
    source: ArrayLike,
    *,
    paths: bool = False,
    stop: Callable[[], str | None] | None = None,
    skip: NDArray[np.bool_] | None = None,
) -> Distances:
    """Exact shortest distances (../shared/DESIGN.md §1) from ``source`` to every target, one search.

    A blocked source, a blocked target or one in another free component gets ``inf``. ``stop``
    is asked between chunks of the search; a reason it returns ends it with ``stopped`` set and
    the unsettled targets at ``inf``. Targets marked in ``skip`` are not searched for (``inf``: an
    all-to-all matrix mirrors the half it has).
    """
    mesh = targets.mesh
    m = len(targets)
    lengths = np.full(m, math.inf)
    s = np.asarray(source, dtype=float).reshape(2)
    if not _free(mesh, s[0], s[1]):
        return Distances(lengths, [None] * m if paths else None)
    sx, sy = snap(float(s[0]), mesh.xs, TOL), snap(float(s[1]), mesh.ys, TOL)
    sp = polygons_at(mesh, sx, sy)
    if len(sp) == 0:  # pragma: no cover - a free point always lies in a polygon
        return Distances(lengths, [None] * m if paths else None)
    nc = mesh.n_corners
    comp = int(mesh.pcomp[sp[0]])
    tkey = np.full(m, math.inf)
    troot = np.full(m, -1, dtype=np.int64)
    for p in sp:  # targets sharing a (convex) polygon with the source: the straight segment
        near = targets.in_polygon(int(p))
        troot[near] = nc
        tkey[near] = np.hypot(*(targets.points[near] - s).T)
    reachable = targets.component == comp
    if skip is not None:
        troot[skip] = nc + 1  # a mark the kernel reads as settled
        reachable &= ~skip
    left = int(np.count_nonzero(reachable & (troot < 0)))
    expansions, stopped = 0, None
    if left:
        ws = _workspace(mesh)
        opened = _open_trees(mesh, ws, np.concatenate([sp, targets.polygons]))
        try:
            state = np.zeros(search.STATE_SIZE, dtype=np.int64)
            ws.stamp += 1
            state[4], state[6], state[8], state[9] = nc, ws.stamp, left, ws.epoch
            todo = np.flatnonzero(reachable & (troot < 0))  # the targets still to settle (search._root_h)
            rem = np.concatenate([[len(todo)], todo]).astype(np.int64)
            rpos = np.zeros(m, dtype=np.int64)
            rpos[todo] = np.arange(1, len(todo) + 1)
            arrays: Targets = (targets.tstart, targets.tlist, targets.snapped, tkey, troot, rem, rpos, ws.root_h)
            status, _, _ = _run(mesh, ws, state, sx, sy, np.array([0.0, 0.0, math.inf, 1.0]), sp,
                                np.zeros(0, dtype=np.int32), ws.best_g, ws.root_par, arrays, None, stop)
            ws.epoch = int(state[9]) + 1
            root_par = ws.root_par.copy() if paths else None
        finally:
            ws.blocked[opened] = True
            ws.busy = False
        expansions = int(state[2])
        if isinstance(status, str):
            stopped = status
    settled = reachable & (troot >= 0)
    lengths[settled] = tkey[settled]
    out = Distances(lengths, None, expansions, stopped)
    if paths:
        out.paths = [_path(mesh, s, targets.points[j], int(troot[j]), root_par if left else None) if settled[j] else None
                     for j in range(m)]
    return out


def _path(mesh: Mesh, s: NDArray[np.float64], t: NDArray[np.float64], root: int,
          root_par: NDArray[np.int64] | None) -> NDArray[np.float64]:
    """``[source, corners..., target]`` from the target's last corner back along the parents."""
    nc = mesh.n_corners
    pts = [(float(t[0]), float(t[1]))]
    r = root
    while r != nc and root_par is not None:
        pts.append((float(mesh.cx[r]), float(mesh.cy[r])))
        r = int(root_par[r])
    pts.append((float(s[0]), float(s[1])))
    path = np.array(pts[::-1])
    keep = np.ones(len(path), dtype=bool)
    keep[1:] = np.abs(np.diff(path, axis=0)).max(axis=1) > 0  # a target on a corner, or on the source
    path = path[keep]
    return path if len(path) >= 2 else np.array([s, t])
