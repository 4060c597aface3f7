"""Robot map formats over HTTP against the live server: POST /maps, /maps/upload, POST /plan."""

from __future__ import annotations

import io
import math
from pathlib import Path

import httpx
import numpy as np
import pytest
from PIL import Image

from planners.formats.movingai import load_scen
from tests.support import assert_problem


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL."""
    return app_client


# A 4 x 3 world with a wall, OccupancyGrid order (data row 0 = y 0 at the origin):
#   y=2: . . . .
#   y=1: . # # .
#   y=0: . . . #
OCC_DATA = [0, 0, 0, 100, 0, 100, 100, 0, 0, 0, 0, 0]
EXPECTED_GRID = [[0, 0, 0, 1], [0, 1, 1, 0], [0, 0, 0, 0]]  # grid[y][x], y up
DRAWN = EXPECTED_GRID[::-1]  # the same map as an image shows it, top row first
ORIGIN = [-1.0, 2.0, 0.0]
RES = 0.25


def _occ(data=OCC_DATA, width=4, height=3):
    return {
        "header": {"frame_id": "map"},
        "info": {
            "width": width,
            "height": height,
            "resolution": RES,
            "origin": {"position": {"x": ORIGIN[0], "y": ORIGIN[1], "z": 0.0}, "orientation": {"w": 1.0}},
        },
        "data": data,
    }


def _png(rows) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.asarray(rows, dtype=np.uint8), mode="L").save(buf, format="PNG")
    return buf.getvalue()


YAML = f"image: wall.png\nresolution: {RES}\norigin: {ORIGIN}\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def test_occupancy_grid_and_yaml_image_store_the_same_map(client: httpx.Client) -> None:
    r = client.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": _occ()})
    assert r.status_code in (200, 201), r.text
    info = r.json()
    assert (info["width"], info["height"], info["blocked_cells"]) == (4, 3, 3)
    assert info["resolution"] == RES and info["origin"] == ORIGIN
    assert client.get(f"/maps/{info['id']}").json()["grid"] == EXPECTED_GRID
    # the same map as map_server YAML + PNG (black occupied): flipped into the same grid, same id
    png = _png([[0 if v else 255 for v in row] for row in DRAWN])
    r2 = client.post("/maps/upload", files={"yaml": ("wall.yaml", YAML), "image": ("wall.png", png, "image/png")})
    assert r2.status_code in (200, 201), r2.text
    assert r2.json()["id"] == info["id"]
    assert r2.json()["origin"] == ORIGIN


def test_plain_image_and_movingai(client: httpx.Client) -> None:
    r = client.post("/maps/upload", files={"image": ("m.png", _png([[0, 255, 255], [255, 255, 40]]), "image/png")})
    assert r.status_code in (200, 201), r.text
    assert r.json()["resolution"] is None
    assert client.get(f"/maps/{r.json()['id']}").json()["grid"] == [[1, 0, 0], [0, 0, 1]]
    text = "type octile\nheight 2\nwidth 3\nmap\n@..\n..T\n"
    r2 = client.post("/maps", json={"format": "movingai", "text": text})
    assert r2.status_code in (200, 201), r2.text
    assert r2.json()["id"] == r.json()["id"]  # same grid, same content hash


def test_plan_on_occupancy_grid_gives_world_path(client: httpx.Client) -> None:
    body = {
        "map": {"format": "ros_occupancy_grid", "occupancy_grid": _occ()},
        "start": [0, 0],
        "goal": [3, 2],
        "algorithm": "astar",
    }
    r = client.post("/plan", json=body, params={"wait": 30})
    assert r.status_code == 200, r.text
    job = r.json()
    assert job["status"] == "succeeded"
    assert job["frame"]["resolution"] == RES and job["frame"]["origin"] == ORIGIN
    path, world = job["result"]["path"], job["result"]["world_path"]
    assert len(world) == len(path)
    # hand-computed: grid (0, 0) is the centre of the corner cell at the origin
    assert world[0] == [ORIGIN[0] + 0.5 * RES, ORIGIN[1] + 0.5 * RES]
    assert world[-1] == [ORIGIN[0] + 3.5 * RES, ORIGIN[1] + 2.5 * RES]
    # every world vertex lands in a free cell of the original message's data
    for wx, wy in world:
        ix, iy = math.floor((wx - ORIGIN[0]) / RES), math.floor((wy - ORIGIN[1]) / RES)
        assert OCC_DATA[iy * 4 + ix] == 0, (wx, wy)
    # a plain inline grid has no frame
    r2 = client.post(
        "/plan", json={"map": {"grid": EXPECTED_GRID}, "start": [0, 0], "goal": [3, 2], "algorithm": "astar"}
    )
    assert r2.status_code == 200 and r2.json()["frame"] is None and r2.json()["result"]["world_path"] is None


def test_plan_with_unknown_cells_blocked_or_not(client: httpx.Client) -> None:
    data = [0, -1, 0]  # 3 x 1: the middle cell unknown
    occ = _occ(data, width=3, height=1)
    body = {
        "map": {"format": "ros_occupancy_grid", "occupancy_grid": occ},
        "start": [0, 0],
        "goal": [2, 0],
        "algorithm": "astar",
    }
    assert_problem(client.post("/plan", json=body), 422, "closed_environment")
    body["map"]["unknown_blocked"] = False
    r = client.post("/plan", json=body)
    assert r.status_code == 200, r.text
    assert r.json()["result"]["length"] == 2.0


def test_bad_format_inputs(client: httpx.Client) -> None:
    total = client.get("/jobs", params={"limit": 1}).json()["total"]
    bad_maps = [
        {"format": "ros_occupancy_grid", "occupancy_grid": _occ(OCC_DATA[:-1])},
        {"format": "ros_occupancy_grid", "occupancy_grid": _occ([200] * 12)},
        {"format": "ros_occupancy_grid"},
        {"format": "movingai"},
        {"format": "movingai", "text": "type octile\nheight 2\nwidth 3\nmap\n...\n"},
        {"format": "geotiff", "text": "x"},
    ]
    for m in bad_maps:
        assert_problem(client.post("/maps", json=m), 422, "invalid_map")
        assert_problem(client.post("/plan", json={"map": m, "start": [0, 0], "goal": [1, 0]}), 422, "invalid_map")
    png = _png([[255, 0]])
    uploads = [
        {"yaml": ("m.yaml", "resolution: [oops\n"), "image": ("m.png", png)},
        {"yaml": ("m.yaml", "image: m.png\nresolution: 0.1\n"), "image": ("m.png", png)},  # no origin
        {"yaml": ("m.yaml", YAML.replace("negate: 0", "negate: 5")), "image": ("m.png", png)},
        {"yaml": ("m.yaml", YAML + "mode: fancy\n"), "image": ("m.png", png)},
        {"yaml": ("m.yaml", YAML), "image": ("m.png", b"not an image")},
        {"image": ("m.png", png[:30])},
    ]
    for files in uploads:
        assert_problem(client.post("/maps/upload", files=files), 422, "invalid_map")
    r = client.post("/maps/upload", files={"yaml": ("m.yaml", YAML)})  # no image part
    assert r.status_code == 422 and r.json()["code"] in ("invalid_parameter", "invalid_map")
    assert client.get("/jobs", params={"limit": 1}).json()["total"] == total  # nothing stored


MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"


@pytest.mark.skipif(not (MOVINGAI / "arena.map").is_file(), reason="shared MovingAI data not present")
def test_movingai_map_over_http_matches_scen_optima(client: httpx.Client) -> None:
    """The .map text sent as format movingai; astar's lengths equal the .scen file's optima."""
    text = (MOVINGAI / "arena.map").read_text()
    lines = load_scen(MOVINGAI / "arena.map.scen")
    stored = client.post("/maps", json={"format": "movingai", "text": text})
    assert stored.status_code in (200, 201), stored.text
    picked = lines[:: max(1, len(lines) // 12)][:12]
    for ln in picked:
        body = {"map": {"id": stored.json()["id"]}, "start": list(ln.start), "goal": list(ln.goal), "algorithm": "astar"}
        job = client.post("/plan", json=body, params={"wait": 30}).json()
        assert job["status"] == "succeeded", job
        assert abs(job["result"]["length"] - ln.optimal_length) < 5e-4, (ln, job["result"]["length"])
