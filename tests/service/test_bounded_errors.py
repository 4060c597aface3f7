"""service.errors.bounded / problem_body: a refusal never echoes input in bulk."""

from __future__ import annotations

import json
from typing import Any

import pytest

from service.errors import MAX_DETAIL_CHARS, bounded, problem_body


def nested(depth: int) -> Any:
    out: Any = 1
    for _ in range(depth):
        out = {"a": [out]}
    return out


HOSTILE = {
    "string": "x" * 1_000_000,
    "list": list(range(1_000_000)),
    "deep": nested(5000),
    "wide": {f"k{i}": "v" * 100 for i in range(100_000)},
    "numbers": [float("nan"), float("inf"), 10**4000, 2**70, True, None],
}


@pytest.mark.parametrize("name", list(HOSTILE))
def test_bounded_values_are_small_json(name: str) -> None:
    out = json.dumps(bounded({"details": HOSTILE[name]}), allow_nan=False)
    assert len(out) < 4096, len(out)


def test_small_values_pass_unchanged() -> None:
    details = {"unknown": ["warp"], "limit": 40000, "parameter": "wait", "ok": True, "x": 0.5, "none": None}
    assert bounded(details) == details


def test_cut_strings_say_how_much_is_left() -> None:
    out = bounded({"s": "y" * 10_000})["s"]
    assert out.startswith("y" * 16) and out.endswith("more characters)") and len(out) < 400


def test_problem_body_bounds_detail_and_members() -> None:
    body = problem_body(422, "invalid_map", "got " + "z" * 100_000, "/plan", details=HOSTILE["wide"])
    assert len(body["detail"]) < MAX_DETAIL_CHARS + 50
    assert len(json.dumps(body)) < 8192
    assert body["code"] == "invalid_map" and body["status"] == 422
