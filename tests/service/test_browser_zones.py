"""Zones as map layers in the viewer (issue 24 items 2 and 5) in headless Chromium, desktop and phone:
a keepout drawn with the draw tool and saved as a layer (POST /maps/{id}/layers), ticked for plans,
unticked, deleted; a zone that cuts the only way named in the panel; the fleet section's robot radius;
the versions select. Every check is against the API's answers (GET /maps/{id}/layers, GET /jobs/{id},
the same body sent over plain HTTP) and the browser's own network log, never the page's numbers alone.

One module server with API keys required: every request the page sends must carry the key.
"""

from __future__ import annotations

import itertools
import json
import re
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.support.select import Select
from selenium.webdriver.support.ui import WebDriverWait

from tests.planners.reference import reference_path_feasible
from tests.service.test_browser import SCREENSHOTS, _canvas, _plan_and_wait, _text, chrome
from tests.service.test_browser_map_tool import (
    SIZES,
    _api_requests,
    _centre_px,
    _drag,
    _open_map,
    _panel_numbers,
    _rgbs,
    _set,
    _use_points,
    _view,
)
from tests.service.test_map_layers import _cells_in

W, H = 30, 20
WHITE = (255, 255, 255)
LENGTH = re.compile(r"\d+\.\d{4} cells")


@pytest.fixture(scope="module")
def keyed(make_module_server: Any, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A server that requires API keys, and one key for the page and for the checks."""
    from tests.conftest import fresh_database_url
    from tests.support import gridplan_cli

    url = fresh_database_url(tmp_path_factory.mktemp("keyed-zones"))
    key = gridplan_cli(url, "keys", "create", "zones").stdout.strip()
    srv = make_module_server(database_url=url, GRIDPLAN_AUTH="required").start()
    srv.key = key
    return srv


@pytest.fixture(scope="module", params=list(SIZES))
def browser(request: pytest.FixtureRequest, keyed: Any) -> Iterator[Any]:
    size, mobile = SIZES[request.param]
    with chrome(size, mobile=mobile) as driver:
        driver.size_name = request.param
        driver.get(keyed.base_url + "/")
        driver.execute_script("localStorage.setItem('gridplan.apiKey', arguments[0]);", keyed.key)
        yield driver


def _client(srv: Any) -> Any:
    return srv.client(headers={"Authorization": f"Bearer {srv.key}"})


def _walled(gaps: list[range]) -> np.ndarray:
    """A W x H free grid with a wall down column 15, open at the rows of ``gaps``."""
    grid = np.zeros((H, W), dtype=bool)
    grid[:, 15] = True
    for rows in gaps:
        grid[list(rows), 15] = False
    return grid


_UPLOADS = itertools.count(1)


def _upload(srv: Any, grid: np.ndarray) -> str:
    """Upload ``grid`` as a map no other test of the module has: a counter's bits block cells of the
    bottom-left corner, so the desktop and phone runs of one test (which share the server) never meet
    each other's layers on the same content-addressed map."""
    g = grid.astype(int).tolist()
    n = next(_UPLOADS)
    for bit in range(10):
        g[H - 1][bit] = max(g[H - 1][bit], (n >> bit) & 1)
    with _client(srv) as c:
        r = c.post("/maps", json={"grid": g})
        assert r.status_code in (200, 201), r.text
        return str(r.json()["id"])


def _grid_of(srv: Any, map_id: str) -> np.ndarray:
    with _client(srv) as c:
        return np.asarray(c.get(f"/maps/{map_id}").json()["grid"], dtype=bool)


def _sent(d: Any, srv: Any) -> list[dict[str, Any]]:
    """The page's API requests since the last call (pages and static files left out); each must carry the key."""
    out = [
        r
        for r in _api_requests(d, srv.base_url)
        if not re.match(r"^/(static/.*|favicon.*|\?.*)?$", r["url"][len(srv.base_url) :])
    ]
    missing = [(r["method"], r["url"]) for r in out if r["headers"].get("Authorization") != f"Bearer {srv.key}"]
    assert not missing, missing
    return out


def _kinds(srv: Any, sent: list[dict[str, Any]]) -> set[tuple[str, str]]:
    """(method, path) of each request, ids as {id} and {layer}."""
    out = set()
    for r in sent:
        path = r["url"][len(srv.base_url) :].split("?")[0]
        path = re.sub(r"/lyr_[0-9a-f]{32}", "/{layer}", re.sub(r"/[0-9a-f]{64}|/[0-9a-f-]{36}", "/{id}", path))
        out.add((r["method"], path))
    return out


def _bodies(sent: list[dict[str, Any]], path: str) -> list[dict[str, Any]]:
    return [
        json.loads(r["postData"])
        for r in sent
        if r["method"] == "POST" and re.search(rf"{path}(\?|$)", r["url"]) and r.get("postData")
    ]


def _zone_mode(d: Any, kind: str, tool: str, name: str = "") -> None:
    if not d.find_element(By.ID, "edit-mode").is_selected():
        d.find_element(By.ID, "edit-mode").click()
    Select(d.find_element(By.ID, "edit-target")).select_by_value("zone")
    Select(d.find_element(By.ID, "zone-kind")).select_by_value(kind)
    Select(d.find_element(By.ID, "edit-tool")).select_by_value(tool)
    if name:
        _set(d, "zone-name", name)


def _listed(d: Any) -> list[dict[str, str]]:
    return d.execute_script(
        "return [...document.querySelectorAll('#layer-list li')].map((li) => ({id: li.dataset.layerId, kind: li.dataset.kind,"
        " covered: li.dataset.covered, used: li.querySelector('.layer-use').checked, text: li.textContent}));"
    )


def _cleared(d: Any) -> None:
    for p in (0, 1):
        assert all(v == "–" for v in _panel_numbers(d, p).values()), _panel_numbers(d, p)


def _set_panels(d: Any, *algorithms: str) -> None:
    for p, a in enumerate(algorithms):
        Select(d.find_element(By.CSS_SELECTOR, f"#panel-{p} .algorithm")).select_by_value(a)


def _reddish(rgb: tuple[int, int, int]) -> bool:
    return rgb[0] - rgb[1] >= 40 and rgb[0] - rgb[2] >= 40


# ------------------------------------------------------------------------------ a keepout as a layer


def test_a_drawn_keepout_is_a_layer_that_plans_use_and_avoid(browser: Any, keyed: Any) -> None:
    """A rectangle and a freehand stroke drawn as one keepout, saved as a layer: its entry in
    GET /maps/{id}/layers covers exactly the drawn cells and the canvas draws them red; plans from both
    panels name it (the jobs' request.layers.applied) and their paths avoid it; unticking it clears
    every result and the next plans send no layers; Delete removes it. Every request carries the key."""
    d, srv = browser, keyed
    grid = _walled([range(2, 6), range(14, 18)])
    map_id = _upload(srv, grid)
    grid = _grid_of(srv, map_id)
    _api_requests(d, srv.base_url)  # drop what came before
    wait = _open_map(d, srv, map_id)
    log = _sent(d, srv)
    canvas = _canvas(d)
    _set_panels(d, "exact", "thetastar")
    _use_points(d, (3, 5), (26, 5))  # through the upper gap, unless it is closed
    assert _plan_and_wait(d, wait) == "done"
    with _client(srv) as c:
        free_len = c.get(f"/jobs/{_text(d, '#panel-0 .job-id')}").json()["result"]["length"]
    # the keepout: a rectangle over the upper gap and a stroke along row 0
    _zone_mode(d, "keepout", "rect", "cleaning")
    v = _view(d, canvas)
    _drag(d, canvas, v, H, [(13, 1), (15, 3), (17, 6)])
    Select(d.find_element(By.ID, "edit-tool")).select_by_value("cells")
    _drag(d, canvas, v, H, [(14, 0), (16, 0)])  # a fast stroke: the cell between counts too
    assert d.find_element(By.ID, "zone-count").get_attribute("data-shapes") == "2"
    assert LENGTH.search(_text(d, "#panel-0 .length"))  # an unsaved zone is no input of the plan yet
    d.find_element(By.ID, "zone-save").click()
    wait.until(lambda _: len(_listed(d)) == 1)
    _cleared(d)  # a new ticked layer: the results planned without it go
    drawn = {(x, y) for x in range(13, 18) for y in range(1, 7)} | {(14, 0), (15, 0), (16, 0)}
    with _client(srv) as c:
        layers = c.get(f"/maps/{map_id}/layers").json()["layers"]
    assert len(layers) == 1
    layer = layers[0]
    assert layer["kind"] == "keepout" and layer["name"] == "cleaning" and not layer["expired"]
    assert layer["covered_cells"] == len(drawn)
    covered = set()
    for z in layer["request"]["zones"]:  # what was sent, read as the API documents its shapes
        if "rect" in z:
            x0, y0, x1, y1 = (int(k) for k in z["rect"])
            covered |= {(x, y) for x in range(x0, x1 + 1) for y in range(y0, y1 + 1)}
        else:
            covered |= {(int(p[0]), int(p[1])) for p in z["cells"]}
    assert covered == drawn
    listed = _listed(d)[0]
    assert listed["id"] == layer["id"] and listed["used"] and listed["covered"] == str(len(drawn))
    assert "cleaning" in listed["text"] and "keepout" in listed["text"]
    # drawn red over the map, and nothing beside it
    v = _view(d, canvas)
    inside = _rgbs(d, canvas, [_centre_px(v, c, H) for c in sorted(drawn)])
    assert all(_reddish(rgb) for rgb in inside), inside
    beside = [(12, 3), (18, 3), (13, 8), (17, 0), (20, 1)]
    assert all(rgb == WHITE for rgb in _rgbs(d, canvas, [_centre_px(v, c, H) for c in beside]))
    # plans name it; their paths keep out
    d.find_element(By.ID, "edit-mode").click()
    log += _sent(d, srv)
    assert _plan_and_wait(d, wait) == "done"
    sent = _sent(d, srv)
    log += sent
    plans = _bodies(sent, "/plan")
    assert plans and all(b["map"] == {"id": map_id, "layers": [layer["id"]]} for b in plans), plans
    mask = np.zeros_like(grid)
    for x, y in drawn:
        mask[y, x] = True
    with _client(srv) as c:
        jobs = [c.get(f"/jobs/{_text(d, f'#panel-{p} .job-id')}").json() for p in (0, 1)]
    for job in jobs:
        assert job["status"] == "succeeded", job
        assert job["request"]["layers"]["applied"] == [{"id": layer["id"], "kind": "keepout", "name": "cleaning"}]
        path = job["result"]["path"]
        assert reference_path_feasible(grid | mask, path) and not _cells_in(path, mask), path
    assert jobs[0]["result"]["length"] > free_len + 1  # around by the lower gap
    assert _text(d, "#panel-0 .length").startswith(f"{jobs[0]['result']['length']:.4f} cells")
    # unticked: every result goes, and the next plans send no layer
    before = _panel_numbers(d, 0)
    d.find_element(By.CSS_SELECTOR, "#layer-list .layer-use").click()
    _cleared(d)
    assert before["job-id"] not in d.find_element(By.TAG_NAME, "body").text
    assert _plan_and_wait(d, wait) == "done"
    sent = _sent(d, srv)
    log += sent
    plans = _bodies(sent, "/plan")
    assert plans and all("layers" not in b["map"] for b in plans), plans
    with _client(srv) as c:
        job = c.get(f"/jobs/{_text(d, '#panel-0 .job-id')}").json()
    assert job["request"].get("layers") is None and job["result"]["length"] == pytest.approx(free_len, abs=1e-9)
    # deleted: gone from the API and the page
    d.find_element(By.CSS_SELECTOR, "#layer-list .layer-delete").click()
    wait.until(lambda _: not _listed(d))
    with _client(srv) as c:
        assert c.get(f"/maps/{map_id}/layers").json()["layers"] == []
        assert c.get(f"/maps/{map_id}/layers/{layer['id']}").status_code == 404
    assert d.find_element(By.ID, "layers-none").is_displayed()
    kinds = _kinds(srv, log + _sent(d, srv))  # every one of them carried the key (_sent)
    for need in (("GET", "/maps/{id}"), ("GET", "/maps/{id}/versions"), ("POST", "/maps/{id}/layers"),
                 ("GET", "/maps/{id}/layers"), ("DELETE", "/maps/{id}/layers/{layer}"), ("POST", "/plan"),
                 ("GET", "/jobs/{id}/image.svg")):  # fmt: skip
        assert need in kinds, (need, kinds)
    d.save_screenshot(str(SCREENSHOTS / f"zones-keepout-{d.size_name}.png"))


# ------------------------------------------------------------------------------ a zone that cuts the only way


def test_a_keepout_polygon_that_cuts_the_only_way_is_named_in_the_panel(browser: Any, keyed: Any) -> None:
    """A keepout polygon clicked vertex by vertex over the only door: the layer covers the cells whose
    centres it holds (drawn red, the cells beside it not); a plan fails closed_environment and each
    panel names the layer as the API's 422 does (details.layers) for the very body the page sent."""
    d, srv = browser, keyed
    map_id = _upload(srv, _walled([range(2, 6)]))
    wait = _open_map(d, srv, map_id)
    canvas = _canvas(d)
    _set_panels(d, "exact", "thetastar")
    _use_points(d, (3, 10), (26, 10))
    _zone_mode(d, "keepout", "polygon", "door")
    v = _view(d, canvas)
    corners = [(13.6, 0.6), (16.4, 0.6), (16.4, 6.4), (13.6, 6.4)]
    for p in [*corners, corners[0]]:  # the first vertex again closes it
        _drag(d, canvas, v, H, [p])
    assert d.find_element(By.ID, "zone-count").get_attribute("data-shapes") == "1"
    d.find_element(By.ID, "zone-save").click()
    wait.until(lambda _: len(_listed(d)) == 1)
    with _client(srv) as c:
        (layer,) = c.get(f"/maps/{map_id}/layers").json()["layers"]
    (zone,) = layer["request"]["zones"]
    assert np.allclose(zone["polygon"], corners, atol=0.2), zone  # where the pointer went, within a few pixels
    cells = [(x, y) for x in range(14, 17) for y in range(1, 7)]
    assert layer["covered_cells"] == len(cells) and layer["name"] == "door"
    v = _view(d, canvas)
    assert all(_reddish(c) for c in _rgbs(d, canvas, [_centre_px(v, c, H) for c in cells]))
    assert all(
        c == WHITE for c in _rgbs(d, canvas, [_centre_px(v, c, H) for c in [(13, 3), (17, 3), (14, 7), (16, 7)]])
    )
    d.find_element(By.ID, "edit-mode").click()
    _api_requests(d, srv.base_url)
    d.find_element(By.ID, "plan").click()
    wait.until(lambda _: _text(d, "#status").startswith("done"))
    named = [{"id": layer["id"], "kind": "keepout", "name": "door"}]
    body = next(b for b in _bodies(_sent(d, srv), "/plan") if b["algorithm"] == "thetastar")
    assert body["map"] == {"id": map_id, "layers": [layer["id"]]}
    with _client(srv) as c:
        r = c.post("/plan", params={"wait": 60}, json=body)
    assert r.status_code == 422 and r.json()["code"] == "closed_environment" and r.json()["details"]["layers"] == named
    for p in (0, 1):
        cut = d.find_element(By.CSS_SELECTOR, f"#panel-{p} .layers-cut")
        assert cut.is_displayed() and cut.get_attribute("data-layers") == layer["id"]
        assert "“door”" in cut.text and layer["id"] in cut.text
        assert "closed_environment" in _text(d, f"#panel-{p} .job-status")
    # unticked, the way is open again and the message goes
    d.find_element(By.CSS_SELECTOR, "#layer-list .layer-use").click()
    assert not d.find_element(By.CSS_SELECTOR, "#panel-0 .layers-cut").is_displayed()
    assert _plan_and_wait(d, wait) == "done"
    d.save_screenshot(str(SCREENSHOTS / f"zones-closed-{d.size_name}.png"))


def test_a_costmap_and_a_speed_mask_are_listed_with_what_they_hold(browser: Any, keyed: Any) -> None:
    """Layers made from masks (a Nav2 costmap, a speed filter mask) are listed with their kind and limits,
    not drawn (their cells are not the request's shapes), and the list keeps working around them."""
    d, srv = browser, keyed
    map_id = _upload(srv, _walled([range(2, 6)]))
    values = np.zeros((H, W), dtype=int)
    values[0:5, 0:5] = 40
    values[6:9, 0:5] = 70
    info = {"width": W, "height": H, "resolution": 0.1, "origin": [0.0, 0.0, 0.0]}
    grid_msg = {"format": "ros_occupancy_grid", "occupancy_grid": {"info": info, "data": values.ravel().tolist()}}
    with _client(srv) as c:
        costmap = c.post(f"/maps/{map_id}/layers", json={"kind": "costmap", "name": "global", "mask": grid_msg}).json()
        speeds = c.post(f"/maps/{map_id}/layers",
                        json={"kind": "speed", "name": "filter", "base": 100, "multiplier": -1, "mask": grid_msg}).json()  # fmt: skip
    _open_map(d, srv, map_id)
    listed = {x["id"]: x for x in _listed(d)}
    assert listed[costmap["id"]]["kind"] == "costmap" and "costmap" in listed[costmap["id"]]["text"]
    assert "speeds 60 %, 30 %" in listed[speeds["id"]]["text"], listed[speeds["id"]]["text"]
    assert all("not drawn" in x["text"] for x in listed.values())


# ------------------------------------------------------------------------------ the fleet's robot radius and layers


def test_the_fleet_sends_the_robot_radius_and_the_blocking_layers(browser: Any, keyed: Any) -> None:
    """With a robot radius the matrix and the tour send robot_radius (not the clearance) and the
    ticked keepout layer (not the speed zone, which they refuse); the matrix shown is the API's answer
    to that very body; without the radius the clearance is sent again."""
    d, srv = browser, keyed
    map_id = _upload(srv, _walled([range(2, 6), range(14, 18)]))
    with _client(srv) as c:
        keep = c.post(
            f"/maps/{map_id}/layers", json={"kind": "keepout", "name": "k", "zones": [{"rect": [14, 2, 16, 5]}]}
        ).json()
        slow = c.post(
            f"/maps/{map_id}/layers",
            json={"kind": "speed", "name": "s", "zones": [{"rect": [0, 0, 4, 4]}], "speed_limit": 40},
        ).json()
    wait = _open_map(d, srv, map_id)
    assert {x["id"]: x["used"] for x in _listed(d)} == {keep["id"]: True, slow["id"]: True}  # in force: ticked
    canvas = _canvas(d)
    _set(d, "robot-radius", "0.4")
    d.find_element(By.ID, "fleet-mode").click()
    v = _view(d, canvas)
    for stop in [(3, 5), (26, 5), (26, 15)]:
        _drag(d, canvas, v, H, [stop])
    assert d.find_element(By.CSS_SELECTOR, "#panel-0 canvas").get_attribute("data-stops") == "3"
    _api_requests(d, srv.base_url)
    d.find_element(By.ID, "fleet-matrix").click()
    wait.until(lambda _: d.find_element(By.ID, "matrix-wrap").is_displayed())
    (body,) = _bodies(_sent(d, srv), "/matrix")
    assert body["robot_radius"] == 0.4 and "clearance" not in body, body
    assert body["map"] == {"id": map_id, "layers": [keep["id"]]} and body["points"] == [[3, 5], [26, 5], [26, 15]]
    grid = _grid_of(srv, map_id)
    kept = grid.copy()
    kept[2:6, 14:17] = True  # the keepout's cells blocked
    with _client(srv) as c:
        job = c.post("/matrix", params={"wait": 60}, json=body).json()
        derived = c.post("/maps", json={"grid": kept.astype(int).tolist()}).json()["id"]
    # a matrix job does not echo request.layers (plan jobs do): it ran on the map with the keepout applied
    assert job["robot_radius"] == 0.4 and job["map_id"] == derived != map_id
    shown = d.execute_script(
        "return [...document.querySelectorAll('#matrix-table td')].map((td) => td.dataset.value ?? null);"
    )
    want = [x for row in job["result"]["distances"] for x in row]
    assert [None if s is None else float(s) for s in shown] == pytest.approx(want, abs=1e-9)
    d.find_element(By.ID, "fleet-tour").click()
    wait.until(lambda _: d.find_element(By.ID, "tour-summary").is_displayed())
    (tour,) = _bodies(_sent(d, srv), "/tour")
    assert tour["robot_radius"] == 0.4 and "clearance" not in tour and tour["map"]["layers"] == [keep["id"]]
    _set(d, "robot-radius", "")
    assert not d.find_element(By.ID, "tour-summary").is_displayed()  # the radius changed: the tour went
    d.find_element(By.ID, "fleet-matrix").click()
    wait.until(lambda _: d.find_element(By.ID, "matrix-wrap").is_displayed())
    (body,) = _bodies(_sent(d, srv), "/matrix")
    assert body["clearance"] == 0 and "robot_radius" not in body
    d.find_element(By.ID, "fleet-mode").click()
    # many robots: the same layers, for the same reason
    d.find_element(By.ID, "mapf-mode").click()
    for cell in [(3, 5), (26, 5)]:  # one agent's start, then its goal
        _drag(d, canvas, v, H, [cell])
    _api_requests(d, srv.base_url)
    d.find_element(By.ID, "mapf-solve").click()
    wait.until(lambda _: not d.find_element(By.ID, "mapf-spinner").is_displayed())
    (solved,) = _bodies(_sent(d, srv), "/mapf")
    assert solved["map"] == {"id": map_id, "layers": [keep["id"]]}, solved
    assert d.find_element(By.ID, "mapf-summary").is_displayed(), d.find_element(By.ID, "mapf-status").text
    d.find_element(By.ID, "mapf-mode").click()


# ------------------------------------------------------------------------------ versions


def test_the_versions_select_lists_the_lineage_and_switches(browser: Any, keyed: Any) -> None:
    """Two versions made with PATCH: the select lists GET /maps/{id}/versions in its order with the
    map shown selected; choosing the root shows it (and its grid); a layer of the root is listed on
    the versions made from it."""
    d, srv = browser, keyed
    root = _upload(srv, _walled([range(2, 6), range(14, 18)]))
    with _client(srv) as c:
        one = c.patch(f"/maps/{root}", json={"changes": [{"rect": [20, 8, 21, 9], "blocked": True}]}).json()["id"]
        two = c.patch(f"/maps/{one}", json={"changes": [{"cells": [[5, 5]], "blocked": True}]}).json()["id"]
        lineage = [x["id"] for x in c.get(f"/maps/{two}/versions").json()["versions"]]
        layer = c.post(
            f"/maps/{root}/layers", json={"kind": "obstacles", "zones": [{"cells": [[8, 8]]}], "expires_in_s": 600}
        ).json()
    assert lineage == [root, one, two]
    _open_map(d, srv, two)
    sel = d.find_element(By.ID, "version-select")
    assert sel.is_displayed()
    assert [o.get_attribute("value") for o in Select(sel).options] == lineage
    assert Select(sel).first_selected_option.get_attribute("value") == two
    (listed,) = _listed(d)
    assert listed["id"] == layer["id"] and "expires" in listed["text"] and "temporary obstacle" in listed["text"]
    Select(sel).select_by_value(root)
    info = d.find_element(By.ID, "version-info")
    WebDriverWait(d, 30).until(lambda _: info.get_attribute("data-map-id") == root)
    grid = _grid_of(srv, root)
    canvas = _canvas(d)
    v = _view(d, canvas)
    assert [c == WHITE for c in _rgbs(d, canvas, [_centre_px(v, (20, 8), H), _centre_px(v, (5, 5), H)])] == [
        not grid[8, 20],
        not grid[5, 5],
    ]
