"""Collision checks of a vehicle footprint against the blocked cells (DESIGN §1b, §1d).

A footprint is a disc of radius ``r > 0`` or a simple polygon (convex or not) in the
robot's frame (x forward, y to the left of it, i.e. toward increasing yaw).

* **Disc.** A point is free iff its Euclidean distance to every blocked square is
  ``>= r`` and it lies in the map bounds shrunk by ``r``. Between two poses the disc is
  swept along the straight segment joining them (a capsule): free iff the segment's
  distance to every blocked square is ``>= r``, computed exactly. A Euclidean distance
  transform ``D`` (cell centre to the nearest blocked centre) answers most segments at
  once: a point ``p`` in cell ``c`` is at least ``D[c] - sqrt(2)/2 - |p - c|`` from
  every blocked square, so a segment whose first end passes that bound with its length
  subtracted is free without looking at any cell; the others test the blocked cells
  around the segment exactly.
* **Polygon.** Free at a pose iff it meets no blocked square's *interior* (touching an
  edge is allowed) and all its vertices lie in the bounds. Polygon vs square: some edge
  of the polygon passes through the open square, or the square's centre lies inside
  the polygon. Between two poses it is placed at poses interpolated linearly in
  ``(x, y, yaw)`` so that no point of it moves more than ``step`` (0.1 cell) between
  two checks; the planner additionally keeps a ``margin`` (0.06 cell) from every
  blocked square at those poses, so that the continuous sweep in between stays clear
  too (a point moving at most 0.1 between checks is within 0.05 of one of them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy import ndimage

from ..errors import InvalidParameter

__all__ = ["CollisionMap", "Footprint", "make_footprint", "motion_free", "pose_free"]

_HALF_DIAG = math.sqrt(0.5)
_TOL = 1e-9
POLY_STEP = 0.1
POLY_MARGIN = 0.06


@dataclass(frozen=True)
class Footprint:
    """A disc (``polygon`` empty) or a polygon; ``circumradius`` bounds every point's
    distance from the robot's origin, ``inscribed`` is the radius of a disc around the
    origin inside the footprint (0 when the origin is outside the polygon)."""

    radius: float
    polygon: NDArray[np.float64]
    circumradius: float
    inscribed: float
    margin: float = 0.0
    step: float = POLY_STEP

    @property
    def is_disc(self) -> bool:
        return self.polygon.shape[0] == 0

    def with_margin(self, margin: float) -> Footprint:
        return Footprint(self.radius, self.polygon, self.circumradius, self.inscribed, margin, self.step)


def _point_in_polygon_py(poly: NDArray[np.float64], x: float, y: float) -> bool:
    return bool(_point_in_polygon(poly, x, y))


def make_footprint(robot_radius: float | None, footprint: object | None) -> Footprint:
    """Validate ``robot_radius`` or ``footprint`` (exactly one) into a :class:`Footprint`."""
    if (robot_radius is None) == (footprint is None):
        raise InvalidParameter("give exactly one of robot_radius (a disc) and footprint (a polygon)")
    if robot_radius is not None:
        if isinstance(robot_radius, bool) or not isinstance(robot_radius, (int, float, np.integer, np.floating)):
            raise InvalidParameter(f"robot_radius must be a number, got {robot_radius!r}")
        r = float(robot_radius)
        if not math.isfinite(r) or r <= 0:
            raise InvalidParameter(f"robot_radius must be a finite number > 0, got {robot_radius!r}")
        return Footprint(r, np.zeros((0, 2)), r, r)
    try:
        poly = np.asarray(footprint, dtype=float)
    except (TypeError, ValueError):
        raise InvalidParameter("footprint must be a list of [x, y] vertices") from None
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3 or not np.isfinite(poly).all():
        raise InvalidParameter("footprint must be at least 3 finite [x, y] vertices")
    area = 0.5 * float(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1]))
    if abs(area) < 1e-9:
        raise InvalidParameter("footprint polygon has no area")
    circ = float(np.max(np.hypot(poly[:, 0], poly[:, 1])))
    inscribed = 0.0
    if _point_in_polygon_py(np.ascontiguousarray(poly), 0.0, 0.0):
        a, b = poly, np.roll(poly, -1, axis=0)
        inscribed = float(min(_point_seg_dist(0.0, 0.0, a[i, 0], a[i, 1], b[i, 0], b[i, 1]) for i in range(len(poly))))
    return Footprint(0.0, np.ascontiguousarray(poly), circ, inscribed)


@dataclass(frozen=True)
class CollisionMap:
    """The blocked cells (``uint8``, ``[y, x]``) and their distance transform ``dist``."""

    blocked: NDArray[np.uint8]
    dist: NDArray[np.float64]

    @classmethod
    def build(cls, grid: NDArray[np.bool_]) -> CollisionMap:
        blocked = np.ascontiguousarray(grid, dtype=np.uint8)
        if blocked.any():
            dist = ndimage.distance_transform_edt(blocked == 0).astype(np.float64)
        else:
            dist = np.full(blocked.shape, 1e9)
        return cls(blocked, np.ascontiguousarray(dist))

    @property
    def width(self) -> int:
        return int(self.blocked.shape[1])

    @property
    def height(self) -> int:
        return int(self.blocked.shape[0])


# ---------------------------------------------------------------------- primitives


@njit(cache=True, nogil=True)
def _point_square_dist(px, py, cx, cy):
    dx = max(abs(px - cx) - 0.5, 0.0)
    dy = max(abs(py - cy) - 0.5, 0.0)
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, nogil=True)
def _point_seg_dist(px, py, ax, ay, bx, by):
    vx = bx - ax
    vy = by - ay
    ll = vx * vx + vy * vy
    t = 0.0
    if ll > 0.0:
        t = min(1.0, max(0.0, ((px - ax) * vx + (py - ay) * vy) / ll))
    dx = ax + t * vx - px
    dy = ay + t * vy - py
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True, nogil=True)
def _clip(ax, ay, bx, by, cx, cy):
    """Liang–Barsky: the parameter interval of segment a->b inside the closed square
    around ``(cx, cy)``; ``(False, 0, 0)`` if they do not meet."""
    t0 = 0.0
    t1 = 1.0
    dx = bx - ax
    dy = by - ay
    for k in range(4):
        if k == 0:
            p, q = -dx, ax - (cx - 0.5)
        elif k == 1:
            p, q = dx, (cx + 0.5) - ax
        elif k == 2:
            p, q = -dy, ay - (cy - 0.5)
        else:
            p, q = dy, (cy + 0.5) - ay
        if p == 0.0:
            if q < 0.0:
                return False, 0.0, 0.0
        else:
            r = q / p
            if p < 0.0:
                if r > t1:
                    return False, 0.0, 0.0
                t0 = max(t0, r)
            else:
                if r < t0:
                    return False, 0.0, 0.0
                t1 = min(t1, r)
    return True, t0, t1


@njit(cache=True, nogil=True)
def seg_square_dist(ax, ay, bx, by, cx, cy):
    """Exact distance from segment a->b to the closed unit square around ``(cx, cy)``."""
    ok, _, _ = _clip(ax, ay, bx, by, cx, cy)
    if ok:
        return 0.0
    d = min(_point_square_dist(ax, ay, cx, cy), _point_square_dist(bx, by, cx, cy))
    for sx in (-0.5, 0.5):
        for sy in (-0.5, 0.5):
            d = min(d, _point_seg_dist(cx + sx, cy + sy, ax, ay, bx, by))
    return d


@njit(cache=True, nogil=True)
def _point_in_polygon(poly, x, y):
    inside = False
    n = poly.shape[0]
    j = n - 1
    for i in range(n):
        xi = poly[i, 0]
        yi = poly[i, 1]
        xj = poly[j, 0]
        yj = poly[j, 1]
        if (yi > y) != (yj > y):
            xc = xi + (y - yi) * (xj - xi) / (yj - yi)
            if x < xc:
                inside = not inside
        j = i
    return inside


@njit(cache=True, nogil=True)
def poly_square_hit(verts, cx, cy, margin):
    """True iff the polygon ``verts`` meets the open unit square around ``(cx, cy)``, or
    (``margin > 0``) comes closer than ``margin`` to the closed square."""
    n = verts.shape[0]
    inner = 0.5 - 1e-12
    for i in range(n):
        j = (i + 1) % n
        ax = verts[i, 0]
        ay = verts[i, 1]
        bx = verts[j, 0]
        by = verts[j, 1]
        ok, t0, t1 = _clip(ax, ay, bx, by, cx, cy)
        if ok and t1 > t0:
            tm = 0.5 * (t0 + t1)
            mx = ax + tm * (bx - ax)
            my = ay + tm * (by - ay)
            if abs(mx - cx) < inner and abs(my - cy) < inner:
                return True
    if _point_in_polygon(verts, cx, cy):
        return True
    if margin > 0.0:
        for i in range(n):
            if _point_square_dist(verts[i, 0], verts[i, 1], cx, cy) < margin:
                return True
            j = (i + 1) % n
            for sx in (-0.5, 0.5):
                for sy in (-0.5, 0.5):
                    if _point_seg_dist(cx + sx, cy + sy, verts[i, 0], verts[i, 1], verts[j, 0], verts[j, 1]) < margin:
                        return True
    return False


# ------------------------------------------------------------------------- checks


@njit(cache=True, nogil=True)
def _cell_bound(dist, w, h, px, py):
    """A lower bound on the distance from ``p`` to every blocked square (from ``dist``)."""
    ix = math.floor(px + 0.5)
    iy = math.floor(py + 0.5)
    ix = min(max(ix, 0), w - 1)
    iy = min(max(iy, 0), h - 1)
    return dist[iy, ix] - _HALF_DIAG - math.sqrt((px - ix) * (px - ix) + (py - iy) * (py - iy))


@njit(cache=True, nogil=True)
def disc_segment_free(blocked, dist, r, x0, y0, x1, y1):
    """The disc of radius ``r`` swept from ``(x0, y0)`` to ``(x1, y1)``: inside the shrunk
    bounds and at distance ``>= r`` from every blocked square."""
    h, w = blocked.shape
    lo_x = -0.5 + r - _TOL
    hi_x = w - 0.5 - r + _TOL
    lo_y = -0.5 + r - _TOL
    hi_y = h - 0.5 - r + _TOL
    if not (lo_x <= x0 <= hi_x and lo_x <= x1 <= hi_x and lo_y <= y0 <= hi_y and lo_y <= y1 <= hi_y):
        return False
    seg = math.sqrt((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0))
    if _cell_bound(dist, w, h, x0, y0) - seg >= r:
        return True
    reach = r + 0.5
    ax0 = max(0, math.ceil(min(x0, x1) - reach - 1e-12))
    ax1 = min(w - 1, math.floor(max(x0, x1) + reach + 1e-12))
    ay0 = max(0, math.ceil(min(y0, y1) - reach - 1e-12))
    ay1 = min(h - 1, math.floor(max(y0, y1) + reach + 1e-12))
    for iy in range(ay0, ay1 + 1):
        for ix in range(ax0, ax1 + 1):
            if blocked[iy, ix] and seg_square_dist(x0, y0, x1, y1, float(ix), float(iy)) < r - _TOL:
                return False
    return True


@njit(cache=True, nogil=True)
def poly_pose_free(blocked, dist, poly, rho, margin, x, y, th):
    """The polygon placed at ``(x, y, th)``: inside the bounds and meeting no blocked
    square's interior (nor within ``margin`` of one)."""
    h, w = blocked.shape
    c = math.cos(th)
    s = math.sin(th)
    n = poly.shape[0]
    verts = np.empty((n, 2))
    mnx = math.inf
    mxx = -math.inf
    mny = math.inf
    mxy = -math.inf
    for i in range(n):
        vx = x + c * poly[i, 0] - s * poly[i, 1]
        vy = y + s * poly[i, 0] + c * poly[i, 1]
        verts[i, 0] = vx
        verts[i, 1] = vy
        mnx = min(mnx, vx)
        mxx = max(mxx, vx)
        mny = min(mny, vy)
        mxy = max(mxy, vy)
    if mnx < -0.5 - _TOL or mny < -0.5 - _TOL or mxx > w - 0.5 + _TOL or mxy > h - 0.5 + _TOL:
        return False
    if _cell_bound(dist, w, h, x, y) >= rho + margin:
        return True
    ax0 = max(0, math.floor(mnx - margin + 0.5))
    ax1 = min(w - 1, math.ceil(mxx + margin - 0.5))
    ay0 = max(0, math.floor(mny - margin + 0.5))
    ay1 = min(h - 1, math.ceil(mxy + margin - 0.5))
    for iy in range(ay0, ay1 + 1):
        for ix in range(ax0, ax1 + 1):
            if blocked[iy, ix] and poly_square_hit(verts, float(ix), float(iy), margin):
                return False
    return True


@njit(cache=True, nogil=True)
def _wrap(a):
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


@njit(cache=True, nogil=True)
def motion_free(blocked, dist, r, poly, rho, margin, pstep, x0, y0, th0, x1, y1, th1):
    """The footprint swept from pose 0 to pose 1 (pose 0 assumed checked already)."""
    if poly.shape[0] == 0:
        return disc_segment_free(blocked, dist, r, x0, y0, x1, y1)
    dth = _wrap(th1 - th0)
    move = math.sqrt((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0)) + rho * abs(dth)
    k = max(1, math.ceil(move / pstep - 1e-9))
    h, w = blocked.shape
    reach = math.sqrt((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0)) + rho + _TOL
    inside = min(x0, x1) - reach >= -0.5 and min(y0, y1) - reach >= -0.5 and max(x0, x1) + reach <= w - 0.5 and max(y0, y1) + reach <= h - 0.5
    if inside and _cell_bound(dist, w, h, x0, y0) - move >= rho + margin:
        return True  # every point of the footprint stays within |p1 - p0| + rho of p0
    for j in range(1, k + 1):
        f = j / k
        if not poly_pose_free(blocked, dist, poly, rho, margin, x0 + f * (x1 - x0), y0 + f * (y1 - y0), th0 + f * dth):
            return False
    return True


@njit(cache=True, nogil=True)
def pose_free(blocked, dist, r, poly, rho, margin, x, y, th):
    if poly.shape[0] == 0:
        return disc_segment_free(blocked, dist, r, x, y, x, y)
    return poly_pose_free(blocked, dist, poly, rho, margin, x, y, th)


def footprint_pose_free(cmap: CollisionMap, fp: Footprint, pose: tuple[float, float, float]) -> bool:
    """Python helper: is the footprint free at ``pose``?"""
    return bool(pose_free(cmap.blocked, cmap.dist, fp.radius, fp.polygon, fp.circumradius, fp.margin, float(pose[0]), float(pose[1]), float(pose[2])))


@njit(cache=True, nogil=True)
def path_sweep_bad(blocked, dist, r, poly, rho, margin, pstep, poses):
    """The first index ``i >= 1`` whose motion from pose ``i - 1`` is not free (0 if pose 0
    itself is not), or -1 if the whole path is free."""
    if not pose_free(blocked, dist, r, poly, rho, margin, poses[0, 0], poses[0, 1], poses[0, 2]):
        return 0
    for i in range(1, poses.shape[0]):
        if not motion_free(blocked, dist, r, poly, rho, margin, pstep, poses[i - 1, 0], poses[i - 1, 1], poses[i - 1, 2], poses[i, 0], poses[i, 1], poses[i, 2]):
            return i
    return -1
