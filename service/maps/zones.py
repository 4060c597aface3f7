"""Speed zones as they travel to a worker inside a job's inputs (JSON-safe, small).

Each zone is its cost and its cells as zlib-compressed packed bits in base64: a zone of a
few hundred cells on a 2 M-cell map is a few hundred bytes, so it rides with the job and a
worker needs no database. ``key`` names the set, so a worker builds the zones' cost layer
once per set (:meth:`service.runner.problems.ProblemCache.costs`).
"""

from __future__ import annotations

import base64
import hashlib
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planners import inflation_layer

__all__ = ["cost_values", "decode_costmap", "decode_zones", "encode_zones"]


def encode_zones(zones: Sequence[tuple[float, NDArray[np.bool_]]]) -> dict[str, Any]:
    """``[(cost, mask)]`` as ``{"key", "zones": [{"cost", "cells"}]}``."""
    out = []
    for cost, mask in zones:
        bits = zlib.compress(np.packbits(np.ascontiguousarray(mask, dtype=bool).ravel()).tobytes(), 6)
        out.append({"cost": float(cost), "cells": base64.b64encode(bits).decode("ascii")})
    digest = hashlib.sha256(repr([(z["cost"], z["cells"]) for z in out]).encode()).hexdigest()[:32]
    return {"key": digest, "zones": out}


def decode_zones(payload: Mapping[str, Any], width: int, height: int) -> NDArray[np.float32]:
    """The zones' costs per cell (the maximum where zones overlap; 0 outside every zone)."""
    layer = np.zeros((height, width), dtype=np.float32)
    n = width * height
    for zone in payload["zones"]:
        bits = np.frombuffer(zlib.decompress(base64.b64decode(zone["cells"])), dtype=np.uint8)
        mask = np.unpackbits(bits, count=n).astype(bool).reshape(height, width)
        np.maximum(layer, np.where(mask, np.float32(zone["cost"]), np.float32(0)), out=layer)
    return layer


def cost_values(
    grid: NDArray[np.bool_],
    robot_radius: float,
    params: Mapping[str, Any],
    costmap: Callable[[str], NDArray[np.float32]] | None = None,
) -> NDArray[np.float32]:
    """A job's cost layer (Nav2's values per cell) from its ``cost`` inputs: the inflation costs when
    the request sent ``inflation_radius`` and ``cost_scaling_factor``, its speed ``zones``' costs and
    its ``costmaps`` (layer ids, their values from ``costmap``), the largest in each cell. What the
    worker plans on and what the pictures draw."""
    radius, scaling = params.get("inflation_radius"), params.get("cost_scaling_factor")
    if radius is not None and scaling is not None:
        values = inflation_layer(grid, robot_radius=robot_radius, inflation_radius=radius, cost_scaling_factor=scaling).values
    else:
        values = np.zeros(grid.shape, dtype=np.float32)
    zones = params.get("zones")
    if zones is not None:
        values = np.maximum(values, decode_zones(zones, grid.shape[1], grid.shape[0]))
    for layer_id in params.get("costmaps") or ():
        if costmap is None:
            raise RuntimeError(f"costmap {layer_id} is needed but nothing provides costmaps here")
        values = np.maximum(values, costmap(layer_id))
    return np.asarray(values, dtype=np.float32)


def decode_costmap(blob: bytes, width: int, height: int) -> NDArray[np.float32]:
    """A costmap layer's stored values (zlib-compressed ``uint8`` Nav2 costs, row-major)."""
    raw = np.frombuffer(zlib.decompress(blob), dtype=np.uint8)
    if raw.size != width * height:
        raise ValueError(f"a costmap of {raw.size} cells for a map of {width} x {height}")
    return raw.reshape(height, width).astype(np.float32)
