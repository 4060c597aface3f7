"""Hostile input over real HTTP (issue 10 item 5): YAML and JSON bombs, stalled and oversized
bodies, truncated images, picture caching, CORS and cross-site form posts.

Every refusal is a small problem+json with its code, and nothing is stored.
"""

from __future__ import annotations

import io
import socket
import time
import uuid
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import numpy as np
import pytest
import requests
from PIL import Image

from tests.conftest import ServerProcess
from tests.support import assert_problem, job_count, wait_terminal

SMALL = 8 * 1024  # the largest refusal body any of these inputs may get
EVIL = "https://evil.example"
APP = "https://app.example"
ROS_YAML = b"image: m.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


def laughs(levels: int) -> bytes:
    """The "billion laughs" YAML (9**levels strings) standing as the map's ``resolution``."""
    lines = ['l0: &l0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"l{i}: &l{i} [" + ",".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, levels)]
    lines += [f"resolution: *l{levels - 1}", "origin: [0, 0, 0]", "image: m.png"]
    return "\n".join(lines).encode()


def png(grid: np.ndarray) -> bytes:
    """A PNG drawing of a bool grid: blocked cells black, top row first."""
    buf = io.BytesIO()
    Image.fromarray(np.where(grid, 0, 255).astype(np.uint8), mode="L").save(buf, format="PNG")
    return buf.getvalue()


def fresh_grid(h: int = 40, w: int = 50) -> np.ndarray:
    """A random grid no earlier test stored (so its first upload is a 201)."""
    rng = np.random.default_rng(uuid.uuid4().int % 2**32)
    grid = rng.random((h, w)) < 0.3
    grid[0, 0] = grid[-1, -1] = False
    return grid


def rss_kib(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS")


def upload(client: httpx.Client, image: bytes, yaml: bytes | None = None, **headers: str) -> httpx.Response:
    files: dict[str, Any] = {"image": ("m.png", image, "image/png")}
    if yaml is not None:
        files["yaml"] = ("m.yaml", yaml, "application/x-yaml")
    return client.post("/maps/upload", files=files, headers=headers)


def assert_small(resp: httpx.Response) -> None:
    assert len(resp.content) < SMALL, len(resp.content)


@pytest.fixture
def unchanged(client: httpx.Client) -> Iterator[None]:
    before = job_count(client)
    yield
    assert job_count(client) == before


# ---- YAML -------------------------------------------------------------------------------------


@pytest.mark.parametrize("levels", [8, 9])
def test_yaml_bomb_is_a_fast_small_422(server: ServerProcess, client: httpx.Client, levels: int) -> None:
    image = png(fresh_grid())
    assert server.proc is not None
    before = rss_kib(server.proc.pid)
    t0 = time.monotonic()
    resp = upload(client, image, laughs(levels))
    elapsed = time.monotonic() - t0
    body = assert_problem(resp, 422, "invalid_map")
    assert "expands" in body["detail"]
    assert_small(resp)
    assert elapsed < 5.0, elapsed  # generous: the server took minutes or never answered
    assert rss_kib(server.proc.pid) - before < 50 * 1024
    assert upload(client, image, ROS_YAML).status_code == 201  # the bomb stored nothing


@pytest.mark.parametrize(
    "yaml",
    [
        b"resolution: " + b"[" * 1000 + b"]" * 1000,
        b"resolution:\n" + b"- " * 1000 + b"1",
        b"resolution: " + b"9" * 5000,
    ],
    ids=["flow-1000", "block-1000", "5000-digit-int"],
)
def test_unreadable_yaml_is_invalid_map(client: httpx.Client, yaml: bytes) -> None:
    resp = upload(client, png(fresh_grid()), yaml + b"\norigin: [0, 0, 0]\n")
    assert_problem(resp, 422, "invalid_map")
    assert_small(resp)
    assert client.get("/healthz").status_code == 200  # the same connection still works


# ---- JSON -------------------------------------------------------------------------------------


@pytest.mark.parametrize(("url", "depth"), [("/plan", 10_000), ("/maps", 10_000), ("/plan", 2_000)])
def test_deep_json_is_json_too_deep(client: httpx.Client, unchanged: None, url: str, depth: int) -> None:
    raw = '{"grid": ' + "[" * depth + "]" * depth + "}"
    resp = client.post(url, content=raw, headers={"content-type": "application/json"})
    assert_problem(resp, 400, "json_too_deep")
    assert client.get("/healthz").status_code == 200  # no reset


HUGE = "x" * 400_000
ECHOES = [
    (
        "/plan",
        {"map": {"preset": "paper-env1"}, "algorithm": "mga", "params": {"iterations": HUGE}},
        "invalid_parameter",
    ),
    (
        "/plan",
        {"map": {"preset": "paper-env1"}, "algorithm": "mga", "params": {f"k{i}{'y' * 40}": 1 for i in range(5000)}},
        "invalid_parameter",
    ),
    ("/plan", {"map": {"preset": "paper-env1"}, "algorithm": HUGE}, "invalid_parameter"),
    ("/plan", {"map": {"preset": "paper-env1"}, **{f"f{i}{'z' * 50}": 1 for i in range(3000)}}, "invalid_parameter"),
    (
        "/maps",
        {
            "format": "ros_occupancy_grid",
            "occupancy_grid": {
                "info": {"width": 1, "height": 1, "resolution": 1, "origin": [1] * 100_000},
                "data": [0],
            },
        },
        "invalid_map",
    ),
    ("/maps", {"grid": [[0, 1] * 1000, [HUGE]]}, "invalid_map"),
]


@pytest.mark.parametrize(("url", "payload", "code"), ECHOES, ids=["param", "keys", "algo", "fields", "origin", "grid"])
def test_refusals_echo_little(client: httpx.Client, unchanged: None, url: str, payload: Any, code: str) -> None:
    resp = client.post(url, json=payload)
    body = assert_problem(resp, 422, code)
    assert_small(resp)
    assert len(body["detail"]) <= 1100


BIG = "9" * 400  # an integer beyond float range: math.isfinite() overflows on it
HUGE_NUMBERS = [
    (
        "/maps",
        '{"format": "ros_occupancy_grid", "occupancy_grid": {"info": {"width": 1, "height": 1, "resolution": '
        + BIG + '}, "data": [0]}}',
        422,
        "invalid_map",
    ),
    ("/plan", '{"map": {"preset": "paper-env1"}, "clearance": ' + BIG + "}", 422, "invalid_parameter"),
    (
        "/plan",
        '{"map": {"preset": "paper-env1"}, "algorithm": "mga", "params": {"crossover_probability": ' + BIG + "}}",
        422,
        "invalid_parameter",
    ),
    ("/plan", '{"map": {"preset": "paper-env1"}, "start": [%s, 1]}' % ("9" * 5000), 400, "malformed_json"),
]


@pytest.mark.parametrize(
    ("url", "raw", "status", "code"), HUGE_NUMBERS, ids=["resolution", "clearance", "param", "digits"]
)
def test_huge_numbers_are_4xx(
    client: httpx.Client, unchanged: None, url: str, raw: str, status: int, code: str
) -> None:
    resp = client.post(url, content=raw, headers={"content-type": "application/json"})
    assert_problem(resp, status, code)
    assert client.get("/healthz").status_code == 200  # a 500 would also have dropped this connection


@pytest.mark.parametrize("line", [f"resolution: {BIG}", f"origin: [{BIG}, 0, 0]", f"free_thresh: {BIG}"])
def test_huge_numbers_in_yaml_are_invalid_map(client: httpx.Client, line: str) -> None:
    yaml = b"resolution: 0.05\norigin: [0, 0, 0]\n" + line.encode() + b"\n"
    assert_problem(upload(client, png(fresh_grid()), yaml), 422, "invalid_map")


# ---- images -----------------------------------------------------------------------------------


@pytest.mark.parametrize("with_yaml", [False, True], ids=["image", "ros"])
@pytest.mark.parametrize("keep", [0.5, 0.9])
def test_truncated_image_is_invalid_map_and_not_stored(client: httpx.Client, with_yaml: bool, keep: float) -> None:
    full = png(fresh_grid(120, 130))
    yaml = ROS_YAML if with_yaml else None
    resp = upload(client, full[: int(len(full) * keep)], yaml)
    body = assert_problem(resp, 422, "invalid_map")
    assert "truncated" in body["detail"]
    assert upload(client, full, yaml).status_code == 201  # 201: the truncated one stored nothing


def test_truncated_pgm_is_invalid_map(client: httpx.Client) -> None:
    pgm = b"P5\n50 40\n255\n" + b"\xff" * (50 * 40 // 2)
    assert_problem(upload(client, pgm), 422, "invalid_map")


# ---- browsers on other sites, default settings --------------------------------------------------


def test_cors_is_off_by_default(client: httpx.Client) -> None:
    ask = {"Origin": APP, "Access-Control-Request-Method": "POST", "Access-Control-Request-Headers": "content-type"}
    pre = client.options("/plan", headers=ask)
    assert "access-control-allow-origin" not in pre.headers
    get = client.get("/algorithms", headers={"Origin": APP})
    assert get.status_code == 200 and "access-control-allow-origin" not in get.headers


def test_cross_site_form_posts_are_refused(server: ServerProcess, client: httpx.Client) -> None:
    image = png(fresh_grid())
    for origin in (EVIL, "null", "http://127.0.0.1:1"):
        assert_problem(upload(client, image, Origin=origin), 403, "cross_origin_forbidden")
    assert_problem(
        client.post(
            "/scen",
            files={"map": ("m.map", b"type octile\nheight 1\nwidth 2\nmap\n..\n"), "scen": ("m.scen", b"version 1\n")},
            headers={"Origin": EVIL},
        ),
        403,
        "cross_origin_forbidden",
    )
    assert_problem(client.delete(f"/jobs/{uuid.uuid4()}", headers={"Origin": EVIL}), 403, "cross_origin_forbidden")
    assert upload(client, image, Origin=server.base_url).status_code == 201  # same origin (the viewer); new
    assert upload(client, image).status_code == 200  # no Origin (curl, robots): allowed, already stored
    assert client.get("/healthz", headers={"Origin": EVIL}).status_code == 200  # reads are not refused


# ---- a server with a short body timeout, CORS for one origin and a picture cache -------------------


@pytest.fixture(scope="module")
def strict(make_module_server: Any) -> ServerProcess:
    return make_module_server(  # type: ignore[no-any-return]
        GRIDPLAN_BODY_TIMEOUT_S="1",
        GRIDPLAN_MAX_BODY_BYTES="1000000",
        GRIDPLAN_MAX_CELLS="250000",
        GRIDPLAN_CORS_ORIGINS=f"{APP}, http://localhost:3000/",
        GRIDPLAN_WORKERS="1",
        GRIDPLAN_RENDER_THREADS="2",
    ).start()


@pytest.fixture
def sc(strict: ServerProcess) -> Iterator[httpx.Client]:
    with strict.client() as c:
        yield c


def _raw(port: int, request: bytes, timeout: float = 30.0) -> tuple[float, bytes]:
    """Send bytes, read until the server closes; (seconds until the first reply byte, reply)."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as s:
        s.sendall(request)
        t0 = time.monotonic()
        first = s.recv(65536)
        waited = time.monotonic() - t0
        data = first
        while chunk := s.recv(65536):
            data += chunk
    return waited, data


def test_stalled_body_gets_408(strict: ServerProcess, sc: httpx.Client) -> None:
    before = job_count(sc)
    head = b"POST /plan HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n"
    waited, reply = _raw(strict.port, head + b'{"map": {"preset": "paper-env1"}')
    status_line, _, rest = reply.partition(b"\r\n")
    assert status_line == b"HTTP/1.1 408 Request Timeout", reply[:300]
    assert b'"code":"request_timeout"' in rest
    assert waited >= 0.9  # not before GRIDPLAN_BODY_TIMEOUT_S = 1
    assert job_count(sc) == before
    # a multipart upload that stalls in the middle of its image
    head = (
        b"POST /maps/upload HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: multipart/form-data; boundary=b\r\n"
        b"Content-Length: 5000\r\n\r\n--b\r\nContent-Disposition: form-data; name=image; filename=m.png\r\n\r\n\x89PNG"
    )
    _, reply = _raw(strict.port, head)
    assert reply.startswith(b"HTTP/1.1 408 "), reply[:300]


def test_oversized_body_gets_413_seen_by_ordinary_clients(strict: ServerProcess, sc: httpx.Client) -> None:
    big = b'{"map": {"preset": "paper-env1"}, "pad": "' + b"x" * 20_000_000 + b'"}'
    json_type = {"content-type": "application/json"}
    for _ in range(2):  # twice on one connection: the first 413 left it usable
        assert_problem(sc.post("/plan", content=big, headers=json_type), 413, "body_too_large")
    r = requests.post(f"{strict.base_url}/plan", data=big, headers=json_type, timeout=60)
    assert r.status_code == 413 and r.json()["code"] == "body_too_large"

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it arrives, then drained
        yield b'{"pad": "'
        for _ in range(300):
            yield b"x" * 65536
        yield b'"}'

    assert_problem(sc.post("/maps", content=chunks(), headers=json_type), 413, "body_too_large")
    assert sc.get("/healthz").status_code == 200


def test_cors_allow_list(strict: ServerProcess, sc: httpx.Client) -> None:
    ask = {"Access-Control-Request-Method": "POST", "Access-Control-Request-Headers": "content-type"}
    for origin in (APP, "http://localhost:3000"):
        pre = sc.options("/plan", headers={"Origin": origin, **ask})
        assert pre.status_code == 200 and pre.headers["access-control-allow-origin"] == origin
    pre = sc.options("/plan", headers={"Origin": EVIL, **ask})
    assert pre.status_code == 400 and "access-control-allow-origin" not in pre.headers
    got = sc.get("/algorithms", headers={"Origin": APP})
    assert got.headers["access-control-allow-origin"] == APP
    image = png(fresh_grid())
    assert_problem(upload(sc, image, Origin=EVIL), 403, "cross_origin_forbidden")
    ok = upload(sc, image, Origin=APP)
    assert ok.status_code == 201 and ok.headers["access-control-allow-origin"] == APP


# ---- pictures -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def finished_job(strict: ServerProcess) -> str:
    grid = np.zeros((300, 300), dtype=int)
    grid[50:250, 150] = 1
    grid[::7, ::5] = 1
    grid[0, 0] = grid[299, 299] = 0
    with strict.client() as c:
        plan = {"map": {"grid": grid.tolist()}, "start": [0, 0], "goal": [299, 299], "algorithm": "astar"}
        r = c.post("/plan", json=plan)
        assert r.status_code in (200, 201, 202), r.text[:300]
        job = wait_terminal(c, r.json()["id"])
    assert job["status"] == "succeeded", job
    return str(job["id"])


@pytest.mark.parametrize("picture", ["image.svg", "image.png", "convergence.svg"])
def test_picture_is_rendered_once_with_etag_and_304(sc: httpx.Client, finished_job: str, picture: str) -> None:
    url = f"/jobs/{finished_job}/{picture}"
    with ThreadPoolExecutor(8) as pool:  # eight at once: one render, shared
        first = list(pool.map(lambda _: sc.get(url), range(8)))
    assert [r.status_code for r in first] == [200] * 8
    assert sorted(r.headers["x-cache"] for r in first) == ["hit"] * 7 + ["miss"]
    tags = {r.headers["etag"] for r in first}
    assert len(tags) == 1 and len({r.content for r in first}) == 1
    etag = tags.pop()
    again = sc.get(url)
    assert again.headers["x-cache"] == "hit" and again.headers["etag"] == etag and again.content == first[0].content
    assert not_modified(sc, url, etag)
    assert not_modified(sc, url, f'"nope", W/{etag}')
    assert sc.get(url, headers={"If-None-Match": '"something-else"'}).status_code == 200


def not_modified(client: httpx.Client, url: str, if_none_match: str) -> bool:
    r = client.get(url, headers={"If-None-Match": if_none_match})
    return r.status_code == 304 and r.content == b"" and r.headers["x-cache"] == "hit"


def test_picture_of_unknown_job_is_404(sc: httpx.Client) -> None:
    assert_problem(sc.get(f"/jobs/{uuid.uuid4()}/image.png"), 404, "not_found")
