"""The viewer as a map tool (issue 24 item 5, issue 23 item 4) in headless Chromium, at desktop and
phone sizes: zoom and pan with exact cell picking, obstacles drawn and saved as a map version, units,
robot radius, costs and headings. Every check is against the API's own answers (the grid of
``GET /maps/{id}``, the stored job of ``GET /jobs/{id}``), or against what the canvas draws, never
against the page's own numbers alone.

One module server (SQLite, room for a 512² MovingAI map and the TurtleBot3 map); the network is cut
off as in test_browser.py, whose helpers these reuse.
"""

from __future__ import annotations

import json
import math
import re
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.actions.wheel_input import ScrollOrigin
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.select import Select
from selenium.webdriver.support.ui import WebDriverWait

from tests.service.test_browser import LENGTH, SCREENSHOTS, TB3, _canvas, _open, _plan_and_wait, _text, chrome

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"
ROOMS = MOVINGAI / "8room_000.map"  # 512 x 512: 1-cell walls with 1-cell doors
SIZES = {"desktop": ((1400, 900), False), "phone": ((390, 844), True)}
LEFT, TOP = 40, 8  # the map area's corner on the canvas (viewer.js M.left, M.top)
# where in a cell the pointer goes: next to every edge and corner, and the middle
EDGES = (
    (0.04, 0.04),
    (0.96, 0.96),
    (0.5, 0.5),
    (0.04, 0.96),
    (0.96, 0.04),
    (0.5, 0.04),
    (0.04, 0.5),
    (0.96, 0.5),
    (0.5, 0.96),
    (0.3, 0.7),
)
DARK, WHITE, MARGIN = (0x33, 0x33, 0x33), (255, 255, 255), (0xF2, 0xB8, 0xB8)


@pytest.fixture(scope="module")
def tool_server(make_module_server: Any) -> Any:
    return make_module_server(GRIDPLAN_MAX_CELLS="300000", GRIDPLAN_MAX_BODY_BYTES="4000000").start()


@pytest.fixture(scope="module", params=list(SIZES))
def browser(request: pytest.FixtureRequest) -> Iterator[Any]:
    size, mobile = SIZES[request.param]
    with chrome(size, mobile=mobile) as driver:
        driver.size_name = request.param
        yield driver


@pytest.fixture(scope="module")
def rooms(tool_server: Any) -> dict[str, Any]:
    """The 512² MovingAI map stored, with its grid as the API answers it."""
    if not ROOMS.is_file():
        pytest.skip("shared MovingAI data not present")
    with tool_server.client() as c:
        r = c.post("/maps", json={"format": "movingai", "text": ROOMS.read_text()})
        assert r.status_code in (200, 201), r.text
        return c.get(f"/maps/{r.json()['id']}").json()


# ------------------------------------------------------------------------------ helpers


def _open_map(d: Any, server: Any, map_id: str) -> WebDriverWait:
    """The page on one stored map (its #map= link), a fresh load each time."""
    d.get(f"{server.base_url}/?load={uuid.uuid4().hex}#map={map_id}")
    wait = WebDriverWait(d, 60)
    wait.until(lambda drv: drv.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
    wait.until(lambda drv: drv.find_element(By.ID, "version-info").get_attribute("data-map-id") == map_id)
    return wait


def _view(d: Any, canvas: Any) -> dict[str, float]:
    """The drawing's transform as the canvas states it: cell (x, y) is centred at
    (left + (x + 0.5) scale, top + (row + 0.5) scale) canvas pixels; k: CSS pixels per canvas pixel."""
    return d.execute_script(
        "const c = arguments[0], r = c.getBoundingClientRect(), s = c.dataset;"
        "return {left: +s.left, top: +s.top, scale: +s.scale, yUp: s.yUp === '1', zoom: +s.zoom,"
        " mapW: +s.mapW, mapH: +s.mapH, k: r.width / c.width};",
        canvas,
    )


def _cell_of(v: dict[str, float], px: float, py: float, h: int) -> tuple[int, int]:
    """The cell whose square is under canvas pixel (px, py), by the stated transform."""
    x, row = math.floor((px - v["left"]) / v["scale"]), math.floor((py - v["top"]) / v["scale"])
    return x, (h - 1 - row if v["yUp"] else row)


def _centre_px(v: dict[str, float], cell: tuple[float, float], h: int) -> tuple[float, float]:
    row = h - 1 - cell[1] if v["yUp"] else cell[1]
    return v["left"] + (cell[0] + 0.5) * v["scale"], v["top"] + (row + 0.5) * v["scale"]


def _rgbs(d: Any, canvas: Any, pixels: list[tuple[float, float]]) -> list[tuple[int, int, int]]:
    """The canvas's own colours at canvas pixels (one script for all)."""
    script = ("const g = arguments[0].getContext('2d');"
              "return arguments[1].map(([x, y]) => [...g.getImageData(x, y, 1, 1).data].slice(0, 3));")  # fmt: skip
    return [tuple(c) for c in d.execute_script(script, canvas, [[math.floor(x), math.floor(y)] for x, y in pixels])]


def _track_pointer(d: Any) -> None:
    """Record where the page's canvases last saw the pointer move and go down (canvas pixels),
    computed as the page's own handlers compute it."""
    d.execute_script(
        "window.__at = window.__down = null; if (window.__tracking) return; window.__tracking = true;"
        "const at = (e) => { const c = e.target, r = c.getBoundingClientRect();"
        " return [(e.clientX - r.left) * c.width / r.width, (e.clientY - r.top) * c.height / r.height]; };"
        "for (const [kind, key] of [['pointermove', '__at'], ['pointerdown', '__down'], ['wheel', '__wheel']]) {"
        " document.addEventListener(kind, (e) => { if (e.target.tagName === 'CANVAS') window[key] = at(e); }, true); }"
    )


def _offset_of(d: Any, canvas: Any, px: float, py: float) -> tuple[int, int]:
    """Canvas pixel (px, py) as a CSS offset from the canvas's centre (what ActionChains takes)."""
    k, w, h = d.execute_script(
        "window.__at = window.__down = null; const c = arguments[0], r = c.getBoundingClientRect();"
        "return [r.width / c.width, r.width, r.height];", canvas)  # fmt: skip
    return round(px * k - w / 2), round(py * k - h / 2)


def _point_at(d: Any, canvas: Any, px: float, py: float, tap: bool = False) -> dict[str, Any]:
    """Move the mouse over canvas pixel (px, py) (with ``tap``: click there, a tap on a phone).
    Then: ``at``, the position the page saw (canvas pixels), the cursor readout, the status, the
    start and goal fields, and the canvas's colour under the pointer."""
    chain = ActionChains(d).move_to_element_with_offset(canvas, *_offset_of(d, canvas, px, py))
    (chain.click() if tap else chain).perform()
    out = d.execute_script(
        "const at = arguments[1] ? window.__down : window.__at, v = (id) => document.getElementById(id).value;"
        "return {at, cursor: document.getElementById('cursor').textContent, status: document.getElementById('status').textContent,"
        " start: [v('start-x'), v('start-y')], goal: [v('goal-x'), v('goal-y')], rgb: at &&"
        " [...arguments[0].getContext('2d').getImageData(Math.floor(at[0]), Math.floor(at[1]), 1, 1).data].slice(0, 3)};",
        canvas, tap)  # fmt: skip
    assert out["at"], "no pointer event reached the canvas"
    m = re.match(r"cursor: cell \((\d+), (\d+)\)", out["cursor"])
    out["cell"] = (int(m.group(1)), int(m.group(2))) if m else None
    return out


def _scroll_to(d: Any, canvas: Any) -> None:
    d.execute_script("arguments[0].scrollIntoView({block: 'center', inline: 'center'});", canvas)


def _drawn_like_the_grid(d: Any, canvas: Any, grid: list[list[int]], cells: list[tuple[int, int]]) -> None:
    """At cells' centres the canvas is dark exactly where the API's grid is blocked (no margin, no costs)."""
    v, h = _view(d, canvas), len(grid)
    markers = [_centre_px(v, p, h) for p in d.execute_script(  # the start and goal markers cover what is under them
        "return ['start', 'goal'].map((k) => ['x', 'y'].map((a) => document.getElementById(`${k}-${a}`).value))"
        ".filter((p) => p[0] !== '').map((p) => p.map(Number));")]  # fmt: skip
    cells = [c for c in cells if all(math.dist(_centre_px(v, c, h), m) > 14 for m in markers)]
    assert cells
    for cell, rgb in zip(cells, _rgbs(d, canvas, [_centre_px(v, c, h) for c in cells]), strict=True):
        assert (rgb == DARK) == bool(grid[cell[1]][cell[0]]), (cell, rgb, v)


def _wall_cells(grid: list[list[int]], x0: int, y0: int, n: int) -> list[tuple[int, int]]:
    """Cells near (x0, y0), both blocked and free ones, where a wall meets free space."""
    out = []
    for y in range(max(1, y0 - n), min(len(grid) - 1, y0 + n)):
        for x in range(max(1, x0 - n), min(len(grid[0]) - 1, x0 + n)):
            if grid[y][x] != grid[y][x + 1]:
                out += [(x, y), (x + 1, y)]
    return out


def _api_requests(d: Any, base: str) -> list[dict[str, Any]]:
    """Every request the page sent to the service since the last call: url, method, headers, body."""
    out = []
    for entry in d.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            req = msg["params"]["request"]
            if req["url"].startswith(base):
                out.append(req)
    return out


def _panel_numbers(d: Any, panel: int) -> dict[str, str]:
    return {
        k: _text(d, f"#panel-{panel} .{k}")
        for k in ("length", "optimum", "ratio", "cost", "min-clearance", "job-status", "job-id")
    }


def _set(d: Any, element_id: str, value: str) -> None:
    el = d.find_element(By.ID, element_id)
    el.clear()
    el.send_keys(value, Keys.TAB)


# ------------------------------------------------------------------------------ 1. zoom, pan, exact picking


def test_exact_cell_picking_at_several_zooms(browser: Any, tool_server: Any, rooms: dict[str, Any]) -> None:
    """The cursor readout, a tap and a click name the cell drawn under the pointer at every zoom:
    positions inside cells and next to their edges, after the buttons, the wheel or a pinch (about
    the pointer) and a pan; a placed start is that cell."""
    d, grid, h = browser, rooms["grid"], rooms["height"]
    phone = d.size_name == "phone"
    wait = _open_map(d, tool_server, rooms["id"])
    canvas = _canvas(d)
    _scroll_to(d, canvas)
    _track_pointer(d)
    v0 = _view(d, canvas)
    assert v0["zoom"] == 1 and v0["scale"] < 1  # a 512² map is drawn under a pixel a cell at first
    checked = 0

    def check_here(fracs: tuple[float, ...]) -> None:
        nonlocal checked
        v = _view(d, canvas)
        cx, cy = _cell_of(v, LEFT + v["mapW"] / 2, TOP + v["mapH"] / 2, h)  # the cell in the middle of the view
        # the transform states what is drawn: dark exactly at the API's blocked cells
        _drawn_like_the_grid(d, canvas, grid, _wall_cells(grid, cx, cy, 3)[:30])
        for cell, (fx, fy) in zip(
            ((cx, cy), (cx + 1, cy), (cx - 1, cy - 1), (cx + 2, cy + 1), (cx, cy + 2)) * 2, fracs
        ):
            row = h - 1 - cell[1] if v["yUp"] else cell[1]
            out = _point_at(
                d, canvas, v["left"] + (cell[0] + fx) * v["scale"], v["top"] + (row + fy) * v["scale"], tap=phone
            )
            want = _cell_of(v, *out["at"], h)  # the square under the pointer the page saw
            assert out["cell"] == want, (out, want, v)
            if v["scale"] >= 6 and 0.2 <= fx <= 0.8 and 0.2 <= fy <= 0.8:  # what is drawn there is that cell
                assert (tuple(out["rgb"]) == DARK) == bool(grid[want[1]][want[0]]), (out, want)
            if phone:  # the tap placed the start or the goal there, or refused a blocked cell by its name
                if grid[want[1]][want[0]]:
                    assert f"cell ({want[0]}, {want[1]}) is blocked" in out["status"], out
                else:
                    assert [str(want[0]), str(want[1])] in (out["start"], out["goal"]), (want, out)
            checked += 1

    for _ in range(4):  # the + button: 1.5x about the middle each time
        d.find_element(By.ID, "zoom-in").click()
    v1 = _view(d, canvas)
    assert v1["zoom"] == pytest.approx(1.5**4) and v1["scale"] == pytest.approx(v0["scale"] * 1.5**4)
    check_here(EDGES)
    px, py = LEFT + v1["mapW"] * 0.3, TOP + v1["mapH"] * 0.6
    if phone:  # (a pinch: its own test, in its own browser) the + button twice
        d.find_element(By.ID, "zoom-in").click()
        d.find_element(By.ID, "zoom-in").click()
        _scroll_to(d, canvas)
    else:  # the wheel zooms about the pointer: the map point under it stays under it
        origin = ScrollOrigin.from_element(canvas, *_offset_of(d, canvas, px, py))
        ActionChains(d).scroll_from_origin(origin, 0, -300).perform()
    wait.until(lambda _: _view(d, canvas)["zoom"] > v1["zoom"] * 1.5)
    v2 = _view(d, canvas)
    if not phone:
        at = d.execute_script("return window.__wheel;")  # where the wheel turned, as the page saw it
        before = ((at[0] - v1["left"]) / v1["scale"], (at[1] - v1["top"]) / v1["scale"])
        after = ((at[0] - v2["left"]) / v2["scale"], (at[1] - v2["top"]) / v2["scale"])
        assert after == pytest.approx(before, abs=1e-6), (before, after)
    check_here(EDGES)
    # a pan: with the Alt key held (desktop), or in pan mode with one finger (phone)
    if phone:
        d.find_element(By.ID, "pan-mode").click()
    start = _offset_of(d, canvas, LEFT + v2["mapW"] / 2, TOP + v2["mapH"] / 2)
    chain = ActionChains(d).move_to_element_with_offset(canvas, *start)
    if not phone:
        chain = chain.key_down(Keys.ALT)
    chain = chain.click_and_hold().move_by_offset(-30, -20).move_by_offset(-30, -20).release()
    (chain if phone else chain.key_up(Keys.ALT)).perform()
    if phone:
        d.find_element(By.ID, "pan-mode").click()
    v3 = _view(d, canvas)
    assert v3["scale"] == pytest.approx(v2["scale"])
    assert (v3["left"] - v2["left"]) * v3["k"] == pytest.approx(-60, abs=1.5)
    assert (v3["top"] - v2["top"]) * v3["k"] == pytest.approx(-40, abs=1.5)
    check_here(EDGES[::-1])
    # a click near a free cell's corner places the start (or the goal) on that cell
    free = next((x, y) for y in range(h) for x in range(len(grid[0]))
                if not grid[y][x] and _in_view(v3, (x, y), h, margin=0.5))  # fmt: skip
    row = h - 1 - free[1] if v3["yUp"] else free[1]
    out = _point_at(
        d, canvas, v3["left"] + (free[0] + 0.85) * v3["scale"], v3["top"] + (row + 0.15) * v3["scale"], tap=True
    )
    assert _cell_of(v3, *out["at"], h) == free
    assert [str(free[0]), str(free[1])] in (out["start"], out["goal"]), (free, out)
    d.save_screenshot(str(SCREENSHOTS / f"map-tool-picking-{d.size_name}.png"))
    d.find_element(By.ID, "zoom-fit").click()
    assert _view(d, canvas)["zoom"] == 1
    assert checked >= 30


def test_a_pinch_zooms_about_the_fingers_on_a_phone(tool_server: Any, rooms: dict[str, Any]) -> None:
    """Two fingers spread on the map (real touch events): the view zooms by their spread about the
    point between them, which stays under them; a tap after it still names the cell under it.
    Its own browser: Chromium's emulated touch input does not take ActionChains after a pinch."""
    with chrome(SIZES["phone"][0], mobile=True) as d:
        _open_map(d, tool_server, rooms["id"])
        canvas = _canvas(d)
        _scroll_to(d, canvas)
        for _ in range(2):
            d.find_element(By.ID, "zoom-in").click()
        _scroll_to(d, canvas)
        v1 = _view(d, canvas)
        rect = d.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.left, r.top];", canvas)
        px, py = LEFT + v1["mapW"] * 0.3, TOP + v1["mapH"] * 0.6
        cx, cy = rect[0] + px * v1["k"], rect[1] + py * v1["k"]
        _pinch(d, cx, cy, 40, 120)
        v2 = _view(d, canvas)
        assert v2["zoom"] == pytest.approx(v1["zoom"] * 3, rel=0.01)  # the fingers spread 3x
        before = ((px - v1["left"]) / v1["scale"], (py - v1["top"]) / v1["scale"])
        after = ((px - v2["left"]) / v2["scale"], (py - v2["top"]) / v2["scale"])
        assert after == pytest.approx(before, abs=0.02), (before, after)


def _pinch(d: Any, x: float, y: float, d0: float, d1: float, steps: int = 6) -> None:
    """Two fingers at (x ± d0/2, y) (viewport CSS pixels) spread to (x ± d1/2, y): a real touch pinch."""

    def points(dist: float) -> list[dict[str, float]]:
        return [{"x": x - dist / 2, "y": y, "id": 7}, {"x": x + dist / 2, "y": y, "id": 8}]

    d.execute_cdp_cmd("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": points(d0)})
    for i in range(1, steps + 1):
        d.execute_cdp_cmd(
            "Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": points(d0 + (d1 - d0) * i / steps)}
        )
    d.execute_cdp_cmd("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})


def _in_view(v: dict[str, float], cell: tuple[int, int], h: int, margin: float = 0.0) -> bool:
    px, py = _centre_px(v, cell, h)
    pad = (0.5 + margin) * v["scale"]
    return LEFT + pad <= px <= LEFT + v["mapW"] - pad and TOP + pad <= py <= TOP + v["mapH"] - pad


def test_doors_and_the_margin_stay_visible_under_a_pixel_a_cell(
    browser: Any, tool_server: Any, rooms: dict[str, Any]
) -> None:
    """Issue 24: doors on a 512² map were invisible and the clearance margin was not drawn below
    2 px a cell. At the whole-map view every door (a free cell between two blocked ones in a wall)
    is drawn light, and a clearance draws its margin; zoomed in, the margin is exact."""
    d, grid, h, w = browser, rooms["grid"], rooms["height"], rooms["width"]
    _open_map(d, tool_server, rooms["id"])
    canvas = _canvas(d)
    v = _view(d, canvas)
    assert v["scale"] < 1
    doors = [(x, y) for y in range(1, h - 1) for x in range(1, w - 1)
             if not grid[y][x] and ((grid[y][x - 1] and grid[y][x + 1]) or (grid[y - 1][x] and grid[y + 1][x]))]  # fmt: skip
    assert len(doors) > 100
    colours = _rgbs(d, canvas, [_centre_px(v, c, h) for c in doors])
    assert all(c == WHITE for c in colours), [(c, rgb) for c, rgb in zip(doors, colours, strict=True) if rgb != WHITE][
        :5
    ]
    walls = [(x, y) for y in range(h) for x in range(w) if grid[y][x]][::97]
    assert sum(c == DARK for c in _rgbs(d, canvas, [_centre_px(v, c, h) for c in walls])) >= 0.7 * len(walls)
    _set(d, "clearance", "1")
    shown = _rgbs(
        d, canvas, [(LEFT + x, TOP + y) for x in range(0, int(v["mapW"]), 3) for y in range(0, int(v["mapH"]), 3)]
    )
    assert shown.count(MARGIN) > 50  # drawn at 0.7 px a cell
    for _ in range(6):
        d.find_element(By.ID, "zoom-in").click()
    v = _view(d, canvas)
    assert v["scale"] > 6
    # a free cell beside a wall: within 1 cell of the wall's square it is margin; beyond, white
    cx, cy = _cell_of(v, LEFT + v["mapW"] / 2, TOP + v["mapH"] / 2, h)
    near_wall = [(x, y) for y in range(cy - 4, cy + 4) for x in range(cx - 4, cx + 4) if not grid[y][x] and grid[y][x + 1]
                 and not any(grid[y + j][x + i] for i in (-2, -1, 0) for j in (-1, 0, 1))]  # fmt: skip
    assert near_wall
    for x, y in near_wall[:5]:
        px, py = _centre_px(v, (x, y), h)
        inside, beyond = _rgbs(d, canvas, [(px, py), (px - 1.25 * v["scale"], py)])
        assert inside == MARGIN and beyond == WHITE, ((x, y), inside, beyond)
    _set(d, "clearance", "0")


# ------------------------------------------------------------------------------ 2. edits saved as a version


def _drag(d: Any, canvas: Any, v: dict[str, float], h: int, cells: list[tuple[int, int]]) -> None:
    """Press on the first cell's centre, move through the others' centres, release on the last."""
    _scroll_to(d, canvas)
    chain = ActionChains(d).move_to_element_with_offset(canvas, *_offset_of(d, canvas, *_centre_px(v, cells[0], h)))
    chain = chain.click_and_hold()
    for c in cells[1:]:
        chain = chain.move_to_element_with_offset(canvas, *_offset_of(d, canvas, *_centre_px(v, c, h)))
    chain.release().perform()


def test_drawn_obstacles_are_saved_as_a_version(browser: Any, tool_server: Any) -> None:
    """A rectangle blocked, a freehand stroke blocked and a rectangle freed, drawn at a zoom, saved
    with "Save as version": the new version's grid (GET /maps/{id}) is the old one with exactly those
    cells changed; the page moves to it (results cleared), shows its parent, plans on it, goes back."""
    d = browser
    with tool_server.client() as c:
        preset = c.get("/presets/paper-env2").json()
        old = c.get(f"/maps/{preset['map_id']}").json()
    grid, h, w = old["grid"], old["height"], old["width"]
    wait = _open(d, tool_server.base_url, "paper-env2")
    canvas = _canvas(d)
    _scroll_to(d, canvas)
    assert _plan_and_wait(d, wait).startswith("done")
    assert LENGTH.fullmatch(_text(d, "#panel-1 .length"))
    d.find_element(By.ID, "zoom-in").click()
    d.find_element(By.ID, "edit-mode").click()
    v = _view(d, canvas)
    # a 3 x 2 rectangle of cells in view, a stroke along a row, and a freed 2 x 2 square over an obstacle
    rect = next((x, y) for y in range(1, h - 3) for x in range(1, w - 4)
                if all(_in_view(v, (x + i, y + j), h) for i in range(4) for j in range(4))
                and not any((x + i, y + j) in (tuple(preset["start"]), tuple(preset["goal"])) for i in range(4) for j in range(4)))  # fmt: skip
    stroke_row = rect[1] + 3
    stroke = [(x, stroke_row) for x in range(rect[0], rect[0] + 4)]
    wall = next((x, y) for y in range(h - 1) for x in range(w - 1)
                if grid[y][x] and _in_view(v, (x, y), h) and _in_view(v, (x + 1, y + 1), h))  # fmt: skip
    _drag(d, canvas, v, h, [rect, (rect[0] + 1, rect[1] + 1), (rect[0] + 2, rect[1] + 1)])
    assert _text(d, "#panel-1 .length") == "–"  # the map drawn is no longer the one planned on
    Select(d.find_element(By.ID, "edit-tool")).select_by_value("cells")
    _drag(d, canvas, v, h, [stroke[0], stroke[-1]])  # a fast stroke: the cells between count too
    Select(d.find_element(By.ID, "edit-tool")).select_by_value("rect")
    Select(d.find_element(By.ID, "edit-action")).select_by_value("free")
    _drag(d, canvas, v, h, [wall, (wall[0] + 1, wall[1] + 1)])
    assert d.find_element(By.ID, "edit-count").get_attribute("data-changes") == "3"
    d.find_element(By.ID, "edit-save").click()
    info = d.find_element(By.ID, "version-info")
    wait.until(lambda _: info.get_attribute("data-parent") == preset["map_id"])
    new_id = info.get_attribute("data-map-id")
    assert new_id != preset["map_id"] and "a version of" in info.text
    want = [row[:] for row in grid]
    for i in range(3):
        for j in range(2):
            want[rect[1] + j][rect[0] + i] = 1
    for x, y in stroke:
        want[y][x] = 1
    for i in range(2):
        for j in range(2):
            want[wall[1] + j][wall[0] + i] = 0
    with tool_server.client() as c:
        new = c.get(f"/maps/{new_id}").json()
    assert new["parent"] == preset["map_id"]
    diff = [(x, y) for y in range(h) for x in range(w) if new["grid"][y][x] != want[y][x]]
    assert not diff, diff
    assert new["grid"] != grid
    # the page shows the new version: its obstacles, no old result, and plans on it
    _drawn_like_the_grid(
        d,
        canvas,
        new["grid"],
        [(x, y) for y in range(h) for x in range(w) if _in_view(_view(d, canvas), (x, y), h)][:200],
    )
    for p in (0, 1):
        assert _text(d, f"#panel-{p} .length") == "–" and _text(d, f"#panel-{p} .job-id") == "–"
    d.find_element(By.ID, "edit-mode").click()
    if d.find_element(By.ID, "start-x").get_attribute("value") and d.find_element(By.ID, "goal-x").get_attribute(
        "value"
    ):
        assert _plan_and_wait(d, wait).startswith("done")
        with tool_server.client() as c:
            job = c.get(f"/jobs/{_text(d, '#panel-1 .job-id')}").json()
        assert job["map_id"] == new_id
    d.save_screenshot(str(SCREENSHOTS / f"map-tool-version-{d.size_name}.png"))
    d.find_element(By.ID, "version-parent").click()  # back to the parent
    wait.until(lambda _: info.get_attribute("data-map-id") == preset["map_id"])
    _drawn_like_the_grid(
        d, canvas, grid, [(x, y) for y in range(h) for x in range(w) if _in_view(_view(d, canvas), (x, y), h)][:200]
    )


# ------------------------------------------------------------------------------ every request sends the key


def test_every_request_of_the_map_tool_sends_the_key(browser: Any, make_module_server: Any,
                                                     tmp_path_factory: pytest.TempPathFactory) -> None:  # fmt: skip
    """With API keys required: zoom, an edit saved as a version, a plan with costs on it, the
    pictures: every request to the API carries the key (read from the browser's own network log),
    and the server accepted them (the version and the jobs exist)."""
    from tests.conftest import fresh_database_url
    from tests.support import gridplan_cli

    url = fresh_database_url(tmp_path_factory.mktemp(f"keyed-map-tool-{browser.size_name}"))
    key = gridplan_cli(url, "keys", "create", "viewer").stdout.strip()
    srv = make_module_server(database_url=url, GRIDPLAN_AUTH="required")
    srv.start()
    d = browser
    d.get(srv.base_url + "/")
    d.execute_script("localStorage.setItem('gridplan.apiKey', arguments[0]);", key)
    _api_requests(d, srv.base_url)  # drop what came before
    try:
        wait = _open(d, srv.base_url, "paper-env1")
        canvas = _canvas(d)
        d.find_element(By.ID, "zoom-in").click()
        d.find_element(By.ID, "edit-mode").click()
        v = _view(d, canvas)
        cell = next(
            (x, y) for y in range(10, 31) for x in range(23) if _in_view(v, (x, y), 31) and _in_view(v, (x + 1, y), 31)
        )
        _drag(d, canvas, v, 31, [cell, (cell[0] + 1, cell[1])])
        d.find_element(By.ID, "edit-save").click()
        info = d.find_element(By.ID, "version-info")
        wait.until(lambda _: info.get_attribute("data-parent"))
        new_id = info.get_attribute("data-map-id")
        d.find_element(By.ID, "edit-mode").click()
        _set(d, "start-x", "1")
        _set(d, "start-y", "1")
        _set(d, "goal-x", "22")
        _set(d, "goal-y", "30")
        d.find_element(By.ID, "costs").click()
        Select(d.find_element(By.CSS_SELECTOR, "#panel-0 .algorithm")).select_by_value("astar")
        assert _plan_and_wait(d, wait) == "done"
        wait.until(lambda _: d.find_element(By.CSS_SELECTOR, "#panel-1 a.picture").is_displayed())
        with httpx_client(srv, key) as c:
            job = c.get(f"/jobs/{_text(d, '#panel-1 .job-id')}").json()
            assert job["map_id"] == new_id and job["request"]["cost"]["weight"] == 2
            assert c.get(f"/maps/{new_id}").json()["parent"]
        sent = [
            r
            for r in _api_requests(d, srv.base_url)
            if not re.match(r"^/(static/.*|favicon.*|\?.*)?$", r["url"][len(srv.base_url) :])
        ]
        kinds = {
            (r["method"], re.sub(r"/[0-9a-f]{64}|/[0-9a-f-]{36}", "/{id}", r["url"][len(srv.base_url) :].split("?")[0]))
            for r in sent
        }
        for need in (
            ("GET", "/presets"),
            ("GET", "/maps/{id}"),
            ("PATCH", "/maps/{id}"),
            ("POST", "/plan"),
            ("GET", "/jobs/{id}/image.svg"),
        ):
            assert need in kinds, (need, kinds)
        missing = [r["url"] for r in sent if r["headers"].get("Authorization") != f"Bearer {key}"]
        assert not missing, missing
    finally:
        d.execute_script("localStorage.removeItem('gridplan.apiKey');")
        srv.stop()


def httpx_client(server: Any, key: str) -> Any:
    return server.client(headers={"Authorization": f"Bearer {key}"})


# ------------------------------------------------------------------------------ 3. units, radius; 4. costs, headings


@pytest.fixture(scope="module")
def tb3(tool_server: Any) -> dict[str, Any]:
    """The TurtleBot3 map stored with its frame, its grid, and two free cells well inside it."""
    if not TB3.is_dir():
        pytest.skip("shared ROS map data not present")
    with tool_server.client() as c:
        files = {
            "image": ("map.pgm", (TB3 / "map.pgm").read_bytes()),
            "yaml": ("map.yaml", (TB3 / "map.yaml").read_bytes()),
        }
        r = c.post("/maps/upload", files=files)
        assert r.status_code in (200, 201), r.text
        info = c.get(f"/maps/{r.json()['id']}").json()
    grid = info["grid"]

    def roomy(x: int, y: int) -> bool:
        return all(not grid[y + j][x + i] for i in range(-6, 7) for j in range(-6, 7))

    cx, cy = info["width"] // 2, info["height"] // 2
    free = sorted(((x, y) for y in range(cy - 60, cy + 60) for x in range(cx - 60, cx + 60) if roomy(x, y)),
                  key=lambda p: (p[0] - cx) ** 2 + (p[1] - cy) ** 2)  # fmt: skip
    info["start"], info["goal"] = (
        free[0],
        max(free[:400], key=lambda p: (p[0] - free[0][0]) ** 2 + (p[1] - free[0][1]) ** 2),
    )
    return info


def _world(info: dict[str, Any], cell: tuple[float, float]) -> tuple[float, float]:
    res, (ox, oy, _) = info["resolution"], info["origin"]
    return ox + (cell[0] + 0.5) * res, oy + (cell[1] + 0.5) * res


def _plan_bodies(d: Any, base: str) -> list[dict[str, Any]]:
    return [
        json.loads(r["postData"])
        for r in _api_requests(d, base)
        if r["method"] == "POST" and "/plan" in r["url"] and r.get("postData")
    ]


def _use_points(d: Any, start: tuple[int, int], goal: tuple[int, int]) -> None:
    for k, p in (("start", start), ("goal", goal)):
        _set(d, f"{k}-x", str(p[0]))
        _set(d, f"{k}-y", str(p[1]))


def test_units_in_metres_reach_the_api_and_clear_every_old_number(
    browser: Any, tool_server: Any, tb3: dict[str, Any]
) -> None:
    """Metres on a map with a frame: the fields turn into metres, no number of the plan in cells
    stays on the page, and what is sent (start, goal, clearance, tolerance in metres) is what the
    stored job says it was sent; its lengths are shown in metres as the API computed them."""
    d, base = browser, tool_server.base_url
    wait = _open_map(d, tool_server, tb3["id"])
    assert d.find_element(By.CSS_SELECTOR, "#units option[value=metres]").is_enabled()
    for p in (0, 1):
        Select(d.find_element(By.CSS_SELECTOR, f"#panel-{p} .algorithm")).select_by_value("thetastar")
    _use_points(d, tb3["start"], tb3["goal"])
    assert _plan_and_wait(d, wait) == "done"
    before = _panel_numbers(d, 1)
    assert LENGTH.match(before["length"]), before
    Select(d.find_element(By.ID, "units")).select_by_value("metres")
    page = d.find_element(By.TAG_NAME, "body").text
    for p in (0, 1):
        assert all(v == "–" for v in _panel_numbers(d, p).values()), _panel_numbers(d, p)
    for key in ("length", "min-clearance", "job-id"):
        assert before[key] not in page, key
    assert LENGTH.match(before["length"]).group(1) not in page
    # the fields are metres now
    sx, sy = (float(d.find_element(By.ID, f"start-{a}").get_attribute("value")) for a in "xy")
    assert (sx, sy) == pytest.approx(_world(tb3, tb3["start"]), abs=1e-4)
    assert _text(d, "#points legend") == "Start, goal, robot (m)"
    _set(d, "clearance", "0.1")
    _set(d, "goal-tolerance", "0.2")
    _api_requests(d, base)
    assert _plan_and_wait(d, wait) == "done"
    bodies = _plan_bodies(d, base)
    assert bodies and all(
        b["units"] == "metres" and b["clearance"] == 0.1 and b["goal_tolerance"] == 0.2 for b in bodies
    ), bodies
    with tool_server.client() as c:
        job = c.get(f"/jobs/{_text(d, '#panel-1 .job-id')}").json()
    req = job["request"]
    assert req["units"] == "metres" and req["clearance"] == 0.1 and req["goal_tolerance"] == 0.2
    assert req["start"] == pytest.approx(_world(tb3, tb3["start"]), abs=1e-6)
    assert job["start"] == pytest.approx(tb3["start"], abs=1e-6) and job["clearance"] == pytest.approx(
        0.1 / tb3["resolution"]
    )
    res = job["result"]
    assert _text(d, "#panel-1 .length") == f"{res['length_m']:.3f} m ({res['length']:.4f} cells)"
    assert _text(d, "#panel-1 .min-clearance") == f"{res['min_clearance_m']:.3f} m ({res['min_clearance']:.4f} cells)"
    # back to cells: the clearance is 2 cells again, the old metres numbers are gone
    Select(d.find_element(By.ID, "units")).select_by_value("cells")
    assert float(d.find_element(By.ID, "clearance").get_attribute("value")) == pytest.approx(2)
    assert _text(d, "#panel-1 .length") == "–"
    d.save_screenshot(str(SCREENSHOTS / f"map-tool-units-{d.size_name}.png"))


def _square_distance(grid: list[list[int]], x: int, y: int) -> float:
    """From cell (x, y)'s centre to the nearest blocked cell's square (brute force, DESIGN §1c)."""
    best = math.inf
    for v, row in enumerate(grid):
        for u, b in enumerate(row):
            if b:
                best = min(best, math.hypot(max(abs(u - x) - 0.5, 0), max(abs(v - y) - 0.5, 0)))
    return best


def test_radius_costs_and_headings(browser: Any, tool_server: Any) -> None:
    """A robot radius is sent instead of the clearance (and what the page shows is the API's answer
    to that very body); costs reach the job and the panel shows the job's cost and smallest clearance;
    the cost layer is drawn where §1c puts costs; a goal yaw set by Shift-dragging the goal marker is
    the job's, the result's headings are drawn; every change clears the plan's numbers."""
    d, base = browser, tool_server.base_url
    with tool_server.client() as c:
        preset = c.get("/presets/paper-env1").json()
        grid = c.get(f"/maps/{preset['map_id']}").json()["grid"]
    h = len(grid)
    wait = _open(d, base, "paper-env1")
    canvas = _canvas(d)
    Select(d.find_element(By.CSS_SELECTOR, "#panel-0 .algorithm")).select_by_value("exact")
    assert _plan_and_wait(d, wait) == "done"
    earlier = _panel_numbers(d, 1)
    # a robot radius: the clearance field is off, the old numbers go, the body has robot_radius only
    _set(d, "robot-radius", "0.4")
    assert not d.find_element(By.ID, "clearance").is_enabled()
    assert all(v == "–" for v in _panel_numbers(d, 1).values())
    assert earlier["length"] not in d.find_element(By.TAG_NAME, "body").text
    _api_requests(d, base)
    _plan_and_wait(d, wait)
    bodies = _plan_bodies(d, base)
    assert bodies and all(b["robot_radius"] == 0.4 and "clearance" not in b for b in bodies), bodies
    sent = next(b for b in bodies if b["algorithm"] == "thetastar")
    with tool_server.client() as c:  # the same body over plain HTTP: the page shows that answer
        r = c.post("/plan", json=sent, params={"wait": 60})
        if r.status_code == 200:
            want = r.json()
            job = c.get(f"/jobs/{_text(d, '#panel-1 .job-id')}").json()
            assert job["request"]["robot_radius"] == 0.4 and job["clearance"] == 0
            assert _text(d, "#panel-1 .length").startswith(f"{want['result']['length']:.4f} cells")
        else:  # refused: the panel says why, with the API's code
            assert f"({r.json()['code']})" in _text(d, "#panel-1 .error"), (r.text, _text(d, "#panel-1 .error"))
    assert d.find_element(By.CSS_SELECTOR, "#panel-1 canvas").get_attribute("data-outline") == "disc 0.4"
    _set(d, "robot-radius", "")
    assert d.find_element(By.ID, "clearance").is_enabled()
    # costs: inflation 3 cells, 1 per cell, weight 2
    d.find_element(By.ID, "costs").click()
    _set(d, "cost-inflation", "3")
    _set(d, "cost-scaling", "1")
    _set(d, "cost-weight", "2")
    v = _view(d, canvas)
    free = [(x, y) for y in range(h) for x in range(len(grid[0])) if not grid[y][x]]
    dist = {c: _square_distance(grid, *c) for c in free[::7]}
    colours = dict(zip(dist, _rgbs(d, canvas, [_centre_px(v, c, h) for c in dist]), strict=True))
    for c, dd in dist.items():
        if tuple(c) in (tuple(preset["start"]), tuple(preset["goal"])):  # under a marker
            continue
        if dd <= 3 - 1e-9:  # 252·exp(-d) > 0 there: a cost drawn
            assert colours[c] != WHITE, (c, dd, colours[c])
        elif dd > 3 + 1e-9:
            assert colours[c] == WHITE, (c, dd, colours[c])
    if d.size_name == "phone":  # no Shift key on a phone: the field
        _set(d, "goal-yaw", "-150")
    else:  # a goal yaw: Shift-drag from the goal marker toward a point up and to the left of it
        _scroll_to(d, canvas)
        g = _centre_px(v, tuple(preset["goal"]), h)
        a = _offset_of(d, canvas, *g)
        ActionChains(d).move_to_element_with_offset(canvas, *a).key_down(Keys.SHIFT).click_and_hold().move_by_offset(
            -20, -10
        ).move_by_offset(-20, -10).release().key_up(Keys.SHIFT).perform()
        yaw = math.atan2(-20 if not v["yUp"] else 20, -40)  # grid axes: y down on the canvas
        assert math.radians(float(d.find_element(By.ID, "goal-yaw").get_attribute("value"))) == pytest.approx(
            yaw, abs=0.03
        )
    _api_requests(d, base)
    assert _plan_and_wait(d, wait) == "done"
    with tool_server.client() as c:
        job = c.get(f"/jobs/{_text(d, '#panel-1 .job-id')}").json()
    sent_yaw = math.radians(float(d.find_element(By.ID, "goal-yaw").get_attribute("value")))
    assert job["request"]["cost"] == {"inflation_radius": 3, "cost_scaling_factor": 1, "weight": 2}
    assert job["request"]["goal"][2] == pytest.approx(sent_yaw, abs=1e-9) and job["goal_yaw"] == pytest.approx(
        sent_yaw, abs=1e-9
    )
    res = job["result"]
    assert res["poses"][-1][2] == pytest.approx(sent_yaw, abs=1e-9)
    assert _text(d, "#panel-1 .cost") == f"{res['cost']:.4f} cells"
    assert _text(d, "#panel-1 .min-clearance") == f"{res['min_clearance']:.4f} cells"
    drawn = d.find_element(By.CSS_SELECTOR, "#panel-1 canvas")
    assert drawn.get_attribute("data-headings") == str(min(60, len(res["poses"])))
    assert float(drawn.get_attribute("data-last-yaw")) == pytest.approx(sent_yaw, abs=1e-9)
    d.save_screenshot(str(SCREENSHOTS / f"map-tool-costs-{d.size_name}.png"))
    # a new weight: the plan's numbers go
    costly = _panel_numbers(d, 1)
    _set(d, "cost-weight", "5")
    assert all(v == "–" for v in _panel_numbers(d, 1).values())
    assert costly["cost"] not in d.find_element(By.TAG_NAME, "body").text
    d.find_element(By.ID, "costs").click()
    _set(d, "goal-yaw", "")
