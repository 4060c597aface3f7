"""``gridplan plan``: plan once from the command line and print one JSON object.

MAP is a JSON file (``{"grid": [[0, 1, ...], ...], "start": [x, y], "goal": [x, y]}``,
or a ROS ``nav_msgs/OccupancyGrid`` as JSON, bare or as ``"occupancy_grid"``), a ROS
map_server ``.yaml`` (with the image it names), a PNG/PGM image (dark = blocked), a
MovingAI ``.map`` file, or a preset name (``paper-env1``, ...). Points are grid cells, or with
``--units metres`` metres in the map frame of a ROS map; maps with a frame also print
``world_path`` and ``length_m``. Exit status: 0 with a
path, 1 when planning ends without one (closed environment, deadline, ...), 2 for bad
input; either way ``error.code`` carries the ../shared/DESIGN.md §4 code.

Usable on its own as ``python -m planners plan ...``; the ``gridplan`` console script
mounts the same sub-command beside the service's.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .api import plan
from .errors import InvalidMap, InvalidParameter, PlanningError
from .formats import maps
from .formats.presets import PRESET_NAMES, preset_info
from .problem import Problem
from .registry import ALGORITHMS
from .termination import Termination

__all__ = ["load_map", "load_problem", "main", "register"]


def _point(text: str) -> list[float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected X,Y, got {text!r}")
    try:
        return [float(parts[0]), float(parts[1])]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected X,Y numbers, got {text!r}") from exc


def _pose(text: str) -> list[float]:
    """``X,Y`` or ``X,Y,YAW`` (yaw in radians, finite)."""
    parts = text.split(",")
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,YAW, got {text!r}")
    try:
        out = [float(p) for p in parts]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected X,Y[,YAW] numbers, got {text!r}") from exc
    if not all(math.isfinite(v) for v in out):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return out


def _param(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def load_map(source: str) -> tuple[Any, maps.MapData | None, Any, Any]:
    """(grid, the map's data when it came in a robot format, file start, file goal) of MAP."""
    path = Path(source)
    if not path.is_file():
        raise InvalidParameter(f"MAP {source!r} is neither a preset ({', '.join(PRESET_NAMES)}) nor a readable file")
    suffix = path.suffix.lower()
    if suffix in (".png", ".pgm"):
        data = maps.parse_image(path.read_bytes())
        return data.grid, data, None, None
    if suffix in (".yaml", ".yml"):
        data = _ros_yaml(path)
        return data.grid, data, None, None
    text = path.read_text(encoding="utf-8", errors="replace")
    if suffix == ".map" or text.startswith("type "):
        data = maps.parse_movingai(text)
        return data.grid, data, None, None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidMap(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno})") from exc
    if isinstance(obj, dict) and "info" in obj and "data" in obj:  # a bare nav_msgs/OccupancyGrid
        obj = {"occupancy_grid": obj}
    if isinstance(obj, dict) and "occupancy_grid" in obj:
        data = maps.parse_occupancy_grid(obj["occupancy_grid"])
        return data.grid, data, obj.get("start"), obj.get("goal")
    if not isinstance(obj, dict) or "grid" not in obj:
        raise InvalidMap(f"{source}: expected an object with a 'grid' member or a ROS OccupancyGrid")
    return obj["grid"], None, obj.get("start"), obj.get("goal")


def load_problem(
    source: str,
    start: Sequence[float] | None,
    goal: Sequence[float] | None,
    clearance: float,
    *,
    units: str = "cells",
) -> Problem:
    """Build the problem from a preset name or a map file; ``units="metres"`` reads start,
    goal and clearance in the map frame (maps with a frame only)."""
    return _load(source, start, goal, clearance, units)[0]


def _load(
    source: str, start: Sequence[float] | None, goal: Sequence[float] | None, clearance: float, units: str
) -> tuple[Problem, maps.MapData | None]:
    if source in PRESET_NAMES:
        if units == "metres":
            raise InvalidParameter(f"--units metres needs a map with a world frame; the preset {source} has none")
        info = preset_info(source)
        return Problem.create(info.grid, start or info.start, goal or info.goal, clearance, name=source), None
    grid, data, file_start, file_goal = load_map(source)
    start, goal = start or file_start, goal or file_goal
    if start is None or goal is None:
        raise InvalidParameter("start and goal are needed: give --start X,Y and --goal X,Y")
    if units == "metres":
        if data is None or data.resolution is None or data.origin is None:
            raise InvalidParameter(f"--units metres needs a map with a world frame (ROS YAML or OccupancyGrid): {source}")
        start, goal = (tuple(p) for p in maps.world_to_grid([start, goal], data.resolution, data.origin))
        clearance = clearance / data.resolution
    return Problem.create(grid, start, goal, clearance, name=Path(source).name), data


def _ros_yaml(path: Path) -> maps.MapData:
    """A ROS map_server YAML and the image it names (relative to the YAML's folder)."""
    text = path.read_text(encoding="utf-8", errors="replace")
    meta = maps._load_yaml(text)
    image = meta.get("image")
    if not isinstance(image, str) or not (path.parent / image).is_file():
        raise InvalidMap(f"{path.name}: its 'image' ({image!r}) is not a readable file next to it")
    return maps.parse_ros_map(text, (path.parent / image).read_bytes())


def _run(args: argparse.Namespace) -> int:
    if args.algorithm == "hybrid":
        return _run_hybrid(args)
    try:
        if any(p is not None and len(p) > 2 for p in (args.start, args.goal)):
            raise InvalidParameter("a yaw (X,Y,YAW) is for --algorithm hybrid here; the service's POST /plan answers poses for every algorithm")
        problem, data = _load(args.map, args.start, args.goal, args.clearance, args.units)
        termination = Termination(timeout_s=args.timeout)
        result = plan(
            problem,
            args.algorithm,
            variant=args.variant,
            params=dict(args.param or []),
            seed=args.seed,
            termination=termination,
            precheck=not args.no_precheck,
        )
    except PlanningError as exc:
        print(json.dumps({"status": "invalid_input", "feasible": False, "length": None, "path": None, "seed": args.seed, "error": exc.to_dict()}))
        return 2
    out = result.to_dict()
    if data is not None and data.has_frame and result.path is not None:
        assert data.resolution is not None
        out["world_path"] = data.to_world(result.path).tolist()
        out["length_m"] = None if result.length is None else result.length * data.resolution
        out["frame"] = {"resolution": data.resolution, "origin": list(data.origin or ())}
    if args.no_path:
        out.pop("path")
        out.pop("world_path", None)
    print(json.dumps(out))
    return 0 if result.ok else 1


def _run_hybrid(args: argparse.Namespace) -> int:
    """Hybrid-A* (planners.vehicles): the vehicle from --model, --turning-radius and --robot-radius or
    --footprint, in --units; prints the poses (cells, grid-axes yaw), reverse flags, length and cost."""
    from .params import build_params
    from .vehicles import plan_vehicle
    from .vehicles.params import HybridParams

    try:
        if args.map in PRESET_NAMES:
            info = preset_info(args.map)
            grid, data, file_start, file_goal = info.grid, None, info.start, info.goal
        else:
            grid, data, file_start, file_goal = load_map(args.map)
        given_start, given_goal = args.start or file_start, args.goal or file_goal
        if given_start is None or given_goal is None or len(given_start) < 3:
            raise InvalidParameter("--algorithm hybrid needs --start X,Y,YAW (and --goal X,Y or X,Y,YAW)")
        start: list[float] = [float(v) for v in given_start]
        goal: list[float] = [float(v) for v in given_goal]
        if args.turning_radius is None:
            raise InvalidParameter("--algorithm hybrid needs --turning-radius R")
        footprint = None if args.footprint is None else json.loads(args.footprint)
        scale, yaw0 = 1.0, 0.0
        if args.units == "metres":
            if data is None or data.resolution is None or data.origin is None:
                raise InvalidParameter(f"--units metres needs a map with a world frame (ROS YAML or OccupancyGrid): {args.map}")
            scale, yaw0 = data.resolution, float((list(data.origin) + [0.0, 0.0, 0.0])[2])
            (sx, sy), (gx, gy) = maps.world_to_grid([start[:2], goal[:2]], data.resolution, data.origin)
            start, goal = [sx, sy, *start[2:]], [gx, gy, *goal[2:]]
        built = build_params(HybridParams, dict(args.param or []))
        res = plan_vehicle(
            _grid(grid), (start[0], start[1], start[2] - yaw0), (goal[0], goal[1], goal[2] - yaw0 if len(goal) > 2 else None),
            model=args.model, min_turning_radius=args.turning_radius / scale,
            robot_radius=None if args.robot_radius is None else args.robot_radius / scale,
            footprint=None if footprint is None else [[x / scale, y / scale] for x, y in footprint],
            goal_yaw_tolerance=args.yaw_tolerance, deadline_s=args.timeout or 10.0,
            headings=built.headings, analytic_ratio=built.analytic_ratio, max_nodes=built.max_nodes,
        )  # fmt: skip
    except (PlanningError, json.JSONDecodeError) as exc:
        error = exc.to_dict() if isinstance(exc, PlanningError) else {"code": "invalid_parameter", "message": f"--footprint is not JSON: {exc}"}
        print(json.dumps({"status": "invalid_input", "poses": None, "error": error}))
        return 2
    found = res.poses is not None and res.reverse is not None
    code = None if found else ("deadline_exceeded" if res.stopped == "deadline_exceeded" else
                               "no_path_found" if res.stopped == "node_limit" else "closed_environment")  # fmt: skip
    out: dict[str, Any] = {
        "status": "solved" if found else code, "algorithm": "hybrid", "model": args.model, "feasible": found,
        "length": res.length if found else None, "search_cost": res.cost if found else None,
        "poses": None if res.poses is None or args.no_path else res.poses.tolist(),
        "reverse": None if res.reverse is None or args.no_path else res.reverse.tolist(),
        "expansions": res.expansions, "elapsed_s": res.elapsed_s,
        "error": None if found else {"code": code, "message": res.message or code},
    }  # fmt: skip
    if found and data is not None and data.has_frame and res.poses is not None:
        assert data.resolution is not None
        out["length_m"] = res.length * data.resolution
        if not args.no_path:
            xy = data.to_world(res.poses[:, :2])
            yaw = (res.poses[:, 2] + yaw0 + math.pi) % (2 * math.pi) - math.pi
            out["world_poses"] = [[float(a), float(b), float(c)] for (a, b), c in zip(xy, yaw, strict=True)]
    print(json.dumps(out))
    return 0 if found else 1


def _grid_and_frame(args: argparse.Namespace) -> tuple[Any, maps.MapData | None, float]:
    """The map of MAP (a preset or a file) and the clearance in cells."""
    if args.map in PRESET_NAMES:
        if args.units == "metres":
            raise InvalidParameter(f"--units metres needs a map with a world frame; the preset {args.map} has none")
        return preset_info(args.map).grid, None, args.clearance
    grid, data, _, _ = load_map(args.map)
    if args.units == "metres":
        if data is None or data.resolution is None or data.origin is None:
            raise InvalidParameter(f"--units metres needs a map with a world frame (ROS YAML or OccupancyGrid): {args.map}")
        return grid, data, args.clearance / data.resolution
    return grid, data, args.clearance


def _cells(data: maps.MapData | None, units: str, pts: list[list[float]]) -> list[list[float]]:
    if units != "metres" or not pts:
        return pts
    assert data is not None and data.resolution is not None and data.origin is not None
    return [list(p) for p in maps.world_to_grid(pts, data.resolution, data.origin)]


def _run_matrix(args: argparse.Namespace) -> int:
    from .geometry import Geometry
    from .matrix import distance_matrix

    try:
        grid, data, clearance = _grid_and_frame(args)
        points = _cells(data, args.units, args.point or [])
        sources = _cells(data, args.units, args.source or [])
        targets = _cells(data, args.units, args.target or [])
        if points and (sources or targets):
            raise InvalidParameter("give --point (all-to-all) or --source and --target, not both")
        if not points and not (sources and targets):
            raise InvalidParameter("give --point X,Y (repeated, all-to-all) or --source and --target")
        geo = Geometry(_grid(grid), clearance)
        m = distance_matrix(geo, points or sources, None if points else targets, algorithm=args.algorithm)
    except PlanningError as exc:
        print(json.dumps({"status": "invalid_input", "error": exc.to_dict()}))
        return 2
    scale = data.resolution if data is not None and data.has_frame and data.resolution else 1.0
    n, k = m.lengths.shape
    if args.csv:
        print("source,target,distance,reason")
        for i in range(n):
            for j in range(k):
                d = m.lengths[i, j]
                print(f"{i},{j},{'' if not math.isfinite(d) else repr(float(d * scale))},{m.reason(i, j) or ''}")
        return 0
    dist = [[float(d * scale) if math.isfinite(d) else None for d in row] for row in m.lengths]
    unreachable = [{"source": i, "target": j, "reason": m.reason(i, j)} for i in range(n) for j in range(k) if dist[i][j] is None]
    print(json.dumps({"distances": dist, "units": "m" if scale != 1.0 else "cells", "unreachable": unreachable,
                      "elapsed_s": m.elapsed_s}))  # fmt: skip
    return 0


def _run_tour(args: argparse.Namespace) -> int:
    from .geometry import Geometry
    from .tour import plan_tour

    try:
        grid, data, clearance = _grid_and_frame(args)
        if args.start is None or not args.waypoint:
            raise InvalidParameter("give --start X,Y and at least one --waypoint X,Y")
        start = _cells(data, args.units, [args.start])[0]
        waypoints = _cells(data, args.units, args.waypoint)
        end = None if args.end is None else _cells(data, args.units, [args.end])[0]
        geo = Geometry(_grid(grid), clearance)
        tour = plan_tour(geo, start, waypoints, end=end, roundtrip=args.roundtrip, optimize=args.optimize,
                         deadline_s=args.timeout or 10.0)  # fmt: skip
    except PlanningError as exc:
        print(json.dumps({"status": "invalid_input", "error": exc.to_dict()}))
        return 2
    out = tour.to_dict()
    print(json.dumps(out))
    return 0 if tour.complete else 1


def _grid(grid: Any) -> Any:
    from .problem import parse_grid

    return parse_grid(grid, max_cells=None)


def _fleet_parsers(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``matrix`` and ``tour``: the fleet questions from the command line, printed as JSON (or CSV)."""
    for name, helptext in (("matrix", "distances between points (all-to-all, or sources x targets) as JSON or CSV"),
                           ("tour", "a path through waypoints, in order or in the shortest order, as JSON")):  # fmt: skip
        p = subparsers.add_parser(name, help=helptext)
        p.add_argument("map", metavar="MAP", help="JSON file, MovingAI .map, ROS YAML, image, or preset name")
        p.add_argument("--clearance", type=float, default=0.0, metavar="D", help="safety distance, in --units")
        p.add_argument("--units", choices=("cells", "metres"), default="cells")
        if name == "matrix":
            p.add_argument("--point", type=_point, action="append", metavar="X,Y", help="all-to-all point (repeatable)")
            p.add_argument("--source", type=_point, action="append", metavar="X,Y", help="row point (repeatable)")
            p.add_argument("--target", type=_point, action="append", metavar="X,Y", help="column point (repeatable)")
            p.add_argument("--algorithm", choices=("exact", "astar"), default="exact")
            p.add_argument("--csv", action="store_true", help="one CSV row per pair instead of JSON")
            p.set_defaults(func=_run_matrix)
        else:
            p.add_argument("--start", type=_point, metavar="X,Y")
            p.add_argument("--waypoint", type=_point, action="append", metavar="X,Y", help="a stop (repeatable, in order)")
            p.add_argument("--end", type=_point, metavar="X,Y")
            p.add_argument("--roundtrip", action="store_true", help="back to the start after the last stop")
            p.add_argument("--optimize", action="store_true", help="the shortest order (proven up to 12 stops)")
            p.add_argument("--timeout", type=float, default=None, metavar="S")
            p.set_defaults(func=_run_tour)


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Add the ``plan``, ``matrix`` and ``tour`` sub-commands to a parser (used by ``gridplan`` and ``python -m planners``)."""
    _fleet_parsers(subparsers)
    p = subparsers.add_parser("plan", help="plan one path and print it as JSON", description=__doc__,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("map", metavar="MAP", help="JSON file, MovingAI .map file, or preset name")
    p.add_argument("--start", type=_pose, metavar="X,Y[,YAW]", help="start point, or pose (yaw in radians; hybrid needs it)")
    p.add_argument("--goal", type=_pose, metavar="X,Y[,YAW]", help="goal point, or pose (hybrid: the final heading)")
    p.add_argument("--algorithm", "-a", choices=(*ALGORITHMS, "hybrid"), default="mpso")
    vehicle = p.add_argument_group("hybrid (a vehicle that cannot turn on the spot), lengths in --units")
    vehicle.add_argument("--model", choices=("dubins", "reeds_shepp"), default="reeds_shepp", help="forward only, or also in reverse")
    vehicle.add_argument("--turning-radius", type=float, metavar="R", help="minimum turning radius")
    vehicle.add_argument("--robot-radius", type=float, metavar="r", help="a disc footprint")
    vehicle.add_argument("--footprint", metavar="JSON", help="a polygon in the robot frame, x forward: [[x, y], ...]")
    vehicle.add_argument("--yaw-tolerance", type=float, default=0.0, metavar="RAD", help="how far the final yaw may be from the goal's")
    p.add_argument("--variant", choices=("paper", "enhanced"), default=None, help="for mga and mpso (default enhanced)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--clearance", type=float, default=0.0, metavar="D", help="safety distance (robot radius), in --units")
    p.add_argument("--units", choices=("cells", "metres"), default="cells",
                   help="metres: --start, --goal and --clearance in the map frame (ROS YAML / OccupancyGrid maps)")
    p.add_argument("--timeout", type=float, default=None, metavar="S", help="planning deadline in seconds")
    p.add_argument("--param", "-p", type=_param, action="append", metavar="NAME=VALUE", help="algorithm parameter (repeatable)")
    p.add_argument("--no-precheck", action="store_true", help="skip the closed-environment pre-check (paper behaviour)")
    p.add_argument("--no-path", action="store_true", help="omit the path from the output")
    p.set_defaults(func=_run)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m planners")
    sub = parser.add_subparsers(dest="command", required=True)
    register(sub)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
