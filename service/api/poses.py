"""Headings of a result (DESIGN §1d): poses in cells, in the map frame, and as a ``nav_msgs/Path``.

Every plan result carries them, computed when the job is read (so jobs stored before
headings existed have them too) with numpy over the whole path at once.

The convention, Nav2's (NavFn, Smac 2D, Theta*): a polyline's vertex takes the heading of
its outgoing segment, the way the robot drives from it; the last vertex takes the goal's
yaw when one was given, else its incoming segment's heading. The first vertex takes its
outgoing heading too, not the start yaw: the start yaw is where the robot stands, the
first pose where it should drive (turning on the spot between them is the controller's,
as with Nav2's rotation shim). A zero-length segment takes the heading of the next
segment that moves (the previous one at the end). A path that never moves (start =
goal) takes the goal yaw, else the start yaw, else 0. Hybrid-A* paths carry their own
poses (its first is the start yaw, its last the goal's within the tolerance).

In the map frame a yaw is the grid yaw plus the origin's yaw (the grid is rotated by it,
never mirrored), and a ``nav_msgs/Path`` pose's orientation is the quaternion of a
rotation about z: ``(0, 0, sin(yaw/2), cos(yaw/2))``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planners.formats.maps import grid_to_world

__all__ = ["FRAME_ID", "nav_path_of", "path_headings", "poses_of", "world_poses_of", "wrap"]

FRAME_ID = "map"


def wrap(a: Any) -> Any:
    """Angles to ``[-pi, pi)``."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def path_headings(path: Any, start_yaw: float | None = None, goal_yaw: float | None = None) -> NDArray[np.float64]:
    """One yaw (grid axes, radians) per vertex of a polyline, by the module's convention."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    n = len(p)
    if n == 0:
        return np.zeros(0)
    d = np.diff(p, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
    if not moving.any():
        still = goal_yaw if goal_yaw is not None else (start_yaw if start_yaw is not None else 0.0)
        return np.full(n, float(wrap(still)))
    seg = np.arctan2(d[:, 1], d[:, 0])
    # a zero-length segment takes the next moving segment's heading (the last moving one's at the end)
    idx = np.where(moving, np.arange(len(seg)), len(seg))
    nxt = np.minimum.accumulate(idx[::-1])[::-1]
    last_moving = int(np.flatnonzero(moving)[-1])
    nxt = np.where(nxt >= len(seg), last_moving, nxt)
    yaw = np.empty(n)
    yaw[:-1] = seg[nxt]
    yaw[-1] = seg[last_moving] if goal_yaw is None else goal_yaw
    return np.asarray(wrap(yaw), dtype=float)


def poses_of(path: Any, start_yaw: float | None = None, goal_yaw: float | None = None) -> list[tuple[float, float, float]] | None:
    """``[x, y, yaw]`` per vertex of a polyline in cells (None without a path)."""
    if not path:
        return None
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    yaw = path_headings(p, start_yaw, goal_yaw)
    return list(zip(p[:, 0].tolist(), p[:, 1].tolist(), yaw.tolist(), strict=True))


def world_poses_of(poses: Sequence[Sequence[float]] | None, frame: Mapping[str, Any] | None) -> list[tuple[float, float, float]] | None:
    """Poses in cells as poses in metres in the map frame (None without poses or a frame)."""
    if not poses or not frame:
        return None
    q = np.asarray(poses, dtype=float).reshape(-1, 3)
    xy = grid_to_world(q[:, :2], frame["resolution"], frame["origin"])
    origin_yaw = float((list(frame["origin"]) + [0.0, 0.0, 0.0])[2])
    yaw = wrap(q[:, 2] + origin_yaw)
    return list(zip(xy[:, 0].tolist(), xy[:, 1].tolist(), yaw.tolist(), strict=True))


def nav_path_of(world_poses: Sequence[Sequence[float]] | None, frame_id: str = FRAME_ID) -> dict[str, Any] | None:
    """A ``nav_msgs/Path`` as JSON (``header``, ``poses[]`` of ``geometry_msgs/PoseStamped``);
    stamps are zero (the path is not tied to a time), as Nav2 leaves them for a plan."""
    if not world_poses:
        return None
    q = np.asarray(world_poses, dtype=float).reshape(-1, 3)
    half = q[:, 2] / 2.0
    qz, qw = np.sin(half).tolist(), np.cos(half).tolist()
    header = {"frame_id": frame_id, "stamp": {"sec": 0, "nanosec": 0}}
    poses = [
        {
            "header": header,
            "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": z, "w": w}},
        }
        for x, y, z, w in zip(q[:, 0].tolist(), q[:, 1].tolist(), qz, qw, strict=True)
    ]
    return {"header": header, "poses": poses}
