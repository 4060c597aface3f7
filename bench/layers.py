"""Keepout zones and temporary obstacles through the service (issue 24 item 2): ``python -m bench --only layers``.

On each shared ROS map, uploaded to a fresh ``gridplan serve`` with its frame: keepout
polygons in metres (slightly rotated rectangles of 1–2.5 m at seeded free places) and one
obstacle layer, then random plans naming them (``exact``, ``thetastar``, ``astar``). Every
answered path is checked by the independent feasibility test of the test suite on the grid
with the zones' cells blocked, the cells computed here by an even-odd test of the cell
centres in world metres (not by the service's rasteriser). Then doors: maps with one door in a
wall and a keepout zone on it (beside two decoys), where the plan must fail with
``closed_environment`` naming the door's zone and no other.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from planners.formats.maps import grid_to_world, parse_ros_map, world_to_grid
from service.client import Client, ClosedEnvironment, GridplanError
from tests.planners.reference import reference_path_feasible

from .disc import ROS
from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import Server, _uptime
from .stats import fmt_s, p95

__all__ = ["SECTIONS", "run_layers"]

MAPS = {"turtlebot3_world": "map.yaml", "nav2_depot": "depot.yaml", "nav2_warehouse": "warehouse.yaml"}
ALGORITHMS = ("exact", "thetastar", "astar")


def _inside(px: np.ndarray, py: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points against a closed polygon (boundary points may go either way:
    the zones here never pass exactly through a cell centre's rounding)."""
    inside = np.zeros(px.shape, dtype=bool)
    n = len(poly)
    for i in range(n):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % n]
        crosses = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = ax + (py - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (px < x_at)
    return inside


def _zone(rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
    w, h = rng.uniform(1.0, 2.5, size=2)
    a = rng.uniform(-0.4, 0.4)
    corners = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return centre + corners @ rot.T


def _keepout_run(api: Client, name: str, yaml_name: str, pairs: int, rng: np.random.Generator) -> dict[str, Any]:
    text = (ROS / name / yaml_name).read_text()
    import yaml

    md = parse_ros_map(text, (ROS / name / yaml.safe_load(text)["image"]).read_bytes())
    assert md.resolution is not None and md.origin is not None
    grid = md.grid
    h, w = grid.shape
    info = api.upload_ros_map(ROS / name / yaml_name)
    ys, xs = np.mgrid[0:h, 0:w]
    centres = grid_to_world(np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float), md.resolution, md.origin)
    free_cells = np.argwhere(~grid)
    mask = np.zeros_like(grid)
    polygons = []
    while len(polygons) < 4:
        y, x = free_cells[rng.integers(len(free_cells))]
        poly = _zone(rng, grid_to_world([[float(x), float(y)]], md.resolution, md.origin)[0])
        cells = world_to_grid(poly, md.resolution, md.origin)
        if (cells < 0).any() or (cells[:, 0] > w - 1).any() or (cells[:, 1] > h - 1).any():
            continue  # a zone past the map's edge is refused (change_out_of_bounds): draw another
        polygons.append(poly.tolist())
        mask |= _inside(centres[:, 0], centres[:, 1], poly).reshape(h, w)
    zone_cells = int(mask.sum())
    keepout = api.add_layer(info.id, {"kind": "keepout", "name": "zones", "units": "metres", "polygons": polygons})
    y, x = free_cells[rng.integers(len(free_cells))]
    obstacle = [max(0, int(x) - 4), max(0, int(y) - 4), min(w - 1, int(x) + 4), min(h - 1, int(y) + 4)]
    pallet = api.add_layer(info.id, {"kind": "obstacles", "name": "pallet", "zones": [{"rect": obstacle}], "expires_in_s": 3600})
    mask[obstacle[1] : obstacle[3] + 1, obstacle[0] : obstacle[2] + 1] = True
    both = grid | mask
    free = np.argwhere(~both)
    out: dict[str, Any] = {"map": name, "cells": f"{w}×{h}", "zone_cells": zone_cells, "service_cells": keepout.covered_cells}
    ref = {"id": info.id, "layers": [keepout.id, pallet.id]}
    for algorithm in ALGORITHMS:
        checked = entering = closed = 0
        times: list[float] = []
        base_times: list[float] = []
        for _ in range(pairs):
            (sy, sx), (gy, gx) = free[rng.integers(len(free), size=2)]
            body = {"start": [int(sx), int(sy)], "goal": [int(gx), int(gy)], "algorithm": algorithm, "seed": 1}
            t0 = time.perf_counter()
            try:
                job = api.plan({"map": ref, **body}, wait=60)
            except ClosedEnvironment:
                closed += 1
                continue
            times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            try:
                api.plan({"map": {"id": info.id}, **body}, wait=60)
                base_times.append(time.perf_counter() - t0)
            except GridplanError:
                pass
            if job.result is None or job.result.path is None:
                continue
            checked += 1
            entering += not reference_path_feasible(both, job.result.path)
        out[algorithm] = {"checked": checked, "entering": entering, "closed": closed,
                          "p50": statistics.median(times) if times else None, "p95": p95(times),
                          "base_p50": statistics.median(base_times) if base_times else None}  # fmt: skip
    return out


def _doors(api: Client, n: int, rng: np.random.Generator) -> tuple[int, int]:
    """(cases where closed_environment named exactly the door's zone, cases)."""
    right = 0
    for _ in range(n):
        h, w = int(rng.integers(20, 60)), int(rng.integers(30, 80))
        grid = rng.random((h, w)) < 0.05
        wall = int(rng.integers(w // 3, 2 * w // 3))
        grid[:, wall] = True
        door = int(rng.integers(2, h - 2))
        grid[door, wall] = False
        grid[door, wall - 1] = grid[door, wall + 1] = False
        grid[1, 1] = grid[h - 2, w - 2] = False
        info = api.upload_map({"grid": grid.astype(int).tolist()})
        decoy1 = api.add_layer(info.id, {"kind": "keepout", "zones": [{"rect": [1, h - 4, 3, h - 3]}]})
        gate = api.add_layer(info.id, {"kind": "keepout", "name": "door", "zones": [{"cells": [[wall, door]]}]})
        decoy2 = api.add_layer(info.id, {"kind": "obstacles", "zones": [{"rect": [w - 4, 1, w - 3, 2]}]})
        body = {"map": {"id": info.id, "layers": [decoy1.id, gate.id, decoy2.id]}, "start": [1, 1], "goal": [w - 2, h - 2],
                "algorithm": "exact"}  # fmt: skip
        try:
            api.plan(body, wait=60)
        except ClosedEnvironment as exc:
            named = [x["id"] for x in (exc.details or {}).get("layers", [])]
            right += named == [gate.id]
        except GridplanError:
            pass
    return right, n


def run_layers(cfg: Config, rec: Recorder) -> None:
    rec.text(f"Load at start: `{_uptime()}` (2 cores, shared).")
    pairs = 6 if cfg.quick else 30
    table = rec.table(
        f"Keepout zones (4 polygons in metres) and a 9 × 9-cell obstacle on the shared ROS maps: {pairs} random pairs an "
        "algorithm, every path checked independently on the grid with the zones blocked",
        ["Map", "Cells", "Zone cells (here / service)", "Algorithm", "Paths checked", "Entering a zone", "Closed",
         "p50 with layers", "p95 with layers", "p50 without"],
    )  # fmt: skip
    entering_total = checked_total = 0
    rng = np.random.default_rng(24)
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-layers-") as d:
        srv = Server(Path(d), name="layers")
        srv.start()
        try:
            with Client(srv.base, timeout=600) as api:
                for name, yaml_name in MAPS.items():
                    if not (ROS / name / yaml_name).exists():
                        continue
                    got = _keepout_run(api, name, yaml_name, pairs, rng)
                    for algorithm in ALGORITHMS:
                        a = got[algorithm]
                        entering_total += a["entering"]
                        checked_total += a["checked"]
                        table.add(got["map"], got["cells"], f"{got['zone_cells']} / {got['service_cells']}", algorithm,
                                  a["checked"], a["entering"], a["closed"], fmt_s(a["p50"]), fmt_s(a["p95"]),
                                  fmt_s(a["base_p50"]))  # fmt: skip
                right, n = _doors(api, 5 if cfg.quick else 20, rng)
        finally:
            srv.stop()
    table.note(
        "Zone cells: here, the cells whose centres this module's even-odd test puts inside one of the 4 polygons; "
        "service, the keepout layer's `covered_cells`. Closed: "
        "pairs the zones cut apart (`closed_environment`). p50 without: the same pair on the map without layers."
    )
    rec.text(f"Doors: {right} of {n} maps with one door in a wall and a keepout zone on it (beside two decoy layers) "
             "failed with `closed_environment` naming the door's zone and only it.")  # fmt: skip
    rec.target("layers-keepout", f"{entering_total} of {checked_total} paths enter a keepout zone or obstacle", entering_total == 0)
    rec.target("layers-closed", f"the cutting zone named in {right} of {n} cases", right == n)
    rec.text(f"Load at end: `{_uptime()}`.")


SECTIONS = [
    SectionSpec(
        "layers",
        "19. Keepout zones and temporary obstacles (issue 24 item 2)",
        run_layers,
        (300, 120),
        (
            TargetSpec("layers-keepout", "issue 24: 0 paths entering a keepout zone under an independent check"),
            TargetSpec("layers-closed", "issue 24: a zone that cuts the only way gives closed_environment with the zone named"),
        ),
    )
]
