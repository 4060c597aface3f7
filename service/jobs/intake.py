"""What every kind's validation shares, before anything is stored: maps, units, points.

Every check a planner would make (map, points, clearance, algorithm, variant, parameters,
seed, timeout) runs before a job is stored, so bad input is refused with its code and no
job row is ever written for it. Here a request's map is resolved (preset, stored, inline
or a robot format, with its unknown cells blocked or freed), its units become cells
through the map's frame, and a blocked start or goal is moved to the nearest feasible
point within its tolerance. A kind (:mod:`service.jobs.kinds`) composes these.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from planners import (
    GoalBlocked,
    GoalOutOfBounds,
    InvalidParameter,
    PlanningError,
    Problem,
    StartBlocked,
    StartOutOfBounds,
    UnknownAlgorithm,
    get_algorithm,
)
from planners.disc import DiscGeometry
from planners.errors import RobotDoesNotFit
from planners.formats.maps import grid_to_world, world_to_grid
from planners.geometry import TOL, Geometry
from planners.matrix import component_of
from planners.params import build_params
from planners.tolerance import blocking_cells, nearest_feasible

from ..api.schemas import FormatMap, InlineMap, MapRef, PresetMap, StoredMap
from ..errors import NoMapFrame, NotFound, UnsupportedParameter
from ..maps.catalog import Catalog
from ..maps.formats import decode, pack_data
from ..maps.layers import RANKING, Applied, Layer, apply_layers
from ..maps.packing import Frame, PackedMap, pack, unpack, unpack_unknown
from ..settings import Settings
from .spec import JobSpec

if TYPE_CHECKING:  # the API's: a worker imports this module, and neither the database nor the guards
    from ..guards.auth import Caller
    from ..storage.layers import LayerBook

__all__ = ["Context", "Intake", "PointOutOfBounds", "ResolvedMap", "Units", "check_algorithm", "check_timeout", "disc_radius", "layers_cutting",
           "points_in_cells", "resolve_map", "settle"]

Point = tuple[float, float]
SEARCH_CELLS = 512.0
"""How far (cells) a refused start or goal looks for its nearest feasible point, at least."""


@dataclass(frozen=True)
class Context:
    """What validation reads: the settings and the maps."""

    settings: Settings
    catalog: Catalog
    layers: LayerBook | None = None
    """Map layers, where the service stores them."""
    caller: Caller | None = None
    """Who asks (a layer is its owner's); None: anyone."""


@dataclass(frozen=True)
class Intake:
    """One validated job, not stored yet: its spec, its map, and what the job row echoes."""

    spec: JobSpec
    packed: PackedMap
    preset: str | None
    frame: dict[str, Any] | None = None
    """``{"resolution", "origin", "axes"}`` for a map with a world frame, else None."""
    request: dict[str, Any] | None = None
    """Units, points and tolerances as sent, and the points in cells (the job's ``request``)."""


@dataclass(frozen=True)
class ResolvedMap:
    """A request's map: the preset's name, the packed map, its grid if already at hand,
    and a preset's own start and goal (None otherwise)."""

    preset: str | None
    packed: PackedMap
    grid: Any
    start: Any = None
    goal: Any = None
    layers: Applied | None = None
    """The layers the request named, applied (``packed`` is then the derived map)."""
    base: PackedMap | None = None
    """With layers: the map as stored, before they were applied."""

    def layers_request(self) -> dict[str, Any]:
        """``{"layers": ...}`` for a job's ``request`` when the request named layers, else nothing."""
        echo = self.layers_echo()
        return {} if echo is None else {"layers": echo}

    def layers_echo(self) -> dict[str, Any] | None:
        """What the job records of its layers: the map they were applied to and which did what."""
        if self.layers is None or self.base is None:
            return None
        a = self.layers
        return {
            "map_id": self.base.id,
            "applied": [lyr.summary() for lyr in (*a.blocking, *a.speed)],
            "expired": [lyr.summary() for lyr in a.expired],
        }

    @property
    def frame(self) -> dict[str, Any] | None:
        return None if self.packed.frame is None else self.packed.frame.to_dict()


def check_algorithm(algorithm: str, variant: str | None, params: dict[str, Any]) -> tuple[str | None, dict[str, Any]]:
    """The variant to run and the effective parameters (defaults included), or a typed refusal."""
    try:
        spec = get_algorithm(algorithm)
        params_cls = spec.params
    except (ImportError, SyntaxError):
        raise UnknownAlgorithm(f"algorithm {algorithm!r} is not available in this installation") from None
    checked = spec.check_variant(variant)
    built: Any = build_params(params_cls, params)  # the algorithm's own Params dataclass
    return checked, {f.name: getattr(built, f.name) for f in dataclasses.fields(built)}


def disc_radius(robot_radius: float | None, clearance: float, units: Units, packed: PackedMap) -> float | None:
    """A fleet kind's round robot (DESIGN §1b): its radius in cells, or None for the square model.

    ``robot_radius`` and ``clearance`` exclude each other (``invalid_parameter``); a radius the
    map cannot hold is ``robot_does_not_fit``."""
    if robot_radius is None:
        return None
    if clearance:
        raise InvalidParameter(
            "robot_radius (a round robot) and clearance (a square one) exclude each other: give one",
            details={"parameter": "robot_radius"},
        )
    radius = units.length(robot_radius)
    if 2 * radius >= min(packed.width, packed.height):
        raise RobotDoesNotFit(
            f"robot_radius {robot_radius:g} {units.name} does not fit in a {packed.width} x {packed.height}-cell map",
            details={"parameter": "robot_radius"},
        )
    return radius


def check_timeout(timeout_s: float | None, settings: Settings) -> float:
    timeout = settings.default_timeout_s if timeout_s is None else timeout_s
    if timeout > settings.max_timeout_s:
        raise InvalidParameter(
            f"timeout_s must be at most {settings.max_timeout_s}, got {timeout}",
            details={"parameter": "timeout_s"},
        )
    return float(timeout)


def resolve_map(ref: MapRef, unknown: str | None, ctx: Context, *, speed_zones: bool = False) -> ResolvedMap:
    """The request's map, with its unknown cells as ``unknown`` says (None: as stored) and the
    layers it names applied. ``speed_zones``: whether the kind ranks paths by cost (a speed layer
    named by a kind that does not is ``unsupported_parameter``; under ``"all"`` it is left out)."""
    found = _map_of(ref, ctx.settings, ctx.catalog)
    if unknown is not None:
        packed, grid = _with_unknown(found.packed, found.grid, unknown, ctx.catalog)
        found = dataclasses.replace(found, packed=packed, grid=grid)
    names = getattr(ref, "layers", None)
    if not names:
        return found
    layers = _named_layers(ref.id, names, ctx)  # type: ignore[union-attr]
    if not speed_zones:
        speed = [lyr for lyr in layers if lyr.kind in RANKING]
        if speed and names != "all":
            raise UnsupportedParameter(
                f"{speed[0].label} ranks paths by cost, which only POST /plan does; name it there",
                details={"parameter": "map.layers", "layer": speed[0].id},
            )
        layers = [lyr for lyr in layers if lyr.kind not in RANKING]
    applied = apply_layers(found.packed, found.grid, layers, dt.datetime.now(dt.UTC), ctx.catalog.derived)
    return dataclasses.replace(found, packed=applied.packed, grid=applied.grid, layers=applied, base=found.packed)


def _named_layers(map_id: str, names: Any, ctx: Context) -> list[Layer]:
    """The layers a request names that it may use on this map: its own (an admin's: any), posted
    on this map or on a version it was made from; any other is ``not_found``."""
    if ctx.layers is None:
        raise NotFound("this service keeps no map layers")
    caller = ctx.caller
    lineage = set(ctx.layers.ancestors(map_id))
    if names == "all":
        found = ctx.layers.of_map(map_id)
        return [lyr for lyr in found if caller is None or caller.may_see(lyr.owner)]
    wanted = list(dict.fromkeys(names))
    by_id = {lyr.id: lyr for lyr in ctx.layers.by_id(wanted)}
    out = []
    for lid in wanted:
        lyr = by_id.get(lid)
        if lyr is None or (caller is not None and not caller.may_see(lyr.owner)):
            raise NotFound(f"no layer with id {lid!r}", details={"parameter": "map.layers", "layer": lid})
        if lyr.map_id not in lineage:
            raise NotFound(
                f"layer {lid!r} belongs to map {lyr.map_id}, which is not map {map_id} nor a version it was made from",
                details={"parameter": "map.layers", "layer": lid},
            )
        out.append(lyr)
    return out


def _map_of(ref: MapRef, settings: Settings, catalog: Catalog) -> ResolvedMap:
    if isinstance(ref, PresetMap):
        entry = catalog.preset(ref.preset)
        return ResolvedMap(ref.preset, entry.packed, None, entry.preset.start, entry.preset.goal)
    if isinstance(ref, StoredMap):
        return ResolvedMap(None, catalog.stored(ref.id), None)
    if isinstance(ref, FormatMap):
        data = decode(ref, settings.max_cells)
        packed = pack_data(data)
        catalog.remember(packed)
        return ResolvedMap(None, packed, data.grid)
    assert isinstance(ref, InlineMap)
    packed, grid = catalog.inline(ref.grid)
    return ResolvedMap(None, packed, grid)


MAX_CUT_TRIALS = 8
"""Blocking layers tried one by one to name those that cut the way (more: all are named)."""


def layers_cutting(ctx: Context, found: ResolvedMap, problem: Problem) -> list[dict[str, Any]]:
    """The blocking layers that cut every way from the problem's start to its goal: none when
    the start reaches the goal, or when the map without layers does not connect them either.

    The connectivity labels of the geometry decide (the planners' own pre-check; for a round
    robot, its outer square's, a necessary condition), so this is a lookup on maps already
    prepared. Layers are tried one by one: those whose removal alone reconnects the two are
    named; when none does, every blocking layer is (they cut it together)."""
    applied, base = found.layers, found.base
    if applied is None or base is None or not applied.blocking:
        return []
    if _connected(problem.geometry, problem.start, problem.goal):
        return []
    clearance = problem.clearance
    radius = problem.robot_radius if problem.is_disc else None
    if not _connected(ctx.catalog.geometry(base, clearance, robot_radius=radius), problem.start, problem.goal):
        return []
    blocking = list(applied.blocking)
    if len(blocking) == 1 or len(blocking) > MAX_CUT_TRIALS:
        return [lyr.summary() for lyr in blocking]
    grid = unpack(base.width, base.height, base.cells)
    alone = []
    for lyr in blocking:
        others = grid.copy()
        for other in blocking:
            if other is not lyr:
                others |= other.mask(base.width, base.height)
        geo = Geometry(others, clearance) if radius is None else DiscGeometry(others, radius)
        if _connected(geo, problem.start, problem.goal):
            alone.append(lyr.summary())
    return alone or [lyr.summary() for lyr in blocking]


def _connected(geo: Geometry | DiscGeometry, start: Point, goal: Point) -> bool:
    pts = np.array([start, goal])
    if not (geo.in_bounds(pts).all() and geo.points_free(pts).all()):
        return False
    a, b = component_of(geo, start), component_of(geo, goal)
    return a == b != 0


def _with_unknown(packed: PackedMap, grid: Any, mode: str, catalog: Catalog) -> tuple[PackedMap, Any]:
    """The map with its unknown cells blocked or freed: itself when that changes nothing, else
    a derived map (same frame and unknown cells, another id) that is stored with the job."""
    unknown = unpack_unknown(packed)
    if unknown is None:
        return packed, grid
    base = unpack(packed.width, packed.height, packed.cells) if grid is None else grid
    derived = (base | unknown) if mode == "blocked" else (base & ~unknown)
    if np.array_equal(derived, base):
        return packed, base
    derived.flags.writeable = False
    out = pack(derived, frame=packed.frame, unknown=unknown, source=packed.source)
    catalog.remember(out)
    return out, derived


class Units:
    """The request's units: metres through the map's frame, or cells as they are."""

    def __init__(self, units: str, packed: PackedMap) -> None:
        self.metres = units == "metres"
        self.packed = packed
        self.frame: Frame | None = packed.frame
        if self.metres and self.frame is None:
            raise NoMapFrame(
                "units metres needs a map with a world frame (a ROS OccupancyGrid or map_server YAML); "
                f"map {packed.id} has none: send cells, or store the map with its frame",
            )
        self.scale = 1.0 if not self.metres or self.frame is None else self.frame.resolution
        self.name = "m" if self.metres else "cells"

    def length(self, value: float) -> float:
        return float(value) / self.scale

    def shown(self, value: float) -> float:
        """A length in cells back in the request's units."""
        return float(value) * self.scale

    def yaw(self, value: float | None) -> float | None:
        """A yaw in grid axes (radians, wrapped): in metres a map-frame yaw less the origin's yaw,
        in cells as it is (so a pose in cells is in grid axes throughout, like ``poses``)."""
        if value is None:
            return None
        origin_yaw = self.frame.origin[2] if self.metres and self.frame is not None else 0.0
        return float((float(value) - origin_yaw + math.pi) % (2 * math.pi) - math.pi)

    def point(self, value: Any, name: str) -> Point:
        """A point in cells; in metres, outside the map is ``*_out_of_bounds`` with the world bounds."""
        if not self.metres:
            return (float(value[0]), float(value[1]))
        assert self.frame is not None
        gx, gy = world_to_grid([value], self.frame.resolution, self.frame.origin)[0]
        w, h = self.packed.width, self.packed.height
        if not (-0.5 - TOL <= gx <= w - 0.5 + TOL and -0.5 - TOL <= gy <= h - 0.5 + TOL):
            cls = StartOutOfBounds if name == "start" else GoalOutOfBounds
            corners = grid_to_world(
                [(-0.5, -0.5), (w - 0.5, -0.5), (w - 0.5, h - 0.5), (-0.5, h - 0.5)],
                self.frame.resolution,
                self.frame.origin,
            )
            bounds = {
                "x_min": float(corners[:, 0].min()),
                "x_max": float(corners[:, 0].max()),
                "y_min": float(corners[:, 1].min()),
                "y_max": float(corners[:, 1].max()),
                "corners": corners.tolist(),
            }
            raise cls(
                f"{name} {list(value)} m is outside the map, which spans x {bounds['x_min']:.6g}..{bounds['x_max']:.6g} m "
                f"and y {bounds['y_min']:.6g}..{bounds['y_max']:.6g} m in the map frame",
                details={"world_bounds": bounds, "point": list(value)},
            )
        return (float(gx), float(gy))


class PointOutOfBounds(PlanningError):
    """A matrix, tour or agent point outside the map (``details``: which list, which index)."""

    code = "point_out_of_bounds"


def points_in_cells(units: Units, pts: list[Any], name: str, width: int, height: int) -> list[list[float]]:
    """A list of points (a matrix's, a tour's, agents') in cells; one outside the map is ``point_out_of_bounds``
    naming the list and the index."""
    out: list[list[float]] = []
    for i, p in enumerate(pts):
        try:
            x, y = units.point(p, "start")
        except PlanningError as exc:
            raise PointOutOfBounds(f"{name}[{i}] {list(p)} is outside the map", details={**exc.details, "list": name, "index": i}) from None
        if not (-0.5 <= x <= width - 0.5 and -0.5 <= y <= height - 0.5):
            raise PointOutOfBounds(
                f"{name}[{i}] {list(p)} is outside the map bounds [-0.5, {width - 0.5}] x [-0.5, {height - 0.5}] (cells)",
                details={"list": name, "index": i},
            )
        out.append([x, y])
    return out


def settle(
    catalog: Catalog,
    packed: PackedMap,
    grid: Any,
    clearance: float,
    start: Point,
    goal: Point,
    units: Units,
    *,
    start_tolerance: float,
    goal_tolerance: float,
) -> Problem:
    """The validated problem; a blocked start or goal moves to its nearest feasible point
    within its tolerance (else ``*_blocked`` with the nearest feasible distance)."""
    try:
        return catalog.problem(packed, clearance, start, goal, grid)
    except (StartBlocked, StartOutOfBounds, GoalBlocked, GoalOutOfBounds):
        pass
    geo = catalog.geometry(packed, clearance, grid)
    start = _settle(geo, packed, start, "start", start_tolerance, units, None)
    goal = _settle(geo, packed, goal, "goal", goal_tolerance, units, geo.component(start))
    return catalog.problem(packed, clearance, start, goal, grid)


def _settle(
    geo: Geometry,
    packed: PackedMap,
    point: Point,
    name: str,
    tolerance: float,
    units: Units,
    component: int | None,
) -> Point:
    """``point`` if feasible, else the nearest feasible point within ``tolerance`` (the one the
    start can reach first, for the goal), else ``*_blocked`` with the nearest feasible distance."""
    pts = np.array([point])
    in_map = -0.5 - TOL <= point[0] <= packed.width - 0.5 + TOL and -0.5 - TOL <= point[1] <= packed.height - 0.5 + TOL
    if not in_map:
        cls = StartOutOfBounds if name == "start" else GoalOutOfBounds
        raise cls(f"{name} {list(point)} is outside the map bounds [-0.5, {packed.width - 0.5}] x [-0.5, {packed.height - 0.5}]")
    in_bounds = bool(geo.in_bounds(pts)[0])
    if in_bounds and geo.points_free(pts)[0]:
        return point
    if not in_bounds and tolerance == 0:  # as the planner library says it: out of the shrunk bounds
        cls = StartOutOfBounds if name == "start" else GoalOutOfBounds
        raise cls(f"{name} {list(point)} is outside the map bounds {list(geo.bounds)} (clearance {geo.clearance:g})")
    if tolerance > 0:
        near = nearest_feasible(geo, point, component=component, max_distance=tolerance + TOL) if component else None
        if near is None:
            near = nearest_feasible(geo, point, max_distance=tolerance + TOL)
        if near is not None:
            return near.point
    # refused: say how far the nearest feasible point is (searched up to a bound, so a point
    # deep inside a large obstacle of a 16 M-cell map costs a bounded search)
    reach = max(4 * tolerance, SEARCH_CELLS)
    near = nearest_feasible(geo, point, max_distance=reach)
    blocked = StartBlocked if name == "start" else GoalBlocked
    distance = None if near is None else units.shown(near.distance)
    within = f"nothing feasible within its {name}_tolerance {units.shown(tolerance):g} {units.name}; "
    nearest = (
        f"no feasible point within {units.shown(reach):.6g} {units.name}"
        if distance is None
        else f"the nearest feasible point is {distance:.6g} {units.name} away"
    )
    raise blocked(
        f"{name} {list(point)} (cells) {_why(geo, packed, point)}; {within if tolerance > 0 else ''}{nearest}",
        details={
            "nearest_feasible_distance": distance,
            "nearest_feasible_point": None if near is None else list(near.point),
            "searched_up_to": units.shown(reach),
            "units": units.name,
        },
    )


def _why(geo: Geometry, packed: PackedMap, point: Point) -> str:
    """Why a point is blocked, naming unknown cells (ROS -1) when they are the reason."""
    d = geo.clearance
    cells = blocking_cells(geo.grid, d, point)
    inside = blocking_cells(geo.grid, 0.0, point)
    if len(cells) == 0:
        return (
            f"is closer than the clearance {d:g} (cells) to the map's edge"
            if not geo.in_bounds(np.array([point]))[0]
            else "is a pinch point between two diagonal obstacles"
        )
    what = "lies in a blocked cell" if len(inside) else f"is closer than the clearance {d:g} (cells) to a blocked cell"
    unknown = unpack_unknown(packed)
    if unknown is None:
        return what
    n_unknown = int(unknown[cells[:, 1], cells[:, 0]].sum())
    if n_unknown == len(cells):
        return f"{what}, and every cell blocking it is unknown (the map does not know it; send unknown: free to plan through unknown cells)"
    if n_unknown:
        return f"{what} ({n_unknown} of the {len(cells)} cells blocking it are unknown)"
    return what

