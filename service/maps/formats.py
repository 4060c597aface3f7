"""Decode the map formats of :mod:`planners.formats` from request bodies (JSON or multipart)."""

from __future__ import annotations

import numpy as np

from planners.errors import InvalidMap
from planners.formats.maps import MapData, parse_image, parse_movingai, parse_occupancy_grid, parse_ros_map

from ..api.schemas import FormatMap
from .jsonarrays import DataFault
from .packing import AXES_FRAMELESS, AXES_Y_UP, Frame, PackedMap, pack

__all__ = ["AXES_FRAMELESS", "AXES_Y_UP", "axes_of", "decode", "decode_upload", "pack_data"]


def axes_of(data: MapData) -> str:
    return AXES_Y_UP if data.has_frame else AXES_FRAMELESS


def pack_data(data: MapData) -> PackedMap:
    """A decoded map, frame and unknown cells included, as the value stored under its id."""
    frame = None
    if data.resolution is not None and data.origin is not None:
        frame = Frame.of(data.resolution, data.origin)
    return pack(data.grid, frame=frame, unknown=data.unknown, source=data.source)


def decode(body: FormatMap, max_cells: int) -> MapData:
    """A JSON-carried format map to grid and frame; ``invalid_map`` when a part is missing."""
    if body.format == "ros_occupancy_grid":
        if body.occupancy_grid is None:
            raise InvalidMap("format ros_occupancy_grid needs an 'occupancy_grid' object")
        msg, fault = body.occupancy_grid, body.occupancy_grid.get("data")
        if isinstance(fault, DataFault):  # read by the body parser: the checks before the values' first
            msg = {**msg, "data": np.zeros(fault.count, dtype=np.int8)}
        data = parse_occupancy_grid(msg, threshold=body.threshold, unknown_blocked=body.unknown_blocked, max_cells=max_cells)
        if isinstance(fault, DataFault):
            raise InvalidMap(fault.message)
        return data
    if body.text is None:
        raise InvalidMap("format movingai needs the .map file as 'text'")
    return parse_movingai(body.text, max_cells=max_cells)


def decode_upload(
    image: bytes,
    yaml_text: bytes | None,
    *,
    threshold: int,
    unknown_blocked: bool,
    image_threshold: float,
    max_cells: int,
) -> MapData:
    """A multipart upload: map_server YAML + its image, or a plain image (dark = blocked)."""
    if yaml_text is not None:
        return parse_ros_map(
            yaml_text, image, threshold=threshold, unknown_blocked=unknown_blocked, max_cells=max_cells
        )
    return parse_image(image, threshold=image_threshold, max_cells=max_cells)
