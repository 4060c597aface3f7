"""Map formats robots already have: ROS occupancy grids, map_server YAML + image, images, MovingAI.

Every reader returns a :class:`MapData`: the bool grid (``grid[y][x]``, True blocked)
plus, when the format has a world frame, its resolution and origin.

Axis conventions (the one rule that matters):

* ROS-framed maps (``nav_msgs/OccupancyGrid`` JSON, map_server YAML + image): grid row
  ``y = 0`` is the **lowest** world y, at ``info.origin``; y grows upwards as in the world
  frame. OccupancyGrid ``data`` are already in that order; an image starts at its top row
  (the highest y), so its rows are flipped. Both give the same grid for the same map, and
  :meth:`MapData.to_world` maps a grid point to metres.
* Frameless maps (a plain PNG/PGM, a MovingAI ``.map``): row 0 is the top row as drawn,
  as in the MovingAI files; there is no world frame.

Pillow and PyYAML are imported lazily, only by the readers that need them, so the
planner core stays numpy-only.
"""

from __future__ import annotations

import io
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidMap, MapTooLarge
from ..problem import MAX_CELLS_DEFAULT
from . import safeyaml
from .movingai import parse_map

__all__ = [
    "MODES",
    "MapData",
    "grid_to_world",
    "occupancy_to_grid",
    "parse_image",
    "parse_movingai",
    "parse_occupancy_grid",
    "parse_ros_map",
    "world_to_grid",
]

_FLOAT_MAX = sys.float_info.max
MODES = ("trinary", "scale", "raw")
"""map_server image modes."""


@dataclass(frozen=True)
class MapData:
    """A grid and, for ROS-framed maps, its world frame.

    ``origin`` is ``(x, y, yaw)`` in metres/radians of the outer corner of cell ``(0, 0)``
    (the lower-left corner of the map in the world frame).
    """

    grid: NDArray[np.bool_]
    resolution: float | None = None
    origin: tuple[float, float, float] | None = None
    unknown: NDArray[np.bool_] | None = None
    """Cells whose occupancy the source does not know (None when there are none)."""
    source: str | None = None
    """Which reader made it: ``ros_occupancy_grid``, ``ros_map_server``, ``image``, ``movingai``."""
    occupancy: NDArray[np.int8] | None = None
    """The source's occupancy values (-1 unknown, 0..100) in grid rows, where it has them (the ROS
    readers): a Nav2 speed filter mask encodes its limits in them."""

    @property
    def has_frame(self) -> bool:
        return self.resolution is not None and self.origin is not None

    def to_world(self, points: Any) -> NDArray[np.float64]:
        """Grid points ``(x, y)`` (cell centres at integers) to world metres.

        ``world = origin_xy + R(yaw) @ ((p + 1/2) * resolution)``: the +1/2 because
        cell ``(0, 0)`` spans ``[-1/2, 1/2]^2`` in grid units and its outer corner is
        the origin.
        """
        if self.resolution is None or self.origin is None:
            raise ValueError("this map has no world frame (resolution and origin)")
        return grid_to_world(points, self.resolution, self.origin)


def grid_to_world(points: Any, resolution: float, origin: Sequence[float]) -> NDArray[np.float64]:
    """Grid points to world metres for row 0 at ``origin = (x, y, yaw)``, y up (see :class:`MapData`)."""
    p = (np.asarray(points, dtype=float).reshape(-1, 2) + 0.5) * resolution
    ox, oy, yaw = (list(origin) + [0.0])[:3]
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack((ox + c * p[:, 0] - s * p[:, 1], oy + s * p[:, 0] + c * p[:, 1]))


def world_to_grid(points: Any, resolution: float, origin: Sequence[float]) -> NDArray[np.float64]:
    """World metres to grid points: the inverse of :func:`grid_to_world`."""
    w = np.asarray(points, dtype=float).reshape(-1, 2)
    ox, oy, yaw = (list(origin) + [0.0])[:3]
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = w[:, 0] - ox, w[:, 1] - oy
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy)) / resolution - 0.5


def _occupancy(values: NDArray[np.integer]) -> NDArray[np.int8]:
    out = np.ascontiguousarray(values, dtype=np.int8)
    out.flags.writeable = False
    return out


def _unknown_mask(values: NDArray[np.integer]) -> NDArray[np.bool_] | None:
    unknown = values < 0
    return _frozen(unknown) if unknown.any() else None


def _check_size(width: int, height: int, max_cells: int | None) -> None:
    if width <= 0 or height <= 0:
        raise InvalidMap(f"map must have a positive size, got {width} x {height}")
    if max_cells is not None and width * height > max_cells:
        raise MapTooLarge(
            f"map has {width * height} cells, the limit is {max_cells}",
            details={"limit": max_cells},
        )


def _finite(value: Any, name: str) -> float:
    # a range test, not math.isfinite: that overflows on an integer beyond float range
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not -_FLOAT_MAX <= value <= _FLOAT_MAX:
        raise InvalidMap(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _resolution(value: Any) -> float:
    res = _finite(value, "resolution")
    if res <= 0:
        raise InvalidMap(f"resolution must be positive, got {res}")
    return res


def occupancy_to_grid(
    values: NDArray[np.integer], *, threshold: int = 50, unknown_blocked: bool = True
) -> NDArray[np.bool_]:
    """ROS occupancy (-1 unknown, 0..100) to blocked cells: ``value >= threshold``, or unknown."""
    if not 0 < threshold <= 100:
        raise InvalidMap(f"threshold must be in 1..100, got {threshold}")
    known = values >= 0
    blocked = known & (values >= threshold)
    if unknown_blocked:
        blocked |= ~known
    return blocked


def parse_occupancy_grid(
    msg: Mapping[str, Any],
    *,
    threshold: int = 50,
    unknown_blocked: bool = True,
    max_cells: int | None = MAX_CELLS_DEFAULT,
) -> MapData:
    """A ``nav_msgs/OccupancyGrid`` as JSON (``{"info": {...}, "data": [...]}``).

    ``data`` is row-major from the cell at ``info.origin``, rows going up in y, which is
    gridplan's order for framed maps: no flip. ``info.origin`` may be a ROS ``Pose``
    (``{"position": {"x", "y"}, "orientation": {"z", "w"}}``) or ``[x, y, yaw]``.
    """
    if not isinstance(msg, Mapping):
        raise InvalidMap("an OccupancyGrid must be a JSON object with 'info' and 'data'")
    info, data = msg.get("info"), msg.get("data")
    if not isinstance(info, Mapping):
        raise InvalidMap("OccupancyGrid lacks an 'info' object")
    is_array = isinstance(data, np.ndarray)  # already decoded (the service's body parser): 1-D integers
    if isinstance(data, np.ndarray) and (data.ndim != 1 or data.dtype.kind not in "iu"):
        raise InvalidMap("OccupancyGrid data must be integers (-1 unknown, 0..100)")
    if not isinstance(data, (np.ndarray, Sequence)) or isinstance(data, (str, bytes)):
        raise InvalidMap("OccupancyGrid 'data' must be a list of integers")
    width, height = info.get("width"), info.get("height")
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise InvalidMap(f"info.{name} must be an integer, got {v!r}")
    assert isinstance(width, int) and isinstance(height, int)
    _check_size(width, height, max_cells)
    res = _resolution(info.get("resolution"))
    origin = _pose(info.get("origin", [0.0, 0.0, 0.0]))
    if len(data) != width * height:
        raise InvalidMap(f"OccupancyGrid data has {len(data)} values, info says {width} x {height} = {width * height}")
    if not is_array and not all(isinstance(v, int) and not isinstance(v, bool) for v in data):
        raise InvalidMap("OccupancyGrid data must be integers (-1 unknown, 0..100)")
    values = np.asarray(data) if is_array else np.asarray(data, dtype=np.int64)
    bad = (values < -1) | (values > 100)
    if bad.any():
        i = int(np.argmax(bad))
        raise InvalidMap(f"OccupancyGrid data[{i}] = {int(values[i])} is outside -1..100")
    values = values.reshape(height, width)
    grid = occupancy_to_grid(values, threshold=threshold, unknown_blocked=unknown_blocked)
    return MapData(_frozen(grid), res, origin, _unknown_mask(values), "ros_occupancy_grid", _occupancy(values))


def _pose(value: Any) -> tuple[float, float, float]:
    """``[x, y, yaw]`` (map_server YAML) or a ROS ``Pose`` dict to ``(x, y, yaw)``."""
    if isinstance(value, Mapping):
        pos = value.get("position", {})
        ori = value.get("orientation", {"w": 1.0})
        if not isinstance(pos, Mapping) or not isinstance(ori, Mapping):
            raise InvalidMap("origin must have 'position' and 'orientation' objects")
        x = _finite(pos.get("x", 0.0), "origin.position.x")
        y = _finite(pos.get("y", 0.0), "origin.position.y")
        qz = _finite(ori.get("z", 0.0), "origin.orientation.z")
        qw = _finite(ori.get("w", 1.0), "origin.orientation.w")
        qx = _finite(ori.get("x", 0.0), "origin.orientation.x")
        qy = _finite(ori.get("y", 0.0), "origin.orientation.y")
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        return (x, y, yaw)
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)) and len(value) in (2, 3):
        vals = [_finite(v, "origin") for v in value]
        return (vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0)
    raise InvalidMap(f"origin must be [x, y, yaw] or a Pose, got {value!r}")


def _frozen(grid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    out = np.ascontiguousarray(grid, dtype=bool)
    out.flags.writeable = False
    return out


def _decode_image(data: bytes, max_cells: int | None) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Image bytes to (grey 0..255 (H, W), alpha 0..1 or None), top row first."""
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError as e:  # pragma: no cover - Pillow is a service dependency
        raise InvalidMap("image maps need Pillow installed") from e
    try:
        img = Image.open(io.BytesIO(data))
        _check_size(img.width, img.height, max_cells)
        img.load()
    except UnidentifiedImageError:  # its message carries a BytesIO repr: say it plainly
        raise InvalidMap("not a readable PNG/PGM image: the file is not in a known image format") from None
    except (Image.DecompressionBombError, OSError, SyntaxError, ValueError) as e:
        raise InvalidMap(f"not a readable PNG/PGM image: {e}") from None
    alpha = None
    if img.mode in ("I", "I;16", "I;16B", "F"):
        arr = np.asarray(img, dtype=np.float64)
        top = 65535.0 if arr.max(initial=0) > 255 else 255.0
        grey = arr * (255.0 / top)
    else:
        if img.mode in ("LA", "RGBA", "PA") or (img.mode == "P" and "transparency" in img.info):
            rgba = np.asarray(img.convert("RGBA"), dtype=np.float64)
            alpha = rgba[..., 3] / 255.0
            grey = rgba[..., :3].mean(axis=2)
        else:
            rgb = np.asarray(img.convert("RGB"), dtype=np.float64)
            grey = rgb.mean(axis=2)  # map_server averages the channels
    return grey, alpha


def parse_image(data: bytes, *, threshold: float = 0.5, max_cells: int | None = MAX_CELLS_DEFAULT) -> MapData:
    """A plain PNG/PGM: dark is blocked (``grey / 255 < threshold``); row 0 is the top row."""
    if not 0.0 < threshold <= 1.0:
        raise InvalidMap(f"threshold must be in (0, 1], got {threshold}")
    grey, _ = _decode_image(data, max_cells)
    return MapData(_frozen(grey / 255.0 < threshold), source="image")


def parse_movingai(text: str, *, max_cells: int | None = MAX_CELLS_DEFAULT) -> MapData:
    """A MovingAI ``.map`` text (see :mod:`planners.formats.movingai`); no world frame."""
    return MapData(_frozen(parse_map(text, max_cells=max_cells)), source="movingai")


def parse_ros_map(
    yaml_text: str | bytes,
    image: bytes,
    *,
    threshold: int = 50,
    unknown_blocked: bool = True,
    max_cells: int | None = MAX_CELLS_DEFAULT,
) -> MapData:
    """A ROS map_server map: its YAML and the image it names (already read by the caller).

    Pixel occupancy ``p = (255 - v) / 255`` (``p = v / 255`` with ``negate: 1``), then by
    ``mode`` (ROS map_server semantics): *trinary* ``p > occupied_thresh`` -> 100,
    ``p < free_thresh`` -> 0, else unknown; *scale* the same ends but values in between
    scaled to ``99 (p - free) / (occ - free)``, and a transparent pixel is unknown;
    *raw* the pixel value itself is the occupancy (255 unknown). The image's top row is
    the highest y, so rows are flipped to put row 0 at ``origin``. Occupancy to blocked
    as in :func:`occupancy_to_grid`.
    """
    meta = _load_yaml(yaml_text)
    res = _resolution(meta.get("resolution"))
    if "origin" not in meta:
        raise InvalidMap("map YAML lacks 'origin'")
    origin = _pose(meta["origin"])
    mode = meta.get("mode", "trinary")
    if mode not in MODES:
        raise InvalidMap(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise InvalidMap(f"negate must be 0 or 1, got {negate!r}")
    occ = _finite(meta.get("occupied_thresh", 0.65), "occupied_thresh")
    free = _finite(meta.get("free_thresh", 0.196), "free_thresh")
    if not 0.0 <= free < occ <= 1.0:
        raise InvalidMap(f"need 0 <= free_thresh < occupied_thresh <= 1, got {free} and {occ}")
    grey, alpha = _decode_image(image, max_cells)
    if mode == "raw":
        v = np.rint(grey).astype(np.int64)
        values = np.where(v == 255, -1, np.minimum(v, 100))
    else:
        p = grey / 255.0 if negate else (255.0 - grey) / 255.0
        values = np.full(p.shape, -1, dtype=np.int64)
        values[p > occ] = 100
        values[p < free] = 0
        if mode == "scale":
            mid = (p >= free) & (p <= occ)
            values[mid] = np.rint(99.0 * (p[mid] - free) / (occ - free)).astype(np.int64)
            if alpha is not None:
                values[alpha < 1.0] = -1
    values = values[::-1]
    grid = occupancy_to_grid(values, threshold=threshold, unknown_blocked=unknown_blocked)
    return MapData(_frozen(grid), res, origin, _unknown_mask(values), "ros_map_server", _occupancy(values))


def _load_yaml(text: str | bytes) -> Mapping[str, Any]:
    try:
        import yaml
    except ImportError as e:  # pragma: no cover - PyYAML is a service dependency
        raise InvalidMap("ROS map YAML needs PyYAML installed") from e
    try:
        meta = safeyaml.load(text)  # safe_load with limits on size, depth and aliases
    except yaml.YAMLError as e:
        raise InvalidMap(f"map YAML is not valid YAML: {e}") from None
    if not isinstance(meta, Mapping):
        raise InvalidMap("map YAML must be a mapping with resolution, origin, image, ...")
    return meta
