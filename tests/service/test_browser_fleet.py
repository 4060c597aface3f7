"""The viewer's fleet section in headless Chromium: stops clicked on the map, their distance
matrix and a tour through them, each checked against the same request asked over HTTP.

One module server; the browser's network is cut off as in test_browser.py (whose helpers this uses).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from typing import Any

import pytest
from selenium.webdriver.common.by import By
from selenium.webdriver.support.select import Select

from tests.service.test_browser import SCREENSHOTS, _canvas, _click_cell, _open, _pixel, _requested_urls, chrome

ENV1_STOPS = [(3, 3), (12, 25), (20, 3), (2, 28)]  # free cells of paper-env1, none on its preset start or goal
TOUR_RGB = (0x8E, 0x24, 0xAA)


@pytest.fixture(scope="module")
def fleet_server(make_module_server: Any) -> Any:
    return make_module_server().start()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chrome((1400, 1300)) as driver:  # tall: the fleet's result and the map in one screenshot
        yield driver


def _post(server: Any, path: str, body: dict) -> dict:
    """The same request as the page's, over plain HTTP (not through the page)."""
    with server.client() as c:
        r = c.post(path, json=body, params={"wait": 60})
    assert r.status_code == 200, r.text
    return r.json()


def _map_ref(server: Any, preset: str) -> dict:
    with server.client() as c:
        return {"id": c.get(f"/presets/{preset}").json()["map_id"]}


def _add_stops(d: Any, stops: list[tuple[int, int]], height: int) -> Any:
    box = d.find_element(By.ID, "fleet-mode")
    if not box.is_selected():
        box.click()
    canvas = _canvas(d)
    for cell in stops:
        _click_cell(d, canvas, cell, height)
    return canvas


def _run(d: Any, wait: Any, button: str) -> None:
    d.find_element(By.ID, button).click()
    wait.until(lambda drv: not drv.find_element(By.ID, "fleet-spinner").is_displayed())


def _matrix_cells(d: Any) -> list[list[list[str]]]:
    """The table's body as [text, title] per cell, row by row (the row's own header dropped)."""
    return d.execute_script(
        "return [...document.querySelectorAll('#matrix-table tbody tr')].map((tr) =>"
        " [...tr.querySelectorAll('td')].map((td) => [td.textContent, td.title]));"
    )


def _shown(d: Any, element_id: str) -> bool:
    return d.find_element(By.ID, element_id).is_displayed()


def _outside(d: Any, server: Any) -> list[str]:
    """Every URL the page asked for that is not the service's own."""
    return [u for u in _requested_urls(d) if not u.startswith((server.base_url, "data:", "blob:"))]


def _shot(d: Any, name: str) -> None:
    """A screenshot from the fleet's controls down (its result and the maps below)."""
    d.execute_script("document.getElementById('fleet').scrollIntoView();")
    d.save_screenshot(str(SCREENSHOTS / name))


def _summary(d: Any, cls: str) -> str:
    return d.find_element(By.CSS_SELECTOR, f"#tour-summary .{cls}").text


def test_stops_matrix_and_optimised_tour_match_the_api(browser: Any, fleet_server: Any) -> None:
    d = browser
    wait = _open(d, fleet_server.base_url)
    start = [d.find_element(By.ID, f"start-{a}").get_attribute("value") for a in "xy"]
    canvas = _add_stops(d, ENV1_STOPS, 31)
    assert canvas.get_attribute("data-stops") == "4"
    assert d.find_element(By.ID, "fleet-stops").text == "4 stops: 1 (3, 3) · 2 (12, 25) · 3 (20, 3) · 4 (2, 28)"
    assert [d.find_element(By.ID, f"start-{a}").get_attribute("value") for a in "xy"] == start  # clicks made stops only
    points = [list(p) for p in ENV1_STOPS]
    ref = _map_ref(fleet_server, "paper-env1")

    # Matrix: the page's table is the API's matrix, cell by cell
    _run(d, wait, "fleet-matrix")
    assert _shown(d, "matrix-wrap"), d.find_element(By.ID, "fleet-status").text
    api = _post(fleet_server, "/matrix", {"map": ref, "points": points})["result"]
    assert api["units"] == "cells" and api["unreachable"] == []
    assert "in cells" in d.find_element(By.CSS_SELECTOR, "#matrix-table caption").text
    heads = [th.text for th in d.find_elements(By.CSS_SELECTOR, "#matrix-table thead th")]
    assert heads[1:] == ["1", "2", "3", "4"]
    shown = _matrix_cells(d)
    assert [[float(t) for t, _ in row] for row in shown] == [[round(v, 4) for v in row] for row in api["distances"]]
    assert [[t for t, _ in row] for row in shown] == [[f"{v:.4f}" for v in row] for row in api["distances"]]

    # Tour, optimised: the order on the page and on the map is the API's
    d.find_element(By.ID, "tour-optimize").click()
    _run(d, wait, "fleet-tour")
    assert _shown(d, "tour-summary") and not _shown(d, "matrix-wrap")  # the matrix made way for the tour
    body = {
        "map": ref,
        "start": points[0],
        "waypoints": points[1:],
        "order": "optimize",
        "roundtrip": False,
        "allow_partial": False,
    }
    tour = _post(fleet_server, "/tour", body)["result"]
    order = _summary(d, "order")
    assert order == " → ".join(str(k) for k in [1, *[w + 2 for w in tour["order"]]]), order
    assert [int(k) - 2 for k in order.split(" → ")[1:]] == tour["order"]
    assert _summary(d, "length") == f"{tour['length']:.4f} cells"
    assert _summary(d, "method") == tour["method"] == "held_karp"
    assert _summary(d, "optimal") == "yes" and _summary(d, "complete") == "complete: 3 legs"
    assert canvas.get_attribute("data-tour-legs") == str(len(tour["legs"])) == "3"
    visits = [0] * 4
    visits[0] = 1
    for k, w in enumerate(tour["order"]):
        visits[w + 1] = k + 2
    assert canvas.get_attribute("data-visits") == ",".join(map(str, visits))
    # the legs are drawn: the middle of a long segment, away from every marker, is the tour's colour
    keep_off = [*ENV1_STOPS, (1, 1), (22, 30)]
    mids = [((p[0] + q[0]) / 2, (p[1] + q[1]) / 2) for leg in tour["legs"] for p, q in zip(leg["path"], leg["path"][1:], strict=False)
            if math.dist(p, q) >= 3]  # fmt: skip
    mids = [m for m in mids if min(math.dist(m, k) for k in keep_off) >= 1.5]
    assert mids
    for m in mids[:3]:
        rgb = _pixel(d, canvas, m, 31)
        assert all(abs(a - b) <= 40 for a, b in zip(rgb, TOUR_RGB, strict=True)), (m, rgb)
    _shot(d, "viewer-fleet-tour.png")

    # a round trip comes back to stop 1
    d.find_element(By.ID, "tour-roundtrip").click()
    assert not _shown(d, "tour-summary") and canvas.get_attribute("data-tour-legs") == "0"  # options changed: cleared
    _run(d, wait, "fleet-tour")
    back = _post(fleet_server, "/tour", {**body, "roundtrip": True})["result"]
    assert _summary(d, "order") == " → ".join(str(k) for k in [1, *[w + 2 for w in back["order"]], 1])
    assert canvas.get_attribute("data-tour-legs") == "4"
    assert _outside(d, fleet_server) == []


def test_changing_stops_or_map_clears_the_result(browser: Any, fleet_server: Any) -> None:
    d = browser
    wait = _open(d, fleet_server.base_url)
    canvas = _add_stops(d, ENV1_STOPS[:3], 31)
    _run(d, wait, "fleet-tour")
    assert _shown(d, "tour-summary") and canvas.get_attribute("data-tour-legs") == "2"
    _click_cell(d, canvas, ENV1_STOPS[3], 31)  # a fourth stop: the tour of three is gone
    assert not _shown(d, "tour-summary") and canvas.get_attribute("data-tour-legs") == "0"
    assert canvas.get_attribute("data-visits") == "" and canvas.get_attribute("data-stops") == "4"
    _run(d, wait, "fleet-matrix")
    assert len(_matrix_cells(d)) == 4
    _click_cell(d, canvas, ENV1_STOPS[1], 31)  # a click on stop 2 removes it: the 4 x 4 matrix is gone
    assert canvas.get_attribute("data-stops") == "3" and not _shown(d, "matrix-wrap")
    assert d.find_element(By.ID, "fleet-stops").text == "3 stops: 1 (3, 3) · 2 (20, 3) · 3 (2, 28)"
    _run(d, wait, "fleet-matrix")
    assert len(_matrix_cells(d)) == 3
    # an answer that arrives after the stops changed is dropped, not shown
    d.execute_script("document.getElementById('fleet-tour').click(); document.getElementById('fleet-clear').click();")
    wait.until(lambda drv: not drv.find_element(By.ID, "fleet-spinner").is_displayed())
    assert (
        not _shown(d, "tour-summary") and not _shown(d, "matrix-wrap") and canvas.get_attribute("data-tour-legs") == "0"
    )
    assert d.find_element(By.ID, "fleet-stops").text == "no stops" and d.find_element(
        By.ID, "fleet-tour"
    ).get_attribute("disabled")
    # a new map: no stops, no result
    _add_stops(d, ENV1_STOPS[:2], 31)
    _run(d, wait, "fleet-matrix")
    assert _shown(d, "matrix-wrap")
    Select(d.find_element(By.ID, "preset")).select_by_value("paper-env2")
    wait.until(lambda drv: _canvas(drv).get_attribute("data-stops") == "0")
    assert not _shown(d, "matrix-wrap") and d.find_element(By.ID, "fleet-stops").text == "no stops"


def test_unreachable_stops_refused_or_partial(browser: Any, fleet_server: Any) -> None:
    d = browser
    wait = _open(d, fleet_server.base_url, "paper-env1-closed")  # its goal (22, 30) is walled in
    stops = [(3, 3), (8, 6), (22, 30)]
    canvas = _add_stops(d, stops, 31)
    _run(d, wait, "fleet-matrix")
    cells = _matrix_cells(d)
    for i, j in [(0, 2), (1, 2), (2, 0), (2, 1)]:
        text, title = cells[i][j]
        assert (
            text == "—"
            and title.startswith(f"no path from stop {i + 1} to stop {j + 1}")
            and "(not_connected)" in title
        )
    assert cells[0][1][0] != "—"
    _shot(d, "viewer-fleet-matrix.png")
    # a tour whose leg has no path: refused, saying which leg
    _run(d, wait, "fleet-tour")
    err = d.find_element(By.ID, "fleet-error")
    assert err.is_displayed() and "no path from stop 2 to stop 3" in err.text and "(closed_environment)" in err.text, (
        err.text
    )
    assert not _shown(d, "tour-summary") and canvas.get_attribute("data-tour-legs") == "0"
    # allowed partial: the tour up to that leg, the unreached stop marked
    d.find_element(By.ID, "tour-partial").click()
    assert not err.is_displayed()
    _run(d, wait, "fleet-tour")
    partial = _summary(d, "complete")
    assert re.fullmatch(
        r"partial: no path from stop 2 to stop 3: .* \(not_connected\); the tour ends at stop 2", partial
    ), partial
    assert "partial" in d.find_element(By.CSS_SELECTOR, "#tour-summary .complete").get_attribute("class")
    assert canvas.get_attribute("data-tour-legs") == "1" and canvas.get_attribute("data-visits") == "1,2,3"
    assert "error" in d.find_element(By.ID, "fleet-status").get_attribute("class")
    assert _summary(d, "order") == "1 → 2 → 3; not reached: 3"
    _shot(d, "viewer-fleet-partial.png")
