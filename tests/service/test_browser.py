"""The viewer page, /docs and /redoc in headless Chromium (Debian's ``chromium`` + ``chromedriver``, via Selenium).

External network is cut off: every non-loopback request goes to a dead proxy, and the
browser's own network log is read to prove no page even tries one. Screenshots go to
``var/screenshots/``. One module server (SQLite, room for the TurtleBot3 map) serves all.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import yaml

if not (shutil.which("chromium") and shutil.which("chromedriver")):
    if os.environ.get("GRIDPLAN_REQUIRE_SERVICES") == "1":  # CI installs them: a skip there is a failure
        raise RuntimeError("GRIDPLAN_REQUIRE_SERVICES=1 but Debian's chromium/chromedriver are not installed")
    pytest.skip("needs Debian's chromium and chromedriver (apt-get install chromium chromium-driver)", allow_module_level=True)
webdriver = pytest.importorskip("selenium.webdriver")

from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support.select import Select
from selenium.webdriver.support.ui import WebDriverWait

SCREENSHOTS = Path(__file__).resolve().parents[2] / "var" / "screenshots"
ROS = Path(__file__).resolve().parents[3] / "shared" / "data" / "ros"  # as tests/planners/conftest.py finds data
TB3 = ROS / "turtlebot3_world"
START_FILL, GOAL_FILL = (0x1B, 0x5E, 0x20), (0xFF, 0xB3, 0x00)


@contextmanager
def chrome(size: tuple[int, int], mobile: bool = False) -> Iterator[Any]:
    """Headless Chromium at ``size`` (a phone with ``mobile``), quit on leaving."""
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or ""
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--window-size={size[0]},{size[1]}",
        "--proxy-server=http://127.0.0.1:9",  # nothing listens there: no external network
        "--proxy-bypass-list=127.0.0.1;localhost",  # ...but the service on loopback goes direct
    ):
        opts.add_argument(arg)
    if mobile:  # a phone: the page is laid out at the device width only with a viewport tag
        opts.add_experimental_option(
            "mobileEmulation", {"deviceMetrics": {"width": size[0], "height": size[1], "pixelRatio": 3.0}}
        )
    opts.set_capability("goog:loggingPrefs", {"performance": "ALL"})
    driver = webdriver.Chrome(options=opts, service=Service(shutil.which("chromedriver") or ""))
    try:
        driver.set_page_load_timeout(30)
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def viewer_server(make_module_server: Any) -> Any:
    return make_module_server(GRIDPLAN_MAX_CELLS="400000", GRIDPLAN_MAX_BODY_BYTES="4000000").start()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chrome((1400, 900)) as driver:
        yield driver


# ------------------------------------------------------------------------------ helpers


def _requested_urls(driver: Any) -> list[str]:
    """Every URL the browser asked for since the last call (Chrome's DevTools network log)."""
    urls = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    return urls


def _open(d: Any, base: str, preset: str | None = "paper-env1") -> WebDriverWait:
    d.get(base + "/")
    wait = WebDriverWait(d, 60)
    wait.until(lambda drv: drv.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
    if preset:
        Select(d.find_element(By.ID, "preset")).select_by_value(preset)
        wait.until(lambda drv: drv.find_element(By.ID, "start-x").get_attribute("value") != "")
    return wait


def _canvas(d: Any, panel: int = 0) -> Any:
    return d.find_element(By.CSS_SELECTOR, f"#panel-{panel} canvas")


def _cell_px(d: Any, canvas: Any, cell: tuple[float, float], map_h: int) -> tuple[float, float]:
    """The cell's centre in CSS pixels from the canvas's top-left, from the drawing's data attributes."""
    info = d.execute_script(
        "const c = arguments[0], r = c.getBoundingClientRect();"
        "return [c.width, r.width, +c.dataset.left, +c.dataset.top, +c.dataset.scale, c.dataset.yUp];",
        canvas,
    )
    width, css_width, left, top, s, y_up = info
    k = css_width / width
    y = (map_h - 1 - cell[1]) if y_up == "1" else cell[1]
    return ((left + (cell[0] + 0.5) * s) * k, (top + (y + 0.5) * s) * k)


def _offset(d: Any, canvas: Any, px: tuple[float, float]) -> tuple[int, int]:
    """Offset from the canvas's centre for ActionChains (the canvas scrolled into view first)."""
    d.execute_script("arguments[0].scrollIntoView({block: 'center', inline: 'center'});", canvas)
    w, h = d.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.width, r.height];", canvas)
    return round(px[0] - w / 2), round(px[1] - h / 2)


def _click_cell(d: Any, canvas: Any, cell: tuple[int, int], map_h: int) -> None:
    dx, dy = _offset(d, canvas, _cell_px(d, canvas, cell, map_h))
    ActionChains(d).move_to_element_with_offset(canvas, dx, dy).click().perform()


def _pixel(d: Any, canvas: Any, cell: tuple[float, float], map_h: int) -> tuple[int, int, int]:
    """The canvas's own pixel at a cell's centre (pixels of the drawing, not of the screen)."""
    left, top, s = (float(canvas.get_attribute(f"data-{k}")) for k in ("left", "top", "scale"))
    yy = (map_h - 1 - cell[1]) if canvas.get_attribute("data-y-up") == "1" else cell[1]
    px, py = int(left + (cell[0] + 0.5) * s), int(top + (yy + 0.5) * s)
    script = "return [...arguments[0].getContext('2d').getImageData(arguments[1], arguments[2], 1, 1).data]"
    script += ".slice(0, 3);"
    return tuple(d.execute_script(script, canvas, px, py))


def _plan_and_wait(d: Any, wait: WebDriverWait) -> str:
    d.find_element(By.ID, "plan").click()
    wait.until(lambda drv: drv.find_element(By.ID, "status").text.startswith("done"))
    return d.find_element(By.ID, "status").text


def _text(d: Any, css: str) -> str:
    return d.find_element(By.CSS_SELECTOR, css).text


def _luminance(rgb: tuple[int, int, int]) -> float:
    lin = [c / 255 / 12.92 if c / 255 <= 0.03928 else ((c / 255 + 0.055) / 1.055) ** 2.4 for c in rgb]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


LENGTH = re.compile(r"(\d+\.\d{4}) cells")


# ------------------------------------------------------------------------------ tests


def test_viewer_plans_paper_env1_by_clicks(browser, viewer_server) -> None:
    d = browser
    with viewer_server.client() as c:
        preset = c.get("/presets/paper-env1").json()
    wait = _open(d, viewer_server.base_url)
    canvas = _canvas(d, 1)
    Select(d.find_element(By.CSS_SELECTOR, "#panel-1 .algorithm")).select_by_value("thetastar")
    start, goal = [int(v) for v in preset["start"]], [int(v) for v in preset["goal"]]
    _click_cell(d, canvas, tuple(start), preset["height"])
    _click_cell(d, canvas, tuple(goal), preset["height"])
    status = d.find_element(By.ID, "status").text
    assert status == f"start [{start[0]},{start[1]}], goal [{goal[0]},{goal[1]}]", status
    assert _plan_and_wait(d, wait) == "done"
    for panel in ("#panel-0", "#panel-1"):
        length = _text(d, f"{panel} .length")
        m = LENGTH.fullmatch(length)
        assert m, (panel, length, _text(d, f"{panel} .job-status"))
        assert float(m.group(1)) >= preset["exact_length"] - 1e-4  # never shorter than the optimum
        assert _text(d, f"{panel} .optimum") == f"{preset['exact_length']:.4f} cells"
        ratio = _text(d, f"{panel} .ratio")
        assert ratio.endswith(" ×")
        assert math.isclose(float(ratio[:-2]), float(m.group(1)) / preset["exact_length"], abs_tol=2e-4)
        assert re.fullmatch(r"\d+\.\d{3} s", _text(d, f"{panel} .planning"))
        assert int(d.find_element(By.CSS_SELECTOR, f"{panel} canvas").get_attribute("data-path-points")) >= 2
    wait.until(
        lambda drv: drv.execute_script(
            "const i = document.querySelector('#panel-0 img.convergence'); return i.complete && i.naturalWidth > 0;"
        )
    )
    # Theta* does not iterate: a sentence, not an empty plot frame
    assert not d.find_element(By.CSS_SELECTOR, "#panel-1 img.convergence").is_displayed()
    assert _text(d, "#panel-1 .no-plot") == "Theta* does not iterate: no convergence plot."
    d.save_screenshot(str(SCREENSHOTS / "viewer.png"))


def test_failed_plan_clears_panels_and_reports_inside_them(browser, viewer_server) -> None:
    d = browser
    wait = _open(d, viewer_server.base_url)
    assert _plan_and_wait(d, wait) == "done"
    assert LENGTH.fullmatch(_text(d, "#panel-0 .length"))
    Select(d.find_element(By.ID, "preset")).select_by_value("paper-env1-closed")
    wait.until(lambda drv: _text(drv, "#map-info").endswith("(paper-env1-closed)"))
    status = _plan_and_wait(d, wait)
    assert status == "done: 2 of 2 planners found no path (see their panels)", status
    assert "error" in d.find_element(By.ID, "status").get_attribute("class")
    for panel in ("#panel-0", "#panel-1"):
        err = d.find_element(By.CSS_SELECTOR, f"{panel} .error")
        assert err.is_displayed() and "(closed_environment)" in err.text, err.text
        assert _text(d, f"{panel} .length") == "–"  # the previous run's numbers are gone
        assert _text(d, f"{panel} .ratio") == "–"
        assert not d.find_element(By.CSS_SELECTOR, f"{panel} img.convergence").is_displayed()
        assert d.find_element(By.CSS_SELECTOR, f"{panel} canvas").get_attribute("data-path-points") == "0"
    d.save_screenshot(str(SCREENSHOTS / "viewer-closed.png"))


def test_plan_is_disabled_with_a_spinner_per_panel_while_running(browser, viewer_server) -> None:
    d = browser
    wait = _open(d, viewer_server.base_url, "paper-env2")
    # the click and the read happen in one script: the state right after the handler ran
    busy = d.execute_script(
        "document.getElementById('plan').click();"
        "return [document.getElementById('plan').disabled,"
        " [...document.querySelectorAll('.panel .spinner')].map((s) => !s.hidden)];"
    )
    assert busy == [True, [True, True]]
    d.find_element(By.ID, "plan").click()  # a second click while running starts nothing
    wait.until(lambda drv: drv.find_element(By.ID, "status").text.startswith("done"))
    assert d.find_element(By.ID, "plan").is_enabled()
    assert all(not s.is_displayed() for s in d.find_elements(By.CSS_SELECTOR, ".panel .spinner"))


def test_markers_drag_type_and_blocked_clicks(browser, viewer_server) -> None:
    d = browser
    with viewer_server.client() as c:
        grid = c.get(f"/maps/{c.get('/presets/paper-env1').json()['map_id']}").json()["grid"]
    h = len(grid)
    _open(d, viewer_server.base_url)
    canvas = _canvas(d)
    start = tuple(int(d.find_element(By.ID, f"start-{a}").get_attribute("value")) for a in "xy")
    assert _pixel(d, canvas, start, h) == START_FILL
    free = next((x, y) for y in range(h - 3, 0, -1) for x in range(3, 20) if not grid[y][x] and (x, y) != start)
    a = _offset(d, canvas, _cell_px(d, canvas, start, h))
    b = _offset(d, canvas, _cell_px(d, canvas, free, h))
    ActionChains(d).move_to_element_with_offset(canvas, *a).click_and_hold().move_by_offset(
        (b[0] - a[0]) // 2, (b[1] - a[1]) // 2
    ).move_to_element_with_offset(canvas, *b).release().perform()
    assert d.find_element(By.ID, "start-x").get_attribute("value") == str(free[0])
    assert d.find_element(By.ID, "start-y").get_attribute("value") == str(free[1])
    assert _pixel(d, canvas, free, h) == START_FILL and _pixel(d, canvas, start, h) != START_FILL
    # typed coordinates move the goal
    gx, gy = next((x, y) for y in range(2, h) for x in range(2, 10) if not grid[y][x] and (x, y) != free)
    for field, value in (("goal-x", gx), ("goal-y", gy)):
        el = d.find_element(By.ID, field)
        el.clear()
        el.send_keys(str(value), Keys.TAB)
    goal_px = _pixel(d, canvas, (gx, gy), h)
    assert goal_px == GOAL_FILL, goal_px
    # start and goal differ by shape (disc, diamond) and by >= 3:1 contrast
    la, lb = sorted((_luminance(START_FILL), _luminance(goal_px)), reverse=True)
    assert (la + 0.05) / (lb + 0.05) >= 3.0
    # a click on a blocked cell is flagged at once and changes nothing
    wall = next((x, y) for y in range(h) for x in range(len(grid[0])) if grid[y][x])
    _click_cell(d, canvas, wall, h)
    status = d.find_element(By.ID, "status")
    assert status.text == f"cell ({wall[0]}, {wall[1]}) is blocked: the start must be on a free cell", status.text
    assert "error" in status.get_attribute("class")
    assert d.find_element(By.ID, "start-x").get_attribute("value") == str(free[0])
    # a typed blocked goal too
    el = d.find_element(By.ID, "goal-x")
    el.clear()
    el.send_keys(str(wall[0]), Keys.TAB)
    el = d.find_element(By.ID, "goal-y")
    el.clear()
    el.send_keys(str(wall[1]), Keys.TAB)
    assert "is blocked: the goal must be on a free cell" in d.find_element(By.ID, "status").text


def test_any_input_change_clears_every_result_it_no_longer_matches(browser, viewer_server) -> None:
    """Issue 24: results used to stay after their inputs changed (a moved goal kept the old length,
    ratio, status and convergence; a new clearance kept the old path, labelled succeeded)."""
    d = browser
    with viewer_server.client() as c:
        grid = c.get(f"/maps/{c.get('/presets/paper-env1').json()['map_id']}").json()["grid"]
    h = len(grid)
    wait = _open(d, viewer_server.base_url)
    panels = ("#panel-0", "#panel-1")

    def planned() -> None:
        assert _plan_and_wait(d, wait).startswith("done")
        for p in panels:
            assert LENGTH.fullmatch(_text(d, f"{p} .length")) and _text(d, f"{p} .job-status") != "–"
            assert d.find_element(By.CSS_SELECTOR, f"{p} canvas").get_attribute("data-path-points") != "0"
            job_id = _text(d, f"{p} .job-id")
            with viewer_server.client() as c:  # the panel's job id and seed are the job's; the preset is named
                job = c.get(f"/jobs/{job_id}").json()
                assert job["seed"] == int(_text(d, f"{p} .seed")) and job["preset"] == "paper-env1"
            link = d.find_element(By.CSS_SELECTOR, f"{p} a.picture")
            wait.until(lambda _, el=link: el.is_displayed())
            assert link.get_attribute("data-job") == job_id and link.get_attribute("download") == f"job-{job_id}.svg"
            svg = d.execute_async_script("fetch(arguments[0]).then((r) => r.text()).then(arguments[1]);", link.get_attribute("href"))
            assert svg.startswith("<?xml") and f"job {job_id}" in svg and ">paper-env1 · " in svg  # titled by its name

    def cleared(which: tuple[str, ...] = panels) -> None:
        for p in which:
            for field in ("length", "optimum", "ratio", "job-status", "iterations", "planning", "total"):
                assert _text(d, f"{p} .{field}") == "–", (p, field)
            assert d.find_element(By.CSS_SELECTOR, f"{p} canvas").get_attribute("data-path-points") == "0"
            assert not d.find_element(By.CSS_SELECTOR, f"{p} img.convergence").is_displayed()

    planned()
    # a goal changed while the plans run: their answers, when they come, are not shown
    goal = tuple(int(d.find_element(By.ID, f"goal-{a}").get_attribute("value")) for a in "xy")
    other = next((x, y) for y in range(2, h) for x in range(2, 12) if not grid[y][x] and (x, y) != goal)
    d.execute_script(
        "document.getElementById('plan').click(); const gx = document.getElementById('goal-x');"
        "gx.value = arguments[0]; gx.dispatchEvent(new Event('change'));", str(other[0]))  # fmt: skip
    wait.until(lambda drv: drv.find_element(By.ID, "status").text.startswith("done"))
    cleared()
    planned()
    goal = tuple(int(d.find_element(By.ID, f"goal-{a}").get_attribute("value")) for a in "xy")
    free = next((x, y) for y in range(h - 3, 0, -1) for x in range(3, 20) if not grid[y][x] and (x, y) != goal)
    el = d.find_element(By.ID, "goal-x")
    el.clear()
    el.send_keys(str(free[0]), Keys.TAB)
    cleared()  # a typed goal
    planned()
    el = d.find_element(By.ID, "clearance")
    el.clear()
    el.send_keys("0.3", Keys.TAB)
    cleared()  # a new clearance
    planned()
    d.find_element(By.CSS_SELECTOR, "#panel-0 details.params summary").click()
    first = d.find_element(By.CSS_SELECTOR, "#panel-0 .param-list input")
    first.clear()
    first.send_keys("7", Keys.TAB)
    cleared(("#panel-0",))  # its own parameter: that panel only
    assert LENGTH.fullmatch(_text(d, "#panel-1 .length"))
    planned()
    # a goal dragged onto a blocked cell stays at the last free cell, and no old result stays
    goal = tuple(int(d.find_element(By.ID, f"goal-{a}").get_attribute("value")) for a in "xy")
    w = len(grid[0])
    mid, wall = next(((gx, gy), (wx, wy)) for gy in range(2, h - 2) for gx in range(2, w - 2)
                     if not grid[gy][gx] and abs(gx - goal[0]) + abs(gy - goal[1]) > 2
                     for wx, wy in ((gx + 1, gy), (gx - 1, gy), (gx, gy + 1), (gx, gy - 1)) if 0 <= wx < w and 0 <= wy < h and grid[wy][wx])  # fmt: skip
    canvas = _canvas(d)
    a, m, b = (_offset(d, canvas, _cell_px(d, canvas, c, h)) for c in (goal, mid, wall))
    ActionChains(d).move_to_element_with_offset(canvas, *a).click_and_hold().move_to_element_with_offset(
        canvas, *m).move_to_element_with_offset(canvas, *b).release().perform()  # fmt: skip
    cleared()
    landed = (int(d.find_element(By.ID, "goal-x").get_attribute("value")), int(d.find_element(By.ID, "goal-y").get_attribute("value")))
    assert landed == mid  # the last free cell it was dragged over
    assert "is blocked" in d.find_element(By.ID, "status").text


def test_a_panel_shows_its_job_live_and_cancels_it(browser, viewer_server) -> None:
    """Issue 24: a timeout field, a live state per panel (queued / running and the seconds so far),
    and a Cancel button that cancels the panel's job."""
    d = browser
    wait = _open(d, viewer_server.base_url, "paper-env1")
    Select(d.find_element(By.CSS_SELECTOR, "#panel-0 .algorithm")).select_by_value("mga")
    Select(d.find_element(By.CSS_SELECTOR, "#panel-0 .variant")).select_by_value("paper")  # BLOCKER: ~9 s, still running when the test clicks
    d.find_element(By.CSS_SELECTOR, "#panel-0 details.params summary").click()
    for name, value in (("iterations", "1000"), ("max_population", "20000"), ("population", "2000")):  # BLOCKER: seconds
        field = d.find_element(By.CSS_SELECTOR, f"#panel-0 .param-list input[data-param='{name}']")
        field.clear()
        field.send_keys(value, Keys.TAB)
    timeout = d.find_element(By.ID, "timeout")
    timeout.clear()
    timeout.send_keys("30", Keys.TAB)
    d.find_element(By.ID, "plan").click()
    cancel = d.find_element(By.CSS_SELECTOR, "#panel-0 button.cancel")
    wait.until(lambda _: cancel.is_displayed() and _text(d, "#panel-0 .job-status").startswith("running · "))
    job_id = _text(d, "#panel-0 .job-id")
    with viewer_server.client() as c:
        job = c.get(f"/jobs/{job_id}").json()
    assert job["status"] == "running" and job["timeout_s"] == 30
    cancel.click()
    wait.until(lambda drv: drv.find_element(By.ID, "status").text.startswith("done"))
    assert _text(d, "#panel-0 .job-status").startswith("cancelled") and not cancel.is_displayed()
    with viewer_server.client() as c:
        assert c.get(f"/jobs/{job_id}").json()["status"] == "cancelled"


def test_names_tooltips_and_units(browser, viewer_server) -> None:
    d = browser
    _open(d, viewer_server.base_url)
    options = d.find_elements(By.CSS_SELECTOR, "#panel-0 .algorithm option")
    assert [o.text for o in options] == ["MGA*", "MPSO*", "A*", "Theta*", "Exact", "Hybrid-A*"]
    assert all(len(o.get_attribute("title")) > 20 for o in options)
    variants = d.find_elements(By.CSS_SELECTOR, "#panel-0 .variant option")
    assert [v.text for v in variants] == ["enhanced", "paper"] and all(v.get_attribute("title") for v in variants)
    params = d.find_elements(By.CSS_SELECTOR, "#panel-0 details.params label")
    assert params and all(p.get_attribute("title") for p in params)
    assert "default" in params[0].get_attribute("title")
    Select(d.find_element(By.CSS_SELECTOR, "#panel-0 .algorithm")).select_by_value("astar")
    assert not d.find_element(By.CSS_SELECTOR, "#panel-0 .variant-label").is_displayed()  # baselines: no variant
    assert "(none)" not in d.page_source
    legend = [li.text for li in d.find_elements(By.CSS_SELECTOR, "#legend li")]
    assert legend == ["start", "goal", "path", "obstacle", "clearance margin"]
    assert _canvas(d).get_attribute("data-scale-cells")  # the scale bar is drawn


def test_any_number_of_panels_and_the_exact_optimum_for_any_points(browser, viewer_server) -> None:
    d = browser
    wait = _open(d, viewer_server.base_url)
    d.find_element(By.ID, "add-panel").click()
    assert len(d.find_elements(By.CSS_SELECTOR, ".panel")) == 3
    Select(d.find_element(By.CSS_SELECTOR, "#panel-2 .algorithm")).select_by_value("astar")
    for field, value in (("start-x", 3), ("start-y", 4), ("goal-x", 20), ("goal-y", 26)):
        el = d.find_element(By.ID, field)
        el.clear()
        el.send_keys(str(value), Keys.TAB)
    status = d.find_element(By.ID, "status").text
    assert status == "start [3,4], goal [20,26]", status  # both free cells of paper-env1
    assert _plan_and_wait(d, wait) == "done"
    with viewer_server.client() as c:  # a plain HTTP plan for the same points: the optimum the page must show
        preset = c.get("/presets/paper-env1").json()
        body = {"map": {"id": preset["map_id"]}, "start": [3, 4], "goal": [20, 26], "algorithm": "exact"}
        opt = c.post("/plan", json=body, params={"wait": 60}).json()["result"]["length"]
    for i in range(3):
        assert _text(d, f"#panel-{i} .optimum") == f"{opt:.4f} cells"
        length = float(LENGTH.fullmatch(_text(d, f"#panel-{i} .length")).group(1))
        assert length >= opt - 1e-4
        assert math.isclose(float(_text(d, f"#panel-{i} .ratio")[:-2]), length / opt, abs_tol=2e-4)


def test_a_hybrid_panel_plans_a_vehicle_and_draws_its_footprints(browser, viewer_server) -> None:
    d = browser
    wait = _open(d, viewer_server.base_url)
    assert not d.find_element(By.CSS_SELECTOR, "#panel-0 .vehicle").is_displayed()
    Select(d.find_element(By.CSS_SELECTOR, "#panel-0 .algorithm")).select_by_value("hybrid")
    assert d.find_element(By.CSS_SELECTOR, "#panel-0 .vehicle").is_displayed()
    assert not d.find_element(By.CSS_SELECTOR, "#panel-0 .variant-label").is_displayed()
    goal_yaw = d.find_element(By.CSS_SELECTOR, "#panel-0 .goal-yaw")
    goal_yaw.clear()
    goal_yaw.send_keys("90", Keys.TAB)
    assert _plan_and_wait(d, wait) == "done"
    assert _text(d, "#panel-0 .job-status") == "succeeded"
    with viewer_server.client() as c:  # the same request over plain HTTP: the same deterministic path
        preset = c.get("/presets/paper-env1").json()
        body = {"map": {"id": preset["map_id"]}, "start": [1, 1, 0.0], "goal": [22, 30, math.pi / 2], "algorithm": "hybrid",
                "kinematics": {"model": "reeds_shepp", "min_turning_radius": 2}, "robot_radius": 0.4}
        res = c.post("/plan", json=body, params={"wait": 60}).json()["result"]
    canvas = _canvas(d)
    d.execute_script("arguments[0].scrollIntoView({block: 'center'});", canvas)
    d.save_screenshot(str(SCREENSHOTS / "viewer-hybrid.png"))
    assert canvas.get_attribute("data-path-points") == str(len(res["poses"]))
    assert canvas.get_attribute("data-footprints") == "8"
    picks = [int(i) for i in canvas.get_attribute("data-footprint-poses").split(",")]
    assert picks[0] == 0 and picks[-1] == len(res["poses"]) - 1
    length = float(LENGTH.fullmatch(_text(d, "#panel-0 .length")).group(1))
    assert length == pytest.approx(res["length"], abs=1e-4)
    assert res["poses"][-1][2] == pytest.approx(math.pi / 2, abs=1e-6)


def test_upload_ros_yaml_and_image_shows_world_coordinates(browser, viewer_server) -> None:
    if not TB3.is_dir():
        pytest.skip("shared ROS map data not present")
    d = browser
    wait = _open(d, viewer_server.base_url, None)
    d.find_element(By.ID, "upload").send_keys(str(TB3 / "map.pgm"))
    d.find_element(By.ID, "upload-yaml").send_keys(str(TB3 / "map.yaml"))
    d.find_element(By.ID, "upload-button").click()
    wait.until(lambda drv: "cells" in _text(drv, "#map-info"))
    meta = yaml.safe_load((TB3 / "map.yaml").read_text())
    res, (ox, oy, _) = meta["resolution"], meta["origin"]
    assert _text(d, "#map-info") == f"384 × 384 cells, {res} m per cell"
    assert d.find_element(By.ID, "y-up").is_selected()  # a map with a frame is drawn y up
    canvas = _canvas(d)
    cell = (200, 150)
    dx, dy = _offset(d, canvas, _cell_px(d, canvas, cell, 384))
    ActionChains(d).move_to_element_with_offset(canvas, dx, dy).perform()
    text = _text(d, "#cursor")
    m = re.fullmatch(r"cursor: cell \((\d+), (\d+)\)( blocked)? · world \((-?\d+\.\d+) m, (-?\d+\.\d+) m\)", text)
    assert m, text
    cx, cy = int(m.group(1)), int(m.group(2))
    assert abs(cx - cell[0]) <= 1 and abs(cy - cell[1]) <= 1
    # map_server: the lower-left pixel's corner is at the origin; grid row 0 is the bottom row
    assert math.isclose(float(m.group(4)), ox + (cx + 0.5) * res, abs_tol=1e-3)
    assert math.isclose(float(m.group(5)), oy + (cy + 0.5) * res, abs_tol=1e-3)
    # the y-up toggle turns the drawing over: the same screen point is now another row
    d.execute_script("arguments[0].click();", d.find_element(By.ID, "y-up"))  # the pointer stays put
    ActionChains(d).move_to_element_with_offset(canvas, dx + 1, dy).perform()
    flipped = re.search(r"cell \((\d+), (\d+)\)", _text(d, "#cursor"))
    assert abs(int(flipped.group(2)) - (383 - cy)) <= 1
    d.save_screenshot(str(SCREENSHOTS / "viewer-ros.png"))


def test_upload_errors_read_as_sentences(browser, viewer_server, tmp_path) -> None:
    d = browser
    wait = _open(d, viewer_server.base_url, None)
    bad = tmp_path / "not-an-image.png"
    bad.write_bytes(b"this is not a picture")
    d.find_element(By.ID, "upload").send_keys(str(bad))
    d.find_element(By.ID, "upload-button").click()
    wait.until(lambda drv: _text(drv, "#map-info").startswith("upload failed"))
    text = _text(d, "#map-info")
    assert "(invalid_map)" in text and "object at 0x" not in text and "<" not in text and "{" not in text, text


def test_keyboard_only_plan(browser, viewer_server) -> None:
    d = browser
    wait = _open(d, viewer_server.base_url, None)
    d.find_element(By.TAG_NAME, "body").click()

    def tab_to(element_id: str) -> None:
        for _ in range(60):
            ActionChains(d).send_keys(Keys.TAB).perform()
            if d.execute_script("return document.activeElement.id") == element_id:
                return
        raise AssertionError(f"never reached #{element_id} with Tab")

    tab_to("preset")
    for _ in range(8):  # arrow down to paper-env1 (the select commits on each arrow)
        if Select(d.find_element(By.ID, "preset")).first_selected_option.get_attribute("value") == "paper-env1":
            break
        ActionChains(d).send_keys(Keys.ARROW_DOWN).perform()
    wait.until(lambda drv: drv.find_element(By.ID, "start-x").get_attribute("value") != "")
    tab_to("start-x")
    for i, value in enumerate(("2", "2", "21", "29")):  # start x, y, goal x, y: select the field's text, type, Tab
        if i:
            ActionChains(d).send_keys(Keys.TAB).perform()
        ActionChains(d).key_down(Keys.CONTROL).send_keys("a").key_up(Keys.CONTROL).send_keys(value).perform()
    ActionChains(d).send_keys(Keys.TAB).perform()
    tab_to("plan")
    assert d.find_element(By.ID, "status").text == "start [2,2], goal [21,29]"
    ActionChains(d).send_keys(Keys.ENTER).perform()
    wait.until(lambda drv: drv.find_element(By.ID, "status").text.startswith("done"))
    assert d.find_element(By.ID, "status").text == "done"
    assert LENGTH.fullmatch(_text(d, "#panel-0 .length"))


def test_phone_size_stacks_panels_and_plans(viewer_server) -> None:
    with chrome((390, 844), mobile=True) as d:
        wait = _open(d, viewer_server.base_url)
        assert d.execute_script("return window.innerWidth") == 390  # the viewport tag: no 40 % zoom-out
        assert d.execute_script("return document.documentElement.scrollWidth") <= 390  # no sideways scrolling
        assert _plan_and_wait(d, wait) == "done"
        rects = d.execute_script(
            "return [...document.querySelectorAll('.panel')].map((p) => { const r = p.getBoundingClientRect();"
            " return [r.left, r.top, r.width]; });"
        )
        assert len(rects) == 2 and rects[0][0] == rects[1][0] and rects[1][1] > rects[0][1]  # one per row
        assert all(w <= 390 for _, _, w in rects)
        canvas = _canvas(d)
        assert d.execute_script("return arguments[0].getBoundingClientRect().right", canvas) <= 390
        d.save_screenshot(str(SCREENSHOTS / "viewer-phone.png"))


@pytest.mark.parametrize("page", ["/", "/docs", "/redoc"])
def test_no_outside_request_and_a_favicon(browser, viewer_server, page) -> None:
    d = browser
    _requested_urls(d)  # drop what earlier tests asked for
    d.get(viewer_server.base_url + page)
    wait = WebDriverWait(d, 30)
    if page == "/":
        wait.until(lambda drv: drv.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
    elif page == "/docs":
        wait.until(lambda drv: drv.find_elements(By.CSS_SELECTOR, ".opblock"))
    else:
        wait.until(lambda drv: drv.find_elements(By.CSS_SELECTOR, "[role=menuitem], .menu-content"))
    urls = _requested_urls(d)
    outside = [u for u in urls if not u.startswith(viewer_server.base_url) and not u.startswith(("data:", "blob:"))]
    assert urls and not outside, outside
    icon = d.execute_script("const l = document.querySelector('link[rel~=icon]'); return l && l.href;")
    assert icon and icon.startswith(viewer_server.base_url), icon
    with viewer_server.client() as c:
        assert c.get(icon).status_code == 200


def test_docs_execute_post_plan_offline(browser, viewer_server) -> None:
    d = browser
    d.get(viewer_server.base_url + "/docs")
    wait = WebDriverWait(d, 30)
    wait.until(lambda drv: drv.find_elements(By.CSS_SELECTOR, "#operations-plan-post_plan_plan_post, .opblock-post"))
    op = d.find_element(By.CSS_SELECTOR, ".opblock-post .opblock-summary")
    assert "/plan" in op.text
    op.click()
    wait.until(lambda drv: drv.find_elements(By.CSS_SELECTOR, ".opblock-post .try-out__btn"))
    d.find_element(By.CSS_SELECTOR, ".opblock-post .try-out__btn").click()
    wait.until(lambda drv: drv.find_elements(By.CSS_SELECTOR, ".opblock-post .execute"))
    d.find_element(By.CSS_SELECTOR, ".opblock-post .execute").click()
    wait.until(
        lambda drv: drv.find_elements(
            By.CSS_SELECTOR, ".opblock-post .live-responses-table tr.response td.response-col_status"
        )
    )
    code = d.find_element(
        By.CSS_SELECTOR, ".opblock-post .live-responses-table tr.response td.response-col_status"
    ).text.strip()
    d.save_screenshot(str(SCREENSHOTS / "docs.png"))
    assert code == "200", code
