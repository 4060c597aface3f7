"""The viewer page and /docs in headless Chromium (Debian's ``chromium`` + ``chromedriver``, via Selenium).

External network is cut off: every non-loopback request goes to a dead proxy, so the
pages must work with only the service's own assets. Screenshots go to ``var/screenshots/``.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

if not (shutil.which("chromium") and shutil.which("chromedriver")):
    if os.environ.get("GRIDPLAN_REQUIRE_SERVICES") == "1":  # CI installs them: a skip there is a failure
        raise RuntimeError("GRIDPLAN_REQUIRE_SERVICES=1 but Debian's chromium/chromedriver are not installed")
    pytest.skip("needs Debian's chromium and chromedriver (apt-get install chromium chromium-driver)", allow_module_level=True)
webdriver = pytest.importorskip("selenium.webdriver")

from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By
from selenium.webdriver.support.select import Select
from selenium.webdriver.support.ui import WebDriverWait

SCREENSHOTS = Path(__file__).resolve().parents[2] / "var" / "screenshots"


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or ""
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1400,1000",
        "--proxy-server=http://127.0.0.1:9",  # nothing listens there: no external network
        "--proxy-bypass-list=127.0.0.1;localhost",  # ...but the service on loopback goes direct
    ):
        opts.add_argument(arg)
    driver = webdriver.Chrome(options=opts, service=Service(shutil.which("chromedriver") or ""))
    driver.set_page_load_timeout(30)
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    try:
        yield driver
    finally:
        driver.quit()


def _click_cell(driver, canvas, cell: tuple[int, int], size: int) -> None:
    rect = driver.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.width, r.height];", canvas)
    dx = (cell[0] + 0.5) * size + 1 - rect[0] / 2  # +1: the canvas border
    dy = (cell[1] + 0.5) * size + 1 - rect[1] / 2
    ActionChains(driver).move_to_element_with_offset(canvas, round(dx), round(dy)).click().perform()


def test_viewer_plans_paper_env1_by_clicks(browser, server, client) -> None:
    d = browser
    preset = client.get("/presets/paper-env1").json()
    d.get(server.base_url + "/")
    wait = WebDriverWait(d, 30)
    wait.until(lambda drv: drv.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
    Select(d.find_element(By.ID, "preset")).select_by_value("paper-env1")
    canvas = d.find_element(By.CSS_SELECTOR, "#panel-1 canvas")
    wait.until(lambda drv: int(canvas.get_attribute("width")) > 10)
    size = int(canvas.get_attribute("width")) // preset["width"]
    Select(d.find_element(By.CSS_SELECTOR, "#panel-1 .algorithm")).select_by_value("thetastar")
    start, goal = [int(v) for v in preset["start"]], [int(v) for v in preset["goal"]]
    _click_cell(d, canvas, tuple(start), size)
    _click_cell(d, canvas, tuple(goal), size)
    status = d.find_element(By.ID, "status").text
    assert status == f"start [{start[0]},{start[1]}], goal [{goal[0]},{goal[1]}]", status
    d.find_element(By.ID, "plan").click()
    wait.until(lambda drv: drv.find_element(By.ID, "status").text == "done")
    for panel in ("#panel-0", "#panel-1"):
        length = d.find_element(By.CSS_SELECTOR, f"{panel} .length").text
        assert re.fullmatch(r"\d+\.\d{4}", length), (
            panel,
            length,
            d.find_element(By.CSS_SELECTOR, f"{panel} .job-status").text,
        )
        # never shorter than the exact optimum (4-decimal display), and the ratio is shown
        assert float(length) >= preset["exact_length"] - 1e-4
        ratio = float(d.find_element(By.CSS_SELECTOR, f"{panel} .ratio").text)
        assert math.isclose(ratio, float(length) / preset["exact_length"], abs_tol=2e-4)
        assert int(d.find_element(By.CSS_SELECTOR, f"{panel} canvas").get_attribute("data-path-points")) >= 2
    wait.until(
        lambda drv: drv.execute_script(
            "const i = document.querySelector('#panel-0 img.convergence'); return i.complete && i.naturalWidth > 0;"
        )
    )
    d.save_screenshot(str(SCREENSHOTS / "viewer.png"))


def test_docs_execute_post_plan_offline(browser, server) -> None:
    d = browser
    d.get(server.base_url + "/docs")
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
