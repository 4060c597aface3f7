"""The shared ROS maps, read independently of ``planners`` (Pillow + numpy + scipy only).

What the tests hold the service to: a pixel is occupied when its occupancy probability
``(255 - v) / 255`` exceeds ``occupied_thresh``, free below ``free_thresh``, unknown in
between (map_server trinary mode); the image's top row is the highest world y, and the
lower-left pixel's outer corner is at ``origin``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import yaml
from PIL import Image
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[2]
MAPS = {
    "turtlebot3_world": "map.yaml",
    "nav2_depot": "depot.yaml",
    "nav2_warehouse": "warehouse.yaml",
}


def ros_data_dir() -> Path | None:
    """``GRIDPLAN_ROS_DATA`` or the first ``shared/data/ros`` above the repository."""
    env = os.environ.get("GRIDPLAN_ROS_DATA")
    if env:
        return Path(env)
    for parent in ROOT.parents:
        cand = parent / "shared" / "data" / "ros"
        if cand.is_dir():
            return cand
    return None


@dataclass(frozen=True)
class RosMap:
    name: str
    yaml_path: Path
    resolution: float
    origin: tuple[float, float, float]
    occupied: np.ndarray  # image order (row 0 = top = highest y)
    unknown: np.ndarray

    @property
    def blocked(self) -> np.ndarray:
        return self.occupied | self.unknown

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # type: ignore[return-value]

    def pixel_centre(self, col: float, row: float) -> tuple[float, float]:
        """World metres of an image pixel's centre (yaw 0 for the shared maps)."""
        h = self.shape[0]
        ox, oy, _ = self.origin
        return (ox + (col + 0.5) * self.resolution, oy + (h - 1 - row + 0.5) * self.resolution)

    def occupancy_grid(self, origin: tuple[float, float, float] | None = None) -> dict[str, object]:
        """The map as a ``nav_msgs/OccupancyGrid`` JSON (rows from the origin up)."""
        values = np.where(self.occupied, 100, np.where(self.unknown, -1, 0))[::-1]
        h, w = self.shape
        return {
            "info": {"width": w, "height": h, "resolution": self.resolution, "origin": list(origin or self.origin)},
            "data": values.ravel().tolist(),
        }

    def endpoints(self, radius_m: float, seed: int = 0) -> tuple[tuple[float, float], tuple[float, float]]:
        """Two world points far apart in one free region, each well clear of every blocked pixel."""
        dist = ndimage.distance_transform_edt(~self.blocked)
        safe = dist * self.resolution > radius_m + 3 * self.resolution
        labels, n = ndimage.label(safe)
        biggest = 1 + int(np.argmax(ndimage.sum(safe, labels, range(1, n + 1))))
        rows, cols = np.nonzero(labels == biggest)
        rng = np.random.default_rng(seed)
        pick = rng.choice(len(rows), size=min(300, len(rows)), replace=False)
        a = pick[0]
        far = pick[np.argmax(np.hypot(rows[pick] - rows[a], cols[pick] - cols[a]))]
        return self.pixel_centre(cols[a], rows[a]), self.pixel_centre(cols[far], rows[far])


@cache
def load(name: str) -> RosMap:
    base = ros_data_dir()
    assert base is not None
    path = base / name / MAPS[name]
    meta = yaml.safe_load(path.read_text())
    grey = np.asarray(Image.open(path.parent / meta["image"]).convert("L"), dtype=np.float64)
    p = grey / 255.0 if meta.get("negate", 0) else (255.0 - grey) / 255.0
    occupied = p > meta["occupied_thresh"]
    free = p < meta["free_thresh"]
    return RosMap(name, path, float(meta["resolution"]), tuple(meta["origin"]), occupied, ~occupied & ~free)


def segment_clearance(m: RosMap, a: tuple[float, float], b: tuple[float, float], radius: float) -> float:
    """Smallest Euclidean distance from segment ``a b`` to any blocked pixel square within reach."""
    r = m.resolution
    h, w = m.shape
    ox, oy, _ = m.origin
    lo_x, hi_x = min(a[0], b[0]) - radius - r, max(a[0], b[0]) + radius + r
    lo_y, hi_y = min(a[1], b[1]) - radius - r, max(a[1], b[1]) + radius + r
    c0, c1 = max(0, int((lo_x - ox) / r) - 1), min(w - 1, int((hi_x - ox) / r) + 1)
    y0, y1 = max(0, int((lo_y - oy) / r) - 1), min(h - 1, int((hi_y - oy) / r) + 1)
    # world row index k (0 = lowest) is image row h - 1 - k
    sub = m.blocked[h - 1 - y1 : h - y0, c0 : c1 + 1][::-1]
    kk, cc = np.nonzero(sub)
    if len(kk) == 0:
        return float("inf")
    bx0 = ox + (cc + c0) * r
    by0 = oy + (kk + y0) * r
    return float(_seg_box_distance(np.array(a), np.array(b), bx0, bx0 + r, by0, by0 + r).min())


def _seg_box_distance(p, q, x0, x1, y0, y1):
    """Euclidean distance from segment pq to each axis-aligned box (0 when they meet)."""
    d = q - p
    t0 = np.zeros_like(x0)
    t1 = np.ones_like(x0)
    outside = np.zeros(x0.shape, dtype=bool)
    for k, lo, hi in ((0, x0, x1), (1, y0, y1)):
        if d[k] == 0:
            outside |= (p[k] < lo) | (p[k] > hi)
        else:
            ta, tb = (lo - p[k]) / d[k], (hi - p[k]) / d[k]
            t0 = np.maximum(t0, np.minimum(ta, tb))
            t1 = np.minimum(t1, np.maximum(ta, tb))
    meets = ~outside & (t0 <= t1)

    def point_box(pt):
        dx = np.maximum(np.maximum(x0 - pt[0], pt[0] - x1), 0.0)
        dy = np.maximum(np.maximum(y0 - pt[1], pt[1] - y1), 0.0)
        return np.hypot(dx, dy)

    def corner_seg(cx, cy):
        L2 = float(d @ d)
        t = np.zeros_like(cx) if L2 == 0 else np.clip(((cx - p[0]) * d[0] + (cy - p[1]) * d[1]) / L2, 0, 1)
        return np.hypot(p[0] + t * d[0] - cx, p[1] + t * d[1] - cy)

    dist = np.minimum(point_box(p), point_box(q))
    for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
        dist = np.minimum(dist, corner_seg(cx, cy))
    return np.where(meets, 0.0, dist)
