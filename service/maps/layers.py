"""Map layers (issue 24): what a layer covers, and a map as a plan sees it with its layers.

A layer never changes its map. A plan that names layers plans on a *derived* grid: the
map's blocked cells plus every keepout and obstacle cell of the layers in force (packed
like any map, so its id is the id of uploading that grid whole, and workers cache it like
one). Speed zones do not block: each gives its cells a Nav2 cost (DESIGN §1c), which the
plan's cost layer takes as the maximum of its own and the zones' (Nav2's layered costmap
combines its layers by maximum too).

A speed limit becomes the cost that makes a cell's factor ``1 + weight·c/252`` the time
it takes to cross it at that speed relative to full speed, ``1/speed``, where the weight
allows it (``c`` is capped at 252, so a factor above ``1 + weight`` is ranked as that).

A speed layer may also come from a Nav2 speed filter mask: an occupancy mask whose value
``v`` in 1..100 limits the speed to ``base + multiplier·v`` (percent, or m/s), and whose 0
and unknown cells have no limit (Nav2's ``SpeedFilter``). Each distinct value is a *level*
of the layer, with its own limit and cells.
"""

from __future__ import annotations

import datetime as dt
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planners import InvalidParameter
from planners.costs import LETHAL, MAX_NON_LETHAL, UNKNOWN
from planners.errors import InvalidMap
from planners.formats.maps import MapData

from ..errors import NoMapFrame, TooManyCells
from .changes import MAX_LISTED_POINTS, covered_cells
from .packing import PackedMap, pack, unpack, unpack_unknown
from .zones import decode_costmap

__all__ = [
    "RANKING",
    "Applied",
    "DerivedCache",
    "Layer",
    "MaskMismatch",
    "SpeedMask",
    "apply_layers",
    "cost_of_speed",
    "costmap_blocks",
    "costmap_values",
    "decoded_mask",
    "layer_cells",
    "mask_of",
    "nav2_costmap",
    "speed_cost",
    "speed_fraction",
    "speed_levels",
    "speed_mask_of",
]

BLOCKING = ("keepout", "obstacles")
RANKING = ("speed", "costmap")
"""Layers that rank paths by cost: only kinds that rank costs take them (a costmap's lethal cells
also block, as a keepout's do)."""


class MaskMismatch(InvalidParameter):
    """A keepout mask whose size is not its map's."""

    code = "mask_mismatch"


@dataclass(frozen=True)
class Layer:
    """A stored layer: which map, whose, what it covers (packed bits of the map's size)."""

    id: str
    map_id: str
    owner: str | None
    kind: str
    name: str | None
    cells: bytes
    covered: int
    speed: float | None
    cost: float | None
    definition: dict[str, Any]
    created_at: dt.datetime
    expires_at: dt.datetime | None
    levels: bytes | None = None
    """Per cell, zlib-compressed ``uint8``, row-major: a speed mask's level (0: no limit), or a
    costmap's Nav2 cost."""
    speeds: tuple[float, ...] | None = None
    """A speed mask's limit per level (level 1 first), as fractions of full speed."""
    _mask: list[NDArray[np.bool_]] = field(default_factory=list, compare=False, repr=False)
    _costs: list[NDArray[np.float32]] = field(default_factory=list, compare=False, repr=False)

    def expired(self, now: dt.datetime) -> bool:
        return self.expires_at is not None and self.expires_at <= now

    def mask(self, width: int, height: int) -> NDArray[np.bool_]:
        """The covered cells as a ``(height, width)`` grid (decoded once)."""
        if not self._mask:
            self._mask.append(unpack(width, height, self.cells))
        return self._mask[0]

    @property
    def blocks_any(self) -> bool:
        """Whether a costmap layer blocks a cell (its ``cells`` are the ones it blocks)."""
        return bool(self.cells.strip(b"\0"))  # packed bits: any bit set (at C speed)

    def costmap(self, width: int, height: int) -> NDArray[np.float32]:
        """A costmap layer's Nav2 costs per cell (decoded once)."""
        if not self._costs:
            assert self.levels is not None
            self._costs.append(decode_costmap(self.levels, width, height))
        return self._costs[0]

    def zone_costs(self, weight: float, width: int, height: int) -> list[tuple[float, NDArray[np.bool_]]]:
        """A speed layer's ``(Nav2 cost, cells)`` under ``weight``: one per level of a speed mask, else
        its one limit or cost over its cells (see the module docstring)."""
        if self.levels is None or self.speeds is None:
            return [(speed_cost(self, weight), self.mask(width, height))]
        levels = np.frombuffer(zlib.decompress(self.levels), dtype=np.uint8).reshape(height, width)
        return [(cost_of_speed(speed, weight), levels == k) for k, speed in enumerate(self.speeds, start=1)]

    @property
    def label(self) -> str:
        return f"{self.kind} layer {self.id}" + (f" ({self.name!r})" if self.name else "")

    def summary(self) -> dict[str, Any]:
        return {"id": self.id, "kind": self.kind, "name": self.name}


def layer_cells(body: Any, parent: PackedMap, max_cells: int) -> NDArray[np.bool_]:
    """The cells a layer request (a validated ``LayerRequest``) covers on ``parent``.

    Zones and polygons follow ``PATCH``'s rule (cell centres in the closed shape); a mask is a
    map of the same size whose blocked cells are the layer's. Refusals: ``no_map_frame``,
    ``change_out_of_bounds``, ``invalid_polygon``, ``empty_polygon``, ``too_many_cells``,
    ``mask_mismatch``, ``invalid_map`` (a mask that does not decode)."""
    w, h = parent.width, parent.height
    if body.mask is not None:
        return _mask_cells(body.mask, parent, max_cells)
    metres = body.units == "metres"
    if metres and parent.frame is None:
        raise NoMapFrame(f"units metres needs a map with a world frame; map {parent.id} has none: send the zones in cells")
    zones = body.zones if body.zones is not None else [_Polygon(p) for p in body.polygons]
    listed = sum(len(getattr(z, "cells", None) or getattr(z, "polygon", None) or ()) for z in zones)
    if listed > MAX_LISTED_POINTS:
        raise TooManyCells(
            f"the layer lists {listed} cells and vertices; at most {MAX_LISTED_POINTS} (use rectangles or polygons)",
            details={"listed": listed, "limit": MAX_LISTED_POINTS},
        )
    mask = np.zeros((h, w), dtype=bool)
    name = "zones" if body.zones is not None else "polygons"
    for index, zone in enumerate(zones):
        mask[covered_cells(zone, index, parent, metres, field=name)] = True
    return mask


@dataclass(frozen=True)
class _Polygon:
    polygon: Sequence[Sequence[float]]


def decoded_mask(mask: Any, max_cells: int) -> Any:
    from .formats import decode  # the schemas' module: imported where a mask is sent

    try:
        return decode(mask, max_cells)
    except InvalidMap as exc:
        raise InvalidMap(f"mask: {exc.message}") from None


def speed_mask_of(data: Any, parent: PackedMap, body: Any) -> SpeedMask:
    """A decoded mask (``MapData``) as a speed mask with the request's ``base``, ``multiplier``,
    ``speed_unit`` and ``max_speed``; ``invalid_parameter`` for a mask without occupancy values."""
    mask_of(data, parent)  # its size and frame
    if data.occupancy is None:
        raise InvalidParameter(
            "a speed mask needs occupancy values (Nav2's speed filter reads them): send it as ros_occupancy_grid, "
            "or upload its map_server YAML and image",
            details={"parameter": "mask"},
        )
    return speed_levels(
        data.occupancy,
        base=0.0 if body.base is None else float(body.base),
        multiplier=1.0 if body.multiplier is None else float(body.multiplier),
        unit=body.speed_unit,
        max_speed=body.max_speed,
    )


def costmap_values(data: Any, parent: PackedMap) -> NDArray[np.uint8]:
    """A decoded costmap mask (an OccupancyGrid's -1..100) as Nav2 costs on ``parent``, by
    :func:`planners.costs.from_occupancy`'s rule: ``v·2.52`` rounded (100 is 252, the dearest cost
    that blocks nothing), unknown 255."""
    mask_of(data, parent)  # its size and frame
    if data.occupancy is None:
        raise InvalidParameter(
            "a costmap needs occupancy values: send it as ros_occupancy_grid, or upload its map_server YAML and image",
            details={"parameter": "mask"},
        )
    occ = data.occupancy.astype(np.float64)
    return np.ascontiguousarray(np.where(occ < 0, UNKNOWN, np.rint(occ * 2.52)), dtype=np.uint8)


def nav2_costmap(msg: Any, parent: PackedMap, max_cells: int) -> NDArray[np.uint8]:
    """A ``nav2_msgs/Costmap`` as JSON (``metadata``: ``size_x``, ``size_y``, ``resolution``,
    ``origin``; row-major ``data`` from the origin, as an OccupancyGrid's) as its values on
    ``parent``: refused (``invalid_map``, ``mask_mismatch``) unless it is the map's size and frame."""
    if not isinstance(msg, dict) or not isinstance(msg.get("metadata"), dict):
        raise InvalidMap("costmap: a nav2_msgs/Costmap is an object with 'metadata' and 'data'")
    meta, data = msg["metadata"], msg.get("data")
    width, height = meta.get("size_x"), meta.get("size_y")
    for name, v in (("size_x", width), ("size_y", height)):
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise InvalidMap(f"costmap: metadata.{name} must be a positive integer, got {v!r}")
    if width * height > max_cells:
        raise TooManyCells(f"costmap: {width * height} cells, the limit is {max_cells}", details={"limit": max_cells})
    if not isinstance(data, list) or len(data) != width * height:
        raise InvalidMap(f"costmap: data must be a list of {width} x {height} = {width * height} values")
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= UNKNOWN for v in data):
        raise InvalidMap("costmap: data must be integers from 0 to 255 (Nav2's costs)")
    values = np.asarray(data, dtype=np.uint8).reshape(height, width)
    resolution = meta.get("resolution")
    if resolution is not None:
        from planners.formats.maps import _resolution  # the OccupancyGrid reader's check

        try:
            resolution = _resolution(resolution)
        except InvalidMap as exc:
            raise InvalidMap(f"costmap: {exc.message}") from None
    occupancy_like = MapData(values >= LETHAL, resolution, _pose_of(meta.get("origin")))
    mask_of(occupancy_like, parent)
    return np.ascontiguousarray(values)


def _pose_of(origin: Any) -> tuple[float, float, float] | None:
    if origin is None:
        return None
    from planners.formats.maps import _pose  # the OccupancyGrid reader's: a Pose or [x, y, yaw]

    try:
        return _pose(origin)
    except InvalidMap as exc:
        raise InvalidMap(f"costmap: {exc.message}") from None


def costmap_blocks(values: NDArray[np.uint8], unknown_blocked: bool) -> NDArray[np.bool_]:
    """The cells a costmap layer blocks: lethal ones (254), and unknown ones (255) when asked."""
    return np.asarray((values == LETHAL) | ((values == UNKNOWN) & unknown_blocked))


def _mask_cells(mask: Any, parent: PackedMap, max_cells: int) -> NDArray[np.bool_]:
    data = decoded_mask(mask, max_cells)
    cells = mask_of(data, parent)
    if data.unknown is not None and "unknown_blocked" not in mask.model_fields_set:
        cells = cells & ~data.unknown  # a mask's unknown cells are no zone unless said so
    return cells


def mask_of(data: Any, parent: PackedMap) -> NDArray[np.bool_]:
    """A decoded mask's blocked cells, refused (``mask_mismatch``) unless it has the map's size
    and, when both have a frame, the same resolution and origin."""
    if data.grid.shape != (parent.height, parent.width):
        raise MaskMismatch(
            f"the mask is {data.grid.shape[1]} x {data.grid.shape[0]} cells; map {parent.id} is {parent.width} x {parent.height}",
            details={"parameter": "mask", "width": parent.width, "height": parent.height},
        )
    if data.resolution is not None and data.origin is not None and parent.frame is not None:
        same = math.isclose(float(data.resolution), parent.frame.resolution, rel_tol=1e-9) and all(
            math.isclose(float(a), float(b), abs_tol=1e-9) for a, b in zip(data.origin, parent.frame.origin, strict=False)
        )
        if not same:
            raise MaskMismatch(
                f"the mask's frame (resolution {data.resolution}, origin {list(data.origin)}) is not the map's "
                f"(resolution {parent.frame.resolution}, origin {list(parent.frame.origin)})",
                details={"parameter": "mask"},
            )
    return np.asarray(data.grid, dtype=bool)


def speed_fraction(body: Any) -> float | None:
    """A speed layer's limit as a fraction of full speed (capped at 1), or None."""
    if body.kind != "speed" or body.speed_limit is None:
        return None
    if body.speed_unit == "percent":
        return float(body.speed_limit) / 100.0
    return min(1.0, float(body.speed_limit) / float(body.max_speed))


def cost_of_speed(speed: float, weight: float) -> float:
    """The Nav2 cost that makes crossing a cell at ``speed`` (a fraction of full speed) cost its time."""
    if weight <= 0:
        return 0.0
    return float(min(MAX_NON_LETHAL, MAX_NON_LETHAL * (1.0 / speed - 1.0) / weight))


def speed_cost(layer: Layer, weight: float) -> float:
    """The Nav2 cost of a speed zone's cells under ``weight`` (see the module docstring)."""
    if layer.cost is not None:
        return float(layer.cost)
    assert layer.speed is not None
    return cost_of_speed(layer.speed, weight)


@dataclass(frozen=True)
class SpeedMask:
    """A speed mask decoded: each cell's level and each level's limit."""

    levels: NDArray[np.uint8]
    speeds: tuple[float, ...]

    @property
    def covered(self) -> NDArray[np.bool_]:
        return np.asarray(self.levels > 0)

    def packed_levels(self) -> bytes:
        return zlib.compress(np.ascontiguousarray(self.levels).tobytes(), 6)


def speed_levels(
    occupancy: NDArray[np.integer], *, base: float, multiplier: float, unit: str, max_speed: float | None
) -> SpeedMask:
    """Nav2's speed filter on an occupancy mask (-1 unknown, 0..100): a value ``v`` in 1..100 limits the
    speed to ``base + multiplier·v`` (percent of full speed, or m/s over ``max_speed``); 0 and unknown
    have none. A value whose limit is not above 0 (or, in percent, above 100) is refused, naming it:
    Nav2 would ignore it with a warning, which a service should not do silently."""
    values = np.asarray(occupancy)
    present = np.unique(values[values > 0])
    levels = np.zeros(values.shape, dtype=np.uint8)
    speeds: list[float] = []
    for v in present.tolist():
        limit = base + multiplier * v
        if limit <= 0 or (unit == "percent" and limit > 100):
            shown = f"{limit:g} %" if unit == "percent" else f"{limit:g} m/s"
            raise InvalidParameter(
                f"mask value {v} gives a speed limit of {shown} (base {base:g} + multiplier {multiplier:g} × {v}); "
                + ("a limit in percent must be in (0, 100]" if unit == "percent" else "a limit must be above 0")
                + ": change base or multiplier, or paint those cells 0 (no limit)",
                details={"parameter": "mask", "value": int(v), "limit": limit},
            )
        speeds.append(limit / 100.0 if unit == "percent" else min(1.0, limit / float(max_speed or 1.0)))
        levels[values == v] = len(speeds)
    return SpeedMask(levels, tuple(speeds))


@dataclass(frozen=True)
class Applied:
    """A map with its layers: the grid plans see, and what each layer did."""

    packed: PackedMap
    """The derived map (the map itself when no layer blocks a free cell)."""
    grid: NDArray[np.bool_] | None
    """The derived grid when at hand (None: unpack ``packed`` if needed)."""
    blocking: tuple[Layer, ...]
    """Keepout and obstacle layers in force, and costmaps with lethal cells (each blocks its cells)."""
    speed: tuple[Layer, ...]
    """Speed zones and costmaps in force (the layers that rank paths by cost)."""
    expired: tuple[Layer, ...]


DerivedCache = Callable[[tuple[str, ...], Callable[[], PackedMap]], PackedMap]
"""``(key, build) -> the derived map``: where the API keeps derived maps, so a fleet's requests on
one map and layer set neither unpack, nor OR, nor hash its grid again."""


def apply_layers(
    packed: PackedMap, grid: Any, layers: Sequence[Layer], now: dt.datetime, cache: DerivedCache | None = None
) -> Applied:
    """``packed`` as a plan naming ``layers`` sees it at ``now`` (expired layers skipped)."""
    live = [lyr for lyr in layers if not lyr.expired(now)]
    expired = tuple(lyr for lyr in layers if lyr.expired(now))
    blocking = tuple(lyr for lyr in live if lyr.kind in BLOCKING or (lyr.kind == "costmap" and lyr.blocks_any))
    speed = tuple(lyr for lyr in live if lyr.kind in RANKING)
    if not blocking:
        return Applied(packed, grid, blocking, speed, expired)
    key = (packed.id, *sorted(lyr.id for lyr in blocking))
    derived = _derived(packed, grid, blocking) if cache is None else cache(key, lambda: _derived(packed, grid, blocking))
    return Applied(derived, grid if derived.id == packed.id else None, blocking, speed, expired)


def _derived(packed: PackedMap, grid: Any, blocking: Sequence[Layer]) -> PackedMap:
    base = unpack(packed.width, packed.height, packed.cells) if grid is None else grid
    derived = base.copy()
    for lyr in blocking:
        derived |= lyr.mask(packed.width, packed.height)
    if np.array_equal(derived, base):
        return packed
    return pack(derived, frame=packed.frame, unknown=unpack_unknown(packed), source=packed.source)
