"""The nearest point a round robot may stand at (DESIGN §1b): a start or goal tolerance for a disc.

The disc's free space ``F`` is the set of points at distance ``>= r`` from every blocked square,
inside the bounds shrunk by ``r``. Its boundary is made of pieces: each blocked square's four
edges pushed out by ``r`` (segments), its four corners' circles of radius ``r`` (arcs), and the
four shrunk bounds (lines). The point of ``F`` nearest to a blocked ``q`` lies on that boundary,
and it is either the foot of ``q`` on one piece (for a circle, the point toward ``q``) or a corner
of ``F`` where two pieces cross. So the candidates are those feet and those crossings, and the
answer is the nearest candidate that the disc's own feasibility test accepts: exact, no sampling.

Crossings are only sought among the pieces no farther from ``q`` than the best foot found (a
corner at distance ``d`` lies on two pieces within ``d``), which keeps the pairs few.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import DiscGeometry

__all__ = ["DiscNearest", "nearest_free_disc"]

_Seg = tuple[float, float, float, float]  # x0, y0, x1, y1 (the shrunk bounds: across the whole map)
_Circle = tuple[float, float]  # centre (radius: the robot's)


@dataclass(frozen=True)
class DiscNearest:
    point: tuple[float, float]
    distance: float


def nearest_free_disc(geo: DiscGeometry, point: tuple[float, float], *, max_distance: float = math.inf) -> DiscNearest | None:
    """The free point nearest to ``point`` for the disc of ``geo``, or None when none lies within ``max_distance``."""
    qx, qy = float(point[0]), float(point[1])
    q = np.array([[qx, qy]])
    if geo.in_bounds(q)[0] and geo.points_free(q)[0]:
        return DiscNearest((qx, qy), 0.0)
    r = geo.radius
    h, w = geo.grid.shape
    reach = min(max_distance, float(max(w, h)) * 2.0) + r + 1.0
    x0, x1 = max(0, math.floor(qx - reach)), min(w - 1, math.ceil(qx + reach))
    y0, y1 = max(0, math.floor(qy - reach)), min(h - 1, math.ceil(qy + reach))
    ys, xs = np.nonzero(geo.grid[y0 : y1 + 1, x0 : x1 + 1])
    segs: list[_Seg] = []
    circles: list[_Circle] = []
    for cx, cy in zip((xs + x0).tolist(), (ys + y0).tolist(), strict=True):
        lo_x, hi_x, lo_y, hi_y = cx - 0.5, cx + 0.5, cy - 0.5, cy + 0.5
        segs += [(lo_x, hi_y + r, hi_x, hi_y + r), (lo_x, lo_y - r, hi_x, lo_y - r),
                 (lo_x - r, lo_y, lo_x - r, hi_y), (hi_x + r, lo_y, hi_x + r, hi_y)]  # fmt: skip
        circles += [(lo_x, lo_y), (hi_x, lo_y), (lo_x, hi_y), (hi_x, hi_y)]
    bx0, bx1, by0, by1 = geo.bounds
    segs += [(bx0, -1.0, bx0, float(h)), (bx1, -1.0, bx1, float(h)), (-1.0, by0, float(w), by0), (-1.0, by1, float(w), by1)]
    segs = list(dict.fromkeys(segs))
    circles = list(dict.fromkeys(circles))

    feet = [_foot_seg(qx, qy, s) for s in segs] + [_foot_circle(qx, qy, c, r) for c in circles]
    best = _first_free(geo, qx, qy, [p for p in feet if p is not None], max_distance)
    bound = max_distance if best is None else best.distance
    near_segs = [s for s in segs if _dist_seg(qx, qy, s) <= bound + 1e-9]
    near_circles = [c for c in circles if abs(math.hypot(qx - c[0], qy - c[1]) - r) <= bound + 1e-9]
    corners: list[tuple[float, float]] = []
    for i, a in enumerate(near_segs):
        for b in near_segs[i + 1 :]:
            corners += _seg_seg(a, b)
        for c in near_circles:
            corners += _seg_circle(a, c, r)
    for i, ca in enumerate(near_circles):
        for cb in near_circles[i + 1 :]:
            corners += _circle_circle(ca, cb, r)
    found = _first_free(geo, qx, qy, corners, bound)
    if found is not None and (best is None or found.distance < best.distance):
        best = found
    return best


def _first_free(geo: DiscGeometry, qx: float, qy: float, pts: list[tuple[float, float]], limit: float) -> DiscNearest | None:
    if not pts:
        return None
    arr = np.array(pts, dtype=float)
    d = np.hypot(arr[:, 0] - qx, arr[:, 1] - qy)
    keep = d <= limit + 1e-9
    arr, d = arr[keep], d[keep]
    if len(arr) == 0:
        return None
    order = np.argsort(d, kind="stable")
    arr, d = arr[order], d[order]
    ok = geo.in_bounds(arr) & geo.points_free(arr)
    if not ok.any():
        return None
    k = int(np.argmax(ok))
    return DiscNearest((float(arr[k, 0]), float(arr[k, 1])), float(d[k]))


def _foot_seg(qx: float, qy: float, s: _Seg) -> tuple[float, float]:
    ax, ay, bx, by = s
    dx, dy = bx - ax, by - ay
    t = ((qx - ax) * dx + (qy - ay) * dy) / (dx * dx + dy * dy)
    t = min(1.0, max(0.0, t))
    return ax + t * dx, ay + t * dy


def _dist_seg(qx: float, qy: float, s: _Seg) -> float:
    fx, fy = _foot_seg(qx, qy, s)
    return math.hypot(qx - fx, qy - fy)


def _foot_circle(qx: float, qy: float, c: _Circle, r: float) -> tuple[float, float] | None:
    dx, dy = qx - c[0], qy - c[1]
    n = math.hypot(dx, dy)
    if n == 0.0:
        return None  # every point of the circle is as near: its crossings with other pieces decide
    return c[0] + r * dx / n, c[1] + r * dy / n


def _seg_seg(a: _Seg, b: _Seg) -> list[tuple[float, float]]:
    ax, ay, bx, by = a
    cx, cy, dx, dy = b
    ux, uy, vx, vy = bx - ax, by - ay, dx - cx, dy - cy
    den = ux * vy - uy * vx
    if abs(den) < 1e-15:
        return []  # parallel (the pieces here are axis-aligned: overlapping ones share their feet)
    t = ((cx - ax) * vy - (cy - ay) * vx) / den
    s = ((cx - ax) * uy - (cy - ay) * ux) / den
    if -1e-12 <= t <= 1 + 1e-12 and -1e-12 <= s <= 1 + 1e-12:
        return [(ax + t * ux, ay + t * uy)]
    return []


def _seg_circle(a: _Seg, c: _Circle, r: float) -> list[tuple[float, float]]:
    ax, ay, bx, by = a
    dx, dy = bx - ax, by - ay
    fx, fy = ax - c[0], ay - c[1]
    qa = dx * dx + dy * dy
    qb = 2 * (fx * dx + fy * dy)
    qc = fx * fx + fy * fy - r * r
    disc = qb * qb - 4 * qa * qc
    if disc < 0:
        return []
    root = math.sqrt(disc)
    out = []
    for t in ((-qb - root) / (2 * qa), (-qb + root) / (2 * qa)):
        if -1e-12 <= t <= 1 + 1e-12:
            out.append((ax + t * dx, ay + t * dy))
    return out


def _circle_circle(a: _Circle, b: _Circle, r: float) -> list[tuple[float, float]]:
    dx, dy = b[0] - a[0], b[1] - a[1]
    d = math.hypot(dx, dy)
    if d == 0.0 or d > 2 * r:
        return []
    mx, my = a[0] + dx / 2, a[1] + dy / 2
    k = math.sqrt(max(0.0, r * r - d * d / 4)) / d
    return [(mx - dy * k, my + dx * k), (mx + dy * k, my - dx * k)]
