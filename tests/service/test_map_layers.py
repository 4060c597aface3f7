"""Map layers (issue 24): keepout zones, temporary obstacles and speed zones over a stored map.

On a real ``gridplan serve`` (SQLite and PostgreSQL). Every path is held to an independent
feasibility test on the grid with the layer's cells blocked (computed here, not by the
service); the speed zones' costs to a plain Dijkstra over factors computed here from the
documented rule; refusals to their codes with nothing stored.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

import httpx
import numpy as np
import pytest

from service.maps.packing import pack
from tests.planners.cost_reference import dijkstra_8
from tests.planners.reference import reference_path_feasible, reference_shortest_length
from tests.support import assert_problem, job_count


def _upload(client: httpx.Client, grid: np.ndarray) -> str:
    r = client.post("/maps", json={"grid": grid.astype(int).tolist()})
    assert r.status_code in (200, 201), r.text
    return str(r.json()["id"])


def _layer(client: httpx.Client, map_id: str, body: dict[str, Any], **kw: Any) -> dict[str, Any]:
    r = client.post(f"/maps/{map_id}/layers", json=body, **kw)
    assert r.status_code == 201, r.text
    assert r.headers["location"] == f"/maps/{map_id}/layers/{r.json()['id']}"
    return dict(r.json())


def _plan(client: httpx.Client, map_ref: dict[str, Any], start: list[float], goal: list[float], **extra: Any) -> httpx.Response:
    return client.post("/plan?wait=30", json={"map": map_ref, "start": start, "goal": goal, **extra})


def _open_grid(seed: int, h: int = 24, w: int = 32, p: float = 0.12) -> np.ndarray:
    grid = np.random.default_rng(seed).random((h, w)) < p
    grid[0, 0] = grid[h - 1, w - 1] = False
    return grid


def _cells_in(path: list[list[float]], mask: np.ndarray) -> bool:
    """Does the polyline pass through the interior of any cell of ``mask``? (dense sampling)"""
    pts = np.asarray(path, dtype=float)
    for a, b in itertools.pairwise(pts):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) * 50)))
        for t in np.linspace(0, 1, n):
            x, y = a + t * (b - a)
            # strictly inside a cell of the zone (its boundary is the free space's edge)
            cx, cy = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
            inside = abs(x - cx) < 0.5 - 1e-6 and abs(y - cy) < 0.5 - 1e-6
            if inside and 0 <= cy < mask.shape[0] and 0 <= cx < mask.shape[1] and mask[cy, cx]:
                return True
    return False


@pytest.mark.parametrize("algorithm", ["exact", "astar", "thetastar", "mpso"])
def test_no_path_enters_a_keepout_zone(client: httpx.Client, algorithm: str) -> None:
    grid = _open_grid(3, p=0.04)  # few corners: the reference optimum is a pure-Python visibility graph
    map_id = _upload(client, grid)
    keepout = np.zeros_like(grid)
    keepout[4:18, 10:16] = True  # cells x 10..15, y 4..17
    layer = _layer(client, map_id, {"kind": "keepout", "name": "cleaning", "zones": [{"rect": [10, 4, 15, 17]}]})
    assert layer["covered_cells"] == int(keepout.sum()) and layer["kind"] == "keepout" and not layer["expired"]
    seen = 0
    rng = np.random.default_rng(7)
    free = np.argwhere(~(grid | keepout))
    for _ in range(6):
        (sy, sx), (gy, gx) = free[rng.integers(len(free), size=2)]
        r = _plan(client, {"id": map_id, "layers": [layer["id"]]}, [int(sx), int(sy)], [int(gx), int(gy)],
                  algorithm=algorithm, seed=1)
        if r.status_code == 422:
            assert r.json()["code"] == "closed_environment"
            continue
        assert r.status_code == 200, r.text
        job = r.json()
        path = job["result"]["path"]
        assert reference_path_feasible(grid | keepout, path), path
        assert not _cells_in(path, keepout)
        assert job["map_id"] == pack(grid | keepout).id  # the derived grid, content-addressed
        assert job["request"]["layers"] == {
            "map_id": map_id, "applied": [{"id": layer["id"], "kind": "keepout", "name": "cleaning"}], "expired": []
        }
        if algorithm == "exact" and seen < 2:
            want = reference_shortest_length(grid | keepout, path[0], path[-1])
            assert abs(job["result"]["length"] - want) < 1e-6
        seen += 1
    assert seen >= 3


def test_a_zone_that_cuts_the_only_way_is_named_in_closed_environment(client: httpx.Client) -> None:
    grid = np.zeros((12, 20), dtype=bool)
    grid[:, 9] = True
    grid[5, 9] = False  # one door
    map_id = _upload(client, grid)
    door = _layer(client, map_id, {"kind": "keepout", "name": "door 5", "polygons": [[[8.6, 4.6], [9.4, 4.6], [9.4, 5.4], [8.6, 5.4]]]})
    other = _layer(client, map_id, {"kind": "obstacles", "zones": [{"cells": [[2, 2]]}]})
    assert door["covered_cells"] == 1
    ok = _plan(client, {"id": map_id}, [1, 1], [18, 10], algorithm="exact")
    assert ok.status_code == 200, ok.text
    r = _plan(client, {"id": map_id, "layers": [door["id"], other["id"]]}, [1, 1], [18, 10], algorithm="exact")
    body = assert_problem(r, 422, "closed_environment")
    assert body["details"]["layers"] == [{"id": door["id"], "kind": "keepout", "name": "door 5"}]
    assert door["id"] in body["detail"] and "door 5" in body["detail"]
    stored = client.get(r.headers["location"]).json()
    assert stored["status"] == "failed" and door["id"] in stored["error"]["message"]


def test_a_round_robot_cut_off_by_a_zone_is_told_which(client: httpx.Client) -> None:
    """As above for a disc (robot_radius): a door four cells wide that a robot of radius 1.2 passes,
    closed by a keepout; the other layer (an obstacle elsewhere) is not named."""
    grid = np.zeros((16, 24), dtype=bool)
    grid[:, 11] = True
    grid[6:10, 11] = False
    map_id = _upload(client, grid)
    door = _layer(client, map_id, {"kind": "keepout", "name": "wide door", "zones": [{"rect": [10, 6, 12, 9]}]})
    other = _layer(client, map_id, {"kind": "obstacles", "zones": [{"cells": [[3, 13]]}]})
    ok = _plan(client, {"id": map_id}, [3, 3], [20, 12], algorithm="exact", robot_radius=1.2)
    assert ok.status_code == 200, ok.text
    r = _plan(client, {"id": map_id, "layers": [door["id"], other["id"]]}, [3, 3], [20, 12], algorithm="exact",
              robot_radius=1.2)  # fmt: skip
    body = assert_problem(r, 422, "closed_environment")
    assert body["details"]["layers"] == [{"id": door["id"], "kind": "keepout", "name": "wide door"}]


def test_a_start_in_a_keepout_zone_is_refused_and_nothing_is_stored(client: httpx.Client) -> None:
    grid = _open_grid(5)
    map_id = _upload(client, grid)
    layer = _layer(client, map_id, {"kind": "keepout", "zones": [{"rect": [0, 0, 3, 3]}]})
    before = job_count(client)
    r = _plan(client, {"id": map_id, "layers": [layer["id"]]}, [1, 1], [30, 22], algorithm="exact")
    assert_problem(r, 422, "start_blocked")
    assert job_count(client) == before


def test_obstacles_stop_applying_when_they_expire(client: httpx.Client) -> None:
    grid = np.zeros((10, 20), dtype=bool)
    map_id = _upload(client, grid)
    pallet = _layer(client, map_id, {"kind": "obstacles", "name": "pallet", "zones": [{"rect": [8, 0, 11, 7]}], "expires_in_s": 2})
    assert pallet["expires_at"] is not None
    ref = {"id": map_id, "layers": [pallet["id"]]}
    blocked = _plan(client, ref, [1, 2], [18, 2], algorithm="exact").json()
    mask = np.zeros_like(grid)
    mask[0:8, 8:12] = True
    assert reference_path_feasible(grid | mask, blocked["result"]["path"])
    assert blocked["result"]["length"] > 17.5  # around the pallet
    time.sleep(max(0.0, 2.3 - 0.0))
    after = _plan(client, ref, [1, 2], [18, 2], algorithm="exact").json()
    assert abs(after["result"]["length"] - 17.0) < 1e-9
    assert after["map_id"] == map_id
    assert after["request"]["layers"]["expired"] == [{"id": pallet["id"], "kind": "obstacles", "name": "pallet"}]
    assert client.get(f"/maps/{map_id}/layers/{pallet['id']}").json()["expired"] is True


def _zone_factors(h: int, w: int, rect: tuple[int, int, int, int], speed: float, weight: float) -> np.ndarray:
    """The documented rule, written apart: c = min(252, 252·(1/speed − 1)/weight) in the zone."""
    x0, y0, x1, y1 = rect
    c = np.zeros((h, w))
    c[y0 : y1 + 1, x0 : x1 + 1] = min(252.0, 252.0 * (1.0 / speed - 1.0) / weight)
    return 1.0 + weight * c / 252.0


def test_a_speed_zone_is_avoided_in_proportion_to_its_limit(client: httpx.Client) -> None:
    h, w = 15, 25
    grid = np.zeros((h, w), dtype=bool)
    map_id = _upload(client, grid)
    rect = (10, 0, 14, 10)
    slow = _layer(client, map_id, {"kind": "speed", "name": "ramp", "zones": [{"rect": list(rect)}], "speed_limit": 40})
    assert slow["speed"] == pytest.approx(0.4)
    ref = {"id": map_id, "layers": [slow["id"]]}
    r = _plan(client, ref, [2, 3], [22, 3], algorithm="astar")
    assert r.status_code == 200, r.text
    got = r.json()["result"]
    want = dijkstra_8(grid, _zone_factors(h, w, rect, 0.4, 2.0), (2, 3), (22, 3))
    assert got["cost"] == pytest.approx(want, rel=1e-9)
    straight = 20 * 1.0 + 5 * (1.0 / 0.4 - 1.0) * 1.0  # through the zone: 5 cells at 2.5×
    assert got["cost"] < straight
    theta = _plan(client, ref, [2, 3], [22, 3], algorithm="thetastar").json()["result"]
    assert theta["cost"] <= got["cost"] + 1e-9
    # with the request's own weight, the zone's cost follows it
    r3 = _plan(client, ref, [2, 3], [22, 3], algorithm="astar",
               cost={"inflation_radius": 1.0, "cost_scaling_factor": 1.0, "weight": 4.0})
    assert r3.status_code == 200, r3.text
    assert r3.json()["request"]["layers"]["applied"][0]["id"] == slow["id"]


def _occupancy_grid(values: np.ndarray, resolution: float = 0.1) -> dict[str, Any]:
    """An OccupancyGrid message of these values (grid row 0 is the row at the origin)."""
    h, w = values.shape
    return {"info": {"width": w, "height": h, "resolution": resolution, "origin": [0.0, 0.0, 0.0]},
            "data": values.astype(int).ravel().tolist()}  # fmt: skip


def _mask_factors(values: np.ndarray, base: float, multiplier: float, weight: float) -> np.ndarray:
    """Nav2's speed filter, written apart: v in 1..100 limits the speed to (base + multiplier·v) %, 0 and -1 not
    at all; each limit s costs min(252, 252·(1/s − 1)/weight)."""
    c = np.zeros(values.shape)
    for (y, x), v in np.ndenumerate(values):
        if v >= 1:
            s = (base + multiplier * v) / 100.0
            c[y, x] = min(252.0, 252.0 * (1.0 / s - 1.0) / weight)
    return 1.0 + weight * c / 252.0


def test_a_nav2_speed_mask_limits_each_cell_by_its_value(client: httpx.Client) -> None:
    h, w = 15, 25
    grid = np.zeros((h, w), dtype=bool)
    r = client.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(np.zeros((h, w)))})
    assert r.status_code in (200, 201), r.text
    map_id = r.json()["id"]
    values = np.zeros((h, w), dtype=int)
    values[0:11, 10:15] = 40  # 60 %: the straight way
    values[11:15, 10:15] = 70  # 30 %: the way round it
    values[12, 0] = -1  # unknown: no limit
    mask = {"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(values)}
    layer = _layer(client, map_id, {"kind": "speed", "name": "filter", "base": 100, "multiplier": -1, "mask": mask})
    assert layer["speeds"] == pytest.approx([0.6, 0.3]) and layer["speed"] is None
    assert layer["covered_cells"] == int((values > 0).sum())
    assert "occupancy_grid" not in layer["request"]["mask"]
    ref = {"id": map_id, "layers": [layer["id"]]}
    got = _plan(client, ref, [2, 3], [22, 3], algorithm="astar")
    assert got.status_code == 200, got.text
    want = dijkstra_8(grid, _mask_factors(values, 100, -1, 2.0), (2, 3), (22, 3))
    assert got.json()["result"]["cost"] == pytest.approx(want, rel=1e-9)
    plain = dijkstra_8(grid, np.ones((h, w)), (2, 3), (22, 3))
    assert want > plain  # the mask does cost something on this pair
    theta = _plan(client, ref, [2, 3], [22, 3], algorithm="thetastar").json()["result"]
    assert theta["cost"] <= got.json()["result"]["cost"] + 1e-9
    with_weight = _plan(client, ref, [2, 3], [22, 3], algorithm="astar",
                        cost={"inflation_radius": 0.01, "cost_scaling_factor": 1.0, "weight": 4.0})  # fmt: skip
    assert with_weight.status_code == 200, with_weight.text
    assert with_weight.json()["result"]["cost"] == pytest.approx(
        dijkstra_8(grid, _mask_factors(values, 100, -1, 4.0), (2, 3), (22, 3)), rel=1e-9)


def test_a_nav2_speed_mask_is_uploaded_with_its_scale_mode_yaml(client: httpx.Client, tmp_path: Any) -> None:
    """A speed filter mask as Nav2's tutorial makes it: a grey image read in map_server's ``scale`` mode with no
    thresholds, base 100 and multiplier -1. Here a pixel of 153 is occupancy round(99·(255 − 153)/255) = 40,
    a 60 % limit; white (255) is 0, no limit. The image's top row is the map's highest row."""
    from PIL import Image

    from service.client import Client

    h, w = 10, 20
    yaml_map = "image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    Image.fromarray(np.full((h, w), 254, dtype=np.uint8)).save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text(yaml_map)
    pixels = np.full((h, w), 255, dtype=np.uint8)
    pixels[0:4, 8:12] = 153  # image rows 0..3 = grid rows 6..9
    Image.fromarray(pixels).save(tmp_path / "s.png")
    (tmp_path / "s.yaml").write_text(
        "image: s.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nmode: scale\nnegate: 0\noccupied_thresh: 1.0\nfree_thresh: 0.0\n")
    with Client(str(client.base_url)) as api:
        map_id = api.upload_ros_map(tmp_path / "m.yaml").id
        layer = api.upload_layer_mask(map_id, tmp_path / "s.yaml", kind="speed", base=100, multiplier=-1, name="slow")
        assert layer.speeds == pytest.approx([0.6]) and layer.covered_cells == 16
        values = np.zeros((h, w), dtype=int)
        values[6:10, 8:12] = 40
        job = api.plan({"map": {"id": map_id, "layers": [layer.id]}, "start": [1, 8], "goal": [18, 8], "algorithm": "astar"},
                       wait=30)  # fmt: skip
        assert job.result is not None
        want = dijkstra_8(np.zeros((h, w), dtype=bool), _mask_factors(values, 100, -1, 2.0), (1, 8), (18, 8))
        assert job.result.cost == pytest.approx(want, rel=1e-9)
        bad = client.post(f"/maps/{map_id}/layers/upload", data={"kind": "speed", "base": "50", "multiplier": "2"},
                          files={"yaml": ("s.yaml", (tmp_path / "s.yaml").read_text(), "text/plain"),
                                 "image": ("s.png", (tmp_path / "s.png").read_bytes(), "image/png")})  # fmt: skip
        assert_problem(bad, 422, "invalid_parameter")  # 50 + 2·40 = 130 %
        assert [x.id for x in api.layers(map_id).layers] == [layer.id]


def _costmap_factors(occupancy: np.ndarray, weight: float) -> np.ndarray:
    """A costmap layer's rule, written apart: OccupancyGrid v (0..100) is Nav2 cost round(2.52·v), unknown 255;
    a cell's factor is 1 + weight·min(c, 252)/252."""
    c = np.where(occupancy < 0, 255.0, np.rint(occupancy * 2.52))
    return 1.0 + weight * np.minimum(c, 252.0) / 252.0


def test_a_costmap_layer_ranks_paths_by_its_values(client: httpx.Client) -> None:
    """A costmap as Nav2 publishes it (an OccupancyGrid of 0..100) stored once as a layer: astar's cost is the
    8-connected optimum of its values (a Dijkstra here), twice in a row (the second time the worker already holds
    it), thetastar never dearer; the picture draws it; a kind that ranks no costs refuses it."""
    h, w = 15, 25
    grid = np.zeros((h, w), dtype=bool)
    r = client.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(np.zeros((h, w)))})
    map_id = r.json()["id"]
    rng = np.random.default_rng(3)
    occupancy = rng.integers(0, 30, size=(h, w))
    occupancy[0:12, 11:14] = 90  # a costly wall with a cheap way round it at the bottom
    occupancy[4, 4] = -1
    mask = {"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(occupancy)}
    layer = _layer(client, map_id, {"kind": "costmap", "name": "global costmap", "mask": mask})
    assert layer["kind"] == "costmap" and layer["covered_cells"] == int(((occupancy < 0) | (occupancy > 0)).sum())
    ref = {"id": map_id, "layers": [layer["id"]]}
    want = dijkstra_8(grid, _costmap_factors(occupancy, 2.0), (2, 3), (22, 3))
    for _ in range(2):
        got = _plan(client, ref, [2, 3], [22, 3], algorithm="astar")
        assert got.status_code == 200, got.text
        assert got.json()["result"]["cost"] == pytest.approx(want, rel=1e-9)
    other = _plan(client, ref, [1, 13], [23, 1], algorithm="astar").json()["result"]
    assert other["cost"] == pytest.approx(dijkstra_8(grid, _costmap_factors(occupancy, 2.0), (1, 13), (23, 1)), rel=1e-9)
    theta = _plan(client, ref, [2, 3], [22, 3], algorithm="thetastar").json()
    assert theta["result"]["cost"] <= want + 1e-9
    assert theta["request"]["layers"]["applied"] == [{"id": layer["id"], "kind": "costmap", "name": "global costmap"}]
    assert client.get(f"/jobs/{theta['id']}/image.svg").status_code == 200
    r = client.post("/matrix?wait=30", json={"map": ref, "points": [[0, 0], [7, 7]]})
    assert_problem(r, 422, "unsupported_parameter")


def test_a_nav2_costmap_of_0_to_255_blocks_its_lethal_cells_and_ranks_the_rest(client: httpx.Client) -> None:
    """nav2_msgs/Costmap's values as they are: 254 (lethal) blocks, 255 (unknown) costs 252 unless
    unknown_blocked; astar's cost is the optimum of the rest on the grid with the lethal cells blocked."""
    h, w = 12, 20
    r = client.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(np.zeros((h, w)))})
    map_id = r.json()["id"]
    values = np.random.default_rng(8).integers(0, 120, size=(h, w))
    values[0:9, 9] = 254  # a lethal wall
    values[10, 2:6] = 255  # unknown
    meta = {"size_x": w, "size_y": h, "resolution": 0.1, "origin": [0.0, 0.0, 0.0]}
    body = {"kind": "costmap", "costmap": {"metadata": meta, "data": values.ravel().tolist()}}
    layer = _layer(client, map_id, body)
    assert "data" not in layer["request"]["costmap"] and layer["covered_cells"] == int((values > 0).sum())
    lethal = values == 254
    factors = 1.0 + 2.0 * np.minimum(values, 252) / 252.0
    got = _plan(client, {"id": map_id, "layers": [layer["id"]]}, [1, 2], [18, 2], algorithm="astar")
    assert got.status_code == 200, got.text
    res = got.json()["result"]
    assert reference_path_feasible(lethal, res["path"])
    assert res["cost"] == pytest.approx(dijkstra_8(lethal, factors, (1, 2), (18, 2)), rel=1e-9)
    blocked = _layer(client, map_id, {**body, "unknown_blocked": True})
    walled = lethal | (values == 255)
    got = _plan(client, {"id": map_id, "layers": [blocked["id"]]}, [1, 11], [18, 11], algorithm="astar").json()["result"]
    assert reference_path_feasible(walled, got["path"])
    assert got["cost"] == pytest.approx(dijkstra_8(walled, factors, (1, 11), (18, 11)), rel=1e-9)
    wrong = {**body, "costmap": {"metadata": {**meta, "resolution": 0.2}, "data": values.ravel().tolist()}}
    assert_problem(client.post(f"/maps/{map_id}/layers", json=wrong), 422, "mask_mismatch")
    bad = {**body, "costmap": {"metadata": meta, "data": [256] * (h * w)}}
    assert_problem(client.post(f"/maps/{map_id}/layers", json=bad), 422, "invalid_map")


def test_a_costmap_is_uploaded_as_its_map_server_yaml_and_image(client: httpx.Client, tmp_path: Any) -> None:
    """A costmap saved as a map_server image in ``raw`` mode (a pixel is the occupancy, 255 unknown): the
    layer's costs are round(2.52·v) in grid rows (the image's top row is the map's highest), and astar's
    cost is their optimum; without the YAML there are no values to read (invalid_parameter)."""
    from PIL import Image

    from service.client import Client

    h, w = 10, 16
    meta = "resolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    Image.fromarray(np.full((h, w), 254, dtype=np.uint8)).save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text("image: m.png\n" + meta)
    pixels = np.random.default_rng(4).integers(0, 60, size=(h, w)).astype(np.uint8)
    pixels[:, 7] = 100
    Image.fromarray(pixels).save(tmp_path / "c.png")
    (tmp_path / "c.yaml").write_text("image: c.png\nmode: raw\n" + meta)
    with Client(str(client.base_url)) as api:
        map_id = api.upload_ros_map(tmp_path / "m.yaml").id
        layer = api.upload_layer_mask(map_id, tmp_path / "c.yaml", kind="costmap", name="raw costmap")
        assert layer.kind == "costmap" and layer.covered_cells == int((pixels > 0).sum())
        occupancy = pixels[::-1].astype(int)  # grid row 0 is the image's bottom row
        job = api.plan({"map": {"id": map_id, "layers": [layer.id]}, "start": [1, 5], "goal": [14, 5], "algorithm": "astar"},
                       wait=30)  # fmt: skip
        assert job.result is not None
        want = dijkstra_8(np.zeros((h, w), dtype=bool), _costmap_factors(occupancy, 2.0), (1, 5), (14, 5))
        assert job.result.cost == pytest.approx(want, rel=1e-9)
    bare = client.post(f"/maps/{map_id}/layers/upload", data={"kind": "costmap"},
                       files={"image": ("c.png", (tmp_path / "c.png").read_bytes(), "image/png")})  # fmt: skip
    assert_problem(bare, 422, "invalid_parameter")


def test_a_costmap_deleted_before_its_job_ran_fails_that_job_not_found(make_server: Any) -> None:
    """A job names its costmap by id and its worker gets the values when it runs: one whose layer was
    deleted while it waited fails plainly (``not_found``), and the pool goes on."""
    from tests.support import LONG_JOB, wait_running, wait_terminal

    srv = make_server(GRIDPLAN_WORKERS="1").start()
    h, w = 10, 16
    with srv.client() as c:
        map_id = c.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(np.zeros((h, w)))}).json()["id"]
        mask = {"format": "ros_occupancy_grid", "occupancy_grid": _occupancy_grid(np.full((h, w), 30))}
        layer = _layer(c, map_id, {"kind": "costmap", "mask": mask})
        busy = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "timeout_s": 20}).json()["id"]
        wait_running(c, busy)
        body = {"map": {"id": map_id, "layers": [layer["id"]]}, "start": [1, 1], "goal": [14, 8], "algorithm": "astar"}
        waiting = c.post("/plan", params={"wait": 0}, json=body).json()["id"]  # queued behind the busy worker
        assert c.delete(f"/maps/{map_id}/layers/{layer['id']}").status_code == 204
        c.delete(f"/jobs/{busy}")
        job = wait_terminal(c, waiting, timeout=60)
        assert job["status"] == "failed" and job["error"]["code"] == "not_found", job
        assert layer["id"] in job["error"]["message"] and "deleted" in job["error"]["message"]
        assert c.post("/plan?wait=30", json={**body, "map": {"id": map_id}}).json()["status"] == "succeeded"


def test_a_speed_zone_is_refused_where_costs_are_not_ranked(client: httpx.Client) -> None:
    grid = np.zeros((8, 8), dtype=bool)
    map_id = _upload(client, grid)
    slow = _layer(client, map_id, {"kind": "speed", "zones": [{"rect": [2, 2, 4, 4]}], "cost": 100})
    r = client.post("/matrix?wait=30", json={"map": {"id": map_id, "layers": [slow["id"]]}, "points": [[0, 0], [7, 7]]})
    assert_problem(r, 422, "unsupported_parameter")


def test_layers_apply_to_later_versions_and_not_to_other_maps(client: httpx.Client) -> None:
    grid = _open_grid(11)
    map_id = _upload(client, grid)
    layer = _layer(client, map_id, {"kind": "keepout", "zones": [{"rect": [12, 0, 13, 20]}]})
    v = client.patch(f"/maps/{map_id}", json={"changes": [{"rect": [20, 20, 22, 22], "blocked": True}]}).json()
    r = _plan(client, {"id": v["id"], "layers": [layer["id"]]}, [1, 1], [30, 1], algorithm="exact")
    assert r.status_code == 200, r.text
    child = grid.copy()
    child[20:23, 20:23] = True
    mask = np.zeros_like(grid)
    mask[0:21, 12:14] = True
    assert reference_path_feasible(child | mask, r.json()["result"]["path"])
    listed = client.get(f"/maps/{v['id']}/layers").json()["layers"]
    assert layer["id"] in [x["id"] for x in listed]
    every = _plan(client, {"id": v["id"], "layers": "all"}, [1, 1], [30, 1], algorithm="exact").json()
    assert layer["id"] in [x["id"] for x in every["request"]["layers"]["applied"]]
    other = _upload(client, _open_grid(12))
    assert_problem(_plan(client, {"id": other, "layers": [layer["id"]]}, [1, 1], [30, 1], algorithm="exact"), 404, "not_found")
    assert_problem(
        _plan(client, {"id": map_id, "layers": ["lyr_" + "0" * 32]}, [1, 1], [30, 1], algorithm="exact"), 404, "not_found"
    )


def test_a_deleted_layer_no_longer_applies(client: httpx.Client) -> None:
    grid = np.zeros((6, 10), dtype=bool)
    map_id = _upload(client, grid)
    layer = _layer(client, map_id, {"kind": "obstacles", "zones": [{"rect": [4, 0, 5, 4]}]})
    assert client.delete(f"/maps/{map_id}/layers/{layer['id']}").status_code == 204
    assert_problem(client.get(f"/maps/{map_id}/layers/{layer['id']}"), 404, "not_found")
    r = _plan(client, {"id": map_id, "layers": [layer["id"]]}, [0, 0], [9, 0], algorithm="exact")
    assert_problem(r, 404, "not_found")
    assert layer["id"] not in [x["id"] for x in client.get(f"/maps/{map_id}/layers").json()["layers"]]


def test_an_idempotent_retry_answers_the_same_layer(client: httpx.Client) -> None:
    map_id = _upload(client, np.zeros((6, 6), dtype=bool))
    body = {"kind": "keepout", "zones": [{"cells": [[2, 2], [3, 3]]}]}
    key = f"layer-{time.time_ns()}"
    first = client.post(f"/maps/{map_id}/layers", json=body, headers={"Idempotency-Key": key})
    again = client.post(f"/maps/{map_id}/layers", json=body, headers={"Idempotency-Key": key})
    assert first.status_code == 201 and again.status_code == 200
    assert first.json()["id"] == again.json()["id"]
    other = client.post(f"/maps/{map_id}/layers", json={**body, "name": "x"}, headers={"Idempotency-Key": key})
    assert_problem(other, 422, "idempotency_conflict")


def test_a_keepout_mask_of_the_maps_size_is_its_blocked_cells(client: httpx.Client) -> None:
    grid = np.zeros((5, 7), dtype=bool)
    map_id = _upload(client, grid)
    rows = ["..@@...", "..@@...", ".......", ".......", "......@"]
    text = "type octile\nheight 5\nwidth 7\nmap\n" + "\n".join(rows) + "\n"
    layer = _layer(client, map_id, {"kind": "keepout", "mask": {"format": "movingai", "text": text}})
    assert layer["covered_cells"] == 5 and "text" not in layer["request"]["mask"]
    wrong = "type octile\nheight 4\nwidth 7\nmap\n" + "\n".join(rows[:4]) + "\n"
    assert_problem(client.post(f"/maps/{map_id}/layers", json={"kind": "keepout", "mask": {"format": "movingai", "text": wrong}}),
                   422, "mask_mismatch")


@pytest.mark.parametrize(
    ("body", "code"),
    [
        ({"kind": "keepout"}, "invalid_parameter"),
        ({"kind": "keepout", "zones": [{"rect": [0, 0, 1, 1]}], "polygons": [[[0, 0], [1, 0], [1, 1]]]}, "invalid_parameter"),
        ({"kind": "speed", "zones": [{"rect": [0, 0, 1, 1]}]}, "invalid_parameter"),
        ({"kind": "speed", "zones": [{"rect": [0, 0, 1, 1]}], "speed_limit": 120}, "invalid_parameter"),
        ({"kind": "speed", "zones": [{"rect": [0, 0, 1, 1]}], "speed_limit": 1, "speed_unit": "m/s"}, "invalid_parameter"),
        ({"kind": "keepout", "zones": [{"rect": [0, 0, 1, 1]}], "cost": 10}, "invalid_parameter"),
        ({"kind": "keepout", "zones": [{"rect": [0, 0, 40, 1]}]}, "change_out_of_bounds"),
        ({"kind": "keepout", "zones": [{"polygon": [[0, 0], [1, 1]]}]}, "invalid_polygon"),
        ({"kind": "keepout", "units": "metres", "zones": [{"rect": [0, 0, 1, 1]}]}, "no_map_frame"),
        ({"kind": "walls", "zones": [{"rect": [0, 0, 1, 1]}]}, "invalid_parameter"),
        ({"kind": "obstacles", "zones": [{"rect": [0, 0, 1, 1]}], "expires_in_s": -1}, "invalid_parameter"),
        ({"kind": "speed", "mask": {"format": "movingai", "text": "type octile\nheight 6\nwidth 8\nmap\n" + "........\n" * 6}},
         "invalid_parameter"),  # a speed mask needs occupancy values
        ({"kind": "speed", "base": 50, "mask": {"format": "ros_occupancy_grid", "occupancy_grid": {
            "info": {"width": 8, "height": 6, "resolution": 0.1}, "data": [60] + [0] * 47}}}, "invalid_parameter"),  # 110 %
        ({"kind": "speed", "speed_limit": 30, "mask": {"format": "ros_occupancy_grid", "occupancy_grid": {
            "info": {"width": 8, "height": 6, "resolution": 0.1}, "data": [10] + [0] * 47}}}, "invalid_parameter"),
        ({"kind": "speed", "speed_unit": "m/s", "mask": {"format": "ros_occupancy_grid", "occupancy_grid": {
            "info": {"width": 8, "height": 6, "resolution": 0.1}, "data": [10] + [0] * 47}}}, "invalid_parameter"),
        ({"kind": "keepout", "base": 100, "zones": [{"rect": [0, 0, 1, 1]}]}, "invalid_parameter"),
        ({"kind": "speed", "mask": {"format": "ros_occupancy_grid", "occupancy_grid": {
            "info": {"width": 8, "height": 5, "resolution": 0.1}, "data": [10] + [0] * 39}}}, "mask_mismatch"),
        ({"kind": "costmap", "zones": [{"rect": [0, 0, 1, 1]}]}, "invalid_parameter"),
        ({"kind": "costmap", "costmap": {"metadata": {"size_x": "8", "size_y": 6}, "data": [0] * 48}}, "invalid_map"),
        ({"kind": "costmap", "costmap": {"data": [0] * 48}}, "invalid_map"),
        ({"kind": "costmap", "costmap": {"metadata": {"size_x": 8, "size_y": 6, "origin": "here"}, "data": [0] * 48}}, "invalid_map"),
        ({"kind": "costmap", "costmap": {"metadata": {"size_x": 8, "size_y": 6, "resolution": -1}, "data": [0] * 48}}, "invalid_map"),
        ({"kind": "costmap", "costmap": {"metadata": {"size_x": 8, "size_y": 6}, "data": [0] * 47}}, "invalid_map"),
        ({"kind": "costmap", "costmap": {"metadata": {"size_x": 8, "size_y": 6}, "data": [True] * 48}}, "invalid_map"),
        ({"kind": "costmap", "costmap": {"metadata": {"size_x": 8, "size_y": 5}, "data": [0] * 40}}, "mask_mismatch"),
        ({"kind": "keepout", "costmap": {"metadata": {"size_x": 8, "size_y": 6}, "data": [0] * 48}}, "invalid_parameter"),
        ({"kind": "costmap", "mask": {"format": "movingai", "text": "type octile\nheight 6\nwidth 8\nmap\n" + "........\n" * 6}},
         "invalid_parameter"),
        ({"kind": "costmap", "mask": {"format": "ros_occupancy_grid", "occupancy_grid": {
            "info": {"width": 8, "height": 5, "resolution": 0.1}, "data": [10] + [0] * 39}}}, "mask_mismatch"),
    ],
)
def test_bad_layers_are_refused_with_a_code_and_nothing_is_stored(client: httpx.Client, body: dict[str, Any], code: str) -> None:
    map_id = _upload(client, np.zeros((6, 8), dtype=bool))
    before = client.get(f"/maps/{map_id}/layers").json()["layers"]
    assert_problem(client.post(f"/maps/{map_id}/layers", json=body), 422, code)
    assert client.get(f"/maps/{map_id}/layers").json()["layers"] == before


def test_a_layer_on_an_unknown_map_is_not_found(client: httpx.Client) -> None:
    r = client.post(f"/maps/{'ab' * 32}/layers", json={"kind": "keepout", "zones": [{"rect": [0, 0, 1, 1]}]})
    assert_problem(r, 404, "not_found")


def test_the_client_adds_lists_uses_and_deletes_layers(client: httpx.Client) -> None:
    from service.client import Client

    grid = np.zeros((8, 12), dtype=bool)
    map_id = _upload(client, grid)
    with Client(str(client.base_url)) as api:
        layer = api.add_layer(map_id, {"kind": "keepout", "zones": [{"rect": [5, 0, 6, 6]}]})
        assert layer.covered_cells == 14
        assert [x.id for x in api.layers(map_id).layers] == [layer.id]
        job = api.plan({"map": {"id": map_id, "layers": [layer.id]}, "start": [1, 1], "goal": [10, 1], "algorithm": "exact"}, wait=30)
        mask = np.zeros_like(grid)
        mask[0:7, 5:7] = True
        assert job.result is not None and reference_path_feasible(grid | mask, job.result.path)
        api.delete_layer(map_id, layer.id)
        assert api.layers(map_id).layers == []


def test_check_tells_which_paths_a_new_obstacle_breaks_and_where(client: httpx.Client) -> None:
    grid = np.zeros((10, 20), dtype=bool)
    map_id = _upload(client, grid)
    first = _plan(client, {"id": map_id}, [1, 5], [18, 5], algorithm="exact").json()
    other = _plan(client, {"id": map_id}, [1, 9], [18, 9], algorithm="exact").json()
    pallet = _layer(client, map_id, {"kind": "obstacles", "zones": [{"rect": [9, 3, 10, 6]}]})
    r = client.post(f"/maps/{map_id}/check", json={"jobs": [first["id"], other["id"]], "layers": [pallet["id"]]})
    assert r.status_code == 200, r.text
    got = r.json()
    assert got["layers"] == [pallet["id"]] and got["feasible"] == 1 and got["infeasible"] == 1
    mask = np.zeros_like(grid)
    mask[3:7, 9:11] = True
    for res, job in zip(got["results"], (first, other), strict=True):
        assert res["feasible"] == reference_path_feasible(grid | mask, job["result"]["path"])
    broken = got["results"][0]["first_infeasible"]
    assert broken["layer"] == pallet["id"] and broken["point"] == pytest.approx([8.5, 5.0])
    assert client.post(f"/maps/{map_id}/check", json={"jobs": [first["id"]]}).json()["feasible"] == 1


def test_a_nav2_keepout_mask_is_uploaded_with_its_yaml(client: httpx.Client) -> None:
    """A map_server map and a keepout mask of the same frame (a Nav2 costmap filter's mask): the mask's occupied
    pixels are the zone. The image's top row is the highest y, so grid row 0 is the mask's bottom row."""
    import io

    from PIL import Image

    h, w = 12, 16
    free = np.full((h, w), 254, dtype=np.uint8)  # map_server: white free
    yaml_text = "image: m.pgm\nresolution: 0.05\norigin: [1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"

    def pgm(pixels: np.ndarray) -> bytes:
        buf = io.BytesIO()
        Image.fromarray(pixels).save(buf, format="PPM" if pixels.ndim == 3 else "PNG")
        return buf.getvalue()

    files = {"yaml": ("m.yaml", yaml_text, "text/plain"), "image": ("m.png", pgm(free), "image/png")}
    map_id = client.post("/maps/upload", files=files).json()["id"]
    mask = free.copy()
    mask[0:3, 4:8] = 0  # black: occupied, the top 3 image rows = grid rows 9..11
    up = client.post(f"/maps/{map_id}/layers/upload", data={"name": "mask", "kind": "keepout"},
                     files={"yaml": ("k.yaml", yaml_text, "text/plain"), "image": ("k.png", pgm(mask), "image/png")})  # fmt: skip
    assert up.status_code == 201, up.text
    layer = up.json()
    assert layer["covered_cells"] == 12 and layer["kind"] == "keepout"
    want = np.zeros((h, w), dtype=bool)
    want[9:12, 4:8] = True
    r = _plan(client, {"id": map_id, "layers": [layer["id"]]}, [1, 10], [14, 10], algorithm="exact")
    assert r.status_code == 200, r.text
    assert reference_path_feasible(want, r.json()["result"]["path"]) and not _cells_in(r.json()["result"]["path"], want)
    other = yaml_text.replace("origin: [1.0, 2.0, 0.0]", "origin: [0.0, 0.0, 0.0]")
    bad = client.post(f"/maps/{map_id}/layers/upload",
                      files={"yaml": ("k.yaml", other, "text/plain"), "image": ("k.png", pgm(mask), "image/png")})  # fmt: skip
    assert_problem(bad, 422, "mask_mismatch")


def test_a_matrix_and_a_batch_record_the_layers_they_applied(client: httpx.Client) -> None:
    grid = np.zeros((8, 12), dtype=bool)
    map_id = _upload(client, grid)
    layer = _layer(client, map_id, {"kind": "keepout", "name": "aisle", "zones": [{"rect": [5, 0, 6, 6]}]})
    ref = {"id": map_id, "layers": [layer["id"]]}
    want = {"map_id": map_id, "applied": [{"id": layer["id"], "kind": "keepout", "name": "aisle"}], "expired": []}
    matrix = client.post("/matrix?wait=30", json={"map": ref, "points": [[1, 1], [10, 1]], "paths": True}).json()
    assert matrix["layers"] == want and matrix["status"] == "succeeded"
    mask = np.zeros_like(grid)
    mask[0:7, 5:7] = True
    assert reference_path_feasible(grid | mask, matrix["result"]["paths"][0][1])
    batch = client.post("/plans?wait=30", json={"map": ref, "pairs": [{"start": [1, 1], "goal": [10, 1]}]}).json()
    assert batch["layers"] == want and reference_path_feasible(grid | mask, batch["results"][0]["path"])
    plain = client.post("/plans?wait=30", json={"map": {"id": map_id}, "pairs": [{"start": [1, 1], "goal": [10, 1]}]}).json()
    assert plain["layers"] is None


def test_pictures_draw_the_layers_a_job_applied_in_their_own_colours(client: httpx.Client) -> None:
    """The SVG has one group per kind of layer applied, covering exactly the layer's cells (runs
    counted here), with a legend entry; the PNG paints those cells in the kind's colour."""
    import io
    import xml.etree.ElementTree as ET

    from PIL import Image

    from service.pictures.render import ZONE_COLOURS

    h, w = 16, 24
    grid = np.zeros((h, w), dtype=bool)
    grid[:, 12] = True
    grid[3:13, 12] = False  # a wide door
    map_id = _upload(client, grid)
    keep = _layer(client, map_id, {"kind": "keepout", "name": "wet floor", "zones": [{"rect": [11, 3, 13, 7]}]})
    slow = _layer(client, map_id, {"kind": "speed", "zones": [{"rect": [0, 0, 5, 15]}], "speed_limit": 50})
    r = _plan(client, {"id": map_id, "layers": "all"}, [2, 10], [20, 10], algorithm="astar")
    assert r.status_code == 200, r.text
    job = r.json()
    assert {x["id"] for x in job["request"]["layers"]["applied"]} == {keep["id"], slow["id"]}
    svg = client.get(f"/jobs/{job['id']}/image.svg")
    assert svg.status_code == 200, svg.text
    root = ET.fromstring(svg.text)
    ns = {"s": "http://www.w3.org/2000/svg"}
    groups = {g.get("data-kind"): g for g in root.iter("{http://www.w3.org/2000/svg}g") if g.get("class") == "zone"}
    assert set(groups) == {"keepout", "speed"}
    for kind, cells in (("keepout", {(x, y) for x in range(11, 14) for y in range(3, 8)}),
                        ("speed", {(x, y) for x in range(6) for y in range(16)})):  # fmt: skip
        g = groups[kind]
        assert g.get("fill") == ZONE_COLOURS[kind] and int(g.get("data-cells")) == len(cells)
        drawn = set()
        for rect in g.findall("s:rect", ns):
            x, y, width = float(rect.get("x")) + 0.5, float(rect.get("y")) + 0.5, int(rect.get("width"))
            drawn |= {(int(x) + k, int(y)) for k in range(width)}
        assert drawn == cells
    legend = {t.get("data-key") for t in root.iter("{http://www.w3.org/2000/svg}text") if t.get("class") == "legend-item"}
    assert {"keepout", "speed", "cost"} <= legend  # the speed zone's costs are what the plan ranked by
    assert root.find(".//s:image[@id='costs']", ns) is not None
    png = client.get(f"/jobs/{job['id']}/image.png", params={"crop": "none", "width": 480})
    assert png.status_code == 200
    img = Image.open(io.BytesIO(png.content)).convert("RGB")
    red = tuple(int(ZONE_COLOURS["keepout"][i : i + 2], 16) for i in (1, 3, 5))
    arr = np.asarray(img)
    assert (np.abs(arr.astype(int) - red).sum(axis=2) == 0).sum() > 20  # the keepout's cells, painted red
    without = _plan(client, {"id": map_id}, [2, 10], [20, 10], algorithm="astar").json()
    plain = ET.fromstring(client.get(f"/jobs/{without['id']}/image.svg").text)
    assert not [g for g in plain.iter("{http://www.w3.org/2000/svg}g") if g.get("class") == "zone"]
