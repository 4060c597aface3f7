"""Pictures of jobs over HTTP: valid SVG with the job's path, PNG, convergence plot."""

from __future__ import annotations

import io
import math
import xml.etree.ElementTree as ET

import httpx
import numpy as np
from PIL import Image

from service.render import convergence_svg, map_svg, runs
from tests.service.service_helpers import assert_problem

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
    assert len(root.findall(".//s:rect", NS)) == 1  # only the background


def test_convergence_svg_by_hand():
    root = ET.fromstring(convergence_svg([None, 10.0, 8.0, 8.0, 6.0]))
    pts = _points(root.find(".//s:polyline[@id='convergence']", NS))
    # L=70, T=20, W=560, H=280, n=5, lo=6, hi=10: iteration 1 -> x = 70 + 140, y = 20
    assert pts == [(210.0, 20.0), (350.0, 160.0), (490.0, 160.0), (630.0, 300.0)]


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
    png = client.get(f"/jobs/{job['id']}/image.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    img = Image.open(io.BytesIO(png.content)).convert("RGB")
    s = img.width // 4
    assert img.getpixel((int(1.5 * s), int(1.5 * s))) == (0x33, 0x33, 0x33)  # the wall cell (1, 1)
    conv = client.get(f"/jobs/{job['id']}/convergence.svg")
    assert conv.status_code == 200
    ET.fromstring(conv.text)


def test_convergence_over_http_for_mpso(client: httpx.Client) -> None:
    body = {"map": {"preset": "paper-env1"}, "algorithm": "mpso", "seed": 3, "timeout_s": 20}
    job = client.post("/plan", json=body, params={"wait": 60}).json()
    assert job["status"] == "succeeded", job
    hist = [v for v in job["result"]["best_length_history"] if v is not None]
    root = ET.fromstring(client.get(f"/jobs/{job['id']}/convergence.svg").text)
    line = root.find(".//s:polyline[@id='convergence']", NS)
    assert len(_points(line)) == len(hist)
    assert float(line.attrib["data-lo"]) == min(hist) and float(line.attrib["data-hi"]) == max(hist)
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
