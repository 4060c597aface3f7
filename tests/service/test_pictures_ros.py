"""Pictures of jobs on a real ROS map, over a real server (``gridplan serve``), the SVG parsed.

What is held against independent numbers: the title names the map (never its hash); the axes
count metres where the map's YAML puts them (a tick's pixel, taken back through ``g#map``'s
transform to grid units and through resolution and origin to the world, is the tick's
label); unknown cells are their own layer whose rectangles cover exactly the image's unknown
pixels (read with Pillow by ``rosmaps``); a crop's window, read off the drawn background,
holds the path's bounding box with the documented margin; ``width`` sizes SVG and PNG;
labels of the convergence plot and of a narrow picture's legend do not overlap (their boxes
estimated from text, anchor and font size); bad options are 422, never 500.
"""

from __future__ import annotations

import io
import itertools
import math
import re
import xml.etree.ElementTree as ET
from typing import Any

import httpx
import numpy as np
import pytest
from PIL import Image

from service.client import Client
from service.pictures.render import convergence_svg
from tests.service import rosmaps
from tests.support import assert_problem

pytestmark = pytest.mark.skipif(rosmaps.ros_data_dir() is None, reason="shared ROS maps not present")

NS = {"s": "http://www.w3.org/2000/svg"}
SVG_NS = "{http://www.w3.org/2000/svg}"
HASH = re.compile(r"[0-9a-f]{64}")
ROBOT = 0.1


@pytest.fixture(scope="module")
def server(make_module_server: Any) -> Any:
    return make_module_server().start()


@pytest.fixture(scope="module")
def http(server: Any) -> Any:
    with httpx.Client(base_url=server.base_url, timeout=120) as c:
        yield c


@pytest.fixture(scope="module")
def turtlebot(server: Any) -> dict[str, Any]:
    """A Theta* plan in metres on turtlebot3_world (94 % unknown cells around the arena)."""
    m = rosmaps.load("turtlebot3_world")
    with Client(server.base_url, timeout=120) as gp:
        info = gp.upload_ros_map(m.yaml_path)
        start, goal = m.endpoints(ROBOT)
        body = {"map": {"id": info.id}, "units": "metres", "start": list(start), "goal": list(goal),
                "clearance": ROBOT, "algorithm": "thetastar"}  # fmt: skip
        job = gp.plan(body)
    assert job.status == "succeeded", job.error
    return {"map": m, "map_id": info.id, "job": job.model_dump(mode="json")}


def _svg(http: httpx.Client, job_id: str, picture: str = "image.svg", **params: Any) -> ET.Element:
    r = http.get(f"/jobs/{job_id}/{picture}", params=params)
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml"), r.text[:300]
    return ET.fromstring(r.content)


def _transform(root: ET.Element) -> tuple[float, float, float, float]:
    """``g#map``'s ``matrix(a 0 0 d e f)``: pixel = (a x + e, d y + f) for grid point (x, y)."""
    m = re.fullmatch(r"matrix\(([-\d.e]+) 0 0 ([-\d.e]+) ([-\d.e]+) ([-\d.e]+)\)", root.find(".//s:g[@id='map']", NS).get("transform"))
    assert m, "g#map's transform is a scale and a shift"
    a, d, e, f = map(float, m.groups())
    return a, d, e, f


def _drawn_window(root: ET.Element) -> tuple[float, float, float, float]:
    """The cells the background rectangle covers, as grid-unit edges ``(x_lo, y_lo, x_hi, y_hi)``."""
    a, d, e, f = _transform(root)
    bg = root.find("s:rect[@id='background']", NS)
    x, y, w, h = (float(bg.get(k)) for k in ("x", "y", "width", "height"))
    xs = sorted(((x - e) / a, (x + w - e) / a))
    ys = sorted(((y - f) / d, (y + h - f) / d))
    return xs[0], ys[0], xs[1], ys[1]


def _cells(root: ET.Element, group: str) -> np.ndarray:
    """The cells covered by ``g#<group>``'s rectangles (grid units, whole map) as (x, y) pairs."""
    out = []
    for r in root.findall(f".//s:g[@id='{group}']/s:rect", NS):
        x0, y0 = float(r.get("x")) + 0.5, float(r.get("y")) + 0.5
        assert float(r.get("height")) == 1 and x0 == int(x0) and y0 == int(y0)
        out.extend((int(x0) + k, int(y0)) for k in range(int(float(r.get("width")))))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def _world_ticks(root: ET.Element, m: rosmaps.RosMap, axis: str) -> list[tuple[float, float]]:
    """Each tick's label and the world coordinate at its pixel (grid unit g is at world origin + (g + ½) res)."""
    a, d, e, f = _transform(root)
    out = []
    for line, text in zip(root.findall(f".//s:line[@class='tick-{axis}']", NS),
                          root.findall(f".//s:text[@class='tick-{axis}']", NS), strict=True):  # fmt: skip
        if axis == "x":
            g = (float(line.get("x1")) - e) / a
            world = m.origin[0] + (g + 0.5) * m.resolution
        else:
            g = (float(line.get("y1")) - f) / d
            world = m.origin[1] + (g + 0.5) * m.resolution
        out.append((float(text.text), world))
    return out


def _is_round_step(values: list[float]) -> bool:
    """Equally spaced by 1, 2 or 5 times a power of ten."""
    steps = np.diff(values)
    step = float(steps[0])
    mantissa = step / 10 ** math.floor(math.log10(step))
    return np.allclose(steps, step, atol=1e-9) and any(math.isclose(mantissa, k) for k in (1, 2, 5))


def test_the_title_names_the_map_and_never_its_hash(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    job = turtlebot["job"]
    root = _svg(http, job["id"])
    heading = "".join(root.find(".//s:text[@id='heading']", NS).itertext())
    title = root.find("s:title", NS).text
    h, w = turtlebot["map"].shape
    assert heading.startswith(f"ROS map {w}x{h} · {turtlebot['map_id'][:8]} · Theta*"), heading
    assert f"job {job['id']}" in title and title.startswith(f"ROS map {w}x{h}")
    for text in (heading, title, "".join(t.text or "" for t in root.iter(f"{SVG_NS}title"))):
        assert not HASH.search(text), text


def test_a_preset_sent_by_its_map_id_is_titled_by_its_name(http: httpx.Client) -> None:
    preset = next(p for p in http.get("/presets").json() if p["name"] == "paper-env1")
    body = {"map": {"id": preset["map_id"]}, "start": preset["start"], "goal": preset["goal"], "algorithm": "mga",
            "params": {"iterations": 5}, "seed": 2, "timeout_s": 30}  # fmt: skip
    job = http.post("/plan", json=body, params={"wait": 60}).json()
    assert job["status"] == "succeeded", job
    root = _svg(http, job["id"])
    assert root.find(".//s:text[@id='heading']", NS).text.startswith("paper-env1 · MGA*")
    conv = _svg(http, job["id"], "convergence.svg")
    assert conv.find("s:title", NS).text.startswith("paper-env1 · MGA*")
    optimum = conv.find(".//s:line[@id='optimum']", NS)  # the preset's optimum, as when sent by name
    assert optimum is not None and float(optimum.get("data-length")) == pytest.approx(preset["exact_length"])
    _assert_no_overlap(conv)


def test_axes_count_metres_where_the_yaml_puts_them(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    m = turtlebot["map"]
    root = _svg(http, turtlebot["job"]["id"])
    assert root.get("data-axes") == "metres"
    assert root.find(".//s:text[@id='x-title']", NS).text == "x (m)"
    assert root.find(".//s:text[@id='y-title']", NS).text == "y (m)"
    for axis in ("x", "y"):
        ticks = _world_ticks(root, m, axis)
        assert len(ticks) >= 3, axis
        for label, world in ticks:
            assert label == pytest.approx(world, abs=1e-4), (axis, label, world)
        assert _is_round_step(sorted(label for label, _ in ticks)), ticks
    # cells on request: each label is the index of the cell whose centre the tick marks
    cells = _svg(http, turtlebot["job"]["id"], axes="cells")
    a, _, e, _ = _transform(cells)
    labels = cells.findall(".//s:text[@class='tick-x']", NS)
    lines = cells.findall(".//s:line[@class='tick-x']", NS)
    assert len(labels) >= 3 and cells.find(".//s:text[@id='x-title']", NS).text == "x (cells)"
    for line, text in zip(lines, labels, strict=True):
        assert (float(line.get("x1")) - e) / a == pytest.approx(int(text.text))


def test_unknown_cells_are_their_own_layer_and_legend_entry(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    m = turtlebot["map"]
    h, w = m.shape
    root = _svg(http, turtlebot["job"]["id"], crop="none")
    assert root.get("data-crop") == f"0,0,{w - 1},{h - 1}"
    unknown = np.zeros((h, w), dtype=bool)  # grid rows: row 0 is the image's bottom row
    xy = _cells(root, "unknown")
    unknown[xy[:, 1], xy[:, 0]] = True
    assert len(xy) == int(m.unknown.sum()) and np.array_equal(unknown, m.unknown[::-1])
    obstacles = np.zeros((h, w), dtype=bool)
    xy = _cells(root, "obstacles")
    obstacles[xy[:, 1], xy[:, 0]] = True
    assert np.array_equal(obstacles, m.occupied[::-1])  # the known obstacles only, not the unknown cells
    fills = {
        "free": root.find("s:rect[@id='background']", NS).get("fill"),
        "obstacle": root.find(".//s:g[@id='obstacles']", NS).get("fill"),
        "unknown": root.find(".//s:g[@id='unknown']", NS).get("fill"),
        "margin": root.find(".//s:g[@id='dilated']", NS).get("fill"),
    }
    assert len(set(fills.values())) == 4, fills
    legend = root.find(".//s:g[@id='legend']", NS)
    items = {t.get("data-key"): t.text for t in legend.findall("s:text", NS)}
    assert items["unknown"] == "unknown (planned as blocked)"  # uploaded with unknown_blocked (the default)
    swatch = legend.findall("s:rect", NS)  # in legend order: obstacle, unknown, clearance margin
    assert [r.get("fill") for r in swatch] == [fills["obstacle"], fills["unknown"], fills["margin"]]


def test_auto_crop_leaves_out_the_unknown_padding(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    m = turtlebot["map"]
    h, w = m.shape
    x_lo, y_lo, x_hi, y_hi = _drawn_window(_svg(http, turtlebot["job"]["id"]))  # crop=auto by default
    rows, cols = np.nonzero(~m.unknown)
    known = (cols.min() - 0.5, h - 1 - rows.max() - 0.5, cols.max() + 0.5, h - 1 - rows.min() + 0.5)
    path = np.asarray(turtlebot["job"]["result"]["path"])
    assert x_lo <= min(known[0], path[:, 0].min()) and x_hi >= max(known[2], path[:, 0].max())
    assert y_lo <= min(known[1], path[:, 1].min()) and y_hi >= max(known[3], path[:, 1].max())
    assert (x_hi - x_lo) * (y_hi - y_lo) < 0.25 * w * h  # the padding is gone


def test_crop_to_the_path_and_to_given_cells(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    job = turtlebot["job"]
    h, w = turtlebot["map"].shape
    path = np.asarray(job["result"]["path"])
    cells = np.floor(path + 0.5)
    (bx0, by0), (bx1, by1) = cells.min(axis=0), cells.max(axis=0)
    margin = max(5, math.ceil(0.1 * max(bx1 - bx0 + 1, by1 - by0 + 1)))  # the documented margin
    want = (max(0, bx0 - margin) - 0.5, max(0, by0 - margin) - 0.5, min(w - 1, bx1 + margin) + 0.5, min(h - 1, by1 + margin) + 0.5)
    root = _svg(http, job["id"], crop="path")
    assert _drawn_window(root) == pytest.approx(want, abs=1e-3)
    assert root.get("viewBox") == f"0 0 {root.get('width')} {root.get('height')}"
    line = root.find(".//s:polyline[@id='path']", NS)  # still the job's own path, in grid units
    drawn = [tuple(map(float, p.split(","))) for p in line.get("points").split()]
    np.testing.assert_allclose(drawn, path, atol=1e-4)
    given = _svg(http, job["id"], crop="150,160,250,230")
    assert _drawn_window(given) == pytest.approx((149.5, 159.5, 250.5, 230.5), abs=1e-3)
    assert given.get("data-crop") == "150,160,250,230"
    gx, gy = (int(v) for v in cells[-1])  # around the goal only: the start is outside, and not drawn over the axes
    assert max(abs(cells[0] - cells[-1])) > 10
    near = _svg(http, job["id"], crop=f"{gx - 3},{gy - 3},{gx + 3},{gy + 3}")
    assert near.find(".//s:circle[@id='start']", NS) is None and near.find(".//s:polygon[@id='goal']", NS) is not None


def test_width_sizes_the_svg_and_the_png(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    job_id = turtlebot["job"]["id"]
    for width in (300, 700, 1600):
        root = _svg(http, job_id, width=width)
        assert root.get("width") == str(width) and root.get("viewBox").startswith(f"0 0 {width} ")
        x_lo, y_lo, x_hi, y_hi = _drawn_window(root)
        bg = root.find("s:rect[@id='background']", NS)
        assert float(bg.get("width")) / float(bg.get("height")) == pytest.approx((x_hi - x_lo) / (y_hi - y_lo))
        assert float(bg.get("x")) + float(bg.get("width")) <= width  # the map fits the asked width
        _assert_no_overlap(root, "legend")
        png = http.get(f"/jobs/{job_id}/image.png", params={"width": width, "crop": "path"})
        assert png.status_code == 200 and Image.open(io.BytesIO(png.content)).size[0] == width


def test_bad_view_options_are_422_and_in_the_openapi(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    job_id = turtlebot["job"]["id"]
    bad = [{"width": 10}, {"width": 100_000}, {"width": "wide"}, {"crop": "1,2,3"}, {"crop": "5,5,1,1"},
           {"crop": "0,0,384,10"}, {"crop": "everything"}, {"axes": "feet"}]  # fmt: skip
    for params in bad:
        for picture in ("image.svg", "image.png"):
            assert_problem(http.get(f"/jobs/{job_id}/{picture}", params=params), 422, "invalid_parameter")
    frameless = http.post("/plan", json={"map": {"grid": [[0, 0, 0], [0, 1, 0], [0, 0, 0]]}, "start": [0, 0],
                                         "goal": [2, 2], "algorithm": "astar"}, params={"wait": 30}).json()  # fmt: skip
    assert frameless["status"] == "succeeded", frameless
    assert_problem(http.get(f"/jobs/{frameless['id']}/image.svg", params={"axes": "metres"}), 422, "invalid_parameter")
    assert _svg(http, frameless["id"]).get("data-axes") == "cells"
    spec = http.get("/openapi.json").json()
    for path in ("/jobs/{job_id}/image.svg", "/jobs/{job_id}/image.png"):
        params = {p["name"]: p for p in spec["paths"][path]["get"]["parameters"] if p["in"] == "query"}
        assert {"axes", "crop", "width"} <= set(params), path
        assert all(len(params[k].get("description", "")) > 40 for k in ("axes", "crop", "width"))
        assert "crop" in spec["paths"][path]["get"]["description"]


# -- labels that do not overlap ---------------------------------------------------------------


def _boxes(root: ET.Element, within: str | None = None) -> list[tuple[str, tuple[float, float, float, float]]]:
    """Every unrotated text's estimated box: 0.6 em a character (wider than sans-serif's
    average), from 0.8 em above the baseline to 0.2 em below, placed by its anchor."""
    base = float(root.get("font-size", 16))
    scope = root if within is None else root.find(f".//s:g[@id='{within}']", NS)
    out = []
    for t in scope.iter(f"{SVG_NS}text"):
        if t.get("transform") or t.find(f"{SVG_NS}tspan") is not None or not (t.text or "").strip():
            continue
        size = float(t.get("font-size", base))
        x, y, w = float(t.get("x")), float(t.get("y")), 0.6 * size * len(t.text)
        left = {"start": x, "middle": x - w / 2, "end": x - w}[t.get("text-anchor", "start")]
        out.append((t.text, (left, y - 0.8 * size, left + w, y + 0.2 * size)))
    return out


def _assert_no_overlap(root: ET.Element, within: str | None = None) -> None:
    boxes = _boxes(root, within)
    assert len(boxes) >= 3
    for (ta, a), (tb, b) in itertools.combinations(boxes, 2):
        apart = a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]
        assert apart, f"{ta!r} {a} overlaps {tb!r} {b}"
    width = float(root.get("width"))
    assert all(0 <= box[0] and box[2] <= width for _, box in boxes), "every label inside the picture"


HISTORIES = [
    ([40.0, 38.0, 36.0], 2, 35.99),  # refined, ending on the optimum: three labels near one point before
    ([None] * 7 + [40.0, 38.0, 36.5, 36.2, 36.2, 36.1], 12, 36.09),
    ([None] * 300 + [12345.678] * 500 + [12000.5] * 200, 999, 11999.0),
    ([None, 7.0], 2, None),
    ([5.0, 5.0], 1, 5.0),
    ([float(200 - k // 10) for k in range(102)], 101, None),  # iteration 101's tick 5 px left of "refined"
]


@pytest.mark.parametrize(("history", "iterations", "optimum"), HISTORIES)
def test_convergence_labels_do_not_overlap_and_infeasible_iterations_are_shown(
    history: list[float | None], iterations: int, optimum: float | None
) -> None:
    root = ET.fromstring(convergence_svg(history, algorithm="mga", iterations=iterations, optimum=optimum))
    _assert_no_overlap(root)
    skipped = next(i for i, v in enumerate(history) if v is not None)
    band = root.find(".//s:rect[@id='infeasible']", NS)
    line = root.find(".//s:polyline[@id='convergence']", NS)
    first_x = float(line.get("points").split()[0].split(",")[0])
    notes = [t.text for t in root.findall(".//s:g[@id='plot-legend']/s:text", NS)]
    if skipped == 0:
        assert band is None and not any("no feasible" in n for n in notes)
        return
    n = len(history)
    last_infeasible_x = 70 + (skipped - 1) / (n - 1) * 560  # L + i / (n - 1) W for entry skipped - 1
    right = float(band.get("x")) + float(band.get("width"))
    assert float(band.get("x")) == 70 and last_infeasible_x < right < first_x
    assert int(band.get("data-iterations")) == skipped
    which = "iteration 1" if skipped == 1 else f"iterations 1–{skipped}"
    assert f"no feasible path yet ({which})" in notes


def test_convergence_over_http_is_labelled_apart(http: httpx.Client, turtlebot: dict[str, Any]) -> None:
    m = turtlebot["map"]
    start, goal = m.endpoints(ROBOT, seed=3)
    body = {"map": {"id": turtlebot["map_id"]}, "units": "metres", "start": list(start), "goal": list(goal),
            "clearance": ROBOT, "algorithm": "mpso", "params": {"iterations": 40}, "seed": 4, "timeout_s": 30}  # fmt: skip
    job = http.post("/plan", json=body, params={"wait": 60}).json()
    assert job["status"] == "succeeded", job
    root = _svg(http, job["id"], "convergence.svg")
    _assert_no_overlap(root)
    history = job["result"]["best_length_history"]
    skipped = next(i for i, v in enumerate(history) if v is not None)
    band = root.find(".//s:rect[@id='infeasible']", NS)
    assert (band is None) if skipped == 0 else int(band.get("data-iterations")) == skipped
    assert float(root.find(".//s:text[@id='last']", NS).text.split(": ")[1]) == pytest.approx(job["result"]["length"], abs=1e-4)
