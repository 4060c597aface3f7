"""Headings on every plan result (issue 23 item 3, DESIGN §1d): ``poses``, ``world_poses``, ``nav_path``.

Against a real ``gridplan serve`` on a SQLite file. Each expected yaw is computed here from the
returned path with atan2 (a vertex faces along its outgoing segment; the last one the goal's yaw
when given, else its incoming segment), world yaws add the map origin's yaw, quaternions are
checked against the yaws; requests without a yaw keep every old field as it was.
"""

from __future__ import annotations

import math
from typing import Any

import httpx
import numpy as np
import pytest

from planners.formats.maps import grid_to_world
from tests.support import assert_problem, job_count, ros_occupancy

ENV1 = {"preset": "paper-env1"}


@pytest.fixture(scope="module")
def client(make_module_server: Any) -> Any:
    srv = make_module_server().start()
    with srv.client(timeout=120) as c:
        yield c


def _wrap(a: Any) -> Any:
    return (np.asarray(a, dtype=float) + math.pi) % (2 * math.pi) - math.pi


def _expected_yaws(path: np.ndarray, goal_yaw: float | None) -> np.ndarray:
    d = np.diff(path, axis=0)
    seg = np.arctan2(d[:, 1], d[:, 0])
    return np.concatenate([seg, [seg[-1] if goal_yaw is None else goal_yaw]])


def _check_poses(res: dict[str, Any], goal_yaw: float | None) -> np.ndarray:
    path = np.asarray(res["path"], dtype=float)
    poses = np.asarray(res["poses"], dtype=float)
    assert poses.shape == (len(path), 3)
    np.testing.assert_array_equal(poses[:, :2], path)
    np.testing.assert_allclose(_wrap(poses[:, 2] - _expected_yaws(path, goal_yaw)), 0.0, atol=1e-12)
    assert res.get("reverse") is None and res.get("search_cost") is None
    return poses


@pytest.mark.parametrize("algorithm", ["astar", "thetastar", "exact", "mpso"])
def test_poses_face_along_the_path_and_end_at_the_goal_yaw(client: httpx.Client, algorithm: str) -> None:
    r = client.post("/plan", json={"map": ENV1, "start": [1, 1, 2.0], "goal": [22, 30, -2.5], "algorithm": algorithm, "seed": 3},
                    params={"wait": 60})  # fmt: skip
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["start_yaw"] == 2.0 and job["goal_yaw"] == -2.5 and job["request"]["start"] == [1, 1, 2.0]
    assert job["start"] == [1, 1] and job["goal"] == [22, 30]
    poses = _check_poses(job["result"], -2.5)
    assert poses[-1, 2] == -2.5  # the goal's yaw, not the incoming segment's
    assert job["result"]["world_poses"] is None and job["result"]["nav_path"] is None  # no frame
    assert client.get(f"/jobs/{job['id']}").json() == job


def test_without_yaws_the_result_is_as_before_with_poses_added(client: httpx.Client) -> None:
    job = client.post("/plan", json={"map": ENV1, "algorithm": "exact"}, params={"wait": 60}).json()
    assert job["status"] == "succeeded" and job["start_yaw"] is None and job["goal_yaw"] is None
    res = job["result"]
    assert res["length"] > 0 and res["proven_optimal"] and len(res["path"]) >= 2
    _check_poses(res, None)


def test_start_equal_to_goal_takes_the_goal_yaw(client: httpx.Client) -> None:
    job = client.post("/plan", json={"map": ENV1, "start": [1, 1, 0.5], "goal": [1, 1, 1.5], "algorithm": "astar"},
                      params={"wait": 60}).json()  # fmt: skip
    assert job["status"] == "succeeded", job
    assert [p[2] for p in job["result"]["poses"]] == [1.5] * len(job["result"]["path"])


@pytest.mark.parametrize("origin_yaw", [0.0, 0.7, -2.9])
def test_world_poses_and_nav_path_on_a_rotated_ros_map(client: httpx.Client, origin_yaw: float) -> None:
    res_m, origin = 0.05, (1.5, -3.0, origin_yaw)
    grid = np.zeros((30, 40), dtype=int)
    grid[5:25, 15:18] = 1
    (sx, sy), (gx, gy) = grid_to_world([(3, 10), (35, 12)], res_m, origin)
    goal_world_yaw = 1.1  # in the map frame
    body = {"map": ros_occupancy(grid, res_m, origin), "units": "metres", "algorithm": "thetastar",
            "start": [float(sx), float(sy), 0.2], "goal": [float(gx), float(gy), goal_world_yaw]}  # fmt: skip
    r = client.post("/plan", json=body, params={"wait": 60})
    assert r.status_code == 200, r.text
    job = r.json()
    res = job["result"]
    # yaws in metres are the map frame's; in cells the grid's (the origin's yaw taken off)
    assert job["goal_yaw"] == pytest.approx(float(_wrap(goal_world_yaw - origin_yaw)), abs=1e-12)
    poses = _check_poses(res, job["goal_yaw"])
    world = np.asarray(res["world_poses"], dtype=float)
    np.testing.assert_allclose(world[:, :2], np.asarray(res["world_path"]), atol=1e-12)
    np.testing.assert_allclose(_wrap(world[:, 2] - (poses[:, 2] + origin_yaw)), 0.0, atol=1e-12)
    wp = np.asarray(res["world_path"])
    seg_world = np.arctan2(np.diff(wp[:, 1]), np.diff(wp[:, 0]))  # headings measured in the map frame itself
    np.testing.assert_allclose(_wrap(world[:-1, 2] - seg_world), 0.0, atol=1e-9)
    assert abs(float(_wrap(world[-1, 2] - goal_world_yaw))) < 1e-12
    nav = res["nav_path"]
    assert nav["header"]["frame_id"] == "map" and len(nav["poses"]) == len(world)
    for p, (x, y, yaw) in zip(nav["poses"], world, strict=True):
        assert p["header"]["frame_id"] == "map"
        pos, q = p["pose"]["position"], p["pose"]["orientation"]
        assert (pos["x"], pos["y"], pos["z"]) == (x, y, 0.0)
        assert (q["x"], q["y"]) == (0.0, 0.0)
        assert q["z"] == pytest.approx(math.sin(yaw / 2), abs=1e-12) and q["w"] == pytest.approx(math.cos(yaw / 2), abs=1e-12)


def test_plans_batch_pairs_carry_poses(client: httpx.Client) -> None:
    pairs = [{"start": [1, 1, 0.3], "goal": [22, 30, 1.0]}, {"start": [2, 5], "goal": [20, 3]}]
    job = client.post("/plans", json={"map": ENV1, "pairs": pairs}, params={"wait": 60}).json()
    assert job["status"] == "succeeded", job
    first, second = job["results"]
    _check_poses(first, 1.0)
    _check_poses(second, None)


@pytest.mark.parametrize(
    ("start", "goal", "code"),
    [([1, 1, "up"], [22, 30], "invalid_yaw"), ([1, 1], [22, 30, None], "invalid_yaw"), ([1, 1, 0, 0], [22, 30], "invalid_parameter")],
)
def test_bad_yaws_are_refused_and_nothing_is_stored(client: httpx.Client, start: list[Any], goal: list[Any], code: str) -> None:
    before = job_count(client)
    assert_problem(client.post("/plan", json={"map": ENV1, "start": start, "goal": goal, "algorithm": "astar"}), 422, code)
    assert_problem(client.post("/plans", json={"map": ENV1, "pairs": [{"start": start, "goal": goal}]}), 422, code)
    assert job_count(client) == before
