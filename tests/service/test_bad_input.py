"""Every bad input of the issue: a 4xx problem+json with its code, and nothing stored."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.support import assert_problem, job_count

MAX_CELLS = 40_000  # the shared server's GRIDPLAN_MAX_CELLS (tests/conftest.py)
MAX_BODY = 1_000_000  # its GRIDPLAN_MAX_BODY_BYTES
GRID = [[0, 0, 0], [0, 1, 0], [0, 0, 0]]
OK: dict[str, Any] = {
    "map": {"grid": GRID},
    "start": [0, 0],
    "goal": [2, 2],
    "algorithm": "astar",
}


def body(**changes: Any) -> dict[str, Any]:
    out = {**OK, **changes}
    return {k: v for k, v in out.items() if v is not ...}


# (id, request body, status, code)
BAD_PLANS = [
    ("ragged-grid", body(map={"grid": [[0, 0, 0], [0, 0]]}), 422, "invalid_map"),
    ("empty-grid", body(map={"grid": []}), 422, "invalid_map"),
    ("empty-row", body(map={"grid": [[]]}), 422, "invalid_map"),
    ("grid-not-a-list", body(map={"grid": "010"}), 422, "invalid_map"),
    ("cell-2", body(map={"grid": [[0, 2], [0, 0]]}), 422, "invalid_map"),
    ("cell-string", body(map={"grid": [[0, "1"], [0, 0]]}), 422, "invalid_map"),
    ("cell-float", body(map={"grid": [[0, 0.5], [0, 0]]}), 422, "invalid_map"),
    ("cell-null", body(map={"grid": [[0, None], [0, 0]]}), 422, "invalid_map"),
    ("map-without-kind", body(map={"cells": GRID}), 422, "invalid_map"),
    ("map-missing", body(map=...), 422, "invalid_map"),
    (
        "map-too-large",
        body(map={"grid": [[0] * 201] * 200}, goal=[200, 199]),
        413,
        "map_too_large",
    ),
    ("start-out-of-bounds", body(start=[3, 0]), 422, "start_out_of_bounds"),
    ("start-negative", body(start=[-0.6, 0]), 422, "start_out_of_bounds"),
    ("goal-out-of-bounds", body(goal=[2, 9]), 422, "goal_out_of_bounds"),
    ("start-blocked", body(start=[1, 1]), 422, "start_blocked"),
    ("goal-blocked", body(goal=[1.2, 0.9]), 422, "goal_blocked"),
    ("start-string", body(start=["0", 0]), 422, "invalid_parameter"),
    ("start-bool", body(start=[True, 0]), 422, "invalid_parameter"),
    ("start-four-numbers", body(start=[0, 0, 0, 0]), 422, "invalid_parameter"),  # [x, y, yaw] is a pose (§1d)
    ("start-yaw-string", body(start=[0, 0, "north"]), 422, "invalid_yaw"),
    ("goal-yaw-bool", body(goal=[2, 2, True]), 422, "invalid_yaw"),
    ("robot-radius-on-mpso", body(robot_radius=0.2, algorithm="mpso"), 422, "unsupported_parameter"),
    ("robot-radius-and-clearance", body(robot_radius=0.2, clearance=0.1), 422, "invalid_parameter"),
    ("kinematics-on-astar", body(kinematics={"model": "dubins", "min_turning_radius": 1}), 422, "unsupported_parameter"),
    ("start-missing-inline", body(start=...), 422, "invalid_parameter"),
    ("goal-missing-inline", body(goal=...), 422, "invalid_parameter"),
    ("clearance-string", body(clearance="0.1"), 422, "invalid_parameter"),
    ("clearance-negative", body(clearance=-0.1), 422, "invalid_parameter"),
    ("clearance-fills-map", body(clearance=1.5), 422, "invalid_parameter"),
    ("seed-string", body(seed="5"), 422, "invalid_parameter"),
    ("seed-negative", body(seed=-1), 422, "invalid_parameter"),
    ("seed-too-big", body(seed=2**32), 422, "invalid_parameter"),
    ("seed-float", body(seed=1.5), 422, "invalid_parameter"),
    ("timeout-zero", body(timeout_s=0), 422, "invalid_parameter"),
    ("timeout-over-max", body(timeout_s=10_000), 422, "invalid_parameter"),
    ("timeout-string", body(timeout_s="1"), 422, "invalid_parameter"),
    ("unknown-algorithm", body(algorithm="dijkstra"), 422, "invalid_parameter"),
    ("variant-on-baseline", body(variant="paper"), 422, "invalid_parameter"),
    (
        "unknown-variant",
        body(algorithm="mpso", variant="turbo"),
        422,
        "invalid_parameter",
    ),
    ("unknown-preset", {"map": {"preset": "paper-env9"}}, 422, "invalid_parameter"),
    (
        "param-out-of-bounds",
        body(algorithm="mga", params={"iterations": 0}),
        422,
        "invalid_parameter",
    ),
    (
        "param-too-big",
        body(algorithm="mpso", params={"particles": 10**9}),
        422,
        "invalid_parameter",
    ),
    (
        "param-wrong-type",
        body(algorithm="mpso", params={"particles": "5"}),
        422,
        "invalid_parameter",
    ),
    (
        "param-unknown",
        body(algorithm="mpso", params={"warp": 9}),
        422,
        "invalid_parameter",
    ),
    ("params-on-astar", body(params={"particles": 5}), 422, "invalid_parameter"),
    ("unknown-field", body(speed=3), 422, "invalid_parameter"),
    ("body-not-object", [1, 2], 422, "invalid_request"),
]

# Raw bodies that JSON cannot express (Python's json module accepts these literals).
BAD_RAW = [
    (
        "nan-start",
        '{"map": {"preset": "paper-env1"}, "start": [NaN, 1]}',
        422,
        "invalid_parameter",
    ),
    (
        "infinite-goal",
        '{"map": {"preset": "paper-env1"}, "goal": [Infinity, 1]}',
        422,
        "invalid_parameter",
    ),
    (
        "nan-clearance",
        '{"map": {"preset": "paper-env1"}, "clearance": NaN}',
        422,
        "invalid_parameter",
    ),
    (
        "infinite-timeout",
        '{"map": {"preset": "paper-env1"}, "timeout_s": Infinity}',
        422,
        "invalid_parameter",
    ),
    ("malformed-json", '{"map": {"preset": "paper-env1"', 400, "malformed_json"),
    ("json-too-deep", '{"map": {"grid": ' + "[" * 10_000 + "]" * 10_000 + "}}", 400, "json_too_deep"),
    ("number-too-long", '{"map": {"preset": "paper-env1"}, "seed": ' + "9" * 5000 + "}", 400, "malformed_json"),
    ("not-json-at-all", "map=paper-env1", 400, "malformed_json"),
]


@pytest.fixture
def unchanged(client: httpx.Client) -> Iterator[None]:
    """The test stores no job."""
    before = job_count(client)
    yield
    assert job_count(client) == before


@pytest.mark.parametrize(
    ("payload", "status", "code"),
    [p[1:] for p in BAD_PLANS],
    ids=[p[0] for p in BAD_PLANS],
)
def test_bad_plan_request(client: httpx.Client, unchanged: None, payload: Any, status: int, code: str) -> None:
    assert_problem(client.post("/plan", json=payload), status, code)


@pytest.mark.parametrize(("raw", "status", "code"), [p[1:] for p in BAD_RAW], ids=[p[0] for p in BAD_RAW])
def test_bad_raw_body(client: httpx.Client, unchanged: None, raw: str, status: int, code: str) -> None:
    assert_problem(
        client.post("/plan", content=raw, headers={"content-type": "application/json"}),
        status,
        code,
    )


@pytest.mark.parametrize("wait", ["-1", "61", "nan", "inf", "soon"])
def test_bad_wait(client: httpx.Client, unchanged: None, wait: str) -> None:
    assert_problem(client.post("/plan", params={"wait": wait}, json=OK), 422, "invalid_parameter")


def test_rejected_map_is_not_stored(client: httpx.Client, unchanged: None) -> None:
    grid = [[0, 0, 1], [0, 1, 0], [1, 0, 0]]
    assert_problem(
        client.post("/plan", json=body(map={"grid": grid}, start=[2, 0])),
        422,
        "start_blocked",
    )
    assert client.post("/maps", json={"grid": grid}).status_code == 201  # 201: it was not there yet


def test_unknown_ids_are_404(client: httpx.Client, unchanged: None) -> None:
    assert_problem(client.post("/plan", json=body(map={"id": "f" * 64})), 404, "not_found")
    assert_problem(client.get("/jobs/00000000-0000-0000-0000-000000000000"), 404, "not_found")
    assert_problem(client.delete("/jobs/00000000-0000-0000-0000-000000000000"), 404, "not_found")
    assert_problem(client.get("/maps/" + "f" * 64), 404, "not_found")
    assert_problem(client.get("/no/such/route"), 404, "not_found")
    assert_problem(client.put("/plan", json=OK), 405, "method_not_allowed")


def test_body_over_the_limit(client: httpx.Client, unchanged: None) -> None:
    big = b'{"map": {"preset": "paper-env1"}, "pad": "' + b"x" * MAX_BODY + b'"}'
    assert_problem(
        client.post("/plan", content=big, headers={"content-type": "application/json"}),
        413,
        "body_too_large",
    )

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted as it arrives
        yield b'{"map": {"preset": "paper-env1"}, "pad": "'
        for _ in range(MAX_BODY // 65536 + 2):
            yield b"x" * 65536
        yield b'"}'

    assert_problem(
        client.post("/plan", content=chunks(), headers={"content-type": "application/json"}),
        413,
        "body_too_large",
    )
    assert_problem(
        client.post("/maps", content=big, headers={"content-type": "application/json"}),
        413,
        "body_too_large",
    )


@pytest.mark.parametrize(
    ("payload", "code"),
    [
        ({"grid": [[0, 1], [0]]}, "invalid_map"),
        ({"grid": [[3]]}, "invalid_map"),
        ({"grid": [[0] * 201] * 200}, "map_too_large"),
        ({}, "invalid_map"),
    ],
    ids=["ragged", "cell-3", "too-large", "no-grid"],
)
def test_bad_map_upload(client: httpx.Client, payload: Any, code: str) -> None:
    assert_problem(
        client.post("/maps", json=payload),
        413 if code == "map_too_large" else 422,
        code,
    )


@pytest.mark.parametrize(
    "params",
    [
        {"limit": 0},
        {"limit": 501},
        {"offset": -1},
        {"status": "done"},
        {"algorithm": "dijkstra"},
        {"limit": "x"},
    ],
)
def test_bad_job_list_query(client: httpx.Client, params: dict[str, Any]) -> None:
    assert_problem(client.get("/jobs", params=params), 422, "invalid_parameter")


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL."""
    return app_client
