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

__all__ = ["MODELS", "Curve", "VehicleResult", "dubins", "plan_vehicle", "reeds_shepp", "sample"]

MODELS = ("dubins", "reeds_shepp")
SLICE = 1000
"""Expansions between two looks at the deadline."""


@dataclass
class VehicleResult:
    """A planned path: ``poses`` ``(n, 3)`` and ``reverse`` ``(n,)`` (True where the motion
    into the pose is in reverse), or None for both when there is none; ``length`` is the
    polyline's length through the poses; ``stopped`` is None, ``"deadline_exceeded"`` or
    ``"node_limit"``; ``message`` says why there is no path."""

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
    return poses, rev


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
) -> VehicleResult:
    """A collision-free path that a vehicle of ``min_turning_radius`` (cells) can follow
    from ``start_pose`` ``[x, y, yaw]`` to ``goal_pose`` (``[x, y]`` or yaw None: any
    final heading; else within ``goal_yaw_tolerance`` radians of it).

    Raises :class:`~planners.errors.InvalidParameter`, ``StartOutOfBounds`` /
    ``GoalOutOfBounds`` (outside the map) and ``StartBlocked`` / ``GoalBlocked`` (the
    footprint there touches a blocked cell or leaves the map) before searching. Returns
    no path with ``stopped="deadline_exceeded"`` when ``deadline_s`` runs out first.
    """
    t0 = time.perf_counter()
    if model not in MODELS:
        raise InvalidParameter(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    arr = parse_grid(grid)
    radius = _number(min_turning_radius, "min_turning_radius", positive=True)
    tol = _number(goal_yaw_tolerance, "goal_yaw_tolerance", minimum=0.0)
    deadline = _number(deadline_s, "deadline_s", positive=True)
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
    fp = make_footprint(robot_radius, footprint)
    h, w = arr.shape
    for (x, y), err, name in (((sx, sy), StartOutOfBounds, "start"), ((gx, gy), GoalOutOfBounds, "goal")):
        if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
            raise err(f"{name} ({x}, {y}) is outside the {w} x {h} map")
    assert sth is not None
    cmap = collision_map(arr)
    search_fp = fp if fp.is_disc else fp.with_margin(POLY_MARGIN)
    if not footprint_pose_free(cmap, fp, (sx, sy, sth)):
        raise StartBlocked(f"the footprint at the start ({sx}, {sy}, {sth}) touches a blocked cell or leaves the map")
    goal_yaws = [gth] if gth is not None else [2 * math.pi * k / headings for k in range(int(headings))]
    if not any(footprint_pose_free(cmap, fp, (gx, gy, t)) for t in goal_yaws):
        raise GoalBlocked(f"the footprint at the goal ({gx}, {gy}) touches a blocked cell or leaves the map")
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
                nx, ny, nth, ng, nh, parent, nprim, nbin, nxt, closed, pos, cell_head,
                hf, hh, hn, counters, sol_types, sol_lens, sol_end, sol_cost, SLICE,
            )
        )
        if status != hy.RUNNING:
            break
        if time.perf_counter() - t0 >= deadline:
            return done(None, None, "deadline_exceeded", int(counters[hy.C_EXP]), f"no path found within {deadline} s")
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
        return done(None, None, None, exp, f"the path found failed the library's own check and was withheld: {why}")
    return done(poses, rev, None, exp, None, float(sol_cost[0]))


def footprint_of(robot_radius: float | None = None, footprint: Any = None) -> Footprint:
    """The validated footprint (for callers that check paths themselves)."""
    return make_footprint(robot_radius, footprint)
