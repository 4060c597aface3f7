"""The API's pydantic schemas (request and response families), apart from the tables.

Numbers are strict (``"1"`` and ``true`` are not numbers here) and finite (NaN and
infinities are refused); unknown fields are refused, so a typo is an error, not a
silently ignored option.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    SerializerFunctionWrapHandler,
    StrictBool,
    Tag,
    TypeAdapter,
    ValidationError,
    ValidatorFunctionWrapHandler,
    WrapSerializer,
    WrapValidator,
)
from pydantic_core import InitErrorDetails

from planners import ALGORITHMS
from planners.formats.maps import grid_to_world
from planners.formats.presets import PRESET_NAMES

from ..maps.jsonarrays import GridFault, GridProblem
from .poses import nav_path_of, poses_of, world_poses_of

__all__ = [
    "PLAN_ALGORITHMS",
    "AlgorithmInfo",
    "Grid",
    "Health",
    "InlineMap",
    "Job",
    "JobError",
    "JobRequest",
    "JobResult",
    "JobTimings",
    "Kinematics",
    "MapCreate",
    "MapDetail",
    "MapInfo",
    "MapRef",
    "PlanAlgorithmName",
    "PlanRequest",
    "Point",
    "Pose",
    "PresetInfo",
    "PresetMap",
    "Problem",
    "Readiness",
    "StoredMap",
    "cell_accepts",
]

SEED_MAX = 2**32 - 1
MAX_MAP_LAYERS = 32
"""Layers one request may name."""

Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Point = Annotated[
    tuple[Number, Number],
    Field(
        description="`[x, y]`: in cells (x the column, y the row), or with `units: metres` in metres in the map frame."
    ),
]
Pose = Annotated[
    tuple[Number, ...],
    Field(
        min_length=2,
        max_length=3,
        description="`[x, y]` or `[x, y, yaw]`: x, y as a point (cells, or metres with `units: metres`); yaw in "
        "radians, counter-clockwise from +x in the map frame (grid axes for a map without a frame). A yaw "
        "that is not a finite number is 422 `invalid_yaw`.",
    ),
]
NonNegative = Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)]
Positive = Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)]
UnitsName = Literal["cells", "metres"]
UnknownMode = Literal["blocked", "free"]
# 0 or 1 (JSON's 0.0 and 1.0 are the same numbers), or a boolean.
Cell = StrictBool | Annotated[float, Field(strict=True, ge=0, le=1, multiple_of=1)]
Row = Annotated[list[Cell], Field(min_length=1)]
_LEVELS: dict[str, TypeAdapter[Any]] = {
    "cell": TypeAdapter(Cell),
    "row": TypeAdapter(Row),
    "grid": TypeAdapter(Annotated[list[Row], Field(min_length=1)]),
}


def cell_accepts(value: Any) -> bool:
    """Whether a (JSON-decoded) value is a valid cell: the body parser asks for spellings it does not know."""
    try:
        _LEVELS["cell"].validate_python(value)
    except ValidationError:
        return False
    return True


def grid_errors(problems: list[GridProblem]) -> list[InitErrorDetails]:
    """The pydantic errors lists would have had for the problems the body parser found."""
    out: list[InitErrorDetails] = []
    for p in problems:
        try:
            _LEVELS[p.level].validate_python(p.value)
        except ValidationError as exc:
            for e in exc.errors():
                out.append(InitErrorDetails(type=e["type"], loc=(*p.loc, *e["loc"]), input=e["input"], ctx=e.get("ctx", {})))
    return out


def _grid_in(value: Any, handler: ValidatorFunctionWrapHandler) -> Any:
    """A grid the body parser read (service.maps.jsonarrays) is a checked numpy array already, or
    a fault that raises the errors lists would have raised; lists are validated cell by cell."""
    if isinstance(value, np.ndarray):
        return value
    if isinstance(value, GridFault):
        if value.problems:
            raise ValidationError.from_exception_data("Grid", grid_errors(value.problems))
        return value  # not rectangular: refused where the grid is parsed, as lists are
    return handler(value)


def _grid_out(value: Any, handler: SerializerFunctionWrapHandler) -> Any:
    return value.tolist() if isinstance(value, np.ndarray) else handler(value)


Grid = Annotated[
    list[Row],
    Field(
        min_length=1,
        description="Rows of cells, row 0 first: `grid[y][x]`; 1 (or true) is blocked, 0 free. All rows the same length.",
    ),
    WrapValidator(_grid_in),
    WrapSerializer(_grid_out),
]
AlgorithmName = Literal[ALGORITHMS]  # type: ignore[valid-type]
PLAN_ALGORITHMS: tuple[str, ...] = (*ALGORITHMS, "hybrid")
"""What ``POST /plan`` runs: the polyline planners, and Hybrid-A* for vehicles (``planners.vehicles``)."""
PlanAlgorithmName = Literal[PLAN_ALGORITHMS]  # type: ignore[valid-type]
PresetName = Literal[PRESET_NAMES]  # type: ignore[valid-type]
JobStatusName = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class InlineMap(_Strict):
    """A grid sent with the request (stored under its content hash)."""

    grid: Grid


class StoredMap(_Strict):
    """A map stored earlier with `POST /maps`."""

    id: Annotated[
        str,
        Field(
            min_length=1,
            max_length=64,
            description="The map id returned by `POST /maps`.",
        ),
    ]
    layers: (
        Annotated[list[Annotated[str, Field(min_length=1, max_length=40)]], Field(max_length=MAX_MAP_LAYERS)]
        | Literal["all"]
        | None
    ) = Field(
        None,
        description="Layers of this map (`POST /maps/{id}/layers`, or of a version it was made from) to plan with: "
        "keepout zones and obstacles block their cells, speed zones make theirs costlier (`POST /plan`). "
        '`"all"`: every layer of yours on it that has not expired. An expired obstacle layer is skipped '
        "and named in the job's `request.layers`; an unknown id is 404 `not_found`.",
    )


class PresetMap(_Strict):
    """One of the paper's environments (`GET /presets`)."""

    preset: PresetName


MapFormatName = Literal["ros_occupancy_grid", "movingai"]


class FormatMap(_Strict):
    """A map in a format robots already have, sent as JSON.

    `ros_occupancy_grid`: `occupancy_grid` is a `nav_msgs/OccupancyGrid` as JSON
    (`info.width`, `info.height`, `info.resolution`, `info.origin` as a Pose or `[x, y, yaw]`,
    row-major `data`, -1 unknown, 0..100). Grid row 0 is the row at the origin (lowest world y).
    `movingai`: `text` is a MovingAI `.map` file; row 0 is its first map line.
    """

    format: MapFormatName = Field(description="Which format the map is in.")
    occupancy_grid: dict[str, Any] | None = Field(
        None, description="The OccupancyGrid message (format ros_occupancy_grid)."
    )
    text: Annotated[str, Field(max_length=50_000_000)] | None = Field(
        None, description="The .map text (format movingai)."
    )
    threshold: Annotated[int, Field(strict=True, ge=1, le=100)] = Field(
        50, description="Occupancy at or above which a known cell is blocked."
    )
    unknown_blocked: StrictBool = Field(True, description="Whether unknown cells (-1) are blocked.")


def _map_kind(value: Any) -> str | None:
    """Which map form a request uses, by the key it has (``grid``, ``id``, ``preset`` or ``format``)."""
    keys = (
        value.keys()
        if isinstance(value, Mapping)
        else (set(type(value).model_fields) if isinstance(value, BaseModel) else ())
    )
    for kind in ("grid", "id", "preset", "format"):
        if kind in keys:
            return kind
    return None


MapRef = Annotated[
    Annotated[InlineMap, Tag("grid")]
    | Annotated[StoredMap, Tag("id")]
    | Annotated[PresetMap, Tag("preset")]
    | Annotated[FormatMap, Tag("format")],
    Discriminator(
        _map_kind,
        custom_error_type="invalid_map",
        custom_error_message="map must have one of the keys grid, id, preset or format",
    ),
]


class Kinematics(_Strict):
    """A vehicle that cannot turn on the spot (DESIGN §1d): `algorithm: hybrid` only."""

    model: Literal["dubins", "reeds_shepp"] = Field(
        description="`dubins` drives forward only; `reeds_shepp` also in reverse (Smac's motion_model_for_search). "
        "Another name is 422 `unknown_model`."
    )
    min_turning_radius: Positive = Field(
        description="Minimum turning radius, in `units` (> 0, else 422 `invalid_radius`)."
    )
    reverse_penalty: Annotated[float, Field(strict=True, ge=1, allow_inf_nan=False)] = Field(
        2.1, description="Cost factor of driving in reverse (Smac's reverse_penalty, >= 1)."
    )
    change_penalty: NonNegative = Field(
        0.2, description="Added cost of a change of direction (Smac's change_penalty)."
    )
    non_straight_penalty: Annotated[float, Field(strict=True, ge=1, allow_inf_nan=False)] = Field(
        1.25, description="Cost factor of turning (Smac's non_straight_penalty, >= 1)."
    )


class CostModel(_Strict):
    """Nav2's inflation costs computed from the map (DESIGN §1c): what `astar` and `thetastar` minimise."""

    inflation_radius: Positive | None = Field(
        None,
        description="How far from the obstacles costs reach, in `units` (Nav2's `inflation_radius`; "
        "default 0.55 with `units: metres`, required in cells).",
    )
    cost_scaling_factor: NonNegative | None = Field(
        None,
        description="How fast the cost falls off with distance, per unit of `units` (Nav2's "
        "`cost_scaling_factor`; default 10 per metre with `units: metres`, required in cells).",
    )
    weight: NonNegative = Field(
        2.0,
        description="How much a unit of cost weighs against a unit of length: the path's cost is "
        "the integral of `1 + weight·cost/252` (Smac's `cost_travel_multiplier`, default 2). 0 is length.",
    )


class PlanRequest(_Strict):
    """A planning request: a map, two points, an algorithm and its settings."""

    map: MapRef
    start: Pose | None = Field(
        None,
        description="Start `[x, y]` or pose `[x, y, yaw]`; optional for a preset (its own is used). "
        "`hybrid` needs the yaw (422 `missing_start_yaw`).",
    )
    goal: Pose | None = Field(
        None,
        description="Goal `[x, y]` or pose `[x, y, yaw]`; optional for a preset. With a yaw, the result's last "
        "pose has it (for `hybrid`: within `yaw_tolerance`).",
    )
    algorithm: PlanAlgorithmName = Field(
        "mpso",
        description="`mga`, `mpso` (the paper's MGA* and MPSO*), the baselines `astar`, `thetastar`, `exact`, "
        "or `hybrid` (Hybrid-A* for a vehicle with `kinematics`).",
    )
    kinematics: Kinematics | None = Field(
        None,
        description="`hybrid` only (required there): the vehicle's model and turning radius. On another "
        "algorithm: 422 `unsupported_parameter`.",
    )
    robot_radius: Positive | None = Field(
        None,
        description="A round robot (DESIGN §1b): a disc of this radius in `units` (> 0), judged by its Euclidean "
        "distance to the blocked cells instead of `clearance`'s square (give one or the other). `exact` "
        "reports the true optimum of segments and arcs (`result.optimum`, `result.arcs`) beside its "
        "polyline's `length`; `astar` and `thetastar` plan on the disc's grid graph; `hybrid` takes it "
        "as the vehicle's footprint. `mga`/`mpso`: 422 `unsupported_parameter`; a radius no point of the "
        "map can hold: 422 `robot_does_not_fit`; tolerances with it: 422 `unsupported_parameter`.",
    )
    footprint: Annotated[list[Annotated[list[Number], Field(min_length=2, max_length=2)]], Field(min_length=3, max_length=64)] | None = Field(
        None,
        description="`hybrid` only: the vehicle's outline, a simple polygon `[[x, y], ...]` in the robot's frame "
        "(x forward, in `units`; Nav2's `footprint`), else 422 `invalid_footprint`. Give it or `robot_radius`.",
    )
    yaw_tolerance: Annotated[float, Field(strict=True, ge=0, le=3.1416, allow_inf_nan=False)] = Field(
        0.0, description="`hybrid` only: how far (radians) the final yaw may be from the goal's."
    )
    variant: Annotated[str, Field(max_length=32)] | None = Field(
        None,
        description="`enhanced` (default) or `paper` for mga/mpso; baselines have none (`GET /algorithms`).",
    )
    params: dict[str, Any] = Field(
        default_factory=dict,
        description="Algorithm parameters; names and bounds in `GET /algorithms`.",
    )
    clearance: NonNegative = Field(0.0, description="Safety distance d >= 0 (the robot's radius), in `units`.")
    cost: CostModel | None = Field(
        None,
        description="Rank paths by Nav2's inflation costs (DESIGN §1c; the robot radius is `clearance`, or "
        "hybrid's footprint): "
        "`astar` returns the 8-connected path of least cost, `thetastar` that path with the shortcuts that "
        "lower its cost; `hybrid` weighs each move by the cost of the cell it ends in (as Smac does, the "
        "footprint's inscribed radius as the robot's); the other planners plan as without it. The result "
        "reports `cost` either way.",
    )
    units: UnitsName = Field(
        "cells",
        description="`cells` (grid units), or `metres`: `start`, `goal`, `clearance` and the tolerances are in "
        "the map frame (the map needs a frame: a ROS map, else 422 `no_map_frame`).",
    )
    goal_tolerance: NonNegative = Field(
        0.0,
        description="When the goal is blocked (in an obstacle or closer than `clearance` to one), plan to the "
        "nearest feasible point at most this far from it (in `units`; Nav2's `tolerance`). Reported as "
        "`result.goal_used`.",
    )
    start_tolerance: NonNegative = Field(
        0.0, description="The same for a start inside an obstacle's clearance; reported as `result.start_used`."
    )
    unknown: UnknownMode | None = Field(
        None,
        description="How to treat the map's unknown cells (ROS -1) for this request: `blocked` or `free`; "
        "default: as the map was stored.",
    )
    seed: Annotated[int, Field(strict=True, ge=0, le=SEED_MAX)] | None = Field(
        None, description="Random seed; generated and stored when absent."
    )
    timeout_s: Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)] | None = Field(
        None,
        description="Planning deadline in seconds (anytime planners return their best path at the deadline).",
    )
    priority: Literal["interactive", "batch"] = Field(
        "interactive",
        description="`interactive` jobs are taken before `batch` ones; among keys, waiting work is served in turn.",
    )


class JobResult(BaseModel):
    """What the planner produced."""

    planner_status: str = Field(description="The planner's own status: solved, deadline_reached, closed_environment, …")
    path: list[tuple[float, float]] | None
    length: float | None
    feasible: bool = Field(
        description="The path passed the geometry re-check (§1; for `hybrid` the §1d check of steps, curvature and "
        "swept footprint). A path that fails is withheld (`planner_status` `infeasible_path`)."
    )
    proven_optimal: bool = Field(False, description="True when the path is proven to be a shortest feasible path (`exact`).")
    poses: list[tuple[float, float, float]] | None = Field(
        None,
        description="`[x, y, yaw]` per vertex of `path` (cells; yaw in grid axes). A vertex takes its outgoing "
        "segment's heading, the last one the goal's yaw when given, else its incoming heading (Nav2's "
        "convention). `hybrid`: the planner's dense poses, the first at the start yaw.",
    )
    world_poses: list[tuple[float, float, float]] | None = Field(
        None, description="`poses` in metres, yaw in the map frame (the origin's yaw added), for a map with a frame."
    )
    reverse: list[bool] | None = Field(
        None, description="`hybrid` only: per pose, whether the motion into it is in reverse (`reeds_shepp`)."
    )
    nav_path: dict[str, Any] | None = Field(
        None,
        description="The path as a `nav_msgs/Path` in JSON, for a map with a frame: `header.frame_id` `map`, "
        "`poses[]` of `geometry_msgs/PoseStamped` (`pose.position{x,y,z}` in metres, `pose.orientation{x,y,z,w}` "
        "the quaternion of the yaw).",
    )
    optimum: float | None = Field(
        None,
        description="`exact` with `robot_radius`: the true shortest length for the disc (segments tangent to arcs "
        "around convex corners, cells); `length` is the returned polyline's, a little longer.",
    )
    optimum_m: float | None = Field(None, description="`optimum` in metres, for a map with a frame.")
    arcs: list[tuple[float, float, float, float, float]] | None = Field(
        None, description="With `optimum`: its arcs, `[centre x, centre y, radius, start angle, signed sweep]` (cells, radians)."
    )
    cost: float | None = Field(
        None,
        description="With `cost`: the path's cost, the integral of `1 + weight·cost/252` along it (DESIGN §1c), "
        "in cells (weight 0: the length).",
    )
    cost_m: float | None = Field(None, description="`cost` in metres, for a map with a frame.")
    min_clearance: float | None = Field(
        None,
        description="The smallest Euclidean distance from the path to a blocked cell (cells); null when none is "
        "within 64 cells of it.",
    )
    min_clearance_m: float | None = Field(None, description="`min_clearance` in metres, for a map with a frame.")
    search_cost: float | None = Field(
        None,
        description="`hybrid` only: the cost the search minimised (length with Smac's turning, reversing and "
        "direction-change penalties), in cells.",
    )
    iterations: int
    evaluations: int
    best_length_history: list[float | None]
    population_sizes: list[int]
    world_path: list[tuple[float, float]] | None = Field(
        None,
        description="The path in world metres (the map frame), for a map with a frame (ROS maps, stored or sent); "
        "`path` stays in grid units (x = column, y = row, row 0 at the origin).",
    )
    length_m: float | None = Field(None, description="`length` in metres, for a map with a frame.")
    start_used: tuple[float, float] | None = Field(
        None, description="The start the path begins at (cells): the nearest feasible point under `start_tolerance`."
    )
    goal_used: tuple[float, float] | None = Field(
        None, description="The goal the path ends at (cells): the nearest feasible point under `goal_tolerance`."
    )
    start_used_world: tuple[float, float] | None = Field(None, description="`start_used` in metres (map frame).")
    goal_used_world: tuple[float, float] | None = Field(None, description="`goal_used` in metres (map frame).")


class JobError(BaseModel):
    code: str
    message: str


class JobTimings(BaseModel):
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    queue_s: float | None = Field(description="From accepted to handed to a worker.")
    planning_s: float | None = Field(description="Inside the planner.")
    total_s: float | None = Field(description="From accepted to finished.")


class MapFrame(BaseModel):
    resolution: float = Field(description="Metres per cell.")
    origin: Annotated[list[float], Field(min_length=3, max_length=3)] = Field(
        description="`[x, y, yaw]` of the outer corner of cell (0, 0)."
    )
    axes: str = Field(description="The axis conventions of `path` and `world_path`.")


def world_path_of(path: Any, frame: Mapping[str, Any] | None) -> list[tuple[float, float]] | None:
    """A path in cells as world coordinates of the map frame (None without a frame)."""
    if not path or not frame:
        return None
    pts = grid_to_world(path, frame["resolution"], frame["origin"])
    return [(float(x), float(y)) for x, y in pts]


def _world_point(point: tuple[float, float] | None, frame: Mapping[str, Any] | None) -> tuple[float, float] | None:
    found = world_path_of([point], frame) if point is not None else None
    return None if found is None else found[0]


class LayerUse(BaseModel):
    id: str
    kind: str
    name: str | None = None


class JobLayers(BaseModel):
    """Which layers a job applied: the map they are over, those in force, those that had expired."""

    map_id: str = Field(description="The map as stored (the job's `map_id` is the map with the layers applied).")
    applied: list[LayerUse]
    expired: list[LayerUse]


class JobRequest(BaseModel):
    """The request's units, endpoints and tolerances as sent (the job's other fields are in cells)."""

    units: UnitsName = "cells"
    start: tuple[float, ...]
    goal: tuple[float, ...]
    clearance: float
    goal_tolerance: float = 0.0
    start_tolerance: float = 0.0
    unknown: UnknownMode | None = None
    kinematics: dict[str, Any] | None = None
    robot_radius: float | None = None
    footprint: list[list[float]] | None = None
    yaw_tolerance: float | None = None
    cost: dict[str, Any] | None = None
    layers: JobLayers | None = Field(None, description="The map layers the request named, when it named any.")


class Job(BaseModel):
    """A planning job, from `queued` to a terminal state."""

    id: str
    kind: Literal["plan"] = Field("plan", description="What the job computes (`plan`: one path; see `PlansJob`).")
    status: JobStatusName
    algorithm: str
    variant: str | None
    seed: int
    params: dict[str, Any]
    map_id: str
    preset: str | None
    start: tuple[float, float]
    goal: tuple[float, float]
    start_yaw: float | None = Field(None, description="The start's yaw in grid axes (radians), when given.")
    goal_yaw: float | None = Field(None, description="The goal's yaw in grid axes (radians), when given.")
    clearance: float
    timeout_s: float
    attempts: int
    result: JobResult | None
    error: JobError | None
    timings: JobTimings
    frame: MapFrame | None = Field(None, description="The world frame of the map (ROS maps, stored or sent).")
    request: JobRequest | None = Field(
        None, description="Units, endpoints and tolerances as sent; `start` and `goal` above are in cells."
    )

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> Job:
        created, started, finished = (
            row["created_at"],
            row["started_at"],
            row["finished_at"],
        )
        res = row["result"]
        frame = row.get("frame")
        request = row.get("request")
        used_start, used_goal = (row["start_x"], row["start_y"]), (row["goal_x"], row["goal_y"])
        length = None if res is None else res.get("length")
        inputs = row.get("inputs") or {}
        start_yaw, goal_yaw = inputs.get("start_yaw"), inputs.get("goal_yaw")
        poses = None if res is None else res.get("poses") or poses_of(res.get("path"), start_yaw, goal_yaw)
        world_poses = world_poses_of(poses, frame)
        return cls(
            frame=None if frame is None else MapFrame(**frame),
            request=None if request is None else JobRequest(**{k: v for k, v in request.items() if k in _REQUEST_KEYS}),
            id=row["id"],
            status=row["status"],
            algorithm=row["algorithm"],
            variant=row["variant"],
            seed=row["seed"],
            params=row["params"] or {},
            map_id=row["map_id"],
            preset=row["preset"],
            start=tuple(request["start_cells"]) if request else used_start,
            goal=tuple(request["goal_cells"]) if request else used_goal,
            start_yaw=start_yaw,
            goal_yaw=goal_yaw,
            clearance=row["clearance"],
            timeout_s=row["timeout_s"],
            attempts=row["attempts"],
            result=None
            if res is None
            else JobResult(
                planner_status=res["status"],
                path=res.get("path"),
                length=res.get("length"),
                feasible=bool(res.get("feasible")),
                proven_optimal=bool(res.get("proven_optimal", False)),
                poses=poses,
                world_poses=world_poses,
                reverse=res.get("reverse"),
                nav_path=nav_path_of(world_poses),
                search_cost=res.get("search_cost"),
                optimum=res.get("optimum"),
                optimum_m=_scaled(res.get("optimum"), frame),
                arcs=res.get("arcs"),
                cost=res.get("cost"),
                cost_m=_scaled(res.get("cost"), frame),
                min_clearance=res.get("min_clearance"),
                min_clearance_m=_scaled(res.get("min_clearance"), frame),
                iterations=res.get("iterations", 0),
                evaluations=res.get("evaluations", 0),
                best_length_history=res.get("best_length_history", []),
                population_sizes=res.get("population_sizes", []),
                world_path=world_path_of(res.get("path"), frame),
                length_m=None if frame is None or length is None else length * frame["resolution"],
                start_used=used_start,
                goal_used=used_goal,
                start_used_world=_world_point(used_start, frame),
                goal_used_world=_world_point(used_goal, frame),
            ),
            error=None
            if row["error_code"] is None
            else JobError(
                code=row["error_code"],
                message=row["error_message"] or row["error_code"],
            ),
            timings=timings_of(created, started, finished, row["planning_s"]),
        )


def _scaled(value: float | None, frame: Mapping[str, Any] | None) -> float | None:
    """A length in cells in metres, on a map with a frame."""
    return None if frame is None or value is None else value * frame["resolution"]


def timings_of(created: Any, started: Any, finished: Any, planning_s: float | None) -> JobTimings:
    """A job's timings from its row's times (every kind answers them alike)."""
    return JobTimings(
        created_at=created,
        started_at=started,
        finished_at=finished,
        queue_s=None if started is None else (started - created).total_seconds(),
        planning_s=planning_s,
        total_s=None if finished is None else (finished - created).total_seconds(),
    )


_REQUEST_KEYS = frozenset(JobRequest.model_fields)


class MapCreate(_Strict):
    grid: Grid


def _create_kind(value: Any) -> str | None:
    kind = _map_kind(value)
    return kind if kind in ("grid", "format") else None


MapCreateBody = Annotated[
    Annotated[MapCreate, Tag("grid")] | Annotated[FormatMap, Tag("format")],
    Discriminator(
        _create_kind,
        custom_error_type="invalid_map",
        custom_error_message="the body must have a grid or a format",
    ),
]


class MapInfo(BaseModel):
    id: str = Field(description="SHA-256 of the grid's canonical encoding: the same grid always has the same id.")
    width: int
    height: int
    blocked_cells: int
    created_at: dt.datetime | None
    resolution: float | None = Field(
        None, description="Metres per cell (null for a map without a world frame). The id hashes it."
    )
    origin: Annotated[list[float], Field(min_length=3, max_length=3)] | None = Field(
        None, description="`[x, y, yaw]` of the outer corner of cell (0, 0) in the map frame, or null. The id hashes it."
    )
    axes: str | None = Field(None, description="The axis convention of the grid's rows.")
    unknown_cells: int = Field(0, description="Cells the source did not know (ROS -1); the id hashes which.")
    source: str | None = Field(
        None, description="Where the map came from: grid, ros_occupancy_grid, ros_map_server, image, movingai."
    )


class MapDetail(MapInfo):
    grid: list[list[int]]
    parent: str | None = Field(None, description="The map this version was made from by PATCH (null for a map uploaded whole).")
    change: dict[str, Any] | None = Field(
        None, description="The change that made this version, as sent (`units`, `changes`), with its `effect` (cells blocked, freed)."
    )


class PresetInfo(BaseModel):
    name: str
    description: str
    map_id: str
    width: int
    height: int
    blocked_cells: int
    start: tuple[float, float]
    goal: tuple[float, float]
    exact_length: float | None = Field(description="The exact optimum at clearance 0 (null for a closed environment).")


class AlgorithmInfo(BaseModel):
    name: str
    available: bool
    variants: list[str | None]
    default_variant: str | None
    params: dict[str, Any] = Field(description="JSON Schema of the algorithm's `params`.")
    kinematics: dict[str, Any] | None = Field(
        None, description="`hybrid`: JSON Schema of the request's `kinematics` (the vehicle's model, radius, penalties)."
    )


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    status: Literal["ready", "not_ready"]
    database: bool
    pool: dict[str, Any]


class Problem(BaseModel):
    """RFC 9457 problem details; `code` is the stable, machine-readable reason."""

    model_config = ConfigDict(extra="allow")

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    code: str
    instance: str | None = None
