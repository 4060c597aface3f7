"""One Polyanya query on a prepared mesh: locate the endpoints, run the kernel, rebuild the path.

The kernel (:mod:`planners.anyangle.polyanya.search`) keeps all its state in arrays handed in
here, so a query can run in chunks: between two chunks this driver looks at the
deadline and grows the node arrays when they fill up.
"""

from __future__ import annotations

import math
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...geometry import TOL
from ...geometry.kernels import locate, point_free, snap
from . import search
from .mesh import Mesh

__all__ = ["Route", "Targets", "corner_distances", "shortest_path"]

_CHUNK = 4096
"""Expansions between two looks at the deadline."""

_FIRST_NODES = 4096
_KEEP_NODES = 1 << 18
"""Node arrays a thread keeps between queries (about 100 bytes a node); larger ones are
grown for one query and dropped."""


class _Workspace(threading.local):
    """One thread's buffers, reused from query to query on the same mesh.

    Filling per-corner arrays and growing the node arrays from scratch on every query cost
    a measurable share of it on large maps (``docs/algorithms.md``, "Measurements behind
    the code"). The per-corner ``best_g`` is stamped per query instead of refilled (see
    :func:`search._push_corner`), ``blocked`` is restored after each query, and
    ``root_par`` is only read along the final path, which this query wrote.
    """

    def __init__(self) -> None:
        self.mesh: weakref.ref[Mesh] | None = None
        self.busy = False
        self.stamp = 0
        self.nodes = _node_arrays(_FIRST_NODES)
        self.blocked = np.zeros(0, dtype=np.bool_)
        self.best_g = np.zeros((0, 2))
        self.root_par = np.zeros(0, dtype=np.int64)
        self.no_targets = _no_targets(0)
        self.root_h = np.zeros((0, 2))
        """Per root, the many-target search's cached bound and its epoch (:func:`search._root_h`)."""
        self.epoch = 1
        """Above every epoch ``root_h`` holds, so a row cached by an earlier search is never read as current."""



Targets = tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64],
                NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]
"""The many-target search's ``(tstart, tlist, tpt, tkey, troot, rem, rpos, hc)`` (see :func:`search.run`)."""


def _no_targets(n_polygons: int) -> Targets:
    """The target arrays of a search with none (a shortest-path query)."""
    return (np.zeros(n_polygons + 1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0),
            np.zeros(0, dtype=np.int64), np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((1, 2)))


def _node_arrays(cap: int) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                    NDArray[np.int64], NDArray[np.int64]]:
    """Node ints and floats, the lazy heap's keys and ids, and the stack of freed node slots."""
    return (np.empty((cap, 5), dtype=np.int64), np.empty((cap, 5)), np.empty(cap), np.empty(cap),
            np.empty(cap, dtype=np.int64), np.empty(cap, dtype=np.int64))


def _grown(arrays: tuple[NDArray[Any], ...], used: int) -> tuple[NDArray[Any], ...]:
    """The node, heap and free-slot arrays at twice the size, their first ``used`` rows copied (the heap and the
    free stack are never longer)."""
    out = []
    for a in arrays:
        b = np.empty((2 * len(a),) + a.shape[1:], dtype=a.dtype)
        b[:used] = a[:used]
        out.append(b)
    return tuple(out)


_local = _Workspace()


def _workspace(mesh: Mesh) -> _Workspace:
    """This thread's buffers, set up for ``mesh`` (fresh ones if a query on this thread is already running)."""
    ws = _local
    if ws.busy:  # pragma: no cover - no caller nests queries; stay correct if one does
        ws = _Workspace()
    if ws.mesh is None or ws.mesh() is not mesh:
        nc = mesh.n_corners
        ws.mesh = weakref.ref(mesh)
        ws.blocked = mesh.pdead.copy()
        ws.best_g = np.zeros((nc + 1, 2))
        ws.root_par = np.full(nc + 1, -1, dtype=np.int64)
        ws.no_targets = _no_targets(mesh.n_polygons)
        ws.root_h = np.zeros((nc + 1, 2))
        ws.epoch = 1
        ws.stamp = 0
    ws.busy = True
    return ws


@dataclass
class Route:
    """What :func:`shortest_path` found: ``path`` ``(k, 2)`` or None (no path, or stopped)."""

    path: NDArray[np.float64] | None
    length: float
    expansions: int = 0
    pushes: int = 0
    stopped: str | None = None


def polygons_at(mesh: Mesh, x: float, y: float) -> NDArray[np.int32]:
    """Ids of the (closed) polygons holding a point: 1, 2 or up to 4 on lines and crossings."""
    return np.array(_polygons_at(mesh, x, y), dtype=np.int32)


def _polygons_at(mesh: Mesh, x: float, y: float) -> list[int]:
    """:func:`polygons_at` as a sorted list (a query reads it a few times before any kernel does)."""
    xl, xh, _ = locate(x, mesh.xs, TOL)
    yl, yh, _ = locate(y, mesh.ys, TOL)
    rp = mesh.rect_poly
    ny, nx = rp.shape
    keys = [(j, i) for j in ((yl,) if yl == yh else (yl, yh)) for i in ((xl,) if xl == xh else (xl, xh))
            if 0 <= j < ny and 0 <= i < nx]
    return sorted({p for p in rp.cells(keys) if p >= 0})


def _free(mesh: Mesh, x: float, y: float) -> bool:
    return bool(point_free(x, y, mesh.xs, mesh.ys, mesh.covered, TOL))


def shortest_path(
    mesh: Mesh,
    start: ArrayLike,
    goal: ArrayLike,
    deadline: float | None = None,
    stop: Callable[[], str | None] | None = None,
) -> Route:
    """Shortest feasible path from start to goal (../shared/DESIGN.md §1) on ``mesh``.

    ``deadline``: a ``time.perf_counter()`` value; past it the search stops with
    ``stopped="deadline_exceeded"`` and no path. ``stop`` (e.g. a planner's
    ``SearchContext.stop_reason``) is asked between chunks too; a reason it returns
    stops the search the same way. A blocked endpoint or endpoints in different free
    components give ``Route(None, inf)``.
    """
    s = np.asarray(start, dtype=float).reshape(2)
    t = np.asarray(goal, dtype=float).reshape(2)
    s0, s1, t0, t1 = float(s[0]), float(s[1]), float(t[0]), float(t[1])  # Python floats: a handful of scalar steps
    if not (_free(mesh, s0, s1) and _free(mesh, t0, t1)):
        return Route(None, math.inf)
    if abs(s0 - t0) <= TOL and abs(s1 - t1) <= TOL:
        return Route(np.array([s, t]), math.hypot(t0 - s0, t1 - s1))
    # Endpoints within TOL of a line count as on it (../shared/DESIGN.md §1): put them there exactly.
    sx, sy = snap(s0, mesh.xs, TOL), snap(s1, mesh.ys, TOL)
    gx, gy = snap(t0, mesh.xs, TOL), snap(t1, mesh.ys, TOL)
    sp, gp = _polygons_at(mesh, sx, sy), _polygons_at(mesh, gx, gy)
    if not sp or not gp or mesh.pcomp[sp[0]] != mesh.pcomp[gp[0]]:
        return Route(None, math.inf)
    if not set(sp).isdisjoint(gp):  # one convex polygon holds both: the straight segment
        return Route(np.array([s, t]), math.hypot(t0 - s0, t1 - s1))

    ws = _workspace(mesh)
    opened = _open_trees(mesh, ws, sp + gp)
    try:
        return _search(mesh, ws, s, t, sx, sy, gx, gy, np.array(sp, dtype=np.int32), np.array(gp, dtype=np.int32),
                       deadline, stop)
    finally:
        ws.blocked[opened] = True
        ws.busy = False


def corner_distances(
    mesh: Mesh, source: ArrayLike, toward: ArrayLike, bound: float, stop: Callable[[], str | None] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.int64]] | None:
    """Exact shortest distances from ``source`` to the mesh's convex corners, within an ellipse.

    A Polyanya search from ``source`` with no goal, its f measured toward the free point
    ``toward``, run until f passes ``bound``: every corner ``c`` with
    ``dist(c) + |c - toward|`` within the bound at which a path from the source can bend
    tautly (the corners Polyanya expands) is settled at its exact distance, the heuristic
    being consistent as in A*; a corner that paths only pass straight by is not. Returns
    ``(dist, pred)`` per corner: ``inf`` where not settled, and a settled corner's
    predecessor on its shortest path (a corner, or -1 for the source itself, which it
    sees). None if ``stop`` answered or an endpoint is not free.
    The search is the one :func:`shortest_path` runs, one-to-many: what the enhanced MGA*
    draws its via corners from (:mod:`planners.metaheuristics.mga`).
    """
    s = np.asarray(source, dtype=float).reshape(2)
    t = np.asarray(toward, dtype=float).reshape(2)
    if not (_free(mesh, s[0], s[1]) and _free(mesh, t[0], t[1])):
        return None
    sx, sy = snap(float(s[0]), mesh.xs, TOL), snap(float(s[1]), mesh.ys, TOL)
    gx, gy = snap(float(t[0]), mesh.xs, TOL), snap(float(t[1]), mesh.ys, TOL)
    sp, gp = polygons_at(mesh, sx, sy), polygons_at(mesh, gx, gy)
    if len(sp) == 0 or len(gp) == 0:
        return None
    nc = mesh.n_corners
    best_g = np.zeros((nc + 1, 2))  # fresh: stamp 1 marks this search's rows (see search._push_corner)
    root_par = np.full(nc + 1, -2, dtype=np.int64)  # -2: not settled
    state = np.zeros(search.STATE_SIZE, dtype=np.int64)
    state[4], state[6] = nc, 1
    ws = _workspace(mesh)
    opened = _open_trees(mesh, ws, np.concatenate([sp, gp]))
    try:
        status, _, _ = _run(mesh, ws, state, sx, sy, np.array([gx, gy, bound, 0.0]), sp, np.zeros(0, dtype=np.int32), best_g,
                            root_par, ws.no_targets, None, stop)
    finally:
        ws.blocked[opened] = True
        ws.busy = False
    if isinstance(status, str):
        return None
    par = root_par[:nc]
    dist = np.where(par != -2, best_g[:nc, 0], np.inf)
    return dist, np.where(par == nc, -1, par)


def _open_trees(mesh: Mesh, ws: _Workspace, polys: list[int] | NDArray[np.int32]) -> list[int]:
    """Unblock the dead-end trees holding ``polys``, up to the core; returns what to block again after the search."""
    opened: list[int] = []
    for p in polys:
        p = int(p)
        while p >= 0 and ws.blocked[p]:
            ws.blocked[p] = False
            opened.append(p)
            p = int(mesh.pparent[p])
    return opened


def _run(mesh: Mesh, ws: _Workspace, state: NDArray[np.int64], sx: float, sy: float, goal: NDArray[np.float64],
         sp: NDArray[np.int32], gp: NDArray[np.int32], best_g: NDArray[np.float64], root_par: NDArray[np.int64],
         targets: Targets, deadline: float | None, stop: Callable[[], str | None] | None
         ) -> tuple[int | str, NDArray[np.int64], NDArray[np.float64]]:
    """Seed the search at the start and run it in chunks (``goal``: ``(x, y, bound, mode)``, see :func:`search.run`).

    Returns the final status (or why it stopped: deadline, ``stop``) and the node arrays,
    grown ones included, where the final node is read.
    """
    m = mesh
    margin = 2 * m.max_degree + 8 + (int(np.diff(targets[0]).max()) if len(targets[1]) else 0)
    ni, nf, hf, hg, hn, fs = ws.nodes
    bufi = np.empty(m.max_degree + 1, dtype=np.int64)
    buff = np.empty((m.max_degree + 1, 4))
    search.start(sx, sy, sp, m.slots, m.vx, m.vy, m.vcorner, m.enbr, m.cx, m.cy, m.cquad, m.cpoly, ws.blocked,
                 ni, nf, hf, hg, hn, fs, state, goal, best_g)
    while True:
        why = "deadline_exceeded" if deadline is not None and time.perf_counter() > deadline else None
        if why is None and stop is not None:
            why = stop()
        if why is not None:
            return why, ni, nf
        status = search.run(_CHUNK, margin, sx, sy, m.slots, m.vx, m.vy, m.vcorner, m.enbr, m.cx, m.cy, m.cquad,
                            m.cpoly, ws.blocked, ni, nf, hf, hg, hn, fs, state, goal, gp, best_g, root_par, bufi, buff, *targets)
        if status == search.FULL:
            ni, nf, hf, hg, hn, fs = _grown((ni, nf, hf, hg, hn, fs), int(state[1]))
            if len(ni) <= _KEEP_NODES:
                ws.nodes = (ni, nf, hf, hg, hn, fs)
            continue
        if status != search.CONTINUE:
            return int(status), ni, nf


def _search(mesh: Mesh, ws: _Workspace, s: NDArray[np.float64], t: NDArray[np.float64], sx: float, sy: float,
            gx: float, gy: float, sp: NDArray[np.int32], gp: NDArray[np.int32], deadline: float | None,
            stop: Callable[[], str | None] | None) -> Route:
    nc = mesh.n_corners
    m = mesh
    root_par = ws.root_par
    ws.stamp += 1
    state = np.zeros(search.STATE_SIZE, dtype=np.int64)
    state[4] = nc  # the start's root id
    state[6] = ws.stamp
    status, ni, nf = _run(mesh, ws, state, sx, sy, np.array([gx, gy, math.inf, 0.0]), sp, gp, ws.best_g, root_par,
                          ws.no_targets, deadline, stop)
    if isinstance(status, str):
        return Route(None, math.inf, int(state[2]), int(state[5]), stopped=status)
    if status == search.EXHAUSTED:  # pragma: no cover - connected endpoints always have a path
        return Route(None, math.inf, int(state[2]), int(state[5]))
    node = int(state[3])
    kind, root = int(ni[node, 0]), int(ni[node, 1])
    pts: list[tuple[float, float]] = [(float(t[0]), float(t[1]))]
    if kind == 0:
        rx, ry = (sx, sy) if root == nc else (m.cx[root], m.cy[root])
        lx, ly, qx, qy = nf[node, 1:5]
        _, side = search.interval_h(rx, ry, lx, ly, qx, qy, gx, gy)
        if side == 1:
            pts.append((float(lx), float(ly)))
        elif side == 2:
            pts.append((float(qx), float(qy)))
    r = root
    cx, cy = m.cx, m.cy
    while r != nc:
        pts.append((float(cx[r]), float(cy[r])))
        r = int(root_par[r])
    pts.append((float(s[0]), float(s[1])))
    pts.reverse()
    kept = [pts[0]]  # a handful of points: plain Python is cheaper than numpy masks here
    for p in pts[1:]:
        if p != kept[-1]:  # a bend at the goal itself
            kept.append(p)
    path = np.array(kept)
    d = path[1:] - path[:-1]
    length = float(np.hypot(d[:, 0], d[:, 1]).sum())
    return Route(path, length, int(state[2]), int(state[5]))
