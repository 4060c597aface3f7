"""Grids as stored values: a canonical byte encoding, its SHA-256 as the map id.

The same grid always gives the same bytes, hence the same id, so storing a map twice
stores it once and workers can cache maps (and their geometry) by id.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["PackedMap", "pack", "unpack"]


@dataclass(frozen=True)
class PackedMap:
    """A grid as ``(id, width, height, packbits bytes)``: small enough to send to a worker."""

    id: str
    width: int
    height: int
    cells: bytes
    blocked_cells: int


def pack(grid: NDArray[np.bool_]) -> PackedMap:
    """Canonical encoding of a bool ``(H, W)`` grid; the id hashes shape and cells."""
    h, w = grid.shape
    cells = np.packbits(np.ascontiguousarray(grid, dtype=bool), axis=None).tobytes()
    digest = hashlib.sha256(b"gridplan-map-v1:%d:%d:" % (h, w) + cells).hexdigest()
    return PackedMap(digest, int(w), int(h), cells, int(np.count_nonzero(grid)))


def unpack(width: int, height: int, cells: bytes) -> NDArray[np.bool_]:
    """The read-only bool grid back from :func:`pack`'s bytes."""
    bits = np.unpackbits(np.frombuffer(cells, dtype=np.uint8), count=width * height)
    grid = bits.astype(bool).reshape(height, width)
    grid.flags.writeable = False
    return grid
