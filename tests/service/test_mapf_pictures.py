"""A mapf job's picture (``GET /jobs/{id}/image.svg``): every agent's path, start and goal, in process.

The SVG is parsed: one ``polyline.agent-path`` per agent whose vertices, taken through ``g#map``'s
transform to pixels and back to cells of the ``rect#background``, are the job's paths step by step;
``?t=`` adds each agent's cell at step t. Plans keep their picture; other kinds still have none.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET

import httpx
import pytest

from tests.support import assert_problem

NS = {"s": "http://www.w3.org/2000/svg"}
ENV1 = {"preset": "paper-env1"}
AGENTS = [
    {"start": [1, 1], "goal": [10, 10]},
    {"start": [10, 10], "goal": [1, 1]},
    {"start": [3, 3], "goal": [20, 3]},
]


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    return app_client


@pytest.fixture
def job(client: httpx.Client) -> dict:
    job = client.post("/mapf", json={"map": ENV1, "agents": AGENTS, "solver": "cbs"}, params={"wait": 60}).json()
    assert job["status"] == "succeeded", job
    return job


def _svg(client: httpx.Client, job_id: str, **params: int) -> ET.Element:
    r = client.get(f"/jobs/{job_id}/image.svg", params=params)
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml"), r.text
    return ET.fromstring(r.content)


def _to_cells(root: ET.Element, pts: list[tuple[float, float]]) -> list[list[int]]:
    """Grid-unit points through ``g#map``'s transform to pixels, then to the cells of the map's box."""
    m = re.fullmatch(r"matrix\(([-\d.e]+) 0 0 ([-\d.e]+) ([-\d.e]+) ([-\d.e]+)\)", root.find(".//s:g[@id='map']", NS).attrib["transform"])
    assert m, "g#map's transform is a scale and a shift"
    sx, sy, ox, oy = map(float, m.groups())
    bg = root.find("s:rect[@id='background']", NS).attrib
    left, top, s = float(bg["x"]), float(bg["y"]), sx
    cells = []
    for x, y in pts:
        px, py = sx * x + ox, sy * y + oy
        cx, cy = (px - left) / s - 0.5, (py - top) / s - 0.5  # the centre of cell (x, y) is ((x + ½) s, (y + ½) s)
        assert cx == pytest.approx(round(cx)) and cy == pytest.approx(round(cy)), "every vertex is a cell's centre"
        cells.append([round(cx), round(cy)])
    return cells


def _points(el: ET.Element) -> list[tuple[float, float]]:
    return [(float(a), float(b)) for a, b in (p.split(",") for p in el.attrib["points"].split())]


def test_every_agent_path_is_drawn_with_its_cells(client: httpx.Client, job: dict) -> None:
    res = job["result"]
    root = _svg(client, job["id"])
    lines = root.findall(".//s:polyline[@class='agent-path']", NS)
    assert len(lines) == len(AGENTS) == len(res["paths"])
    assert [int(el.attrib["data-agent"]) for el in lines] == list(range(len(AGENTS)))
    for el, path in zip(lines, res["paths"], strict=True):
        assert _points(el) == [tuple(map(float, c)) for c in path]  # grid units: the path itself, waits included
        assert _to_cells(root, _points(el)) == path
    assert len({el.attrib["stroke"] for el in lines}) == len(AGENTS), "a colour per agent"
    starts = root.findall(".//s:circle[@class='agent-start']", NS)
    goals = root.findall(".//s:polygon[@class='agent-goal']", NS)
    assert _to_cells(root, [(float(c.attrib["cx"]), float(c.attrib["cy"])) for c in starts]) == [a["start"] for a in AGENTS]
    assert len(goals) == len(AGENTS)
    for g, a, line in zip(goals, AGENTS, lines, strict=True):
        xs, ys = zip(*_points(g), strict=True)  # a diamond around the goal
        assert [(min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2] == a["goal"] and g.attrib["stroke"] == line.attrib["stroke"]
    summary = root.find(".//s:text[@id='mapf-summary']", NS)
    assert summary.attrib["data-agents"] == "3"
    assert summary.attrib["data-sum-of-costs"] == str(res["sum_of_costs"]) and summary.attrib["data-makespan"] == str(res["makespan"])
    assert f"sum of costs {res['sum_of_costs']}" in summary.text and f"makespan {res['makespan']}" in summary.text
    assert root.find(".//s:g[@id='positions']", NS) is None  # without t: paths only


@pytest.mark.parametrize("t", [0, 3, 10_000])
def test_positions_at_step_t(client: httpx.Client, job: dict, t: int) -> None:
    paths = job["result"]["paths"]
    root = _svg(client, job["id"], t=t)
    group = root.find(".//s:g[@id='positions']", NS)
    assert group is not None and group.attrib["data-t"] == str(t)
    at = group.findall("s:circle[@class='agent-at']", NS)
    drawn = _to_cells(root, [(float(c.attrib["cx"]), float(c.attrib["cy"])) for c in at])
    assert drawn == [p[min(t, len(p) - 1)] for p in paths]


def test_mapf_has_no_png_and_a_bad_step_is_refused(client: httpx.Client, job: dict) -> None:
    assert_problem(client.get(f"/jobs/{job['id']}/image.png"), 404, "not_found")
    assert_problem(client.get(f"/jobs/{job['id']}/convergence.svg"), 404, "not_found")
    assert client.get(f"/jobs/{job['id']}/image.svg", params={"t": -1}).status_code == 422


def test_plan_picture_unchanged_and_other_kinds_have_none(client: httpx.Client) -> None:
    plan = client.post("/plan", json={"map": ENV1, "algorithm": "astar"}, params={"wait": 60}).json()
    assert plan["status"] == "succeeded", plan
    root = _svg(client, plan["id"])
    path = root.find(".//s:polyline[@id='path']", NS)
    assert _points(path) == [tuple(map(float, p)) for p in plan["result"]["path"]]
    assert root.find(".//s:polyline[@class='agent-path']", NS) is None
    assert client.get(f"/jobs/{plan['id']}/image.png").status_code == 200
    matrix = client.post("/matrix", json={"map": ENV1, "points": [[1, 1], [10, 10]]}, params={"wait": 30}).json()
    assert matrix["status"] == "succeeded", matrix
    assert_problem(client.get(f"/jobs/{matrix['id']}/image.svg"), 404, "not_found")


def test_mapf_crop_to_the_paths_keeps_every_agent_in_view() -> None:
    """``crop=path`` on a mapf picture: the window holds every agent's path, start and goal plus
    the documented margin (at least 5 cells), and ``width`` sizes it."""
    import numpy as np

    from service.pictures.render import mapf_svg

    grid = np.zeros((200, 300), dtype=bool)
    paths = [[[100, 50], [101, 50], [102, 51]], [[120, 80], [120, 79]]]
    starts, goals = [p[0] for p in paths], [p[-1] for p in paths]
    root = ET.fromstring(mapf_svg(grid, starts, goals, paths, crop="path", width=500))
    assert root.attrib["width"] == "500"
    x0, y0, x1, y1 = (int(v) for v in root.attrib["data-crop"].split(","))
    assert (x0, y0, x1, y1) == (100 - 5, 50 - 5, 120 + 5, 80 + 5)  # a 21 x 31 box: the 5-cell margin
    drawn = _to_cells(root, [(float(c.attrib["cx"]), float(c.attrib["cy"])) for c in root.findall(".//s:circle[@class='agent-start']", NS)])
    assert drawn == [[x - x0, y - y0] for x, y in starts]  # the box's cells start at the window's corner
