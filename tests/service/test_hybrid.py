"""``algorithm: hybrid`` in ``POST /plan``: vehicles with a turning radius and a footprint (issue 26, DESIGN §1d).

Against a real ``gridplan serve`` (uvicorn, the process pool) on a SQLite file. Every returned
path is checked by the independent checker of the planner tests
(tests/planners/vehicles_reference.py: dense samples, exact point-to-square distances), its
headings by atan2 of its own steps, its ``nav_path`` quaternions against its yaws; bad input
against its code and the job count (nothing stored).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from typing import Any

import httpx
import numpy as np
import pytest

from planners.formats.maps import grid_to_world
from service.client import Client, ClosedEnvironment, Kinematics, PlanRequest
from tests.planners.vehicles_reference import reference_problems
from tests.support import assert_problem, job_count, ros_occupancy, until, wait_running, wait_terminal

OPEN = np.zeros((20, 30), dtype=int).tolist()


def _aisle() -> np.ndarray:
    """A hall with a dead-end aisle 5 cells wide going up from its top wall (as in the planner tests)."""
    g = np.zeros((50, 60), dtype=int)
    g[:22, :] = 1
    g[:22, 28:33] = 0
    g[:3, :] = 1
    return g


PARKED = [30.0, 6.0, -math.pi / 2]  # at the end of the aisle, nose to the wall


def _walls() -> np.ndarray:
    g = np.zeros((40, 60), dtype=int)
    g[0:26, 18:21] = 1
    g[14:40, 38:41] = 1
    return g


@pytest.fixture(scope="module")
def server(make_module_server: Any) -> Any:
    return make_module_server().start()


@pytest.fixture(scope="module")
def client(server: Any) -> Any:
    with server.client(timeout=120) as c:
        yield c


def _plan(client: httpx.Client, body: dict[str, Any], wait: float = 60) -> httpx.Response:
    return client.post("/plan", json=body, params={"wait": wait})


def _wrap(a: Any) -> Any:
    return (np.asarray(a, dtype=float) + math.pi) % (2 * math.pi) - math.pi


def _assert_path_consistent(res: dict[str, Any]) -> np.ndarray:
    """path = the poses' points, length = their polyline, reverse one per pose."""
    poses = np.asarray(res["poses"], dtype=float)
    assert poses.shape[1] == 3 and len(res["reverse"]) == len(poses)
    np.testing.assert_allclose(np.asarray(res["path"]), poses[:, :2], atol=0)
    assert res["length"] == pytest.approx(float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()), rel=1e-12)
    assert res["feasible"] and res["planner_status"] == "solved"
    return poses


CASES = [
    ("dubins", OPEN, [3, 10, 0.0], [25, 4, 1.0], {"robot_radius": 1.0}, 4.0),
    ("reeds_shepp", OPEN, [3, 10, 0.0], [6, 10, math.pi], {"robot_radius": 1.0}, 4.0),
    ("dubins", _walls().tolist(), [5, 5, math.pi / 2], [55, 35, 0.0], {"robot_radius": 1.5}, 3.0),
    ("reeds_shepp", _walls().tolist(), [5, 5, 0.0], [55, 35, None], {"footprint": [[1.6, 0.9], [-0.8, 0.9], [-0.8, -0.9], [1.6, -0.9]]}, 3.0),
    ("dubins", _walls().tolist(), [5, 30, -math.pi / 2], [50, 5, math.pi], {"footprint": [[1.5, 0.0], [-0.8, 1.0], [-0.8, -1.0]]}, 3.0),
]


@pytest.mark.parametrize(("model", "grid", "start", "goal", "outline", "radius"), CASES)
def test_hybrid_paths_pass_the_independent_checker(
    client: httpx.Client, model: str, grid: list[list[int]], start: list[float], goal: list[Any], outline: dict[str, Any], radius: float
) -> None:
    goal_sent = goal if goal[2] is not None else goal[:2]
    body = {"map": {"grid": grid}, "start": start, "goal": goal_sent, "algorithm": "hybrid", "timeout_s": 20,
            "kinematics": {"model": model, "min_turning_radius": radius}, **outline}  # fmt: skip
    r = _plan(client, body)
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["status"] == "succeeded" and job["algorithm"] == "hybrid", job
    res = job["result"]
    poses = _assert_path_consistent(res)
    problems = reference_problems(
        np.asarray(grid, dtype=bool), poses, np.asarray(res["reverse"]), model=model, radius=radius,
        start=start, goal=goal, robot_radius=outline.get("robot_radius"), footprint=outline.get("footprint"),
    )  # fmt: skip
    assert problems == [], problems[:3]
    if model == "dubins":
        assert not any(res["reverse"])
    # a pose's heading is its motion's: consecutive poses move along their mean heading (backwards in reverse)
    d = np.diff(poses[:, :2], axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-9
    mean = poses[:-1, 2] + 0.5 * _wrap(np.diff(poses[:, 2])) + np.where(np.asarray(res["reverse"][1:]), math.pi, 0.0)
    assert np.abs(_wrap(np.arctan2(d[:, 1], d[:, 0]) - mean))[moving].max() < 1e-6
    assert job["start_yaw"] == pytest.approx(start[2]) and (job["goal_yaw"] is None) == (goal[2] is None)
    assert res["world_poses"] is None and res["nav_path"] is None  # no frame
    assert res["search_cost"] >= res["length"] - 1e-9
    assert job["request"]["kinematics"]["model"] == model
    assert client.get(f"/jobs/{job['id']}").json() == job


def test_reeds_shepp_backs_out_of_a_dead_end_where_dubins_has_no_path(client: httpx.Client) -> None:
    grid = _aisle()
    body = {"map": {"grid": grid.tolist()}, "start": PARKED, "goal": [45, 38, 0.0], "algorithm": "hybrid",
            "robot_radius": 1.5, "timeout_s": 10}  # fmt: skip
    before = job_count(client)
    dub = _plan(client, {**body, "kinematics": {"model": "dubins", "min_turning_radius": 6}})
    if dub.status_code == 422:  # the lattice exhausted: no path, the job stored and named
        problem = assert_problem(dub, 422, "closed_environment")
        assert client.get(f"/jobs/{problem['job_id']}").json()["status"] == "failed"
    else:  # or it ran out of time
        assert dub.status_code == 200 and dub.json()["error"]["code"] == "deadline_exceeded", dub.text
    rs = _plan(client, {**body, "kinematics": {"model": "reeds_shepp", "min_turning_radius": 6}})
    assert rs.status_code == 200, rs.text
    res = rs.json()["result"]
    poses = _assert_path_consistent(res)
    assert any(res["reverse"])
    assert reference_problems(grid.astype(bool), poses, np.asarray(res["reverse"]), model="reeds_shepp", radius=6,
                              start=PARKED, goal=[45, 38, 0.0], robot_radius=1.5) == []  # fmt: skip
    assert job_count(client) == before + 2


def test_metres_on_a_rotated_ros_map_give_world_poses_and_a_nav_path(client: httpx.Client) -> None:
    res_m, origin = 0.05, (2.0, -1.0, 0.4)
    grid = _walls()
    occ = ros_occupancy(grid, res_m, origin)
    cells_start, cells_goal = (5.0, 5.0, 0.3), (55.0, 35.0, -1.2)
    # the same poses in the map frame
    (sx, sy), (gx, gy) = grid_to_world([cells_start[:2], cells_goal[:2]], res_m, origin)
    start_m = [float(sx), float(sy), cells_start[2] + origin[2]]
    goal_m = [float(gx), float(gy), cells_goal[2] + origin[2]]
    body = {"map": occ, "units": "metres", "start": start_m, "goal": goal_m, "algorithm": "hybrid", "timeout_s": 20,
            "kinematics": {"model": "reeds_shepp", "min_turning_radius": 0.15}, "robot_radius": 0.06}  # fmt: skip
    r = _plan(client, body)
    assert r.status_code == 200, r.text
    job = r.json()
    res = job["result"]
    poses = _assert_path_consistent(res)
    assert job["start_yaw"] == pytest.approx(cells_start[2], abs=1e-9) and job["goal_yaw"] == pytest.approx(cells_goal[2], abs=1e-9)
    assert reference_problems(grid.astype(bool), poses, np.asarray(res["reverse"]), model="reeds_shepp", radius=0.15 / res_m,
                              start=cells_start, goal=cells_goal, robot_radius=0.06 / res_m) == []  # fmt: skip
    world = np.asarray(res["world_poses"])
    np.testing.assert_allclose(world[:, :2], grid_to_world(poses[:, :2], res_m, origin), atol=1e-9)
    np.testing.assert_allclose(_wrap(world[:, 2] - poses[:, 2] - origin[2]), 0.0, atol=1e-9)
    assert abs(_wrap(world[0, 2] - start_m[2])) < 1e-9 and abs(_wrap(world[-1, 2] - goal_m[2])) < 1e-6
    nav = res["nav_path"]
    assert nav["header"]["frame_id"] == "map" and len(nav["poses"]) == len(world)
    for p, (x, y, yaw) in zip(nav["poses"], world, strict=True):
        assert p["header"]["frame_id"] == "map"
        pos, q = p["pose"]["position"], p["pose"]["orientation"]
        assert (pos["x"], pos["y"], pos["z"]) == pytest.approx((x, y, 0.0), abs=1e-12)
        assert q["x"] == 0.0 and q["y"] == 0.0 and math.hypot(q["z"], q["w"]) == pytest.approx(1.0, abs=1e-12)
        assert abs(_wrap(2 * math.atan2(q["z"], q["w"]) - yaw)) < 1e-9
    assert res["length_m"] == pytest.approx(res["length"] * res_m)


def test_a_tiny_deadline_is_deadline_exceeded(client: httpx.Client) -> None:
    big = np.zeros((200, 200), dtype=int)
    big[:50, :60] = _aisle()
    body = {"map": {"grid": big.tolist()}, "start": PARKED, "goal": [180, 180, 0.0], "algorithm": "hybrid",
            "kinematics": {"model": "reeds_shepp", "min_turning_radius": 6}, "robot_radius": 1.5, "timeout_s": 1e-4}  # fmt: skip
    r = _plan(client, body)
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["status"] == "failed" and job["error"]["code"] == "deadline_exceeded", job
    assert job["result"]["path"] is None and job["result"]["poses"] is None and job["result"]["nav_path"] is None


BOWTIE = [[2.0, 1.0], [-1.0, -1.0], [2.0, -1.5], [-1.0, 1.5]]
KIN = {"model": "dubins", "min_turning_radius": 3}
BAD: list[tuple[str, dict[str, Any], str]] = [
    ("turning radius 0", {"kinematics": {"model": "dubins", "min_turning_radius": 0}}, "invalid_radius"),
    ("turning radius < 0", {"kinematics": {"model": "dubins", "min_turning_radius": -2}}, "invalid_radius"),
    ("robot radius 0", {"robot_radius": 0}, "invalid_radius"),
    ("robot radius < 0", {"robot_radius": -1}, "invalid_radius"),
    ("bow-tie footprint", {"robot_radius": None, "footprint": BOWTIE}, "invalid_footprint"),
    ("two-vertex footprint", {"robot_radius": None, "footprint": [[1, 0], [-1, 0]]}, "invalid_footprint"),
    ("flat footprint", {"robot_radius": None, "footprint": [[1, 0], [0, 0], [-1, 0]]}, "invalid_footprint"),
    ("both outlines", {"footprint": [[1, 1], [-1, 1], [-1, -1], [1, -1]]}, "invalid_footprint"),
    ("no outline", {"robot_radius": None}, "invalid_footprint"),
    ("missing start yaw", {"start": [3, 10]}, "missing_start_yaw"),
    ("start yaw a string", {"start": [3, 10, "north"]}, "invalid_yaw"),
    ("goal yaw a string", {"goal": [25, 4, "east"]}, "invalid_yaw"),
    ("unknown model", {"kinematics": {"model": "ackermann", "min_turning_radius": 3}}, "unknown_model"),
    ("no kinematics", {"kinematics": None}, "invalid_parameter"),
    ("clearance with hybrid", {"clearance": 0.5}, "unsupported_parameter"),
    ("a variant", {"variant": "paper"}, "invalid_parameter"),
    ("unknown param", {"params": {"headingz": 72}}, "invalid_parameter"),
    ("kinematics on astar", {"algorithm": "astar", "robot_radius": None}, "unsupported_parameter"),
    ("robot_radius on mga", {"algorithm": "mga", "kinematics": None}, "unsupported_parameter"),
    ("footprint on thetastar", {"algorithm": "thetastar", "kinematics": None, "robot_radius": None, "footprint": [[1, 1], [-1, 1], [0, -1]]}, "unsupported_parameter"),
    ("start in a wall", {"map": {"grid": _walls().tolist()}, "start": [19, 10, 0.0]}, "start_blocked"),
    ("footprint touching a wall at the start", {"map": {"grid": _walls().tolist()}, "start": [16.5, 10, 0.0], "robot_radius": 1.2}, "start_blocked"),
    ("goal off the map", {"goal": [40, 4, 0.0]}, "goal_out_of_bounds"),
]


@pytest.mark.parametrize(("what", "change", "code"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_refused_with_its_code_and_nothing_is_stored(client: httpx.Client, what: str, change: dict[str, Any], code: str) -> None:
    body = {"map": {"grid": OPEN}, "start": [3, 10, 0.0], "goal": [25, 4, 1.0], "algorithm": "hybrid", "kinematics": KIN, "robot_radius": 1.0}
    body = {k: v for k, v in {**body, **change}.items() if v is not None}
    before = job_count(client)
    problem = assert_problem(client.post("/plan", json=body), 422, code)
    assert job_count(client) == before, what
    if code == "unsupported_parameter":
        assert problem["details"]["parameter"] in ("kinematics", "robot_radius", "footprint", "clearance")
    if what == "robot_radius on mga":
        assert "robot_radius (a round robot) is planned by astar, thetastar, exact and hybrid" in problem["detail"]


@pytest.mark.parametrize("yaw", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_a_yaw_that_is_not_a_finite_number_is_invalid_yaw(client: httpx.Client, yaw: str) -> None:
    for algorithm, extra in (("hybrid", {"kinematics": KIN, "robot_radius": 1.0}), ("astar", {})):
        body = json.dumps({"map": {"grid": OPEN}, "start": [3, 10, 0.0], "goal": [25, 4, 0.0], "algorithm": algorithm, **extra})
        body = body.replace('"start": [3, 10, 0.0]', f'"start": [3, 10, {yaw}]')
        before = job_count(client)
        r = client.post("/plan", content=body, headers={"Content-Type": "application/json"})
        assert_problem(r, 422, "invalid_yaw")
        assert job_count(client) == before


def test_hybrid_is_listed_and_filtered(client: httpx.Client) -> None:
    algos = {a["name"]: a for a in client.get("/algorithms").json()}
    assert algos["hybrid"]["available"] and set(algos["hybrid"]["kinematics"]["properties"]) >= {
        "model", "min_turning_radius", "reverse_penalty", "change_penalty", "non_straight_penalty"}  # fmt: skip
    body = {"map": {"grid": OPEN}, "start": [3, 10, 0.0], "goal": [25, 4], "algorithm": "hybrid", "kinematics": KIN, "robot_radius": 1.0}
    job = _plan(client, body).json()
    listed = client.get("/jobs", params={"algorithm": "hybrid", "limit": 500}).json()["items"]
    assert job["id"] in {j["id"] for j in listed} and all(j["algorithm"] == "hybrid" for j in listed)


def test_the_picture_draws_the_footprint_along_the_path_with_headings(client: httpx.Client) -> None:
    rect = [[1.6, 0.9], [-0.8, 0.9], [-0.8, -0.9], [1.6, -0.9]]
    body = {"map": {"grid": _walls().tolist()}, "start": [5, 5, 0.0], "goal": [55, 35, 0.5], "algorithm": "hybrid",
            "kinematics": {"model": "reeds_shepp", "min_turning_radius": 3}, "footprint": rect, "timeout_s": 20}
    job = _plan(client, body).json()
    assert job["status"] == "succeeded", job
    poses = job["result"]["poses"]
    r = client.get(f"/jobs/{job['id']}/image.svg")
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(r.text)
    ns = {"s": "http://www.w3.org/2000/svg"}
    outlines = root.findall(".//s:g[@id='footprints']/s:polygon", ns)
    heads = root.findall(".//s:g[@id='headings']/s:g", ns)
    assert 2 <= len(outlines) == len(heads) <= 8
    picked = [int(o.get("data-pose")) for o in outlines]
    assert picked[0] == 0 and picked[-1] == len(poses) - 1
    for o, h in zip(outlines, heads, strict=True):
        x, y, yaw = poses[int(o.get("data-pose"))]
        c, s = math.cos(yaw), math.sin(yaw)
        want = np.array([(x + c * px - s * py, y + s * px + c * py) for px, py in rect])
        got = np.array([[float(v) for v in p.split(",")] for p in o.get("points").split()])
        np.testing.assert_allclose(got, want, atol=1e-3)
        line = h.find("s:line", ns)
        dx, dy = float(line.get("x2")) - float(line.get("x1")), float(line.get("y2")) - float(line.get("y1"))
        assert abs(_wrap(math.atan2(dy, dx) - yaw)) < 1e-2
    assert "Hybrid-A*" in root.find(".//s:text[@id='heading']", ns).text


def test_the_python_client_sends_a_typed_vehicle_and_reads_its_poses(server: Any) -> None:
    grid = _aisle()
    req = PlanRequest(map={"grid": grid.tolist()}, algorithm="hybrid", start=tuple(PARKED), goal=(45.0, 38.0, 0.0),
                      kinematics=Kinematics(model="reeds_shepp", min_turning_radius=6), robot_radius=1.5, timeout_s=10)
    with Client(server.base_url, timeout=120) as gp:
        job = gp.plan(req, wait=60)
        assert job.status == "succeeded" and job.result is not None and job.result.poses and job.result.reverse
        assert reference_problems(grid.astype(bool), job.result.poses, job.result.reverse, model="reeds_shepp", radius=6,
                                  start=PARKED, goal=[45, 38, 0.0], robot_radius=1.5) == []
        with pytest.raises(ClosedEnvironment):
            gp.plan(req.model_copy(update={"kinematics": Kinematics(model="dubins", min_turning_radius=6), "timeout_s": 30}), wait=60)


def test_a_running_hybrid_job_is_cancelled(client: httpx.Client) -> None:
    """Dubins cannot park nose out in the dead end: on a large open hall it searches until its node
    limit, long enough to be cancelled while it runs; the worker is free again afterwards."""
    big = np.zeros((400, 400), dtype=int)
    big[:50, :60] = _aisle()
    body = {"map": {"grid": big.tolist()}, "start": [200.0, 300.0, 0.0], "goal": [30.0, 6.0, math.pi / 2], "algorithm": "hybrid",
            "kinematics": {"model": "dubins", "min_turning_radius": 6}, "robot_radius": 1.5, "timeout_s": 60}
    r = client.post("/plan", json=body, params={"wait": 0})
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    wait_running(client, job_id, timeout=60)
    assert client.delete(f"/jobs/{job_id}").status_code == 200
    done = wait_terminal(client, job_id, timeout=60)
    assert done["status"] == "cancelled" and (done["result"] is None or done["result"]["path"] is None), done
    until(lambda: all(w["job_id"] != job_id for w in client.get("/readyz").json()["pool"]["workers"]) or None, 60, what="the worker to be free")
