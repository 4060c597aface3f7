"""The viewer's "Many robots" section in headless Chromium: agents clicked on paper-env1, solved by
POST /mapf, played back with the time slider; the costs and every position drawn checked against the API.

One module server; the browser's network is cut off as in test_browser.py (whose helpers this uses).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.support.select import Select

from tests.service.test_browser import SCREENSHOTS, _canvas, _click_cell, _open, _pixel, chrome

H = 31  # paper-env1's height
AGENTS = [((3, 3), (20, 3)), ((20, 6), (3, 6)), ((12, 25), (12, 6))]  # free cells, two apart or more
COLOURS = [(0x1F, 0x77, 0xB4), (0xD6, 0x27, 0x28), (0x2C, 0xA0, 0x2C)]  # agents 1-3 (render.agent_colour)


@pytest.fixture(scope="module")
def mapf_server(make_module_server: Any) -> Any:
    return make_module_server().start()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chrome((1400, 1300)) as driver:
        yield driver


def _add_agents(d: Any, agents: list[tuple[tuple[int, int], tuple[int, int]]]) -> Any:
    box = d.find_element(By.ID, "mapf-mode")
    if not box.is_selected():
        box.click()
    canvas = _canvas(d)
    for start, goal in agents:
        _click_cell(d, canvas, start, H)
        _click_cell(d, canvas, goal, H)
    return canvas


def _solve(d: Any, wait: Any) -> None:
    d.find_element(By.ID, "mapf-solve").click()
    wait.until(lambda drv: not drv.find_element(By.ID, "mapf-spinner").is_displayed())


def _dd(d: Any, cls: str) -> str:
    return d.find_element(By.CSS_SELECTOR, f"#mapf-summary .{cls}").text


def _slide(d: Any, t: int) -> None:
    d.execute_script(
        "const s = document.getElementById('mapf-t'); s.value = String(arguments[0]);"
        " s.dispatchEvent(new Event('input', {bubbles: true}));",
        t,
    )


def test_agents_clicked_solved_and_played_back(browser: Any, mapf_server: Any) -> None:
    d = browser
    wait = _open(d, mapf_server.base_url)
    canvas = _add_agents(d, AGENTS)
    assert canvas.get_attribute("data-mapf-agents") == "3"
    agents = d.execute_script("return window.gridplanMapf.agents();")
    assert agents == [{"start": list(s), "goal": list(g)} for s, g in AGENTS]
    assert d.find_element(By.ID, "mapf-agents").text.startswith("3 agents: 1 (3, 3)→(20, 3)")
    Select(d.find_element(By.ID, "mapf-solver")).select_by_value("cbs")
    _solve(d, wait)
    summary = d.find_element(By.ID, "mapf-summary")
    assert summary.is_displayed(), d.find_element(By.ID, "mapf-status").text
    with mapf_server.client() as c:  # the page's job, asked directly; and the same instance solved again
        job = c.get(f"/jobs/{summary.get_attribute('data-job-id')}").json()
        body = {"map": {"preset": "paper-env1"}, "agents": [{"start": list(s), "goal": list(g)} for s, g in AGENTS], "solver": "cbs"}
        again = c.post("/mapf", json=body, params={"wait": 60}).json()
    res = job["result"]
    assert job["status"] == again["status"] == "succeeded" and job["agents"] == 3
    assert again["result"]["sum_of_costs"] == res["sum_of_costs"]  # cbs: the optimum either way
    assert _dd(d, "soc") == str(res["sum_of_costs"]) and _dd(d, "makespan") == str(res["makespan"])
    assert _dd(d, "bounds") == f"sum of costs ≥ {res['sum_of_costs_lower_bound']}, makespan ≥ {res['makespan_lower_bound']}"
    assert _dd(d, "optimal") == ("yes (sum of costs)" if res["proven_optimal"] else "no") and res["proven_optimal"]
    assert d.find_element(By.ID, "mapf-t").get_attribute("max") == str(res["makespan"])
    paths = res["paths"]
    for t in sorted({0, 1, res["makespan"] // 2, res["makespan"], *(len(p) - 1 for p in paths)}):
        _slide(d, t)
        want = [p[min(t, len(p) - 1)] for p in paths]
        assert d.find_element(By.ID, "mapf-t-value").text == f"t = {t} / {res['makespan']}"
        assert json.loads(canvas.get_attribute("data-mapf-positions")) == want, t
        assert d.execute_script("return window.gridplanMapf.positions(arguments[0]);", t) == want
        for (x, y), rgb in zip(want, COLOURS, strict=True):  # each agent's disc is drawn there, in its colour
            got = _pixel(d, canvas, (x - 0.25, y), H)  # off the centre: its number is white
            assert all(abs(a - b) <= 40 for a, b in zip(got, rgb, strict=True)), (t, x, y, got)
    d.execute_script("document.getElementById('mapf').scrollIntoView();")
    d.save_screenshot(str(SCREENSHOTS / "viewer-mapf.png"))
    # Play runs to the makespan and stops there
    _slide(d, 0)
    d.find_element(By.ID, "mapf-play").click()
    assert d.execute_script("return window.gridplanMapf.playing();")
    wait.until(lambda drv: not drv.execute_script("return window.gridplanMapf.playing();"))
    assert d.find_element(By.ID, "mapf-t-value").text == f"t = {res['makespan']} / {res['makespan']}"
    assert json.loads(canvas.get_attribute("data-mapf-positions")) == [p[-1] for p in paths]
    # a picture of the job, fetched by the page
    wait.until(lambda drv: drv.find_element(By.ID, "mapf-picture").get_attribute("href"))

    # changing the agents clears the result
    _click_cell(d, canvas, AGENTS[2][0], H)  # a click on agent 3's start removes it
    assert canvas.get_attribute("data-mapf-agents") == "2" and not summary.is_displayed()
    assert canvas.get_attribute("data-mapf-positions") == "" and not d.find_element(By.ID, "mapf-player").is_displayed()
    assert d.execute_script("return window.gridplanMapf.job();") is None


def test_random_agents_solve_and_a_refusal_shows_its_message(browser: Any, mapf_server: Any) -> None:
    d = browser
    wait = _open(d, mapf_server.base_url)
    n = d.find_element(By.ID, "mapf-n")
    n.clear()
    n.send_keys("12")
    d.find_element(By.ID, "mapf-random").click()
    canvas = _canvas(d)
    assert canvas.get_attribute("data-mapf-agents") == "12"
    _solve(d, wait)  # lacam
    assert _dd(d, "agents") == "12", d.find_element(By.ID, "mapf-status").text
    makespan = int(_dd(d, "makespan"))
    _slide(d, makespan)
    job = d.execute_script("return window.gridplanMapf.job();")
    assert json.loads(canvas.get_attribute("data-mapf-positions")) == [a["goal"] for a in d.execute_script("return window.gridplanMapf.agents();")]
    assert job["result"]["makespan"] == makespan
    Select(d.find_element(By.ID, "mapf-solver")).select_by_value("cbs")  # another solver: the result is gone
    assert not d.find_element(By.ID, "mapf-summary").is_displayed()

    # a goal walled in: the 422 (goal_unreachable) is shown as its sentence
    _open(d, mapf_server.base_url, "paper-env1-closed")
    _add_agents(d, [((3, 3), (22, 30))])
    _solve(d, wait)
    err = d.find_element(By.ID, "mapf-error")
    assert err.is_displayed() and "(goal_unreachable)" in err.text, err.text
    assert d.find_element(By.ID, "mapf-status").text == "refused" and not d.find_element(By.ID, "mapf-summary").is_displayed()
    # a new map clears the agents
    Select(d.find_element(By.ID, "preset")).select_by_value("paper-env1")
    wait.until(lambda drv: _canvas(drv).get_attribute("data-mapf-agents") == "0")
    assert not err.is_displayed() and d.find_element(By.ID, "mapf-agents").text == "no agents"
