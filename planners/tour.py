"""The order of a tour through waypoints, over a distance matrix (OSRM's ``trip``, Nav2's via points).

A tour starts at node 0 (the robot), visits every waypoint once and ends at a given node, back
at the start (a round trip), or wherever its last waypoint is (open). Orders are computed on the
exact distance matrix of :mod:`planners.matrix`, so "shortest" means shortest in the map:

* :func:`held_karp`, dynamic programming over subsets: the optimum, for up to
  :data:`EXACT_MAX` waypoints (2^12 x 12^2 steps, compiled).
* beyond that, :func:`farthest_insertion` (OSRM's ``trip`` heuristic) and VROOM's solver
  (``pyvroom``, exploration level 5, half the deadline); the shorter is improved for the rest of
  the deadline by 2-opt and Or-opt moves with double-bridge kicks (:func:`polish`), so the answer
  is never longer than farthest insertion's. Why VROOM and not OR-Tools: ``docs/algorithms.md``, "Tours".
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from .anyangle.exact import shortest_path
from .disc.geometry import DiscGeometry
from .disc.many import disc_leg
from .errors import InvalidParameter
from .geometry import Geometry, path_length
from .matrix import component_of, distance_matrix

__all__ = ["EXACT_MAX", "Leg", "Tour", "TourOrder", "farthest_insertion", "held_karp", "order_tour", "plan_tour", "polish",
           "tour_length"]

EXACT_MAX = 12
"""Waypoints up to which the order is the proven optimum (Held-Karp)."""
ORDER_SHARE_S = 1.0
"""Seconds (at most half the deadline left) an order of more than 12 waypoints may search."""


@dataclass
class TourOrder:
    """Waypoint visiting order (indices into the waypoints, 0-based), its length and how it was found."""

    order: list[int]
    length: float
    method: str
    """``fixed``, ``held_karp`` (proven optimal), ``farthest_insertion`` or ``vroom``."""
    proven_optimal: bool


def tour_length(d: NDArray[np.float64], nodes: list[int]) -> float:
    """Length of the node sequence ``nodes`` over the matrix ``d``."""
    return float(sum(d[a, b] for a, b in itertools.pairwise(nodes)))


def _nodes(order: list[int], end: int | None) -> list[int]:
    """Matrix nodes of a tour: 0 (start), waypoint ``k`` is node ``k + 1``, then the end node if any."""
    return [0, *[k + 1 for k in order], *([] if end is None else [end])]


def order_tour(d: NDArray[np.float64], n_waypoints: int, end: int | None, *, optimize: bool, deadline_s: float = 1.0) -> TourOrder:
    """The waypoint order over the finite matrix ``d`` (start = node 0, waypoints 1..n, ``end`` a node or None).

    ``end`` is 0 for a round trip, the extra node ``n + 1`` for a given end, None for an open tour.
    """
    n = n_waypoints
    if not optimize or n <= 1:
        order = list(range(n))
        return TourOrder(order, tour_length(d, _nodes(order, end)), "fixed" if not optimize else "held_karp", optimize)
    if n <= EXACT_MAX:
        order = held_karp(d, n, end)
        return TourOrder(order, tour_length(d, _nodes(order, end)), "held_karp", True)
    t0 = time.perf_counter()
    fi = farthest_insertion(d, n, end)
    best = TourOrder(fi, tour_length(d, _nodes(fi, end)), "farthest_insertion", False)
    left = deadline_s - (time.perf_counter() - t0)
    found = _vroom(d, n, end, 0.5 * left) if left > 0.05 else None
    if found is not None:
        length = tour_length(d, _nodes(found, end))
        if length < best.length - 1e-9:
            best = TourOrder(found, length, "vroom", False)
    left = deadline_s - (time.perf_counter() - t0)
    polished = polish(d, best.order, end, seconds=max(0.0, left))
    length = tour_length(d, _nodes(polished, end))
    if length < best.length - 1e-9:
        best = TourOrder(polished, length, f"{best.method}+local_search", False)
    return best


# ------------------------------------------------------------------ a whole tour: order and legs


@dataclass
class Leg:
    """One leg: its two points (``start``, ``waypoints[i]``, ``end``), its exact path and length (cells)."""

    from_point: str
    to_point: str
    path: NDArray[np.float64]
    length: float


@dataclass
class Tour:
    """A tour through waypoints (Nav2's ``ComputePathThroughPoses`` with ``allow_partial_planning``).

    ``order`` lists every waypoint (the unreachable last); ``legs`` stop before the first leg with
    no path, which ``failed_leg`` names (``{"from", "to", "reason"}``) and ``last_reached_index``
    counts up to (its position in ``order``, -1 for none).
    """

    order: list[int]
    legs: list[Leg]
    length: float
    complete: bool
    last_reached_index: int
    failed_leg: dict[str, str] | None
    method: str
    proven_optimal: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe: what the service stores and the command line prints (legs' paths as lists)."""
        legs = [{"from": leg.from_point, "to": leg.to_point, "path": leg.path.tolist(), "length": leg.length} for leg in self.legs]
        return {"order": self.order, "legs": legs, "length": self.length, "complete": self.complete,
                "last_reached_index": self.last_reached_index, "failed_leg": self.failed_leg, "method": self.method,
                "proven_optimal": self.proven_optimal}  # fmt: skip


def plan_tour(
    geo: Geometry | DiscGeometry,
    start: Sequence[float],
    waypoints: Sequence[Sequence[float]],
    *,
    end: Sequence[float] | None = None,
    roundtrip: bool = False,
    optimize: bool = False,
    deadline_s: float = 10.0,
) -> Tour:
    """A tour from ``start`` through every waypoint to ``end``, back to the start, or to the last waypoint.

    With ``optimize`` the order is the shortest over the exact distance matrix of every point
    (:mod:`planners.matrix`), proven up to :data:`EXACT_MAX` waypoints; waypoints the start cannot
    reach come last. Each leg is the exact shortest path of its points, re-checked by the geometry.
    """
    if end is not None and roundtrip:
        raise InvalidParameter("give end or roundtrip, not both")
    t0 = time.perf_counter()
    n = len(waypoints)
    points = [list(map(float, start)), *[list(map(float, w)) for w in waypoints], *([list(map(float, end))] if end is not None else [])]
    last = 0 if roundtrip else (n + 1 if end is not None else None)
    comp = [component_of(geo, p) for p in points]
    if not optimize or n <= 1:
        return _legs(geo, points, n, list(range(n)), last, comp, "fixed" if not optimize else "held_karp", optimize)
    deadline = t0 + deadline_s
    matrix = distance_matrix(geo, points, stop=lambda: "deadline_exceeded" if time.perf_counter() > deadline else None)
    reach = [k for k in range(1, n + 1) if comp[k] and comp[k] == comp[0]]
    unreached = [k for k in range(1, n + 1) if k not in reach]
    end_ok = last is None or last == 0 or bool(comp[last] and comp[last] == comp[0])
    keep = [0, *reach, *([last] if last is not None and last > 0 and end_ok else [])]
    sub = matrix.lengths[np.ix_(keep, keep)]
    if matrix.stopped is not None or not np.isfinite(sub).all():  # the matrix ran out of time
        return _legs(geo, points, n, list(range(n)), last, comp, "fixed", False, stopped=True)
    sub_end = None if last is None else (0 if last == 0 else (len(keep) - 1 if end_ok else None))
    left = deadline - time.perf_counter()
    found = order_tour(sub, len(reach), sub_end, optimize=True, deadline_s=min(ORDER_SHARE_S, max(0.0, left / 2)))
    order = [reach[k] - 1 for k in found.order] + [k - 1 for k in unreached]
    return _legs(geo, points, n, order, last, comp, found.method, found.proven_optimal and not unreached)


def _label(node: int, n: int) -> str:
    return "start" if node == 0 else f"waypoints[{node - 1}]" if node <= n else "end"


def _leg(geo: Geometry | DiscGeometry, a: list[float], b: list[float]) -> NDArray[np.float64] | None:
    """The shortest path of one leg: exact for the square model, the disc's polyline for a round robot."""
    if isinstance(geo, DiscGeometry):
        return disc_leg(geo, a, b)
    return shortest_path(geo, np.array(a), np.array(b)).path


def _legs(geo: Geometry | DiscGeometry, points: list[list[float]], n: int, order: list[int], last: int | None, comp: list[int], method: str,
          proven: bool, stopped: bool = False) -> Tour:
    """Each leg's exact path in ``order`` (waypoint indices), stopping at the first leg with no path."""
    seq = [0, *[k + 1 for k in order], *([last] if last is not None else [])]
    legs: list[Leg] = []
    failed = None
    for a, b in itertools.pairwise(seq):
        if stopped:
            reason: str | None = "stopped"
        elif not comp[a]:
            reason = "source_blocked"
        elif not comp[b]:
            reason = "target_blocked"
        else:
            reason = None if comp[a] == comp[b] else "not_connected"
        path = None if reason else _leg(geo, points[a], points[b])
        if path is None or not geo.path_free(path):
            failed = {"from": _label(a, n), "to": _label(b, n), "reason": reason or "not_connected"}
            break
        path[0], path[-1] = points[a], points[b]
        legs.append(Leg(_label(a, n), _label(b, n), path, path_length(path)))
    reached = sum(1 for leg in legs if leg.to_point.startswith("waypoints"))
    return Tour(order, legs, float(sum(leg.length for leg in legs)), failed is None, reached - 1, failed, method,
                bool(proven and failed is None))


# ------------------------------------------------------------------ exact: Held-Karp


def held_karp(d: NDArray[np.float64], n: int, end: int | None) -> list[int]:
    """The optimal order of waypoints 1..n from node 0 to ``end`` (0: back to the start; None: open)."""
    close = np.zeros(n + 1)
    if end is not None:
        close = np.array([d[i, end] for i in range(n + 1)])
    order = _held_karp(np.ascontiguousarray(d[: n + 1, : n + 1]), n, close)
    return [int(v) - 1 for v in order]


@numba.njit(cache=True)
def _held_karp(d, n, close):  # pragma: no cover - compiled
    full = (1 << n) - 1
    cost = np.full((1 << n, n), np.inf)
    back = np.full((1 << n, n), -1, dtype=np.int64)
    for j in range(n):
        cost[1 << j, j] = d[0, j + 1]
    for mask in range(1, full + 1):
        for j in range(n):
            c = cost[mask, j]
            if not (mask >> j) & 1 or c == np.inf:
                continue
            for k in range(n):
                if (mask >> k) & 1:
                    continue
                nm = mask | (1 << k)
                nc = c + d[j + 1, k + 1]
                if nc < cost[nm, k]:
                    cost[nm, k] = nc
                    back[nm, k] = j
    best, last = np.inf, -1
    for j in range(n):
        c = cost[full, j] + close[j + 1]
        if c < best:
            best, last = c, j
    out = np.empty(n, dtype=np.int64)
    mask = full
    for i in range(n - 1, -1, -1):
        out[i] = last + 1
        prev = back[mask, last]
        mask ^= 1 << last
        last = prev
    return out


# ------------------------------------------------------------------ heuristics


def farthest_insertion(d: NDArray[np.float64], n: int, end: int | None) -> list[int]:
    """OSRM ``trip``'s construction: repeatedly insert the waypoint farthest from the tour where it costs least."""
    tail = 0 if end is None else end
    route = [0, tail] if end is not None else [0]
    left = set(range(1, n + 1))
    nearest = np.array([d[0, j] if end is None else min(d[0, j], d[tail, j]) for j in range(d.shape[0])])
    while left:
        far = max(left, key=lambda j: nearest[j])
        best_cost, best_at = math.inf, len(route)
        for pos in range(1, len(route) + 1):
            a = route[pos - 1]
            if pos < len(route):
                b = route[pos]
                cost = d[a, far] + d[far, b] - d[a, b]
            else:
                if end is not None:
                    continue
                cost = d[a, far]  # open tour: append at the end
            if cost < best_cost:
                best_cost, best_at = cost, pos
        route.insert(best_at, far)
        left.discard(far)
        nearest = np.minimum(nearest, d[far])
    inner = route[1:-1] if end is not None else route[1:]
    return [v - 1 for v in inner]


def _vroom(d: NDArray[np.float64], n: int, end: int | None, seconds: float) -> list[int] | None:
    """VROOM (``pyvroom``) on the matrix, exploration level 5, stopped after ``seconds``; None if it answers nothing."""
    import datetime as dt

    import vroom

    size = n + 1 if end is None or end == 0 else n + 2
    scale = 1e6 / max(1.0, float(d[:size, :size].max()))  # integer durations, 1e-6 of the longest leg apart
    durations = np.rint(d[:size, :size] * scale).astype(np.uint32)
    problem = vroom.Input()
    problem.set_durations_matrix(profile="car", matrix_input=durations)
    vehicle = {"start": 0} if end is None else {"start": 0, "end": end}
    problem.add_vehicle(vroom.Vehicle(1, **vehicle))
    problem.add_job([vroom.Job(k, location=k) for k in range(1, n + 1)])
    solution = problem.solve(exploration_level=5, nb_threads=2, timeout=dt.timedelta(seconds=seconds))
    steps = solution.routes
    order = [int(j) - 1 for j in steps[steps["type"] == "job"]["id"].tolist()]
    return order if sorted(order) == list(range(n)) else None


def polish(d: NDArray[np.float64], order: list[int], end: int | None, seconds: float = 0.0, seed: int = 0) -> list[int]:
    """2-opt and Or-opt moves until none shortens the tour, then, for ``seconds``, iterated local
    search (a random double-bridge kick, the moves again, kept when shorter): never longer than ``order``."""
    nodes = np.array(_nodes(order, end), dtype=np.int64)
    dd = np.ascontiguousarray(d)
    if end is None:  # an open tour: a free end, as a node at distance 0 from every node
        size = d.shape[0]
        dd = np.zeros((size + 1, size + 1))
        dd[:size, :size] = d
        nodes = np.append(nodes, size)
    _local_search(dd, nodes)
    if seconds > 0 and len(nodes) >= 8:
        rng = np.random.default_rng(seed)
        stop = time.perf_counter() + seconds
        while time.perf_counter() < stop:
            _kicks(dd, nodes, 20, rng.integers(0, 2**31, size=(20, 3)))
    if end is None:
        nodes = nodes[:-1]
    inner = nodes[1:] if end is None else nodes[1:-1]
    return [int(v) - 1 for v in inner]


@numba.njit(cache=True)
def _cost(d, t):  # pragma: no cover - compiled
    c = 0.0
    for i in range(t.shape[0] - 1):
        c += d[t[i], t[i + 1]]
    return c


@numba.njit(cache=True)
def _kicks(d, t, rounds, draws):  # pragma: no cover - compiled
    """``rounds`` double-bridge kicks of the inner nodes of ``t``, each followed by the local search; kept when shorter."""
    n = t.shape[0]
    best = _cost(d, t)
    for r in range(rounds):
        inner = n - 2
        a = 1 + draws[r, 0] % (inner - 2)
        b = a + 1 + draws[r, 1] % max(1, (n - 2 - a))
        c = b + 1 + draws[r, 2] % max(1, (n - 1 - b)) if b + 1 < n - 1 else n - 1
        if not (1 <= a < b < c <= n - 1):
            continue
        trial = np.concatenate((t[:a], t[b:c], t[a:b], t[c:]))
        _local_search(d, trial)
        cost = _cost(d, trial)
        if cost < best - 1e-9:
            best = cost
            t[:] = trial


@numba.njit(cache=True)
def _local_search(d, t):  # pragma: no cover - compiled
    """In place on the node sequence ``t`` (first and last fixed): 2-opt reversals and moves of 1-3 nodes."""
    n = t.shape[0]
    improved = True
    while improved:
        improved = False
        for i in range(n - 3):
            for j in range(i + 2, n - 1):
                delta = d[t[i], t[j]] + d[t[i + 1], t[j + 1]] - d[t[i], t[i + 1]] - d[t[j], t[j + 1]]
                if delta < -1e-9:
                    t[i + 1:j + 1] = t[i + 1:j + 1][::-1].copy()
                    improved = True
        for length in range(1, 4):
            for i in range(1, n - length):
                a, b = t[i - 1], t[i + length]
                first, last = t[i], t[i + length - 1]
                gain = d[a, first] + d[last, b] - d[a, b]
                for j in range(n - 1):
                    if i - 1 <= j <= i + length - 1:
                        continue
                    p, q = t[j], t[j + 1]
                    for rev in range(2):
                        x, y = (first, last) if rev == 0 else (last, first)
                        delta = d[p, x] + d[y, q] - d[p, q] - gain
                        if delta < -1e-9:
                            seg = t[i:i + length].copy()
                            if rev == 1:
                                seg = seg[::-1].copy()
                            rest = np.concatenate((t[:i], t[i + length:]))
                            at = j + 1 if j < i else j + 1 - length
                            t[:] = np.concatenate((rest[:at], seg, rest[at:]))
                            improved = True
                            break
                    if improved:
                        break
                if improved:
                    break
            if improved:
                break
