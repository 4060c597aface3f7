"""Pictures of jobs over HTTP: valid SVG with the job's path, PNG, convergence plot."""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET

import httpx
import numpy as np
import pytest
from PIL import Image

from service.pictures.render import convergence_svg, map_png, map_svg, runs
from tests.support import assert_problem


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL."""
    return app_client


NS = {"s": "http://www.w3.org/2000/svg"}
WALL = [[0, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 0]]


def _points(el: ET.Element) -> list[tuple[float, float]]:
    return [tuple(float(v) for v in p.split(",")) for p in el.attrib["points"].split()]  # type: ignore[misc]


def test_runs_by_hand():
    grid = np.array([[1, 1, 0, 1], [0, 0, 0, 0], [0, 1, 1, 1]], dtype=bool)
    assert runs(grid) == [(0, 0, 1), (0, 3, 3), (2, 1, 3)]


def test_map_svg_rects_cover_blocked_cells_and_dilation():
    grid = np.array(WALL, dtype=bool)
    root = ET.fromstring(map_svg(grid, (0, 1), (3, 1), [(0, 1), (1, 0.5), (3, 1)], clearance=0.25))
    obst = root.find(".//s:g[@id='obstacles']", NS)
    rects = [r.attrib for r in obst.findall("s:rect", NS)]
    assert rects == [{"x": "0.5", "y": "0.5", "width": "2", "height": "1"}]  # cells x 1..2 of row 1
    dil = [r.attrib for r in root.find(".//s:g[@id='dilated']", NS).findall("s:rect", NS)]
    assert dil == [{"x": "0.25", "y": "0.25", "width": "2.5", "height": "1.5"}]


def test_large_map_is_one_image():
    grid = np.zeros((300, 300), dtype=bool)
    grid[::2, ::2] = True  # 22 500 runs
    root = ET.fromstring(map_svg(grid, (1, 1), (299, 299), None))
    assert root.find(".//s:image[@id='obstacles']", NS) is not None
    assert root.find(".//s:g[@id='map']//s:rect", NS) is None  # no per-run rectangles


def _luminance(hex_colour: str) -> float:
    """WCAG 2 relative luminance, written out here rather than taken from the renderer."""
    rgb = [int(hex_colour[i : i + 2], 16) / 255 for i in (1, 3, 5)]
    lin = [c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def _contrast(a: str, b: str) -> float:
    la, lb = sorted((_luminance(a), _luminance(b)), reverse=True)
    return (la + 0.05) / (lb + 0.05)


def test_convergence_svg_by_hand():
    root = ET.fromstring(convergence_svg([None, 10.0, 8.0, 8.0, 6.0], algorithm="mga"))
    line = root.find(".//s:polyline[@id='convergence']", NS)
    pts = _points(line)
    # L=70, T=20, W=560, H=260, n=5; range 6..10 padded by 8 % of 4: lo=5.68, hi=10.32
    lo, hi = 5.68, 10.32
    want = [(70 + i / 4 * 560, 20 + (hi - v) / (hi - lo) * 260) for i, v in [(1, 10), (2, 8), (3, 8), (4, 6)]]
    assert all(math.isclose(a, b, abs_tol=1e-3) for p, q in zip(pts, want, strict=True) for a, b in zip(p, q))
    assert math.isclose(float(line.attrib["data-lo"]), lo) and math.isclose(float(line.attrib["data-hi"]), hi)
    assert len(root.findall(".//s:circle[@class='point']", NS)) == 4
    assert root.find(".//s:line[@id='optimum']", NS) is None  # no optimum given, none drawn


def test_convergence_single_point_is_drawn_in_a_padded_range():
    root = ET.fromstring(convergence_svg([None, None, 12.5], algorithm="mpso", iterations=3))
    line = root.find(".//s:polyline[@id='convergence']", NS)
    assert float(line.attrib["data-lo"]) < 12.5 < float(line.attrib["data-hi"])
    dots = root.findall(".//s:circle[@class='point']", NS)
    assert len(dots) == 1 and float(dots[0].attrib["r"]) >= 2  # visible, unlike a one-point polyline


def test_convergence_optimum_is_dashed_and_refinement_labelled():
    root = ET.fromstring(convergence_svg([40.0, 38.0, 36.0], algorithm="mga", iterations=2, optimum=35.0))
    opt = root.find(".//s:line[@id='optimum']", NS)
    assert opt is not None and opt.attrib["stroke-dasharray"]
    line = root.find(".//s:polyline[@id='convergence']", NS)
    lo, hi = float(line.attrib["data-lo"]), float(line.attrib["data-hi"])
    assert lo < 35.0  # the optimum is inside the plotted range
    assert math.isclose(float(opt.attrib["y1"]), 20 + (hi - 35.0) / (hi - lo) * 260, abs_tol=1e-3)
    texts = " ".join(t.text or "" for t in root.iter("{http://www.w3.org/2000/svg}text"))
    assert "refinement" in texts and "exact optimum 35" in texts


def test_non_iterative_planners_get_no_plot():
    for algorithm, label in (("astar", "A*"), ("thetastar", "Theta*"), ("exact", "Exact")):
        root = ET.fromstring(convergence_svg([12.0], algorithm=algorithm))
        assert root.find(".//s:polyline", NS) is None and root.find(".//s:rect", NS) is None  # no empty frame
        assert root.find(".//s:text[@id='empty']", NS).text == f"{label} does not iterate: no convergence plot"


def test_map_svg_has_title_legend_axes_scale_and_distinct_markers():
    grid = np.zeros((20, 30), dtype=bool)
    grid[5:15, 10] = True
    svg = map_svg(grid, (2, 3), (25, 17), [(2, 3), (25, 17)], 0.5, heading="demo · MGA* · length 1", resolution=0.05)
    root = ET.fromstring(svg)
    assert root.find(".//s:text[@id='heading']", NS).text == "demo · MGA* · length 1"
    legend = [t.text for t in root.findall(".//s:g[@id='legend']/s:text", NS)]
    assert legend == ["start", "goal", "path", "obstacle", "clearance margin"]
    assert len(root.findall(".//s:line[@class='tick-x']", NS)) >= 3
    assert len(root.findall(".//s:line[@class='tick-y']", NS)) >= 3
    scale = root.find(".//s:g[@id='scale']", NS)
    cells = int(scale.attrib["data-cells"])
    assert math.isclose(float(scale.attrib["data-metres"]), cells * 0.05)
    assert scale.find("s:text", NS).text == f"scale: {cells} cells = {cells * 0.05:g} m"
    start, goal = root.find(".//s:circle[@id='start']", NS), root.find(".//s:polygon[@id='goal']", NS)
    assert (start.attrib["cx"], start.attrib["cy"]) == ("2", "3")
    corners = _points(goal)
    assert len(corners) == 4  # a diamond, not a disc
    assert math.isclose(sum(x for x, _ in corners) / 4, 25) and math.isclose(sum(y for _, y in corners) / 4, 17)
    assert _contrast(start.attrib["fill"], goal.attrib["fill"]) >= 3.0


def test_png_pixels_show_wall_markers_and_path():
    from service.pictures.render import layout

    grid = np.zeros((20, 30), dtype=bool)
    grid[0:10, 15] = True
    png = map_png(grid, (2, 15), (28, 15), [(2, 15), (28, 15)], heading="pixels", note=None)
    img = Image.open(io.BytesIO(png)).convert("RGB")
    lay = layout(30, 20)
    assert img.size == (lay.width, lay.height)
    px = lambda x, y: img.getpixel(tuple(int(v) for v in lay.px(x, y)))
    assert px(15, 3) == (0x33, 0x33, 0x33)  # a wall cell
    assert px(8, 15) == (0x15, 0x65, 0xC0)  # on the path
    assert px(2, 15) == (0x1B, 0x5E, 0x20)  # start's fill
    assert px(28, 15) == (0xFF, 0xB3, 0x00)  # goal's fill
    title = img.crop((lay.left, 0, lay.left + 200, lay.top - 4)).convert("L")
    assert min(title.get_flattened_data()) < 100  # the title line is drawn


def test_path_is_visible_on_a_1536_pixel_map():
    from service.pictures.render import layout

    n = 1536
    grid = np.zeros((n, n), dtype=bool)
    grid[n // 2, : n // 2] = True
    path = [(10.0, 10.0), (n - 10.0, n - 10.0)]
    lay = layout(n, n)
    assert lay.s == 1 and lay.path_w >= 3  # one pixel a cell, the path still 3 px wide
    img = Image.open(io.BytesIO(map_png(grid, path[0], path[1], path))).convert("RGB")
    blue = 0
    for t in np.linspace(0.1, 0.9, 9):
        x, y = lay.px(10 + t * (n - 20), 10 + t * (n - 20))
        for dx in (-1, 0, 1):  # across the line, the three pixels are all path-coloured
            blue += img.getpixel((int(x) + dx, int(y))) == (0x15, 0x65, 0xC0)
    assert blue >= 25
    root = ET.fromstring(map_svg(grid, path[0], path[1], path))
    line = root.find(".//s:polyline[@id='path']", NS)
    assert float(line.attrib["stroke-width"]) >= 3 and line.attrib["vector-effect"] == "non-scaling-stroke"


def test_job_pictures_over_http(client: httpx.Client) -> None:
    body = {"map": {"grid": WALL}, "start": [0, 1], "goal": [3, 1], "algorithm": "thetastar", "clearance": 0.1}
    job = client.post("/plan", json=body, params={"wait": 30}).json()
    assert job["status"] == "succeeded", job
    r = client.get(f"/jobs/{job['id']}/image.svg")
    assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
    root = ET.fromstring(r.text)
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    pts = _points(root.find(".//s:polyline[@id='path']", NS))
    assert all(
        math.isclose(a, b, abs_tol=1e-5) for p, q in zip(pts, job["result"]["path"], strict=True) for a, b in zip(p, q)
    )
    assert pts[0] == (0.0, 1.0) and pts[-1] == (3.0, 1.0)
    assert root.find(".//s:circle[@id='start']", NS).attrib["cx"] == "0"
    assert root.find(".//s:g[@id='dilated']", NS) is not None
    heading = root.find(".//s:text[@id='heading']", NS).text
    assert "Theta*" in heading and f"length {job['result']['length']:.4f}".rstrip("0").rstrip(".") + " cells" in heading
    assert "clearance 0.1 cells" in heading
    png = client.get(f"/jobs/{job['id']}/image.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    img = Image.open(io.BytesIO(png.content)).convert("RGB")
    from service.pictures.render import layout

    lay = layout(4, 3)
    assert img.getpixel(tuple(int(v) for v in lay.px(1.2, 1.2))) == (0x33, 0x33, 0x33)  # the wall cell (1, 1)
    conv = client.get(f"/jobs/{job['id']}/convergence.svg")
    assert conv.status_code == 200
    croot = ET.fromstring(conv.text)
    assert croot.find(".//s:polyline", NS) is None
    assert "does not iterate" in croot.find(".//s:text[@id='empty']", NS).text


def test_closed_environment_picture_says_so(client: httpx.Client) -> None:
    body = {"map": {"preset": "paper-env1-closed"}, "algorithm": "mga"}
    problem = client.post("/plan", json=body, params={"wait": 30})
    assert_problem(problem, 422, "closed_environment")
    job = {"id": problem.json()["job_id"]}
    root = ET.fromstring(client.get(f"/jobs/{job['id']}/image.svg").text)
    note = root.find(".//s:g[@id='note']/s:text", NS).text
    assert "closed environment" in note
    assert "no path" in root.find(".//s:text[@id='heading']", NS).text
    img = Image.open(io.BytesIO(client.get(f"/jobs/{job['id']}/image.png").content)).convert("RGB")
    red = (np.asarray(img) == (0xB0, 0x00, 0x20)).all(axis=2).sum()
    assert red > 100  # the note's red frame and text


def test_last_plotted_point_is_the_reported_length(client: httpx.Client) -> None:
    for algorithm, variant in (("mga", "enhanced"), ("mga", "paper"), ("mpso", "enhanced")):
        body = {"map": {"preset": "paper-env1"}, "algorithm": algorithm, "variant": variant, "seed": 5, "timeout_s": 30}
        job = client.post("/plan", json=body, params={"wait": 60}).json()
        assert job["status"] == "succeeded", job
        root = ET.fromstring(client.get(f"/jobs/{job['id']}/convergence.svg").text)
        line = root.find(".//s:polyline[@id='convergence']", NS)
        lo, hi = float(line.attrib["data-lo"]), float(line.attrib["data-hi"])
        _, y = _points(line)[-1]
        plotted = hi - (y - 20) / 260 * (hi - lo)  # invert y = T + (hi - v) / (hi - lo) H
        assert math.isclose(plotted, job["result"]["length"], abs_tol=1e-4 * (hi - lo)), (algorithm, variant)
        opt = root.find(".//s:line[@id='optimum']", NS)  # the preset's own start/goal at clearance 0
        assert opt is not None and float(opt.attrib["data-length"]) <= job["result"]["length"] + 1e-9


def test_convergence_over_http_for_mpso(client: httpx.Client) -> None:
    body = {"map": {"preset": "paper-env1"}, "algorithm": "mpso", "seed": 3, "timeout_s": 20}
    job = client.post("/plan", json=body, params={"wait": 60}).json()
    assert job["status"] == "succeeded", job
    hist = [v for v in job["result"]["best_length_history"] if v is not None]
    root = ET.fromstring(client.get(f"/jobs/{job['id']}/convergence.svg").text)
    line = root.find(".//s:polyline[@id='convergence']", NS)
    assert len(_points(line)) == len(hist)
    assert float(line.attrib["data-lo"]) < min(hist) and float(line.attrib["data-hi"]) > max(hist)  # padded
    assert float(line.attrib["data-last"]) == job["result"]["length"] == hist[-1]
    assert len(job["result"]["best_length_history"]) == int(line.attrib["data-iterations"])


def test_pictures_of_unknown_job(client: httpx.Client) -> None:
    for suffix in ("image.svg", "image.png", "convergence.svg"):
        assert_problem(client.get(f"/jobs/00000000-0000-0000-0000-000000000000/{suffix}"), 404, "not_found")


def test_viewer_page_and_assets_are_served_locally(client: httpx.Client) -> None:
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "/static/viewer.js" in page.text and "http://" not in page.text and "https://" not in page.text
    js = client.get("/static/viewer.js")
    assert js.status_code == 200 and "javascript" in js.headers["content-type"]
    assert "https://" not in js.text and "http://" not in js.text  # no CDN
    assert client.get("/static/viewer.css").status_code == 200


def test_a_turned_frame_is_labelled_in_metres_along_the_maps_own_axes():
    """With a yaw, a grid column is not a line of constant world x: ticks count metres from the
    origin's corner along the map's x axis, at (g + 1/2) * resolution for grid unit g."""
    import re

    grid = np.zeros((40, 60), dtype=bool)
    frame = {"resolution": 0.25, "origin": [3.0, -2.0, 0.5]}
    root = ET.fromstring(map_svg(grid, (1, 1), (50, 30), [(1, 1), (50, 30)], flip_y=True, frame=frame))
    assert root.find(".//s:text[@id='x-title']", NS).text == "x along the map (m from its origin)"
    a, _, _, _, e, _ = map(float, re.findall(r"[-\d.e]+", root.find(".//s:g[@id='map']", NS).attrib["transform"]))
    lines = root.findall(".//s:line[@class='tick-x']", NS)
    labels = root.findall(".//s:text[@class='tick-x']", NS)
    assert len(lines) >= 3
    for line, text in zip(lines, labels, strict=True):
        g = (float(line.attrib["x1"]) - e) / a
        assert float(text.text) == pytest.approx((g + 0.5) * 0.25, abs=1e-6)
