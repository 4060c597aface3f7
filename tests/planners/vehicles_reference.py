"""An independent checker of vehicle paths (DESIGN §1d), written apart from planners.vehicles.

Plain numpy, and none of the library's geometry: the footprint is sampled densely
along every straight piece between consecutive poses and each sample is measured
against every blocked square nearby with the exact point-to-square distance (disc), or
the polygon's outline is sampled at densely interpolated poses and each sample tested
for lying strictly inside a blocked square (polygon; a polygon covering a whole square
is caught by testing the square's centre for lying inside the polygon). Headings come
from consecutive poses.
"""

from __future__ import annotations

import math

import numpy as np

SAMPLE = 0.02  # spacing of the dense samples, cells


def _ang(a):  # type: ignore[no-untyped-def]
    return np.arctan2(np.sin(a), np.cos(a))


def _disc_clear(blocked: np.ndarray, pts: np.ndarray, r: float) -> float:
    """Smallest (distance to the nearest blocked square) - r over the points (inf: none near)."""
    h, w = blocked.shape
    lo = np.floor(pts.min(axis=0) - r - 1).astype(int)
    hi = np.ceil(pts.max(axis=0) + r + 1).astype(int)
    x0, y0 = max(lo[0], 0), max(lo[1], 0)
    x1, y1 = min(hi[0], w - 1), min(hi[1], h - 1)
    if x0 > x1 or y0 > y1:
        return math.inf
    ys, xs = np.nonzero(blocked[y0 : y1 + 1, x0 : x1 + 1])
    if len(xs) == 0:
        return math.inf
    cx = xs + x0
    cy = ys + y0
    dx = np.maximum(np.abs(pts[:, 0:1] - cx[None, :]) - 0.5, 0.0)
    dy = np.maximum(np.abs(pts[:, 1:2] - cy[None, :]) - 0.5, 0.0)
    return float(np.sqrt(dx * dx + dy * dy).min() - r)


def _outline(poly: np.ndarray) -> np.ndarray:
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        k = max(1, math.ceil(np.hypot(*(b - a)) / SAMPLE))
        t = np.arange(k)[:, None] / k
        out.append(a + t * (b - a))
    return np.vstack(out)


def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    inside = False
    n = len(poly)
    for i in range(n):
        (xi, yi), (xj, yj) = poly[i], poly[i - 1]
        if (yi > y) != (yj > y) and x < xi + (y - yi) * (xj - xi) / (yj - yi):
            inside = not inside
    return inside


def reference_problems(
    grid,  # type: ignore[no-untyped-def]
    poses,
    reverse,
    *,
    model: str,
    radius: float,
    start,
    goal,
    robot_radius: float | None = None,
    footprint=None,
    yaw_tolerance: float = 0.0,
) -> list[str]:
    """Every way the path breaks §1d (empty: it is feasible)."""
    g = np.asarray(grid, dtype=bool)
    h, w = g.shape
    p = np.asarray(poses, dtype=float)
    rev = np.asarray(reverse, dtype=bool)
    bad: list[str] = []
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2 or len(rev) != len(p):
        return ["malformed poses"]
    if np.hypot(p[0, 0] - start[0], p[0, 1] - start[1]) > 1e-6 or abs(_ang(p[0, 2] - start[2])) > 1e-6:
        bad.append("does not start at the start pose")
    if np.hypot(p[-1, 0] - goal[0], p[-1, 1] - goal[1]) > 1e-6:
        bad.append("does not end at the goal")
    if len(goal) > 2 and goal[2] is not None and abs(_ang(p[-1, 2] - goal[2])) > yaw_tolerance + 1e-6:
        bad.append("wrong final yaw")
    if model == "dubins" and rev.any():
        bad.append("Dubins path reverses")
    for i in range(1, len(p)):
        dx, dy = p[i, 0] - p[i - 1, 0], p[i, 1] - p[i - 1, 1]
        ds = math.hypot(dx, dy)
        if ds > 1.0 + 1e-9:
            bad.append(f"step {ds} > 1 at {i}")
        dth = abs(math.atan2(math.sin(p[i, 2] - p[i - 1, 2]), math.cos(p[i, 2] - p[i - 1, 2])))
        if dth > ds / radius + 1e-6:
            bad.append(f"turn {dth} over {ds} exceeds 1/R at {i}")
        if ds > 1e-9:  # the chord of an arc or a straight runs along the mean heading
            mean = p[i - 1, 2] + 0.5 * math.atan2(math.sin(p[i, 2] - p[i - 1, 2]), math.cos(p[i, 2] - p[i - 1, 2]))
            ux, uy = math.cos(mean), math.sin(mean)
            along = (dx * ux + dy * uy) / ds
            if (along < 1 - 1e-9 and not rev[i]) or (along > -1 + 1e-9 and rev[i]):
                bad.append(f"motion into {i} not along its heading / reverse flag")
    if robot_radius is not None:
        r = float(robot_radius)
        pts = [p[:1, :2]]
        for i in range(1, len(p)):
            a, b = p[i - 1, :2], p[i, :2]
            k = max(1, math.ceil(np.hypot(*(b - a)) / SAMPLE))
            t = np.arange(1, k + 1)[:, None] / k
            pts.append(a + t * (b - a))
        allp = np.vstack(pts)
        if (allp[:, 0] < -0.5 + r - 1e-9).any() or (allp[:, 0] > w - 0.5 - r + 1e-9).any() or (allp[:, 1] < -0.5 + r - 1e-9).any() or (allp[:, 1] > h - 0.5 - r + 1e-9).any():
            bad.append("disc leaves the map")
        for chunk in range(0, len(allp), 64):
            c = _disc_clear(g, allp[chunk : chunk + 64], r)
            if c < -1e-9:
                bad.append(f"disc touches a blocked square (by {-c:.2e}) near sample {chunk}")
                break
    else:
        poly = np.asarray(footprint, dtype=float)
        outline = _outline(poly)
        rho = float(np.hypot(poly[:, 0], poly[:, 1]).max())
        dense = [p[0]]
        for i in range(1, len(p)):
            a, b = p[i - 1], p[i]
            dth = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
            k = max(1, math.ceil((math.hypot(b[0] - a[0], b[1] - a[1]) + rho * abs(dth)) / SAMPLE))
            for j in range(1, k + 1):
                f = j / k
                dense.append(np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dth]))
        inner = 0.5 - 1e-9
        for q in dense:
            c, s = math.cos(q[2]), math.sin(q[2])
            world = np.column_stack((q[0] + c * outline[:, 0] - s * outline[:, 1], q[1] + s * outline[:, 0] + c * outline[:, 1]))
            if (world[:, 0] < -0.5 - 1e-9).any() or (world[:, 0] > w - 0.5 + 1e-9).any() or (world[:, 1] < -0.5 - 1e-9).any() or (world[:, 1] > h - 0.5 + 1e-9).any():
                bad.append("polygon leaves the map")
                break
            ix = np.clip(np.rint(world[:, 0]).astype(int), 0, w - 1)
            iy = np.clip(np.rint(world[:, 1]).astype(int), 0, h - 1)
            hit = g[iy, ix] & (np.abs(world[:, 0] - ix) < inner) & (np.abs(world[:, 1] - iy) < inner)
            if hit.any():
                bad.append(f"polygon outline inside a blocked square at pose {q}")
                break
            corners = np.column_stack((q[0] + c * poly[:, 0] - s * poly[:, 1], q[1] + s * poly[:, 0] + c * poly[:, 1]))
            x0, y0 = np.floor(corners.min(axis=0)).astype(int)
            x1, y1 = np.ceil(corners.max(axis=0)).astype(int)
            for cy in range(max(y0, 0), min(y1, h - 1) + 1):
                for cx in range(max(x0, 0), min(x1, w - 1) + 1):
                    if g[cy, cx] and _inside(corners, cx, cy):
                        bad.append(f"polygon covers blocked cell {(cx, cy)}")
                        break
    return bad
