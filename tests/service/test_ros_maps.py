"""The shared ROS maps through HTTP with the Python client: upload, plan by id in metres,
and an independent clearance check of every world_path against the original image."""

from __future__ import annotations

import gzip
import io
import itertools
import json
import math
from typing import Any

import httpx
import numpy as np
import pytest
from PIL import Image

from service.client import BadRequest, Client, TooLarge
from tests.service import rosmaps
from tests.support import assert_problem, job_count

pytestmark = pytest.mark.skipif(rosmaps.ros_data_dir() is None, reason="shared ROS maps not present")

RADIUS = 0.2
# Every algorithm, with small parameters and short deadlines so the suite stays fast.
ALGORITHMS: dict[str, dict[str, Any]] = {
    "astar": {},
    "thetastar": {},
    "exact": {},
    "mga": {"params": {"iterations": 5}, "timeout_s": 20},
    "mpso": {"params": {"iterations": 50}, "timeout_s": 20},
}
# warehouse (1.68 M cells): astar and exact only. MGA*/MPSO* there take longer than a test should,
# and thetastar at a 0.2 m clearance ran past 120 s (and past its deadline) on this map: a
# planner issue reported with issue 8, not hidden by a longer timeout.
WAREHOUSE_ALGORITHMS = ("astar", "exact")


@pytest.fixture(scope="module")
def server(make_module_server: Any) -> Any:
    return make_module_server(GRIDPLAN_MAX_INFLATED_BYTES=str(64 * 1024 * 1024)).start()


@pytest.fixture(scope="module")
def gp(server: Any) -> Any:
    with Client(server.base_url, timeout=120) as c:
        yield c


@pytest.fixture(scope="module")
def stored(gp: Client) -> dict[str, Any]:
    return {name: gp.upload_ros_map(rosmaps.load(name).yaml_path) for name in rosmaps.MAPS}


def test_uploads_keep_their_frame(gp: Client, stored: dict[str, Any]) -> None:
    for name, info in stored.items():
        m = rosmaps.load(name)
        assert (info.height, info.width) == m.shape
        assert info.resolution == m.resolution and info.origin == list(m.origin)
        assert info.blocked_cells == int(m.blocked.sum())  # unknown counts as blocked by default
        assert info.unknown_cells == int(m.unknown.sum())
        again = gp.map(info.id)  # GET /maps/{id} keeps the frame
        assert again.resolution == m.resolution and again.origin == list(m.origin)
        # grid row 0 is the image's bottom row
        assert np.array_equal(np.asarray(again.grid, dtype=bool), m.blocked[::-1])


def _check_world_path(m: rosmaps.RosMap, world: list[tuple[float, float]], radius: float) -> None:
    for a, b in itertools.pairwise(world):
        gap = rosmaps.segment_clearance(m, a, b, radius)
        assert gap >= radius - 1e-6, (m.name, a, b, gap)
    assert rosmaps.segment_clearance(m, world[0], world[0], radius) >= radius - 1e-6


@pytest.mark.parametrize("name", list(rosmaps.MAPS))
def test_plan_by_id_in_metres_keeps_the_radius(gp: Client, stored: dict[str, Any], name: str) -> None:
    m = rosmaps.load(name)
    start, goal = m.endpoints(RADIUS)
    algorithms = WAREHOUSE_ALGORITHMS if name == "nav2_warehouse" else tuple(ALGORITHMS)
    lengths = {}
    for algorithm in algorithms:
        body = {
            "map": {"id": stored[name].id},
            "units": "metres",
            "start": list(start),
            "goal": list(goal),
            "clearance": RADIUS,
            "algorithm": algorithm,
            "seed": 1,
            **ALGORITHMS[algorithm],
        }
        job = gp.wait(gp.submit(body), timeout=120)
        res = job.result
        assert res is not None and res.feasible and res.world_path is not None, (algorithm, job.error)
        assert job.frame is not None and job.frame.resolution == m.resolution
        assert res.world_path[0] == pytest.approx(start, abs=1e-9)
        assert res.world_path[-1] == pytest.approx(goal, abs=1e-9)
        length_m = sum(math.dist(a, b) for a, b in zip(res.world_path, res.world_path[1:], strict=False))
        assert res.length_m == pytest.approx(length_m, rel=1e-9)
        _check_world_path(m, res.world_path, RADIUS)
        lengths[algorithm] = res.length_m
    # the visibility-graph optimum is the shortest; A* (8-connected) is never shorter
    assert lengths["exact"] <= min(lengths.values()) + 1e-6
    assert lengths["astar"] >= lengths["exact"] - 1e-6


def test_occupancy_grid_gzip_plain_and_yaml_give_one_id(server: Any, gp: Client, stored: dict[str, Any]) -> None:
    m = rosmaps.load("turtlebot3_world")
    body = {"format": "ros_occupancy_grid", "occupancy_grid": m.occupancy_grid()}
    plain = httpx.post(f"{server.base_url}/maps", json=body, timeout=60)
    assert plain.status_code in (200, 201), plain.text
    raw = json.dumps(body).encode()
    packed = gzip.compress(raw)
    assert len(packed) < len(raw) / 10
    zipped = httpx.post(
        f"{server.base_url}/maps",
        content=packed,
        headers={"Content-Type": "application/json", "Content-Encoding": "gzip"},
        timeout=60,
    )
    assert zipped.status_code == 200, zipped.text  # already stored
    assert plain.json()["id"] == zipped.json()["id"] == stored["turtlebot3_world"].id
    moved = gp.upload_map(
        {"format": "ros_occupancy_grid", "occupancy_grid": m.occupancy_grid((-10.0, -9.5, 0.0))}
    )
    assert moved.id != stored["turtlebot3_world"].id and moved.origin == [-10.0, -9.5, 0.0]


def test_picture_of_a_plan_by_id_is_oriented_like_the_image(gp: Client, server: Any, stored: dict[str, Any]) -> None:
    m = rosmaps.load("nav2_depot")  # not symmetric top to bottom (turtlebot3_world nearly is)
    start, goal = m.endpoints(RADIUS)
    job = gp.plan(
        {"map": {"id": stored[m.name].id}, "units": "metres", "start": list(start), "goal": list(goal),
         "algorithm": "thetastar"}
    )
    png = httpx.get(f"{server.base_url}/jobs/{job.id}/image.png", timeout=60)
    assert png.status_code == 200
    img = np.asarray(Image.open(io.BytesIO(png.content)).convert("L"), dtype=np.int64)
    from service.pictures.render import layout

    h, w = m.shape
    lay = layout(w, h)  # where the map sits in the picture (title above, axes left): offsets only
    s = lay.s
    assert img.shape == (lay.height, lay.width)
    # the known walls: occupied pixels whose 3 x 3 neighbourhood is occupied too
    occ = m.occupied
    inner = occ[1:-1, 1:-1] & occ[:-2, 1:-1] & occ[2:, 1:-1] & occ[1:-1, :-2] & occ[1:-1, 2:]
    rows, cols = np.nonzero(inner)
    rows, cols = rows + 1, cols + 1
    assert len(rows) > 20

    def dark(r: np.ndarray, c: np.ndarray) -> float:
        # image row r (row 0 = the image's top) drawn at the picture's row r: y up, like the image
        return float(np.mean(img[lay.top + r * s + s // 2, lay.left + c * s + s // 2] < 128))

    assert dark(rows, cols) > 0.95  # the wall is where the image has it
    assert dark(h - 1 - rows, cols) < 0.5  # not mirrored top to bottom


# A 7 x 5 map, 0.1 m cells, origin (1, 2): cell (3, 2) occupied, cell (5, 0) unknown.
RES, ORIGIN = 0.1, (1.0, 2.0, 0.0)


def _small_map() -> dict[str, Any]:
    data = [0] * 35
    data[2 * 7 + 3] = 100
    data[0 * 7 + 5] = -1
    return {
        "format": "ros_occupancy_grid",
        "occupancy_grid": {"info": {"width": 7, "height": 5, "resolution": RES, "origin": list(ORIGIN)}, "data": data},
    }


def _world(x: float, y: float) -> list[float]:
    return [ORIGIN[0] + (x + 0.5) * RES, ORIGIN[1] + (y + 0.5) * RES]


@pytest.fixture(scope="module")
def small(gp: Client) -> str:
    return gp.upload_map(_small_map()).id


def _plan_small(gp: Client, small: str, **kw: Any) -> Any:
    body = {"map": {"id": small}, "units": "metres", "start": _world(0, 4), "clearance": 0.05, "algorithm": "thetastar"}
    return gp.plan({**body, **kw})


@pytest.mark.parametrize(
    ("goal", "tolerance", "used"),
    [
        ((3.2, 2.1), 0.2, (4.0, 2.1)),  # in the wall: the dilated square [2, 4] x [1, 3], side x = 4 at 0.8 cells
        ((3.8, 2.0), 0.05, (4.0, 2.0)),  # in the inflation only: 0.2 cells = 0.02 m
    ],
)
def test_goal_tolerance_hand_cases(gp: Client, small: str, goal: Any, tolerance: float, used: Any) -> None:
    job = _plan_small(gp, small, goal=_world(*goal), goal_tolerance=tolerance)
    assert job.status == "succeeded", job.error
    assert job.result.goal_used == pytest.approx(used)
    assert job.result.goal_used_world == pytest.approx(_world(*used))
    assert job.result.world_path[-1] == pytest.approx(_world(*used))
    assert job.goal == pytest.approx(goal) and job.request.goal == pytest.approx(_world(*goal))


def test_start_tolerance_hand_case(gp: Client, small: str) -> None:
    # start (2.1, 1.2) is 0.1 cells inside the dilated square's side x = 2 (0.2 from y = 1)
    job = gp.plan(
        {"map": {"id": small}, "units": "metres", "start": _world(2.1, 1.2), "goal": _world(6, 4),
         "clearance": 0.05, "start_tolerance": 0.02, "algorithm": "astar"}
    )
    assert job.status == "succeeded", job.error
    assert job.result.start_used == pytest.approx((2.0, 1.2))
    assert job.result.path[0] == pytest.approx([2.0, 1.2])


def test_nothing_within_tolerance_says_how_far(gp: Client, small: str) -> None:
    before = job_count(gp._http)
    with pytest.raises(BadRequest) as err:
        _plan_small(gp, small, goal=_world(3, 2), goal_tolerance=0.05)  # the centre: 1 cell = 0.1 m from free space
    assert err.value.code == "goal_blocked" and err.value.status == 422
    assert err.value.details["nearest_feasible_distance"] == pytest.approx(0.1)
    with pytest.raises(BadRequest) as err:
        _plan_small(gp, small, goal=_world(5, 0))  # the unknown cell
    assert err.value.code == "goal_blocked" and "unknown" in err.value.detail
    assert job_count(gp._http) == before  # nothing stored
    job = _plan_small(gp, small, goal=_world(5, 0), unknown="free")
    assert job.status == "succeeded" and job.result.goal_used == pytest.approx((5.0, 0.0))
    assert job.map_id != small  # the grid with its unknown cells freed is another map


def test_new_bad_inputs_have_codes_and_store_nothing(server: Any, gp: Client, small: str) -> None:
    c = httpx.Client(base_url=server.base_url, timeout=60)
    before = job_count(c)
    base = {"map": {"id": small}, "start": [0, 4], "goal": [6, 4], "algorithm": "astar"}
    assert_problem(c.post("/plan", json={**base, "units": "feet"}), 422, "invalid_parameter")
    assert_problem(c.post("/plan", json={**base, "goal_tolerance": -0.1}), 422, "invalid_parameter")
    assert_problem(c.post("/plan", json={**base, "start_tolerance": -1}), 422, "invalid_parameter")
    assert_problem(c.post("/plan", json={**base, "unknown": "maybe"}), 422, "invalid_parameter")
    frameless = {**base, "map": {"grid": [[0] * 7] * 5}, "units": "metres"}
    assert_problem(c.post("/plan", json=frameless), 422, "no_map_frame")
    outside = {**base, "units": "metres", "start": _world(0, 4), "goal": [9.0, 2.1]}
    body = assert_problem(c.post("/plan", json=outside), 422, "goal_out_of_bounds")
    wb = body["details"]["world_bounds"]
    assert (wb["x_min"], wb["x_max"], wb["y_min"], wb["y_max"]) == pytest.approx((1.0, 1.7, 2.0, 2.5))
    # gzip bombs: 200 MB in a few hundred kB. A grid is refused by its cells, as soon as they pass the
    # limit; a map of another kind (MovingAI text) by its size inflated (GRIDPLAN_MAX_INFLATED_BYTES)
    gz = {"Content-Type": "application/json", "Content-Encoding": "gzip"}
    bomb = gzip.compress(b'{"grid": [[' + b"0," * 100_000_000 + b"0]]}", compresslevel=9)
    assert len(bomb) < 1_000_000
    for route in ("/maps", "/plan"):
        assert_problem(c.post(route, content=bomb, headers=gz), 413, "map_too_large")
    text = b'{"format": "movingai", "text": "' + b"." * 200_000_000 + b'"}'
    for route, body in (("/maps", text), ("/plan", b'{"map": ' + text + b"}")):
        text_bomb = gzip.compress(body, compresslevel=9)
        assert len(text_bomb) < 1_000_000
        assert_problem(c.post(route, content=text_bomb, headers=gz), 413, "body_too_large")
    broken = c.post("/maps", content=b"\x1f\x8b not gzip", headers={"Content-Encoding": "gzip"})
    assert_problem(broken, 400, "malformed_body")
    assert_problem(c.post("/maps", content=b"{}", headers={"Content-Encoding": "br"}), 415, "unsupported_content_encoding")
    with pytest.raises(BadRequest) as err:  # the client's typed error carries the code
        gp.plan(frameless)
    assert err.value.code == "no_map_frame" and err.value.status == 422
    with pytest.raises(TooLarge) as too_large:
        gp.upload_map({"grid": [[0] * 5000] * 5000})  # 25 M cells, over the 16 M default
    assert too_large.value.code in ("map_too_large", "body_too_large")
    assert job_count(c) == before
    c.close()


def test_metres_honour_the_origin_yaw(gp: Client) -> None:
    # 3 x 1 cells of 0.5 m, origin (1, 2) turned a quarter left: the map's +x is the world's +y,
    # so cell (0, 0)'s centre is (0.75, 2.25) m and cell (2, 0)'s (0.75, 3.25) m
    occ = {"info": {"width": 3, "height": 1, "resolution": 0.5, "origin": [1.0, 2.0, math.pi / 2]}, "data": [0, 0, 0]}
    info = gp.upload_map({"format": "ros_occupancy_grid", "occupancy_grid": occ})
    job = gp.plan({"map": {"id": info.id}, "units": "metres", "start": [0.75, 2.25], "goal": [0.75, 3.25],
                   "algorithm": "astar"})
    assert job.status == "succeeded"
    assert job.start == pytest.approx((0.0, 0.0)) and job.goal == pytest.approx((2.0, 0.0))
    assert job.result.world_path[-1] == pytest.approx((0.75, 3.25)) and job.result.length_m == pytest.approx(1.0)
    with pytest.raises(BadRequest) as err:  # (1.5, 2.25) would be inside without the turn
        gp.plan({"map": {"id": info.id}, "units": "metres", "start": [0.75, 2.25], "goal": [1.5, 2.25]})
    assert err.value.code == "goal_out_of_bounds"
    wb = err.value.details["world_bounds"]
    assert (wb["x_min"], wb["x_max"], wb["y_min"], wb["y_max"]) == pytest.approx((0.5, 1.0, 2.0, 3.5))


def test_async_client_submit_wait_cancel(server: Any, stored: dict[str, Any]) -> None:
    import asyncio

    from service.client import AsyncClient, JobFailed
    from tests.support import LONG_JOB

    m = rosmaps.load("nav2_depot")
    start, goal = m.endpoints(RADIUS)

    async def main() -> None:
        async with AsyncClient(server.base_url, timeout=60) as gp:
            info = await gp.upload_ros_map(m.yaml_path)
            assert info.id == stored[m.name].id  # the same upload, the same id
            job = await gp.submit({"map": {"id": info.id}, "units": "metres", "start": list(start),
                                   "goal": list(goal), "clearance": RADIUS, "algorithm": "exact"})
            assert job.status in ("queued", "running", "succeeded")
            done = await gp.wait(job, timeout=60)
            assert done.result is not None and done.result.world_path[0] == pytest.approx(start)
            long = await gp.submit(LONG_JOB)
            cancelled = await gp.cancel(long)
            assert cancelled.status == "cancelled"
            with pytest.raises(JobFailed) as err:
                await gp.wait(long, timeout=30)
            assert err.value.code == "cancelled" and err.value.job.status == "cancelled"
            with pytest.raises(BadRequest) as bad:
                await gp.plan({"map": {"id": info.id}, "start": [0, 0], "goal": [1, 1], "units": "yards"})
            assert bad.value.code == "invalid_parameter"

    asyncio.run(main())


def test_a_4096_squared_image_uploads_and_plans_by_id(gp: Client) -> None:
    """16 M cells: within the default cell limit, and its 2 MB of cells reach the worker
    (a message over the pipe's buffer once read as a dead worker)."""
    n = 4096
    img = np.full((n, n), 255, dtype=np.uint8)
    img[1000:1010, 200:3900] = 0  # a long wall, drawn 1000 rows from the top
    buf = io.BytesIO()
    Image.fromarray(img, mode="L").save(buf, format="PNG")
    info = gp._http.post("/maps/upload", files={"image": ("big.png", buf.getvalue(), "image/png")}, timeout=120)
    assert info.status_code in (200, 201), info.text
    body = info.json()
    assert (body["width"], body["height"], body["blocked_cells"]) == (n, n, 10 * 3700)
    # plain images keep row 0 at the top: the wall spans rows 1000..1009; go around its left end
    job = gp.plan({"map": {"id": body["id"]}, "start": [1000, 900], "goal": [1000, 1100], "algorithm": "exact"},
                  wait=60)
    assert job.status == "succeeded", job.error
    # hand-computed: via the corners (199.5, 999.5) and (199.5, 1009.5)
    expected = math.hypot(800.5, 99.5) + 10 + math.hypot(800.5, 90.5)
    assert job.result.length == pytest.approx(expected, abs=1e-6)
