"""The library's own re-check of a returned path against DESIGN §1d.

:func:`check_path` tests, for consecutive poses ``p[i-1] -> p[i]``: the step is at most
one cell; the heading changes by at most ``|p[i] - p[i-1]| / R + 1e-6`` (the chord, so
arcs must be sampled finely: see :func:`planners.vehicles.curves.safe_step`); the motion
goes along the poses' mean heading (forward) or against it (reverse, Reeds–Shepp only);
the footprint swept between them is free (:func:`planners.vehicles.footprint.motion_free`
with no margin) and inside the bounds; the ends are the start and goal poses. The
planner calls it before returning and withholds a path that fails.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .footprint import CollisionMap, Footprint, path_sweep_bad

__all__ = ["check_path"]

_END_TOL = 1e-6


def _ang(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray((a + math.pi) % (2.0 * math.pi) - math.pi, dtype=np.float64)


def check_path(
    cmap: CollisionMap,
    fp: Footprint,
    poses: NDArray[np.float64],
    reverse: NDArray[np.bool_],
    *,
    model: str,
    radius: float,
    start: tuple[float, float, float],
    goal: tuple[float, float, float | None],
    yaw_tolerance: float = 0.0,
) -> str | None:
    """None if the path satisfies §1d, else what is wrong with it."""
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2 or not np.isfinite(p).all():
        return "poses must be an (n >= 2, 3) array of finite numbers"
    if len(reverse) != len(p):
        return "one reverse flag per pose"
    if model == "dubins" and bool(np.any(reverse)):
        return "a Dubins path cannot reverse"
    if math.hypot(p[0, 0] - start[0], p[0, 1] - start[1]) > _END_TOL or abs(_ang(np.array([p[0, 2] - start[2]]))[0]) > _END_TOL:
        return "the path does not begin at the start pose"
    if math.hypot(p[-1, 0] - goal[0], p[-1, 1] - goal[1]) > _END_TOL:
        return "the path does not end at the goal"
    if goal[2] is not None and abs(_ang(np.array([p[-1, 2] - goal[2]]))[0]) > yaw_tolerance + _END_TOL:
        return "the path does not end at the goal's yaw"
    d = np.diff(p[:, :2], axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    if np.any(ds > 1.0 + 1e-9):
        return f"consecutive poses {float(ds.max()):.3f} cells apart (at most 1)"
    dth = np.abs(_ang(np.diff(p[:, 2])))
    over = dth - ds / radius
    if np.any(over > 1e-6):
        i = int(np.argmax(over))
        return f"heading changes by {dth[i]:.6f} over {ds[i]:.6f} cells at pose {i + 1} (radius {radius})"
    # a pose's heading is its path's: the chord between two poses on an arc or a straight
    # points along their mean heading (the opposite way in reverse)
    back = np.asarray(reverse[1:], dtype=bool)
    mean = p[:-1, 2] + 0.5 * _ang(np.diff(p[:, 2])) + np.where(back, math.pi, 0.0)
    moving = ds > 1e-9
    off = np.abs(_ang(np.arctan2(d[:, 1], d[:, 0]) - mean))
    if np.any(moving & (off > 1e-6)):
        i = int(np.argmax(np.where(moving, off, 0.0)))
        return f"the motion into pose {i + 1} is {off[i]:.2e} rad off its heading (or against its direction flag)"
    bad = int(path_sweep_bad(cmap.blocked, cmap.dist, fp.radius, fp.polygon, fp.circumradius, 0.0, fp.step, np.ascontiguousarray(p)))
    if bad == 0:
        return "the footprint at the start touches a blocked cell or leaves the map"
    if bad > 0:
        return f"the footprint swept into pose {bad} touches a blocked cell or leaves the map"
    return None
