"""``exact`` for a round robot: the true optimum of ../shared/DESIGN.md §1b, and a feasible polyline near it.

The free space of a disc of radius ``r`` is the map shrunk by ``r`` minus the blocked
squares grown by ``r`` (rounded squares). Its boundary bulges into the free space only
along arcs of radius ``r`` around the *convex corners* of the blocked union (grid
vertices with exactly one of their four cells blocked, outside the map counting as
free); straight offset edges and the shrunk bounds are flat, and where two grown
squares cross the free space has a notch, not a bulge. A shortest path bends only where
the boundary bulges, so it is straight segments tangent to those arcs, and the arcs
between the tangent points. A vertex with two diagonal cells blocked (a pinch) has no
arc: its arc directions lie inside the other square's growth.

Corner circles. The arc of a corner is the quarter circle of directions pointing away
from its blocked cell (its *window*: there the corner is the square's nearest point).
Other grown squares and the bounds cut it; :func:`_free_intervals` finds the parts that
stay free, exactly up to tolerance: the free set along the circle can change only where
the circle crosses a line or a corner circle of a nearby grown square or a bound, so the
window is cut at those angles and each piece's midpoint is tested. Circles with no free
part are dropped (with ``r`` of a few cells that is most corners of a wall).

Search. A* over states ``(circle, orientation, tangent point)`` plus start and goal:
from a state the robot rolls along the arc, in its orientation and within one free
interval, to a departure point, then leaves on a segment tangent there (an outer
bitangent keeps the orientation, an inner one reverses it; a point tangent goes to the
goal). Costs are arc length plus segment length, the heuristic the distance to the
goal (consistent: every move is at least as long as its chord), so the first time the
goal is popped its cost is the optimum. A segment is accepted only if the exact disc
test (:class:`~planners.disc.geometry.DiscGeometry`) passes; the square model of
clearance ``r/√2 − 1e-6`` (:attr:`DiscGeometry.outer`) rejects most candidates first
(a necessary condition, cheap). Departures of a (circle, orientation) pair are computed
once per map (:class:`_Prepared`, cached by map and radius), the start's and goal's per query.

Polyline. Each arc (at most a quarter turn) is replaced by a circumscribed polygon: the
arc is cut into ``k`` equal pieces of at most :data:`ARC_STEP` radians and the tangents at
the cut points are joined, so every point of it is at distance ``>= r`` from the corner
and within the arc's sector (where the corner is the nearest point of its square). It
is longer than the arc by the factor ``tan(δ/2)/(δ/2) ≈ 1 + δ²/12`` (2e-4 at 0.05 rad) and
bulges out by ``r(1/cos(δ/2) − 1)``; where that bulge meets another obstacle (an arc in a
passage exactly as wide as the robot) the step is halved until the disc re-check passes.

Size. A (circle, orientation) pair's candidate bitangents (both tangent points on free arcs)
are found by one compiled scan over all circles (:func:`planners.disc.kernels.bitangent_candidates`)
and cached per map; a candidate's visibility is tested only when a search could use it, and
with more than :data:`UB_CIRCLES` circles only if it could beat the disc's Theta* path (an
upper bound, so this stays exact). The scan is the limit: ``O(circles)`` per expanded
circle (measured in ``docs/algorithms.md``, "Round robots": a 512² random map with 44k
circles takes 17 s cold; the shared ROS maps at r = 0.22 m have at most 1.2k circles).
At a deadline the search stops without a path (``deadline_exceeded``): unlike the square
``exact`` it keeps no bound path.
"""

from __future__ import annotations

import heapq
import itertools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..context import SearchContext, SolverOutput
from ..geometry import path_length
from ..problem import Problem
from ..support.lru import LRU
from . import kernels
from .geometry import DISC_TOL, DiscGeometry

__all__ = ["ARC_STEP", "DiscRoute", "convex_corners", "shortest_disc_path", "shortest_disc_paths", "solve"]

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
ANG_TOL = 1e-9
"""Angles (radians) closer than this are equal when placing a tangent point in a free interval."""
ARC_STEP = 0.05
"""Largest angle of one side of the circumscribed polygon (the polyline is ≤ 2.1e-4 longer)."""
UB_CIRCLES = 2000
"""With more corner circles than this, ``exact`` first plans the disc's Theta* path (A* and
shortcuts, :mod:`planners.disc.grid`) and tests only the bitangents that could beat it."""


# --------------------------------------------------------------------------- corners


def convex_corners(grid: NDArray[np.bool_]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Grid vertices with exactly one blocked cell among their four, and each one's window start.

    Returns ``(centres (n, 2), theta0 (n,))``: the arc of corner ``i`` is the directions
    ``[theta0[i], theta0[i] + π/2]``, those pointing away from its blocked cell."""
    g = np.pad(np.asarray(grid, dtype=bool), 1, constant_values=False)
    # vertex (a, b) at (a - 0.5, b - 0.5) touches cells (a-1, b-1), (a, b-1), (a-1, b), (a, b)
    ul, ur, ll, lr = g[:-1, :-1], g[:-1, 1:], g[1:, :-1], g[1:, 1:]
    count = ul.astype(np.int8) + ur + ll + lr
    bb, aa = np.nonzero(count == 1)
    sx = np.where(ur[bb, aa] | lr[bb, aa], 1, -1)  # side of the blocked cell, x
    sy = np.where(ll[bb, aa] | lr[bb, aa], 1, -1)  # and y
    # window: the opposite quadrant, signs (-sx, -sy)
    ex, ey = -sx, -sy
    theta0 = np.select(
        [(ex > 0) & (ey > 0), (ex < 0) & (ey > 0), (ex < 0) & (ey < 0)], [0.0, HALF_PI, math.pi], default=1.5 * math.pi
    )
    centres = np.column_stack([aa - 0.5, bb - 0.5]).astype(float)
    return centres, theta0.astype(float)


def _local(theta: NDArray[np.float64], theta0: float | NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle relative to a window start, in ``(-π, π]`` (a window is ``[0, π/2]``)."""
    return np.mod(np.asarray(theta) - theta0 + math.pi, TWO_PI) - math.pi


def _free_intervals(geo: DiscGeometry, c: NDArray[np.float64], theta0: float) -> list[tuple[float, float]]:
    """The free parts of corner ``c``'s arc, as ``[a, b]`` in window angles (module docstring)."""
    r = geo.radius
    cx, cy = float(c[0]), float(c[1])
    h, w = geo.grid.shape
    x0, x1, y0, y1 = geo.bounds
    reach = 0.5 + 2.0 * r
    i0, i1 = max(0, math.ceil(cx - reach)), min(w - 1, math.floor(cx + reach))
    j0, j1 = max(0, math.ceil(cy - reach)), min(h - 1, math.floor(cy + reach))
    jj, ii = np.nonzero(geo.grid[j0 : j1 + 1, i0 : i1 + 1])
    ii = (ii + i0).astype(float)
    jj = (jj + j0).astype(float)
    # the circle crosses a vertical line x = X at ±acos((X - cx)/r), a horizontal one at asin, π - asin
    xl = np.unique(np.concatenate([[x0, x1], ii - 0.5 - r, ii + 0.5 + r]))
    yl = np.unique(np.concatenate([[y0, y1], jj - 0.5 - r, jj + 0.5 + r]))
    vx = (xl - cx) / r
    vx = vx[np.abs(vx) <= 1.0]
    vy = (yl - cy) / r
    vy = vy[np.abs(vy) <= 1.0]
    ax, ay = np.arccos(vx), np.arcsin(vy)
    # and a corner circle (radius r) at distance d <= 2r at its direction ± acos(d / 2r)
    kx = np.concatenate([ii - 0.5, ii - 0.5, ii + 0.5, ii + 0.5])
    ky = np.concatenate([jj - 0.5, jj + 0.5, jj - 0.5, jj + 0.5])
    d = np.hypot(kx - cx, ky - cy)
    near = (d > 1e-12) & (d <= 2.0 * r)
    base = np.arctan2(ky[near] - cy, kx[near] - cx)
    half = np.arccos(d[near] / (2.0 * r))
    crit = np.concatenate([[theta0, theta0 + HALF_PI], ax, -ax, ay, math.pi - ay, base + half, base - half])
    loc = _local(crit, theta0)
    loc = np.unique(np.clip(loc[(loc >= -ANG_TOL) & (loc <= HALF_PI + ANG_TOL)], 0.0, HALF_PI))
    loc = np.unique(np.concatenate([[0.0, HALF_PI], loc]))
    if len(loc) < 2:
        loc = np.array([0.0, HALF_PI])
    mids = 0.5 * (loc[:-1] + loc[1:])
    ang = theta0 + mids
    pts = np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)])
    ok = geo.points_free(pts)
    out: list[tuple[float, float]] = []
    for k in range(len(mids)):
        if not ok[k]:
            continue
        a, b = float(loc[k]), float(loc[k + 1])
        if out and abs(out[-1][1] - a) <= 1e-15:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


# ------------------------------------------------------------------------- prepared


def _rot(e: NDArray[np.float64], ang: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """Rotate unit vectors ``e (n, 2)`` by ``ang`` (counter-clockwise, radians)."""
    c, s = np.cos(ang), np.sin(ang)
    return np.column_stack([c * e[:, 0] - s * e[:, 1], s * e[:, 0] + c * e[:, 1]])


@dataclass
class _Departures:
    """Bitangents leaving one circle in one orientation with both ends on free arcs (arrays of
    equal length); ``vis`` is filled in as the searches need it (-1 not tested yet, 0, 1)."""

    psi: NDArray[np.float64]  # departure angle at the circle (window angle)
    k: NDArray[np.int64]  # its free interval
    to: NDArray[np.int64]  # the circle it arrives at
    sigma: NDArray[np.int64]  # orientation there
    psi_to: NDArray[np.float64]  # arrival angle there (window angle)
    k_to: NDArray[np.int64]
    point_to: NDArray[np.float64]  # (m, 2) arrival point
    length: NDArray[np.float64]
    src: NDArray[np.float64]  # (m, 2) departure point
    vis: NDArray[np.int8]


@dataclass
class _Prepared:
    """Corner circles with free arcs, and their departures (computed on first use)."""

    geo: DiscGeometry
    centres: NDArray[np.float64]
    theta0: NDArray[np.float64]
    intervals: list[list[tuple[float, float]]]
    departures: dict[tuple[int, int], _Departures] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)
    tests: int = 0
    lo: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 1)))
    """``(n, M)`` free intervals' starts per circle, NaN-padded (what :meth:`place` reads)."""
    hi: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 1)))
    qx: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    """Signs of each window's quadrant (x, y)."""
    qy: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        mid = self.theta0 + 0.25 * math.pi  # each window's middle direction: its quadrant's signs
        self.qx = np.sign(np.cos(mid))
        self.qy = np.sign(np.sin(mid))
        m = max([1] + [len(iv) for iv in self.intervals])
        self.lo = np.full((self.n, m), np.nan)
        self.hi = np.full((self.n, m), np.nan)
        for i, iv in enumerate(self.intervals):
            for k, (a, b) in enumerate(iv):
                self.lo[i, k], self.hi[i, k] = a, b

    @property
    def n(self) -> int:
        return len(self.centres)

    @classmethod
    def build(cls, geo: DiscGeometry) -> _Prepared:
        centres, theta0 = convex_corners(geo.grid)
        keep, ivs = [], []
        for i in range(len(centres)):
            iv = _free_intervals(geo, centres[i], float(theta0[i]))
            if iv:
                keep.append(i)
                ivs.append(iv)
        idx = np.array(keep, dtype=np.int64)
        return cls(geo, centres[idx].reshape(-1, 2), theta0[idx], ivs)

    def place(self, j: NDArray[np.int64], points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Window angle and free interval (−1: none) of tangent points on circles ``j``."""
        if len(j) == 0:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        d = points - self.centres[j]
        psi = _local(np.arctan2(d[:, 1], d[:, 0]), self.theta0[j])
        with np.errstate(invalid="ignore"):  # NaN padding compares False
            inside = (psi[:, None] >= self.lo[j] - ANG_TOL) & (psi[:, None] <= self.hi[j] + ANG_TOL)
        k = np.where(inside.any(axis=1), inside.argmax(axis=1), -1).astype(np.int64)
        return psi, k

    def visible(self, p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Exact disc test of segments ``p -> q``, after the square model's necessary one."""
        ok = np.zeros(len(p), dtype=bool)
        if len(p) == 0:
            return ok
        pre = self.geo.outer.segments_free(p, q)
        idx = np.nonzero(pre)[0]
        if len(idx):
            ok[idx] = self.geo.segments_free(p[idx], q[idx])
        self.tests += len(p)
        return ok

    def candidates(self, i: int, sigma: int) -> tuple[NDArray[Any], ...]:
        """Bitangents leaving circle ``i`` in orientation ``sigma`` with both tangent points on
        free arcs (compiled: :func:`planners.disc.kernels.bitangent_candidates`)."""
        c = self.centres
        return tuple(
            kernels.bitangent_candidates(
                int(i), int(sigma), self.geo.radius, np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1]),
                self.theta0, self.qx, self.qy, self.lo, self.hi, ANG_TOL,
            )
        )  # fmt: skip

    def candidates_numpy(self, i: int, sigma: int) -> tuple[NDArray[Any], ...]:
        """:meth:`candidates` in numpy (the tests compare the two)."""
        r = self.geo.radius
        ci = self.centres[i]
        others = np.nonzero(np.arange(self.n) != i)[0]
        delta = self.centres[others] - ci
        dist = np.hypot(delta[:, 0], delta[:, 1])
        e = delta / np.maximum(dist, 1e-300)[:, None]
        parts = []
        a = r * _rot(e, -sigma * HALF_PI)
        parts.append((others, ci + a, self.centres[others] + a, np.full(len(others), sigma)))
        far = dist >= 2.0 * r - 1e-12
        if far.any():
            beta = np.arccos(np.minimum(1.0, 2.0 * r / dist[far]))
            a2 = r * _rot(e[far], -sigma * beta)
            parts.append((others[far], ci + a2, self.centres[others[far]] - a2, np.full(int(far.sum()), -sigma)))
        to = np.concatenate([p[0] for p in parts])
        src = np.concatenate([p[1] for p in parts])
        dst = np.concatenate([p[2] for p in parts])
        sig = np.concatenate([p[3] for p in parts]).astype(np.int64)
        psi, k = self.place(np.full(len(to), i, dtype=np.int64), src)
        psi_to, k_to = self.place(to, dst)
        sel = np.nonzero((k >= 0) & (k_to >= 0))[0]
        return to[sel], sig[sel], psi[sel], k[sel], psi_to[sel], k_to[sel], src[sel], dst[sel]

    def leaving(self, i: int, sigma: int) -> _Departures:
        """The candidate bitangents leaving circle ``i`` in orientation ``sigma`` (cached; visibility
        is tested lazily by the search, only for those it could use)."""
        key = (i, sigma)
        with self.lock:
            hit = self.departures.get(key)
        if hit is not None:
            return hit
        to, sig, psi, k, psi_to, k_to, src, dst = self.candidates(i, sigma)
        out = _Departures(psi, k, to, sig, psi_to, k_to, dst, np.hypot(*(dst - src).T), src, np.full(len(to), -1, np.int8))
        with self.lock:
            self.departures[key] = out
        return out


_cache: LRU[tuple[str, float], _Prepared] = LRU(max_entries=8)
_cache_lock = threading.Lock()


def prepared(geo: DiscGeometry) -> _Prepared:
    """The corner circles of ``geo``'s map and radius, built once per process (LRU of 8)."""
    key = geo.content_key
    with _cache_lock:
        hit = _cache.get(key)
    if hit is None:
        hit = _Prepared.build(geo)
        with _cache_lock:
            _cache.put(key, hit)
    return hit


# --------------------------------------------------------------------------- search


@dataclass
class DiscRoute:
    """What :func:`shortest_disc_path` found.

    ``optimum`` is the length of the shortest feasible path (segments and arcs);
    ``path`` a feasible polyline that goes around each arc outside it (None: no path);
    ``visits`` the arcs, ``(centre x, centre y, radius, start angle, signed sweep)``.
    """

    path: NDArray[np.float64] | None
    optimum: float = math.inf
    visits: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    proven: bool = True
    stopped: str | None = None
    expansions: int = 0
    tests: int = 0


def _point_tangents(
    p: NDArray[np.float64], centres: NDArray[np.float64], r: float, sign: int
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64]]:
    """Tangent points on every circle, seen from point ``p``, with each one's orientation.

    ``sign = +1``: arriving from ``p`` (σ with ``a = r·rot(e, +σγ)``); ``-1``: leaving toward ``p``
    (``a = r·rot(e, −σγ)``); ``e`` points from the centre to ``p``, ``cos γ = r/D``."""
    delta = p - centres
    dist = np.hypot(delta[:, 0], delta[:, 1])
    ok = dist >= r - DISC_TOL
    idx = np.nonzero(ok)[0]
    e = delta[idx] / np.maximum(dist[idx], 1e-300)[:, None]
    gam = np.arccos(np.clip(r / np.maximum(dist[idx], r), -1.0, 1.0))
    js, pts, sig = [], [], []
    for s in (1, -1):
        a = r * _rot(e, sign * s * gam)
        js.append(idx)
        pts.append(centres[idx] + a)
        sig.append(np.full(len(idx), s, dtype=np.int64))
    return np.concatenate(js), np.concatenate(pts), np.concatenate(sig)


def shortest_disc_path(
    geo: DiscGeometry,
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    ctx: SearchContext | None = None,
    *,
    arc_step: float = ARC_STEP,
    upper_bound: float = math.inf,
) -> DiscRoute:
    """The optimum of §1b from ``start`` to ``goal`` (both free) and its polyline (module docstring).

    ``upper_bound``: the length of some feasible path, if known; successors that cannot
    beat it are not tested for visibility (exact: the optimum is no longer than it)."""
    start = np.asarray(start, dtype=float).reshape(2)
    goal = np.asarray(goal, dtype=float).reshape(2)
    if np.abs(start - goal).max() <= 1e-7:
        return DiscRoute(np.array([start, goal]), float(np.hypot(*(goal - start))))
    if geo.segments_free(start[None], goal[None])[0]:
        d = float(np.hypot(*(goal - start)))
        return DiscRoute(np.array([start, goal]), d, tests=1)
    stop = ctx.stop_reason if ctx is not None else None
    return _search(geo, start, goal[None], stop, arc_step, upper_bound, aim=True)[0]


def shortest_disc_paths(
    geo: DiscGeometry,
    start: NDArray[np.float64],
    goals: NDArray[np.float64],
    stop: Callable[[], str | None] | None = None,
    *,
    arc_step: float = ARC_STEP,
) -> list[DiscRoute]:
    """:func:`shortest_disc_path` from ``start`` to each of ``goals`` (all free) by one search:
    a Dijkstra over the same states that settles every goal (the answers equal the A*'s; it
    pays when the goals are many and each A* would expand much of the map). Each route carries
    the shared search's expansions."""
    start = np.asarray(start, dtype=float).reshape(2)
    goals = np.asarray(goals, dtype=float).reshape(-1, 2)
    out: list[DiscRoute | None] = [None] * len(goals)
    near = np.abs(goals - start).max(axis=1) <= 1e-7
    seen = ~near
    if seen.any():
        seen[seen] = geo.segments_free(np.repeat(start[None], int(seen.sum()), axis=0), goals[seen])
    for t in np.flatnonzero(near | seen).tolist():  # the straight segment is the shortest path there is
        out[t] = DiscRoute(np.array([start, goals[t]]), float(np.hypot(*(goals[t] - start))), tests=int(not near[t]))
    rest = np.flatnonzero(~(near | seen))
    if len(rest):
        routes = _search(geo, start, goals[rest], stop, arc_step, math.inf, aim=False)
        for t, route in zip(rest.tolist(), routes, strict=True):
            out[t] = route
    return [route for route in out if route is not None]


def _search(
    geo: DiscGeometry,
    start: NDArray[np.float64],
    goals: NDArray[np.float64],
    stop: Callable[[], str | None] | None,
    arc_step: float,
    upper_bound: float,
    aim: bool,
) -> list[DiscRoute]:
    """The search over tangent states from ``start`` until every goal is settled (module docstring).

    ``aim``: A* toward the one goal (its distance is the heuristic); else Dijkstra, which
    settles the goals in order of distance. A goal is settled when a node of it is first popped."""
    prep = prepared(geo)
    tests0 = prep.tests
    r = geo.radius
    ubs = upper_bound * (1.0 + 1e-9) + 1e-9 if math.isfinite(upper_bound) else math.inf
    aim_at = goals[0]
    # each goal's tangents, by circle and orientation: visibility decided when first needed
    g_psi, g_k, g_pts = [], [], []
    goal_dep: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for t, goal in enumerate(goals):
        gj, gpts, gsig = _point_tangents(goal, prep.centres, r, -1)
        gpsi, gk = prep.place(gj, gpts)
        g_psi.append(gpsi)
        g_k.append(gk)
        g_pts.append(gpts)
        for m in np.nonzero(gk >= 0)[0].tolist():
            goal_dep.setdefault((int(gj[m]), int(gsig[m])), []).append((t, m))
    goal_ok: dict[tuple[int, int], bool] = {}

    def h(pt: NDArray[np.float64]) -> float:
        return float(np.hypot(*(aim_at - pt))) if aim else 0.0

    # a node: (circle, sigma, arrival psi, interval, point, g, parent, departure psi at the parent's circle);
    # circle -1 is the start, -2 a goal (then the interval field holds the goal's index)
    nodes: list[tuple[int, int, float, int, NDArray[np.float64], float, int, float]] = [(-1, 0, 0.0, -1, start, 0.0, -1, 0.0)]
    best: dict[tuple[int, int, float], float] = {}
    heap: list[tuple[float, int, int]] = []
    tie = itertools.count()
    heapq.heappush(heap, (h(start), next(tie), 0))

    def push(circle: int, sigma: int, psi: float, k: int, pt: NDArray[np.float64], g: float, parent: int, dep: float) -> None:
        key = (circle, sigma, round(psi, 10))
        if g >= best.get(key, math.inf) - 1e-12:
            return
        best[key] = g
        nodes.append((circle, sigma, psi, k, pt, g, parent, dep))
        heapq.heappush(heap, (g + h(pt), next(tie), len(nodes) - 1))

    # the start's tangents
    sj, spts, ssig = _point_tangents(start, prep.centres, r, 1)
    spsi, sk = prep.place(sj, spts)
    sel = np.nonzero(sk >= 0)[0]
    vis = prep.visible(np.repeat(start[None], len(sel), axis=0), spts[sel])
    for m in sel[vis].tolist():
        push(int(sj[m]), int(ssig[m]), float(spsi[m]), int(sk[m]), spts[m], float(np.hypot(*(spts[m] - start))), 0, 0.0)

    closed: set[tuple[int, int, float]] = set()
    settled = [-1] * len(goals)
    left = len(goals)
    expansions = 0
    stopped = None
    while heap:
        if stop is not None and expansions % 64 == 0:
            stopped = stop()
            if stopped is not None:
                break
        _, _, u = heapq.heappop(heap)
        circle, sigma, psi, k, _pt, g, _parent, _dep = nodes[u]
        if circle == -2:
            if settled[k] < 0:
                settled[k] = u
                left -= 1
                if left == 0:
                    break
            continue
        key = (circle, sigma, round(psi, 10))
        if key in closed or g > best.get(key, math.inf) + 1e-12:
            continue
        closed.add(key)
        expansions += 1
        for t, m in goal_dep.get((circle, sigma), []):  # leave for a goal
            gpsi_m = float(g_psi[t][m])
            if settled[t] >= 0 or int(g_k[t][m]) != k or sigma * (gpsi_m - psi) < -ANG_TOL:
                continue
            if (t, m) not in goal_ok:
                goal_ok[t, m] = bool(prep.visible(g_pts[t][m][None], goals[t][None])[0])
            if goal_ok[t, m]:
                gn = g + r * max(0.0, sigma * (gpsi_m - psi)) + float(np.hypot(*(goals[t] - g_pts[t][m])))
                nodes.append((-2, 0, 0.0, t, goals[t], gn, u, gpsi_m))
                heapq.heappush(heap, (gn, next(tie), len(nodes) - 1))
        dep = prep.leaving(circle, sigma)
        ok = np.nonzero((dep.k == k) & (sigma * (dep.psi - psi) >= -ANG_TOL))[0]
        gns = g + r * np.maximum(0.0, sigma * (dep.psi[ok] - psi)) + dep.length[ok]
        if math.isfinite(ubs):  # what cannot beat the bound path needs no test
            keep = gns + np.hypot(*(aim_at - dep.point_to[ok]).T) <= ubs
            ok, gns = ok[keep], gns[keep]
        unknown = ok[dep.vis[ok] < 0]
        if len(unknown):
            dep.vis[unknown] = prep.visible(dep.src[unknown], dep.point_to[unknown])
        good = dep.vis[ok] == 1
        for m, gn in zip(ok[good].tolist(), gns[good].tolist(), strict=True):
            push(int(dep.to[m]), int(dep.sigma[m]), float(dep.psi_to[m]), int(dep.k_to[m]), dep.point_to[m], gn, u, float(dep.psi[m]))
    tests = prep.tests - tests0
    routes = []
    for t, found in enumerate(settled):
        if found < 0:
            routes.append(DiscRoute(None, proven=stopped is None, stopped=stopped, expansions=expansions, tests=tests))
            continue
        chain = []
        v = found
        while v >= 0:
            chain.append(nodes[v])
            v = nodes[v][6]
        chain.reverse()
        # arcs: circle node i rolls from its arrival psi to the departure psi stored in node i + 1
        arcs = [(a[0], a[1], a[2], b[7]) for a, b in itertools.pairwise(chain[1:])]
        route = _route(prep, start, goals[t], arcs, arc_step)
        route.optimum = float(nodes[found][5])
        route.expansions, route.tests = expansions, tests
        routes.append(route)
    return routes


def _arc_points(c: NDArray[np.float64], r: float, t0: float, sweep: float, step: float) -> NDArray[np.float64]:
    """The circumscribed polygon of the arc from angle ``t0`` over ``sweep`` (signed): its
    tangent points' joins, without the two ends (which are the tangent points themselves)."""
    k = max(1, math.ceil(abs(sweep) / step - 1e-12))
    delta = sweep / k
    rad = r / math.cos(0.5 * delta)
    ang = t0 + delta * (np.arange(k) + 0.5)
    return np.column_stack([c[0] + rad * np.cos(ang), c[1] + rad * np.sin(ang)])


def _route(
    prep: _Prepared, start: NDArray[np.float64], goal: NDArray[np.float64], arcs: list[tuple[int, int, float, float]], step: float
) -> DiscRoute:
    """The polyline of a sequence of arcs ``(circle, sigma, psi in, psi out)``, its step halved
    until the disc re-check passes (at most 12 times), and the arcs themselves."""
    r = prep.geo.radius
    visits = []
    for i, sigma, pin, pout in arcs:
        sweep = sigma * max(0.0, sigma * (pout - pin))
        visits.append((float(prep.centres[i, 0]), float(prep.centres[i, 1]), r, float(prep.theta0[i] + pin), sweep))
    path = None
    for _ in range(13):
        pts = [start]
        for cx, cy, rr, t0, sweep in visits:
            c = np.array([cx, cy])
            pts.append(c + rr * np.array([math.cos(t0), math.sin(t0)]))
            if abs(sweep) > 1e-12:
                pts.extend(_arc_points(c, rr, t0, sweep, step))
                t1 = t0 + sweep
                pts.append(c + rr * np.array([math.cos(t1), math.sin(t1)]))
        pts.append(goal)
        arr = np.array(pts, dtype=float)
        keep = np.ones(len(arr), dtype=bool)
        keep[1:] = np.abs(np.diff(arr, axis=0)).max(axis=1) > 1e-12
        keep[-1] = True
        arr = arr[keep]
        if len(arr) >= 2 and np.abs(arr[-2] - arr[-1]).max() <= 1e-12:
            arr = np.delete(arr, -2, axis=0)
        path = arr
        if prep.geo.path_free(arr):
            break
        step *= 0.5
    return DiscRoute(path, visits=visits)


def solve(problem: Problem, params: object, ctx: SearchContext) -> SolverOutput:
    """``exact`` on a disc problem: the optimum's polyline, with the optimum and its arcs.

    The polyline is not itself a shortest path (it goes around the arcs), so it is not
    reported ``proven_optimal``; ``optimum`` is the proven length. No path means the
    search, which is complete, proved the goal unreachable."""
    geo = problem.geometry
    assert isinstance(geo, DiscGeometry)
    ub = math.inf
    if prepared(geo).n > UB_CIRCLES:
        from .grid import thetastar_solve

        sub = SearchContext(seed=ctx.rng, variant=None, termination=ctx.termination, started=ctx.started)
        bound = thetastar_solve(problem, params, sub)
        if bound.path is not None and geo.path_free(bound.path):
            ub = path_length(bound.path)
    res = shortest_disc_path(geo, np.array(problem.start), np.array(problem.goal), ctx, upper_bound=ub)
    ctx.count(res.tests)
    if res.path is None:
        ctx.end_iteration(None)
        if res.stopped is not None:
            return SolverOutput(None, stopped=res.stopped)
        return SolverOutput(None, message="start and goal lie in different free components of the round robot", unreachable=True)
    ctx.end_iteration(path_length(res.path))
    return SolverOutput(res.path, optimum=res.optimum, arcs=res.visits)
