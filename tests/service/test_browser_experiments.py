"""The viewer's experiments panel in headless Chromium: run a small experiment from the
page and find its box plots drawn (medians where the API puts them), with no outside request."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.support.ui import WebDriverWait

from tests.service.test_browser import SCREENSHOTS, _requested_urls, chrome  # skips without chromium


@pytest.fixture(scope="module")
def exp_server(make_module_server: Any) -> Any:
    return make_module_server().start()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chrome((1400, 900)) as driver:
        yield driver


def test_experiment_box_plots(browser: Any, exp_server: Any) -> None:
    d = browser
    d.get(exp_server.base_url + "/")
    wait = WebDriverWait(d, 240)
    wait.until(lambda drv: drv.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
    definition = {
        "map": {"preset": "paper-env1"},
        "runs": 3,
        "timeout_s": 60,
        "configurations": [{"algorithm": "astar"}, {"algorithm": "thetastar"}],
    }
    box = d.find_element(By.ID, "exp-definition")
    box.clear()
    d.execute_script("arguments[0].value = arguments[1];", box, json.dumps(definition))
    d.find_element(By.ID, "exp-start").click()
    wait.until(lambda drv: re.search(r": done, 7/7 runs done", drv.find_element(By.ID, "exp-status").text))
    exp_id = d.find_element(By.ID, "exp-id").get_attribute("value")
    plots = d.find_elements(By.CSS_SELECTOR, "#exp-plots svg.boxplot")
    assert len(plots) == 2
    boxes = plots[0].find_elements(By.CSS_SELECTOR, "g.box")
    assert len(boxes) == 2, "one box per configuration"
    api = httpx.get(f"{exp_server.base_url}/experiments/{exp_id}").json()
    for g, conf in zip(boxes, api["configurations"], strict=True):
        assert float(g.get_attribute("data-median")) == pytest.approx(conf["length"]["median"])
        assert g.find_elements(By.CSS_SELECTOR, "rect") and g.find_elements(By.CSS_SELECTOR, "line.median")
    assert plots[0].find_elements(By.CSS_SELECTOR, "line.optimum"), "the exact optimum is drawn dashed"
    rows = d.find_elements(By.CSS_SELECTOR, "#exp-table tr")
    assert len(rows) == 3 and "3/3" in rows[1].text
    # ticks at round values (1, 2 or 5 × a power of ten apart), none below 0; times on a log scale
    lengths = [float(t.get_attribute("data-value")) for t in plots[0].find_elements(By.CSS_SELECTOR, "text.tick[data-value]")]
    assert len(lengths) >= 2 and min(lengths) >= 0
    step = lengths[1] - lengths[0]
    mantissa = step / 10 ** math.floor(math.log10(step))
    assert any(abs(mantissa - m) < 1e-9 for m in (1, 2, 5)), step
    assert all(abs(v / step - round(v / step)) < 1e-6 for v in lengths), lengths
    assert "log scale" in plots[1].find_element(By.CSS_SELECTOR, "text.plot-title").text
    times = plots[1].find_elements(By.CSS_SELECTOR, "text.tick[data-value]")
    assert times and all(float(t.get_attribute("data-value")) > 0 for t in times)
    assert all(re.fullmatch(r"[\d.]+ (µs|ms|s)", t.text) for t in times), [t.text for t in times]
    d.execute_script("document.getElementById('exp-plots').scrollIntoView();")
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    d.save_screenshot(str(SCREENSHOTS / "experiments.png"))
    outside = [u for u in _requested_urls(d) if not u.startswith((exp_server.base_url, "data:", "blob:"))]
    assert outside == []


def test_with_a_key_required_the_experiment_and_its_downloads_send_the_key(make_module_server: Any, browser: Any,
                                                                          tmp_path_factory: pytest.TempPathFactory) -> None:  # fmt: skip
    """Issue 24: with API keys required, the panel used to answer "needs an API key" with a valid key
    in the field, and its CSV / OMPL links gave 401. Every request now carries the key."""
    from tests.conftest import fresh_database_url
    from tests.support import gridplan_cli

    url = fresh_database_url(tmp_path_factory.mktemp("keyed-browser"))
    key = gridplan_cli(url, "keys", "create", "viewer").stdout.strip()
    srv = make_module_server(database_url=url, GRIDPLAN_AUTH="required").start()
    assert httpx.get(f"{srv.base_url}/experiments/nothing").status_code == 401  # no key: refused
    d = browser
    d.get(srv.base_url + "/")
    d.execute_script("localStorage.setItem('gridplan.apiKey', arguments[0]);", key)
    d.get(srv.base_url + "/")
    wait = WebDriverWait(d, 240)
    wait.until(lambda drv: drv.find_element(By.TAG_NAME, "body").get_attribute("data-ready") == "1")
    definition = {"map": {"preset": "paper-env1"}, "runs": 2, "timeout_s": 60, "configurations": [{"algorithm": "astar"}]}
    box = d.find_element(By.ID, "exp-definition")
    d.execute_script("arguments[0].value = arguments[1];", box, json.dumps(definition))
    d.find_element(By.ID, "exp-start").click()
    wait.until(lambda drv: re.search(r": done, 3/3 runs done", drv.find_element(By.ID, "exp-status").text))
    assert d.find_elements(By.CSS_SELECTOR, "#exp-plots svg.boxplot")
    # a download link fetches with the key and saves what came back: record the save instead of doing it
    d.execute_script(
        "window.__saved = []; const click = HTMLAnchorElement.prototype.click;"
        "HTMLAnchorElement.prototype.click = function () { if (this.download) { window.__saved.push([this.download, this.href]); return; }"
        " return click.call(this); };"
    )
    for text, first in (("CSV", "experiment_id"), ("OMPL benchmark log", "")):
        d.find_element(By.LINK_TEXT, text).click()
        wait.until(lambda drv: drv.execute_script("return window.__saved.length") > 0)
        name, blob = d.execute_script("return window.__saved.pop();")
        body = d.execute_async_script("const done = arguments[1]; fetch(arguments[0]).then((r) => r.text()).then(done);", blob)
        assert name.startswith("experiment-") and "401" not in d.find_element(By.ID, "exp-status").text
        assert body and "unauthorized" not in body.lower(), body[:200]
        if first:
            assert body.split(",", 1)[0].strip() == first, body[:200]
