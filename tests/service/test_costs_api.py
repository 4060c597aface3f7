"""POST /plan with Nav2's inflation costs (issue 23 item 2, DESIGN §1c), against a real
``gridplan serve`` on a SQLite file.

The expected numbers are computed here from the map by the plain-Python references of
``tests/planners/cost_reference.py`` (Nav2's formula on brute-force distances, a textbook
Dijkstra on the 8-connected grid, brute-force clearances), never by the service's code.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import httpx
import numpy as np
import pytest

from tests.planners.cost_reference import dijkstra_8, inflation_costs, path_clearance
from tests.planners.reference import reference_path_feasible
from tests.planners.vehicles_reference import reference_problems
from tests.support import assert_problem, job_count, ros_occupancy

RES = 0.05
ROBOT_M = 0.1  # two cells
COST_M = {"inflation_radius": 0.4, "cost_scaling_factor": 4.0, "weight": 2.0}
CELLS_COST = {"inflation_radius": 0.4 / RES, "cost_scaling_factor": 4.0 * RES, "weight": 2.0}
"""The same layer in cells: radii over the resolution, the scaling factor times it."""


def _warehouse() -> np.ndarray:
    """A 36 x 24 room with shelves: aisles wide enough for the costs to push a path off the walls."""
    g = np.zeros((24, 36), dtype=bool)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = True
    for x0 in (7, 17, 27):
        g[4:17, x0 : x0 + 3] = True
    g[10:12, 12:14] = True
    return g


GRID = _warehouse()
MAP = ros_occupancy(GRID, RES, (1.0, -2.0, 0.0))


@pytest.fixture(scope="module")
def client(make_module_server: Any) -> Any:
    srv = make_module_server().start()
    with srv.client(timeout=120) as c:
        yield c


def _factors(weight: float, robot_m: float = ROBOT_M) -> np.ndarray:
    c = inflation_costs(GRID, robot_m, COST_M["inflation_radius"], COST_M["cost_scaling_factor"], RES)
    return 1.0 + weight * np.minimum(c, 252) / 252


def _cell(x: int, y: int) -> list[float]:
    """Cell (x, y)'s centre in metres (origin (1, -2), no yaw)."""
    return [1.0 + (x + 0.5) * RES, -2.0 + (y + 0.5) * RES]


def _plan(client: httpx.Client, algorithm: str, a: tuple[int, int], b: tuple[int, int], **extra: Any) -> dict[str, Any]:
    """Plan from cell ``a`` to cell ``b`` (sent in metres unless ``extra`` says otherwise)."""
    body = {"map": MAP, "units": "metres", "start": _cell(*a), "goal": _cell(*b), "algorithm": algorithm,
            "clearance": ROBOT_M, "cost": COST_M, "seed": 2, **extra}  # fmt: skip
    r = client.post("/plan", json=body, params={"wait": 60})
    assert r.status_code == 200, r.text
    job: dict[str, Any] = r.json()
    assert job["status"] == "succeeded", job
    return job


@pytest.mark.parametrize(("start", "goal"), [((3, 3), (32, 19)), ((4, 20), (32, 5)), ((12, 2), (23, 21))])
def test_astar_cost_is_the_reference_optimum_of_the_objective(client: httpx.Client, start: tuple[int, int], goal: tuple[int, int]) -> None:
    # in cells, so that the endpoints are exactly cell centres; at clearance 0 the graph is the MovingAI rule's
    job = _plan(client, "astar", start, goal, clearance=0.0, units="cells", start=list(start), goal=list(goal), cost=CELLS_COST)
    res = job["result"]
    want = dijkstra_8(GRID, _factors(COST_M["weight"], robot_m=0.0), start, goal)
    assert res["cost"] == pytest.approx(want, rel=1e-6)  # the layer is float32
    assert res["cost_m"] == pytest.approx(want * RES, rel=1e-6)
    assert reference_path_feasible(GRID, res["path"])
    clearance = path_clearance(GRID, np.asarray(res["path"]))
    assert res["min_clearance"] == pytest.approx(clearance, abs=1e-9)
    assert res["min_clearance_m"] == pytest.approx(clearance * RES, abs=1e-9)
    assert job["request"]["cost"] == CELLS_COST
    assert res["proven_optimal"] is False


def test_costs_keep_paths_off_the_walls_and_thetastar_is_never_dearer(client: httpx.Client) -> None:
    start, goal = (3, 3), (32, 19)
    grid_path = _plan(client, "astar", start, goal)["result"]
    any_angle = _plan(client, "thetastar", start, goal)["result"]
    plain = _plan(client, "thetastar", start, goal, cost=None)["result"]
    assert any_angle["cost"] <= grid_path["cost"] + 1e-9
    assert reference_path_feasible(GRID, any_angle["path"], ROBOT_M / RES)
    assert plain.get("cost") is None  # no layer asked for: no cost
    # the plain path grazes the clearance's squares; the costed one keeps well off the walls
    assert ROBOT_M / RES - 1e-9 <= plain["min_clearance"] < ROBOT_M / RES * math.sqrt(2)
    assert any_angle["min_clearance"] > plain["min_clearance"] + 0.4
    assert any_angle["length"] >= plain["length"] - 1e-9  # the exact-length optimum cannot be beaten on length


def test_other_planners_report_the_cost_of_their_path(client: httpx.Client) -> None:
    factors = _factors(COST_M["weight"])
    for algorithm in ("exact", "mpso"):
        res = _plan(client, algorithm, (3, 3), (32, 19))["result"]
        path = np.asarray(res["path"])
        # the integral by a fine midpoint rule, each piece charged at its cell
        total = 0.0
        for a, b in itertools.pairwise(path):
            n = 4000
            for i in range(n):
                x, y = a + (i + 0.5) / n * (b - a)
                total += math.dist(a, b) / n * factors[math.floor(y + 0.5), math.floor(x + 0.5)]
        assert res["cost"] == pytest.approx(total, rel=2e-3), algorithm
        assert res["cost"] >= res["length"]


def test_bad_cost_requests_are_refused_and_store_nothing(client: httpx.Client) -> None:
    before = job_count(client)
    cells = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}
    body = assert_problem(client.post("/plan", json={**cells, "cost": {"weight": 1.0}}), 422, "invalid_parameter")
    assert "inflation_radius" in body["detail"]
    for bad in ({"inflation_radius": -1}, {"inflation_radius": 2, "weight": -0.5}, {"inflation_radius": 2, "cost_scaling_factor": "x"},
                {"inflation_radius": 2, "extra": 1}):  # fmt: skip
        assert_problem(client.post("/plan", json={**cells, "cost": bad}), 422, "invalid_parameter")
    hybrid = {"map": {"grid": [[0] * 20 for _ in range(20)]}, "algorithm": "hybrid", "start": [3, 3, 0.0], "goal": [15, 15, 0.0],
              "kinematics": {"model": "dubins", "min_turning_radius": 3}, "robot_radius": 1, "cost": {"weight": 1}}  # fmt: skip
    assert_problem(client.post("/plan", json=hybrid), 422, "invalid_parameter")
    assert job_count(client) == before


@pytest.mark.parametrize("model", ["dubins", "reeds_shepp"])
def test_hybrid_with_costs_keeps_off_the_walls_and_reports_the_cost(client: httpx.Client, model: str) -> None:
    start, goal = [3.0, 3.0, 1.5708], [32.0, 19.0, 0.0]
    body = {"map": MAP, "start": start, "goal": goal, "algorithm": "hybrid", "timeout_s": 20, "robot_radius": ROBOT_M / RES,
            "kinematics": {"model": model, "min_turning_radius": 3.0}, "cost": CELLS_COST}  # fmt: skip
    costed = client.post("/plan", json=body, params={"wait": 60}).json()
    plain = client.post("/plan", json={**body, "cost": None}, params={"wait": 60}).json()
    assert costed["status"] == plain["status"] == "succeeded", (costed, plain)
    res, base = costed["result"], plain["result"]
    poses = np.asarray(res["poses"])
    assert reference_problems(GRID, poses, np.asarray(res["reverse"]), model=model, radius=3.0, start=start, goal=goal,
                              robot_radius=ROBOT_M / RES) == []  # fmt: skip
    factors = _factors(COST_M["weight"])
    want = sum(math.dist(a, b) / 200 * factors[math.floor(y + 0.5), math.floor(x + 0.5)]
               for a, b in itertools.pairwise(poses[:, :2]) for x, y in (a + (i + 0.5) / 200 * (b - a) for i in range(200)))  # fmt: skip
    assert res["cost"] == pytest.approx(want, rel=2e-3)
    assert base.get("cost") is None
    assert res["min_clearance"] == pytest.approx(path_clearance(GRID, poses[:, :2]), abs=1e-9)
    # the library plans with and without the layer and keeps the cheaper path
    plain_cost = sum(math.dist(a, b) / 200 * factors[math.floor(y + 0.5), math.floor(x + 0.5)]
                     for a, b in itertools.pairwise(np.asarray(base["poses"])[:, :2]) for x, y in (a + (i + 0.5) / 200 * (b - a) for i in range(200)))  # fmt: skip
    assert res["cost"] <= plain_cost * (1 + 2e-3)  # never dearer than ignoring the layer (the sums err by 2e-3)


def test_in_cells_the_parameters_are_per_cell(client: httpx.Client) -> None:
    """The same layer asked in cells gives the same costs as in metres (same path, same cost)."""
    start, goal = [3.25, 3.5], [32.0, 19.25]
    body = {"map": MAP, "start": start, "goal": goal, "algorithm": "astar", "clearance": ROBOT_M / RES, "cost": CELLS_COST}
    r = client.post("/plan", json=body, params={"wait": 60})
    assert r.status_code == 200, r.text
    metres = {**body, "units": "metres", "start": [1.0 + (start[0] + 0.5) * RES, -2.0 + (start[1] + 0.5) * RES],
              "goal": [1.0 + (goal[0] + 0.5) * RES, -2.0 + (goal[1] + 0.5) * RES], "clearance": ROBOT_M, "cost": COST_M}  # fmt: skip
    m = client.post("/plan", json=metres, params={"wait": 60})
    assert m.status_code == 200, m.text
    assert r.json()["result"]["cost"] == pytest.approx(m.json()["result"]["cost"], rel=1e-6)


def test_the_picture_shows_the_cost_layer_the_robot_at_the_goal_and_the_headings(client: httpx.Client) -> None:
    import base64
    import io
    import xml.etree.ElementTree as ET

    from PIL import Image

    ns = {"s": "http://www.w3.org/2000/svg"}
    job = _plan(client, "thetastar", (3, 3), (32, 19), units="cells", start=[3, 3, 0.5], goal=[32, 19, -1.0],
                clearance=ROBOT_M / RES, cost=CELLS_COST)  # fmt: skip
    svg = ET.fromstring(client.get(f"/jobs/{job['id']}/image.svg").content)
    image = svg.find(".//s:image[@id='costs']", ns)
    assert image is not None
    png = Image.open(io.BytesIO(base64.b64decode(image.get("href", "").split(",", 1)[1])))
    alpha = np.asarray(png)[..., 3]
    want = inflation_costs(GRID, ROBOT_M, COST_M["inflation_radius"], COST_M["cost_scaling_factor"], RES)
    assert alpha.shape == GRID.shape
    assert ((alpha > 0) == (want > 0.5)).mean() > 0.99  # shaded exactly where the layer has a cost
    assert alpha[GRID].min() > alpha[(want > 0) & (want < 200)].max()  # darker nearer the obstacles
    robot = svg.find(".//s:rect[@id='robot']", ns)
    assert robot is not None
    assert float(robot.get("width", 0)) == pytest.approx(2 * ROBOT_M / RES)
    assert float(robot.get("x", 0)) + float(robot.get("width", 0)) / 2 == pytest.approx(32)
    yaws = [float(g.get("data-yaw", "nan")) for g in svg.findall(".//s:g[@id='headings']/s:g", ns)]
    path = np.asarray(job["result"]["path"])
    assert yaws == pytest.approx([math.atan2(*(path[1] - path[0])[::-1]), -1.0], abs=1e-5)  # drawn to 6 digits
    assert any("cost" in (t.text or "") for t in svg.findall(".//s:g[@id='legend']/s:text", ns))
    plain = _plan(client, "thetastar", (3, 3), (32, 19), units="cells", start=[3, 3], goal=[32, 19], clearance=0.0, cost=None)
    svg = ET.fromstring(client.get(f"/jobs/{plain['id']}/image.svg").content)
    assert svg.find(".//s:image[@id='costs']", ns) is None and svg.find(".//s:rect[@id='robot']", ns) is None
