"""Plain-Python references for cost layers and clearances (DESIGN §1c), written apart from
:mod:`planners.costs`: clamping for point-square distances, segment-against-edge tests for
segment-square distances, brute force over every blocked cell, and a textbook Dijkstra."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np


def point_square(px: float, py: float, cx: int, cy: int) -> float:
    """Distance from a point to the closed unit square around (cx, cy): clamp, then measure."""
    qx = min(max(px, cx - 0.5), cx + 0.5)
    qy = min(max(py, cy - 0.5), cy + 0.5)
    return math.hypot(px - qx, py - qy)


def _point_segment(px: float, py: float, a: tuple[float, float], b: tuple[float, float]) -> float:
    vx, vy = b[0] - a[0], b[1] - a[1]
    ll = vx * vx + vy * vy
    t = 0.0 if ll == 0 else min(1.0, max(0.0, ((px - a[0]) * vx + (py - a[1]) * vy) / ll))
    return math.hypot(a[0] + t * vx - px, a[1] + t * vy - py)


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segments_meet(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float], d: tuple[float, float]) -> bool:
    d1, d2, d3, d4 = _cross(c, d, a), _cross(c, d, b), _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return min(_point_segment(*a, c, d), _point_segment(*b, c, d), _point_segment(*c, a, b), _point_segment(*d, a, b)) == 0


def segment_square(a: tuple[float, float], b: tuple[float, float], cx: int, cy: int) -> float:
    """0 if the segment has a point in the square, else the least distance between the
    segment and the square's four edges (segment against segment)."""
    if point_square(*a, cx, cy) == 0 or point_square(*b, cx, cy) == 0:
        return 0.0
    corners = [(cx - 0.5, cy - 0.5), (cx + 0.5, cy - 0.5), (cx + 0.5, cy + 0.5), (cx - 0.5, cy + 0.5)]
    best = math.inf
    for k in range(4):
        c, d = corners[k], corners[(k + 1) % 4]
        if _segments_meet(a, b, c, d):
            return 0.0
        best = min(best, _point_segment(*a, c, d), _point_segment(*b, c, d), _point_segment(*c, a, b), _point_segment(*d, a, b))
    return best


def dijkstra_8(grid: np.ndarray, factors: np.ndarray, s: tuple[int, int], t: tuple[int, int]) -> float:
    """Plain Dijkstra on cell centres, 8-connected with no corner cutting, each move
    costing its length times the mean factor of its two end cells."""
    return _settle(grid, factors, s, t).get(t, math.inf)


def dijkstra_8_all(grid: np.ndarray, factors: np.ndarray, s: tuple[int, int]) -> dict[tuple[int, int], float]:
    """:func:`dijkstra_8` to every reachable cell ``(x, y)``."""
    return _settle(grid, factors, s, None)


def _settle(grid: np.ndarray, factors: np.ndarray, s: tuple[int, int], t: tuple[int, int] | None) -> dict[tuple[int, int], float]:
    h, w = grid.shape
    best = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if (x, y) == t:
            return best
        if d > best[(x, y)]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nx, ny = x + dx, y + dy
                if (dx, dy) == (0, 0) or not (0 <= nx < w and 0 <= ny < h) or grid[ny, nx]:
                    continue
                if dx and dy and (grid[y, nx] or grid[ny, x]):
                    continue
                nd = d + math.hypot(dx, dy) * 0.5 * (factors[y, x] + factors[ny, nx])
                if nd < best.get((nx, ny), math.inf):
                    best[(nx, ny)] = nd
                    heapq.heappush(heap, (nd, (nx, ny)))
    return best if t is None else {}


def inflation_costs(grid: np.ndarray, robot_radius: float, inflation_radius: float, scaling: float, resolution: float) -> np.ndarray:
    """Nav2's formula cell by cell, on distances to every blocked square (radii in metres)."""
    blocked = [(int(x), int(y)) for y, x in np.argwhere(grid)]
    out = np.zeros(grid.shape)
    for (y, x), b in np.ndenumerate(grid):
        d = min((point_square(x, y, bx, by) for bx, by in blocked), default=math.inf) * resolution
        if b:
            out[y, x] = 254
        elif d <= robot_radius:
            out[y, x] = 253
        elif d <= inflation_radius:
            out[y, x] = 252 * math.exp(-scaling * (d - robot_radius))
    return out


def path_clearance(grid: np.ndarray, path: np.ndarray) -> float:
    """Smallest distance from the polyline to a blocked square, by brute force."""
    blocked = [(int(x), int(y)) for y, x in np.argwhere(grid)]
    segs = [(path[0], path[0])] if len(path) == 1 else list(itertools.pairwise(path))
    return min((segment_square(tuple(a), tuple(b), x, y) for a, b in segs for x, y in blocked), default=math.inf)
