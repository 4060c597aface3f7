"""Paths for robots that cannot turn on the spot (issue 26; DESIGN §1d).

>>> import numpy as np
>>> r = plan_vehicle(np.zeros((20, 30), bool), (3, 10, 0), (25, 10, 0), model="dubins", min_turning_radius=4, robot_radius=1)
>>> r.found, round(r.length, 6)
(True, 22.0)

:func:`plan_vehicle` runs Hybrid-A* (:mod:`.hybrid`) for a car-like robot of minimum
turning radius ``R`` (cells): ``model="dubins"`` drives forward only, ``"reeds_shepp"``
also in reverse. The footprint is a disc (``robot_radius``) or a polygon in the robot's
frame (``footprint``, x forward). The path is a dense sequence of poses (at most
:func:`~.curves.safe_step` apart), re-checked against §1d by :mod:`.check` before it is
returned. Curves on their own: :mod:`.curves`.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import GoalBlocked, GoalOutOfBounds, InvalidParameter, StartBlocked, StartOutOfBounds
from ..problem import parse_grid
from . import curves as cv
from . import hybrid as hy
from .check import check_path
from .curves import Curve, dubins, reeds_shepp, sample
from .footprint import POLY_MARGIN, CollisionMap, Footprint, footprint_pose_free, make_footprint

__all__ = ["MODELS", "Curve", "VehicleResult", "check_vehicle", "dubins", "footprint_of", "plan_vehicle", "reeds_shepp", "sample", "simple_polygon"]

MODELS = ("dubins", "reeds_shepp")
SLICE = 1000
"""Expansions between two looks at the deadline."""


@dataclass
class VehicleResult:
    """A planned path: ``poses`` ``(n, 3)`` and ``reverse`` ``(n,)`` (True where the motion
    into the pose is in reverse), or None for both when there is none; ``length`` is the
    polyline's length through the poses; ``stopped`` is None, ``"deadline_exceeded"`` or
    ``"node_limit"`` or ``"cancelled"``; ``message`` says why there is no path."""

    poses: NDArray[np.float64] | None
    reverse: NDArray[np.bool_] | None
    length: float
    stopped: str | None
    expansions: int
    elapsed_s: float
    message: str | None = None
    cost: float = math.inf
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        return self.poses is not None


_MAPS: OrderedDict[tuple[Any, ...], CollisionMap] = OrderedDict()


def collision_map(grid: NDArray[np.bool_]) -> CollisionMap:
    """The :class:`CollisionMap` of ``grid``, from a small cache keyed by the grid's bytes."""
    key = (grid.shape, hashlib.blake2b(np.ascontiguousarray(grid, dtype=np.uint8).tobytes(), digest_size=16).digest())
    hit = _MAPS.get(key)
    if hit is not None:
        _MAPS.move_to_end(key)
        return hit
    cm = CollisionMap.build(grid)
    _MAPS[key] = cm
    while len(_MAPS) > 4:
        _MAPS.popitem(last=False)
    return cm


def _number(v: Any, name: str, *, positive: bool = False, minimum: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(float(v)):
        raise InvalidParameter(f"{name} must be a finite number, got {v!r}")
    x = float(v)
    if positive and x <= 0:
        raise InvalidParameter(f"{name} must be > 0, got {v!r}")
    if minimum is not None and x < minimum:
        raise InvalidParameter(f"{name} must be >= {minimum}, got {v!r}")
    return x


def _pose(v: Any, name: str, yaw_optional: bool) -> tuple[float, float, float | None]:
    if not isinstance(v, (list, tuple, np.ndarray)) or len(v) not in ((2, 3) if yaw_optional else (3,)):
        want = "[x, y] or [x, y, yaw]" if yaw_optional else "[x, y, yaw]"
        raise InvalidParameter(f"{name} must be {want}")
    x = _number(v[0], name)
    y = _number(v[1], name)
    if len(v) == 2 or v[2] is None:
        return x, y, None
    return x, y, float(cv.wrap(_number(v[2], name)))


def _polyline_length(p: NDArray[np.float64]) -> float:
    return float(np.sum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))))


def _assemble(
    parts: list[NDArray[np.float64]],
    revs: list[NDArray[np.bool_]],
    types: NDArray[np.int64],
    lens: NDArray[np.float64],
    radius: float,
    step: float,
    at: tuple[float, float, float],
    goal_xy: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The lattice part (``parts``) followed by the closing curve sampled from pose ``at``."""
    n_curve = int(cv.sample_count(lens, radius, step))
    cp = np.empty((n_curve, 3))
    cr = np.zeros(n_curve, dtype=np.bool_)
    m_curve = int(cv.sample_kernel(at[0], at[1], at[2], types, lens, radius, step, cp, cr))
    if m_curve > 1:
        parts = [*parts, cp[1:m_curve]]
        revs = [*revs, cr[1:m_curve]]
    poses = np.vstack(parts)
    rev = np.concatenate(revs)
    if len(poses) == 1:
        poses = np.vstack([poses, poses])
        rev = np.concatenate([rev, rev])
    rev[0] = rev[1]
    poses[:, 2] = (poses[:, 2] + math.pi) % (2 * math.pi) - math.pi
    poses[-1, :2] = goal_xy
    return _thin_straights(poses, rev)


def _thin_straights(poses: NDArray[np.float64], rev: NDArray[np.bool_], max_step: float = 1.0) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Drop poses inside straight runs (same heading and direction on both sides) while the
    kept ones stay at most ``max_step`` apart (§1d allows one cell). Arcs keep the chord-safe
    step their curvature test needs; a warehouse path is mostly straights, so this cuts its
    poses (and the service's answer) several times over at no cost in length or safety."""
    n = len(poses)
    if n < 3:
        return poses, rev
    straight = (np.abs(np.diff(poses[:, 2])) <= 1e-12) & (rev[1:] == rev[:-1])  # segment i: pose i to i + 1
    interior = np.zeros(n, dtype=np.bool_)
    interior[1:-1] = straight[:-1] & straight[1:]
    if not interior.any():
        return poses, rev
    keep = np.ones(n, dtype=np.bool_)
    xy = poses[:, :2]
    last = 0
    for i in range(1, n - 1):
        if interior[i] and math.hypot(xy[i + 1, 0] - xy[last, 0], xy[i + 1, 1] - xy[last, 1]) <= max_step:
            keep[i] = False
        else:
            last = i
    return poses[keep], rev[keep]


@dataclass(frozen=True)
class _Validated:
    grid: NDArray[np.bool_]
    radius: float
    tol: float
    fp: Footprint
    cmap: CollisionMap
    start: tuple[float, float, float]
    goal: tuple[float, float, float | None]


def _validated(
    grid: Any, start_pose: Any, goal_pose: Any, model: str, min_turning_radius: float, robot_radius: float | None,
    footprint: Any, goal_yaw_tolerance: float, headings: int, reverse_penalty: float, change_penalty: float,
    non_straight_penalty: float, analytic_ratio: float, max_nodes: int,
) -> _Validated:
    """Every check before a search (the same for :func:`plan_vehicle` and :func:`check_vehicle`)."""
    if model not in MODELS:
        raise InvalidParameter(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    arr = parse_grid(grid)
    radius = _number(min_turning_radius, "min_turning_radius", positive=True)
    tol = _number(goal_yaw_tolerance, "goal_yaw_tolerance", minimum=0.0)
    for name, val in (("reverse_penalty", reverse_penalty), ("non_straight_penalty", non_straight_penalty)):
        _number(val, name, minimum=1.0)
    _number(change_penalty, "change_penalty", minimum=0.0)
    _number(analytic_ratio, "analytic_ratio", positive=True)
    if isinstance(headings, bool) or not isinstance(headings, (int, np.integer)) or not 8 <= int(headings) <= 720:
        raise InvalidParameter(f"headings must be an integer in [8, 720], got {headings!r}")
    if isinstance(max_nodes, bool) or not isinstance(max_nodes, (int, np.integer)) or int(max_nodes) < 1:
        raise InvalidParameter(f"max_nodes must be a positive integer, got {max_nodes!r}")
    sx, sy, sth = _pose(start_pose, "start_pose", False)
    gx, gy, gth = _pose(goal_pose, "goal_pose", True)
    fp = footprint_of(robot_radius, footprint)
    h, w = arr.shape
    for (x, y), err, name in (((sx, sy), StartOutOfBounds, "start"), ((gx, gy), GoalOutOfBounds, "goal")):
        if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
            raise err(f"{name} ({x}, {y}) is outside the {w} x {h} map")
    assert sth is not None
    cmap = collision_map(arr)
    if not footprint_pose_free(cmap, fp, (sx, sy, sth)):
        raise StartBlocked(f"the footprint at the start ({sx}, {sy}, {sth}) touches a blocked cell or leaves the map")
    goal_yaws = [gth] if gth is not None else [2 * math.pi * k / headings for k in range(int(headings))]
    if not any(footprint_pose_free(cmap, fp, (gx, gy, t)) for t in goal_yaws):
        raise GoalBlocked(f"the footprint at the goal ({gx}, {gy}) touches a blocked cell or leaves the map")
    return _Validated(arr, radius, tol, fp, cmap, (sx, sy, sth), (gx, gy, gth))


def check_vehicle(
    grid: Any,
    start_pose: Any,
    goal_pose: Any,
    *,
    model: str,
    min_turning_radius: float,
    robot_radius: float | None = None,
    footprint: Any = None,
    goal_yaw_tolerance: float = 0.0,
    headings: int = 72,
    reverse_penalty: float = 2.1,
    change_penalty: float = 0.2,
    non_straight_penalty: float = 1.25,
    analytic_ratio: float = 3.5,
    max_nodes: int = 2_000_000,
) -> None:
    """Raise what :func:`plan_vehicle` would raise for these arguments, without searching
    (a service refuses bad input before it stores a job)."""
    _validated(
        grid, start_pose, goal_pose, model, min_turning_radius, robot_radius, footprint, goal_yaw_tolerance,
        headings, reverse_penalty, change_penalty, non_straight_penalty, analytic_ratio, max_nodes,
    )


def plan_vehicle(
    grid: Any,
    start_pose: Any,
    goal_pose: Any,
    *,
    model: str,
    min_turning_radius: float,
    robot_radius: float | None = None,
    footprint: Any = None,
    goal_yaw_tolerance: float = 0.0,
    deadline_s: float = 5.0,
    headings: int = 72,
    reverse_penalty: float = 2.1,
    change_penalty: float = 0.2,
    non_straight_penalty: float = 1.25,
    analytic_ratio: float = 3.5,
    max_nodes: int = 2_000_000,
    cancel: Callable[[], bool] | None = None,
    cost_factors: NDArray[np.float64] | None = None,
) -> VehicleResult:
    """A collision-free path that a vehicle of ``min_turning_radius`` (cells) can follow
    from ``start_pose`` ``[x, y, yaw]`` to ``goal_pose`` (``[x, y]`` or yaw None: any
    final heading; else within ``goal_yaw_tolerance`` radians of it).

    Raises :class:`~planners.errors.InvalidParameter`, ``StartOutOfBounds`` /
    ``GoalOutOfBounds`` (outside the map) and ``StartBlocked`` / ``GoalBlocked`` (the
    footprint there touches a blocked cell or leaves the map) before searching. Returns
    no path with ``stopped="deadline_exceeded"`` when ``deadline_s`` runs out first, and
    with ``stopped="cancelled"`` when ``cancel()`` (asked between slices of expansions)
    says so. ``cost_factors`` (``[y, x]``, each ≥ 1: :meth:`planners.costs.CostLayer.factors`)
    weighs every move by the cell it ends in, as Smac does with its costmap; the search
    also runs without it, and the path cheaper under the factors is returned.
    """
    kw: dict[str, Any] = {
        "model": model, "min_turning_radius": min_turning_radius, "robot_radius": robot_radius, "footprint": footprint,
        "goal_yaw_tolerance": goal_yaw_tolerance, "headings": headings, "reverse_penalty": reverse_penalty,
        "change_penalty": change_penalty, "non_straight_penalty": non_straight_penalty, "analytic_ratio": analytic_ratio,
        "max_nodes": max_nodes, "cancel": cancel,
    }  # fmt: skip
    if cost_factors is None:
        return _search(grid, start_pose, goal_pose, deadline_s=deadline_s, **kw)
    # Weighing moves by cells steers the search, but its analytic expansions and coarse
    # primitives do not minimise the §1c integral: plan both ways, keep the cheaper path,
    # so a cost layer never makes the answer dearer than ignoring it.
    t0 = time.perf_counter()
    deadline = _number(deadline_s, "deadline_s", positive=True)
    weighed = _search(grid, start_pose, goal_pose, deadline_s=deadline, cost_factors=cost_factors, **kw)
    left = deadline - (time.perf_counter() - t0)
    if left <= 0 or weighed.stopped == "cancelled":
        return weighed
    plain = _search(grid, start_pose, goal_pose, deadline_s=left, **kw)
    found = [r for r in (weighed, plain) if r.poses is not None]
    if not found:
        return weighed if weighed.stopped is not None or plain.stopped is None else plain
    from ..costs import path_cost  # here: planners.costs uses this package's distance kernel

    factors = np.ascontiguousarray(cost_factors, dtype=np.float64)
    best = min(found, key=lambda r: path_cost(r.poses[:, :2], factors))  # type: ignore[index]
    best.elapsed_s = time.perf_counter() - t0
    best.expansions = weighed.expansions + plain.expansions
    return best


def _search(
    grid: Any,
    start_pose: Any,
    goal_pose: Any,
    *,
    model: str,
    min_turning_radius: float,
    robot_radius: float | None = None,
    footprint: Any = None,
    goal_yaw_tolerance: float = 0.0,
    deadline_s: float = 5.0,
    headings: int = 72,
    reverse_penalty: float = 2.1,
    change_penalty: float = 0.2,
    non_straight_penalty: float = 1.25,
    analytic_ratio: float = 3.5,
    max_nodes: int = 2_000_000,
    cancel: Callable[[], bool] | None = None,
    cost_factors: NDArray[np.float64] | None = None,
) -> VehicleResult:
    """One Hybrid-A* search (:func:`plan_vehicle` without the cost layer's second search)."""
    t0 = time.perf_counter()
    if cost_factors is not None:
        cost_factors = np.ascontiguousarray(cost_factors, dtype=np.float64)
        if cost_factors.shape != np.shape(grid) or not (cost_factors >= 1.0).all():
            raise InvalidParameter("cost_factors must be the grid's shape, every factor >= 1")
    factors = cost_factors if cost_factors is not None else np.ones((1, 1))
    v = _validated(
        grid, start_pose, goal_pose, model, min_turning_radius, robot_radius, footprint, goal_yaw_tolerance,
        headings, reverse_penalty, change_penalty, non_straight_penalty, analytic_ratio, max_nodes,
    )
    deadline = _number(deadline_s, "deadline_s", positive=True)
    arr, radius, tol, fp, cmap = v.grid, v.radius, v.tol, v.fp, v.cmap
    (sx, sy, sth), (gx, gy, gth) = v.start, v.goal
    h, w = arr.shape
    search_fp = fp if fp.is_disc else fp.with_margin(POLY_MARGIN)
    step = cv.safe_step(radius)
    code = cv.DUBINS if model == "dubins" else cv.REEDS_SHEPP

    def done(poses: NDArray[np.float64] | None, rev: NDArray[np.bool_] | None, stopped: str | None, exp: int, msg: str | None, cost: float = math.inf) -> VehicleResult:
        length = _polyline_length(poses) if poses is not None else math.inf
        return VehicleResult(poses, rev, length, stopped, exp, time.perf_counter() - t0, msg, cost)

    # the curve from the start itself first: on open maps it is the answer, without any search
    sol_types = np.zeros(5, dtype=np.int64)
    sol_lens = np.zeros(5)
    sol_end = np.zeros(3)
    direct = hy._analytic(
        cmap.blocked, cmap.dist, search_fp.radius, search_fp.polygon, search_fp.circumradius, search_fp.margin, search_fp.step,
        code, radius, step, sx, sy, sth, gx, gy, gth if gth is not None else 0.0, gth is not None, tol, sol_types, sol_lens, sol_end,
    )
    if direct >= 0.0:
        poses, rev = _assemble([np.array([[sx, sy, sth]])], [np.zeros(1, dtype=np.bool_)], sol_types, sol_lens, radius, step, (sx, sy, sth), (gx, gy))
        why = check_path(cmap, fp, poses, rev, model=model, radius=radius, start=(sx, sy, sth), goal=(gx, gy, gth), yaw_tolerance=tol)
        if why is None:
            return done(poses, rev, None, 0, None, float(hy._curve_cost(sol_types, sol_lens, radius, float(non_straight_penalty), float(reverse_penalty))))
    # the heuristic's 2-D distances, over cells where some point could hold the footprint
    # (a point p free for a disc of radius r lies in a cell whose centre is >= r + 1/2 - sqrt(1/2) from every blocked centre)
    reach = max(0.0, fp.inscribed - (math.sqrt(0.5) - 0.5))
    free = (cmap.dist >= reach - 1e-9) & (cmap.blocked == 0)
    gix = min(max(math.floor(gx + 0.5), 0), w - 1)
    giy = min(max(math.floor(gy + 0.5), 0), h - 1)
    six = min(max(math.floor(sx + 0.5), 0), w - 1)
    siy = min(max(math.floor(sy + 0.5), 0), h - 1)
    free[giy, gix] = True
    free[siy, six] = True
    fld, cut = hy.dijkstra_field(free, gix, giy, 1.25, six, siy)
    if not math.isfinite(fld[siy, six]) and not math.isfinite(cut):
        return done(None, None, None, 0, "the goal is not reachable from the start by the footprint's free cells")

    if time.perf_counter() - t0 >= deadline:
        return done(None, None, "deadline_exceeded", 0, f"no path found within {deadline} s")
    off, pn, plen, psteer, pdir, _ = hy.primitives(model, radius, int(headings), step)
    cap = int(max_nodes)
    nx = np.empty(cap)
    ny = np.empty(cap)
    nth = np.empty(cap)
    ng = np.empty(cap)
    nh = np.empty(cap)
    parent = np.empty(cap, dtype=np.int64)
    nprim = np.empty(cap, dtype=np.int64)
    nbin = np.empty(cap, dtype=np.int64)
    nxt = np.empty(cap, dtype=np.int64)
    closed = np.empty(cap, dtype=np.uint8)
    pos = np.empty(cap, dtype=np.int64)
    hf = np.empty(cap)
    hh = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    cell_head = np.full(h * w, -1, dtype=np.int64)
    counters = np.zeros(8, dtype=np.int64)
    sol_cost = np.zeros(1)
    # the start node
    b0 = int(hy._bin(sth, int(headings)))
    nx[0], ny[0], nth[0], ng[0], nprim[0], parent[0], nbin[0], closed[0], pos[0] = sx, sy, sth, 0.0, -1, -1, b0, 0, -1
    h0 = float(hy._heuristic(fld, w, h, cut, code, radius, sx, sy, sth, gx, gy, gth if gth is not None else 0.0, gth is not None and tol <= 1e-9))
    nh[0] = h0
    nxt[0] = -1
    cell_head[siy * w + six] = 0
    counters[hy.C_NODES] = 1
    counters[hy.C_HEAP] = hy.heap_push(hf, hh, hn, pos, 0, 0, h0, h0)
    counters[hy.C_SINCE] = 1 << 30  # try the curve from the start first
    poly = search_fp.polygon
    status = hy.RUNNING
    while True:
        status = int(
            hy.hybrid_kernel(
                cmap.blocked, cmap.dist, fld, cut, search_fp.radius, poly, search_fp.circumradius, search_fp.margin, search_fp.step,
                code, radius, int(headings), step,
                off, pn, plen, psteer, pdir,
                gx, gy, gth if gth is not None else 0.0, gth is not None, tol, gth is not None and tol <= 1e-9,
                float(reverse_penalty), float(change_penalty), float(non_straight_penalty), float(analytic_ratio),
                factors, cost_factors is not None,
                nx, ny, nth, ng, nh, parent, nprim, nbin, nxt, closed, pos, cell_head,
                hf, hh, hn, counters, sol_types, sol_lens, sol_end, sol_cost, SLICE,
            )
        )
        if status != hy.RUNNING:
            break
        if time.perf_counter() - t0 >= deadline:
            return done(None, None, "deadline_exceeded", int(counters[hy.C_EXP]), f"no path found within {deadline} s")
        if cancel is not None and cancel():
            return done(None, None, "cancelled", int(counters[hy.C_EXP]), "planning was cancelled")
    exp = int(counters[hy.C_EXP])
    if status == hy.EXHAUSTED:
        return done(None, None, None, exp, f"no path: every reachable (cell, heading) was expanded ({model})")
    if status == hy.FULL:
        return done(None, None, "node_limit", exp, f"no path within {cap} search nodes")
    # rebuild: the primitives from the start to the solution node, then the closing curve
    chain = []
    u = int(counters[hy.C_SOL])
    while u >= 0:
        chain.append(u)
        u = int(parent[u])
    chain.reverse()
    parts = [np.array([[sx, sy, sth]])]
    revs = [np.array([bool(pdir[nprim[chain[1]]] < 0) if len(chain) > 1 else False])]
    for a, b in itertools.pairwise(chain):
        m = int(nprim[b])
        c, s = math.cos(nth[a]), math.sin(nth[a])
        o = off[m, : pn[m]]
        seg = np.column_stack((nx[a] + c * o[:, 0] - s * o[:, 1], ny[a] + s * o[:, 0] + c * o[:, 1], nth[a] + o[:, 2]))
        parts.append(seg)
        revs.append(np.full(len(seg), bool(pdir[m] < 0)))
    last = chain[-1]
    poses, rev = _assemble(parts, revs, sol_types, sol_lens, radius, step, (float(nx[last]), float(ny[last]), float(nth[last])), (gx, gy))
    why = check_path(cmap, fp, poses, rev, model=model, radius=radius, start=(sx, sy, sth), goal=(gx, gy, gth), yaw_tolerance=tol)
    if why is not None:
        out = done(None, None, None, exp, f"the path found failed the library's own check and was withheld: {why}")
        out.details["withheld"] = why
        return out
    return done(poses, rev, None, exp, None, float(sol_cost[0]))


def _segments_cross(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], d: NDArray[np.float64]) -> bool:
    """Whether the closed segments ab and cd share a point (collinear overlaps included)."""

    def orient(p: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64]) -> float:
        v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])
        return 0.0 if abs(v) <= 1e-12 else float(v)

    def on(p: NDArray[np.float64], q: NDArray[np.float64], r: NDArray[np.float64]) -> bool:
        return bool(min(p[0], q[0]) - 1e-12 <= r[0] <= max(p[0], q[0]) + 1e-12 and min(p[1], q[1]) - 1e-12 <= r[1] <= max(p[1], q[1]) + 1e-12)

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return True
    return (o1 == 0 and on(a, b, c)) or (o2 == 0 and on(a, b, d)) or (o3 == 0 and on(c, d, a)) or (o4 == 0 and on(c, d, b))


def simple_polygon(poly: Any) -> str | None:
    """None if ``poly`` (``(n, 2)`` vertices, in order) is a simple polygon, else what is wrong:
    a repeated vertex, or two edges that are not neighbours touching or crossing. The
    footprint tests assume one outline around one area; a bow tie has two."""
    p = np.asarray(poly, dtype=float)
    n = len(p)
    for i in range(n):
        if np.hypot(*(p[i] - p[(i + 1) % n])) <= 1e-12:
            return f"vertices {i} and {(i + 1) % n} coincide"
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share their common vertex only (checked below for folds)
            if _segments_cross(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n]):
                return f"edges {i} and {j} cross or touch"
    for i in range(n):  # a neighbour folding back onto its edge
        a, b, c = p[i - 1], p[i], p[(i + 1) % n]
        u, v = b - a, c - b
        if abs(u[0] * v[1] - u[1] * v[0]) <= 1e-12 and float(u @ v) < 0:
            return f"the outline folds back at vertex {i}"
    return None


def footprint_of(robot_radius: float | None = None, footprint: Any = None) -> Footprint:
    """The validated footprint: a disc of ``robot_radius`` > 0, or a simple polygon of at least
    three vertices with an area (``InvalidParameter`` otherwise, ``details.parameter`` naming it)."""
    fp = make_footprint(robot_radius, footprint)
    if not fp.is_disc:
        why = simple_polygon(fp.polygon)
        if why is not None:
            raise InvalidParameter(f"footprint must be a simple polygon: {why}", details={"parameter": "footprint"})
    return fp
