"""Maps as stored values: a canonical byte encoding, its SHA-256 as the map id.

The same map always gives the same bytes, hence the same id, so storing a map twice
stores it once and workers can cache maps (and their geometry) by id. A map is its
blocked cells, the cells its source did not know (ROS ``-1``), and its world frame
(resolution and origin): the id hashes all three, so one grid in two frames is two
maps. A map with neither unknown cells nor a frame keeps the ``v1`` id of the bare grid.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["AXES_FRAMELESS", "AXES_Y_UP", "Frame", "PackedMap", "pack", "unpack", "unpack_unknown"]

AXES_Y_UP = (
    "grid: x = column, y = row, row 0 at the map origin (lowest world y), y up; "
    "world = origin + R(yaw) ((x + 0.5) r, (y + 0.5) r) in metres"
)
AXES_FRAMELESS = "grid: x = column, y = row, row 0 is the first (top) row; no world frame"


@dataclass(frozen=True)
class Frame:
    """A map's world frame: metres per cell and the pose of the outer corner of cell (0, 0)."""

    resolution: float
    origin: tuple[float, float, float]

    @classmethod
    def of(cls, resolution: float, origin: Any) -> Frame:
        """Canonical values: yaw in (-pi, pi], no negative zeros (so equal frames hash equal)."""
        x, y, yaw = (float(v) for v in (list(origin) + [0.0])[:3])
        yaw = math.remainder(yaw, 2 * math.pi)
        if yaw <= -math.pi + 1e-12:
            yaw += 2 * math.pi
        return cls(float(resolution), (x + 0.0, y + 0.0, yaw + 0.0))

    def key(self) -> bytes:
        """What the map id hashes: the resolution to 12 significant digits, the origin to a
        nanometre and the yaw to 1e-12 rad: enough to tell real frames apart, coarse enough
        that a pose read from a quaternion and the same pose from a YAML agree."""
        x, y, yaw = self.origin
        parts = (round(x, 9) + 0.0, round(y, 9) + 0.0, round(yaw, 12) + 0.0)
        return (f"{self.resolution:.12g}," + ",".join(repr(v) for v in parts)).encode()

    def to_dict(self) -> dict[str, Any]:
        """The job's ``frame`` (the API's ``MapFrame``)."""
        return {"resolution": self.resolution, "origin": list(self.origin), "axes": AXES_Y_UP}


@dataclass(frozen=True)
class PackedMap:
    """A map as ``(id, width, height, packbits bytes, ...)``: small enough to send to a worker."""

    id: str
    width: int
    height: int
    cells: bytes
    blocked_cells: int
    frame: Frame | None = None
    unknown: bytes | None = None
    """``packbits`` of the unknown cells, or None when every cell is known."""
    unknown_cells: int = 0
    source: str | None = None
    """Where the map came from (``grid``, ``ros_occupancy_grid``, ``ros_map_server``, ...); not hashed."""


def _bits(grid: NDArray[np.bool_]) -> bytes:
    return np.packbits(np.ascontiguousarray(grid, dtype=bool), axis=None).tobytes()


def pack(
    grid: NDArray[np.bool_],
    *,
    frame: Frame | None = None,
    unknown: NDArray[np.bool_] | None = None,
    source: str | None = None,
) -> PackedMap:
    """Canonical encoding of a bool ``(H, W)`` grid; the id hashes shape, cells, unknown cells and frame."""
    h, w = grid.shape
    cells = _bits(grid)
    if unknown is not None and not unknown.any():
        unknown = None
    unknown_bytes = None if unknown is None else _bits(unknown)
    if frame is None and unknown_bytes is None:
        digest = hashlib.sha256(b"gridplan-map-v1:%d:%d:" % (h, w) + cells).hexdigest()
    else:
        hasher = hashlib.sha256(b"gridplan-map-v2:%d:%d:" % (h, w) + cells)
        hasher.update(b":unknown:" + (unknown_bytes or b""))
        hasher.update(b":frame:" + (b"" if frame is None else frame.key()))
        digest = hasher.hexdigest()
    return PackedMap(
        digest,
        int(w),
        int(h),
        cells,
        int(np.count_nonzero(grid)),
        frame,
        unknown_bytes,
        0 if unknown is None else int(np.count_nonzero(unknown)),
        source,
    )


def unpack(width: int, height: int, cells: bytes) -> NDArray[np.bool_]:
    """The read-only bool grid back from :func:`pack`'s bytes."""
    bits = np.unpackbits(np.frombuffer(cells, dtype=np.uint8), count=width * height)
    grid = bits.view(np.bool_).reshape(height, width)  # the bits are 0 or 1: a bool view, not a second copy
    grid.flags.writeable = False
    return grid


def unpack_unknown(packed: PackedMap) -> NDArray[np.bool_] | None:
    """The unknown cells of a packed map, or None when all are known."""
    if packed.unknown is None:
        return None
    return unpack(packed.width, packed.height, packed.unknown)
