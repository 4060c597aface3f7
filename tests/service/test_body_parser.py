"""The streaming body parser (service.maps.jsonscan, jsonarrays) against json.loads + pydantic.

Whatever a body is, read in any pieces, the parser must end where the old path did: the
same value (grids as arrays), the same pydantic errors for bad cells and rows, the same
planner error for a ragged grid or bad OccupancyGrid data, and a JSON error where
json.loads fails. The one difference allowed is the point of the issue: a map past the cell
limit is refused (map_too_large) as soon as it is seen, before errors later in the text.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from planners import MapTooLarge, PlanningError
from planners.formats.maps import parse_occupancy_grid
from planners.problem import parse_grid
from service.api.schemas import MapCreate, PlanRequest, cell_accepts
from service.errors import BodyTooLarge
from service.maps.catalog import Catalog
from service.maps.jsonarrays import DataFault
from service.maps.jsonscan import BodyParser

CELLS = ["0", "1", "true", "false", "0.0", "1.0", "1e0", "-0.0", "-0", "1E0", "2", "0.5", "-1", '"1"', "null", "[]", "{}", "[0]",
         '{"a": [1, "]"]}', '"a,]b"', "NaN", "Infinity", "1.00", "00", "tru"]
GOOD = ["0", "1", "true", "false", "0.0", "1.0"]


def parse(text: bytes, pieces: list[int], max_cells: int = 10**7, other: int = 1 << 20) -> Any:
    p = BodyParser(max_cells=max_cells, accepts=cell_accepts, other_bytes=other)
    pos = 0
    for n in pieces:
        if pos >= len(text):
            break
        p.feed(text[pos : pos + n])
        pos += n
    if pos < len(text):
        p.feed(text[pos:])
    return p.finish()


def outcome(model: type, load: Any, text: bytes, max_cells: int = 10**7) -> tuple[Any, ...]:
    """What a body comes to: ('json',) | ('deep',) | ('pydantic', errors) | ('planner', code, message) | ('ok', grid)."""
    try:
        value = load(text)
    except RecursionError:
        return ("deep",)
    except ValueError:
        return ("json",)
    try:
        body = model.model_validate(value)
    except ValidationError as exc:
        return ("pydantic", [(e["type"], e["loc"], e["msg"]) for e in exc.errors()][:20])
    grid = body.grid if model is MapCreate else body.map.grid
    try:
        catalog = Catalog(lambda _: None, max_cells=max_cells)
        _, arr = catalog.inline(grid)
    except PlanningError as exc:
        return ("planner", exc.code, exc.message)
    return ("ok", np.asarray(parse_grid(arr, max_cells=None)).tolist())


def cells_in(text: bytes) -> int:
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return -1
    grid = value.get("grid") if isinstance(value, dict) else None
    return sum(len(r) for r in grid if isinstance(r, list)) if isinstance(grid, list) else -1


@st.composite
def grid_texts(draw: st.DrawFn) -> bytes:
    rows = draw(st.integers(0, 5))
    width = draw(st.integers(0, 5))
    sep = draw(st.sampled_from([",", ", ", " ,\n ", ",\t"]))
    parts = []
    for _ in range(rows):
        kind = draw(st.sampled_from(["row"] * 8 + ["scalar", "empty", "ragged"]))
        if kind == "scalar":
            parts.append(draw(st.sampled_from(["5", '"x"', "null", "0", "true"])))
            continue
        n = 0 if kind == "empty" else width + (draw(st.integers(-1, 1)) if kind == "ragged" else 0)
        cells = [draw(st.sampled_from(GOOD if draw(st.integers(0, 5)) else CELLS)) for _ in range(max(n, 0))]
        parts.append("[" + sep.join(cells) + "]")
    text = '{"grid": [' + sep.join(parts) + "]}"
    if draw(st.integers(0, 6)) == 0 and len(text) > 2:  # a corruption: one byte gone or one added
        i = draw(st.integers(1, len(text) - 1))
        text = text[:i] + draw(st.sampled_from(["", ",", "[", "]", "0", " ", '"', "}"])) + text[i + 1 :]
    return text.encode()


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grid_texts(), st.lists(st.integers(1, 9), min_size=1, max_size=40))
def test_grids_end_as_with_json_loads(text: bytes, pieces: list[int]) -> None:
    expected = outcome(MapCreate, json.loads, text)
    try:
        got = outcome(MapCreate, lambda t: parse(t, pieces), text)
    except MapTooLarge:  # not with this limit
        raise AssertionError(text) from None
    assert got == expected, text


@pytest.mark.parametrize("pieces", [[1], [3], [1 << 20]])
def test_large_grid_is_refused_as_soon_as_it_passes_the_limit(pieces: list[int]) -> None:
    row = b"[" + b",".join([b"0"] * 10) + b"]"
    head = b'{"grid": [' + b",".join([row] * 10)  # 100 cells so far
    p = BodyParser(max_cells=95, accepts=cell_accepts, other_bytes=1 << 20)
    with pytest.raises(MapTooLarge) as err:
        for i in range(0, len(head), pieces[0]):
            p.feed(head[i : i + pieces[0]])
    assert "95" in err.value.message and "row 9" in err.value.message
    assert err.value.details == {"limit": 95}


def test_cell_limit_counts_the_cells_not_the_rows() -> None:
    text = b'{"grid": [' + b",".join([b"[0, 1]"] * 50) + b"]}"
    assert parse(text, [7], max_cells=100)["grid"].shape == (50, 2)
    with pytest.raises(MapTooLarge):
        parse(text, [7], max_cells=99)


def test_other_fields_are_bounded() -> None:
    text = b'{"map": {"preset": "paper-env1"}, "params": {"x": [' + b"0," * 600_000 + b"0]}}"
    with pytest.raises(BodyTooLarge):
        parse(text, [1 << 16], other=1 << 20)
    big_text = b'{"format": "movingai", "text": "' + b"." * 3_000_000 + b'"}'  # a map: not counted
    assert len(parse(big_text, [1 << 16], other=1 << 20)["text"]) == 3_000_000


@pytest.mark.parametrize(
    "body",
    [
        {"map": {"grid": [[0, 1], [1, 0]]}, "start": [0, 0], "goal": [1, 1], "params": {"a": [1, {"b": "[]"}]}},
        {"map": {"format": "ros_occupancy_grid", "occupancy_grid": {"info": {"width": 3, "height": 1}, "data": [0, -1, 100]}}},
        {"grid": [[True, False]], "extra": "x"},
        {"map": {"id": "abc"}, "grid": [[0]]},
        [1, 2, {"grid": [[0]]}],
        "a string",
        {"gr\u0069d": [[0]], "é": "ü", "\u0000": None},
    ],
)
@pytest.mark.parametrize("piece", [1, 5, 1 << 16])
def test_other_values_come_back_as_json_loads_gives_them(body: Any, piece: int) -> None:
    text = json.dumps(body, ensure_ascii=bool(piece % 2)).encode()
    got = parse(text, [piece])

    def plain(v: Any) -> Any:
        if isinstance(v, np.ndarray):
            return v.astype(int).tolist()
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, list):
            return [plain(x) for x in v]
        return v

    def ints(v: Any) -> Any:
        if isinstance(v, bool):
            return int(v)
        if isinstance(v, dict):
            return {k: ints(x) for k, x in v.items()}
        if isinstance(v, list):
            return [ints(x) for x in v]
        return v

    assert plain(got) == ints(json.loads(text)) or plain(got) == json.loads(text)


@st.composite
def data_texts(draw: st.DrawFn) -> bytes:
    values = draw(st.lists(st.sampled_from(["0", "100", "-1", "5", "101", "-2", "1.0", "true", '"5"', "[1]", "99999999999999999999",
                                            "007", "-", "50"]), max_size=8))
    sep = draw(st.sampled_from([",", ", ", " , ", ",\n", ",  "]))
    width, data = max(len(values), 1), sep.join(values)
    return f'{{"info": {{"width": {width}, "height": 1, "resolution": 0.1}}, "data": [{data}]}}'.encode()


@settings(max_examples=1500, deadline=None)
@given(data_texts(), st.lists(st.integers(1, 7), min_size=1, max_size=30))
def test_occupancy_data_ends_as_with_json_loads(text: bytes, pieces: list[int]) -> None:
    def run(load: Any) -> tuple[Any, ...]:
        try:
            msg = load(text)
        except ValueError:
            return ("json",)
        wrapped = {"occupancy_grid": msg}
        data = msg["data"]
        if isinstance(data, DataFault):
            msg = {**msg, "data": np.zeros(data.count, dtype=np.int8)}
        try:
            out = parse_occupancy_grid(msg, max_cells=None)
        except PlanningError as exc:
            return ("planner", exc.message)
        except OverflowError:  # the old path: an integer beyond int64 (a 500 then)
            return ("overflow",)
        if isinstance(data, DataFault):
            return ("planner", data.message)
        del wrapped
        return ("ok", out.grid.tolist(), None if out.unknown is None else out.unknown.tolist())

    expected = run(json.loads)
    got = run(lambda t: parse(b'{"occupancy_grid": ' + t + b"}", pieces)["occupancy_grid"])
    if expected == ("overflow",):
        assert got[0] == "planner" and "outside -1..100" in got[1]
    else:
        assert got == expected, text


def test_a_plan_body_keeps_its_fields() -> None:
    text = b'{"map": {"grid": [[0, 0, 0], [0, 1, 0]]}, "start": [0, 0], "goal": [2, 1], "algorithm": "astar", "clearance": 0.1}'
    body = PlanRequest.model_validate(parse(text, [4]))
    assert body.map.grid.shape == (2, 3) and body.start == (0, 0) and math.isclose(body.clearance, 0.1)
    assert body.model_dump(mode="json")["map"]["grid"] == [[False, False, False], [False, True, False]]


@pytest.mark.parametrize("encoding", ["compact", "dumps", "bools", "floats", "indent"])
@pytest.mark.parametrize("seed", [1, 2])
def test_big_grids_in_any_pieces(encoding: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = rng.random((300, 700)) < 0.3
    cells: Any = grid.tolist() if encoding == "bools" else grid.astype(float if encoding == "floats" else int).tolist()
    text = json.dumps({"grid": cells}, separators=(",", ":") if encoding == "compact" else None,
                      indent=1 if encoding == "indent" else None).encode()
    pieces = rng.integers(1, 120_000, size=200).tolist()
    assert np.array_equal(parse(text, pieces)["grid"], grid)
    ragged = [list(r) for r in cells]
    ragged[int(rng.integers(1, 300))].append(0)
    got = parse(json.dumps({"grid": ragged}).encode(), pieces)["grid"]
    assert got.deferred is not None and got.deferred.message == outcome(MapCreate, json.loads, json.dumps({"grid": ragged}).encode())[2]


@pytest.mark.parametrize("sep", [",", ", ", ",\n "])
def test_big_occupancy_data_in_any_pieces(sep: str) -> None:
    rng = np.random.default_rng(5)
    values = rng.choice([-1, 0, 0, 7, 100], size=250_000)
    text = ('{"occupancy_grid": {"data": [' + sep.join(map(str, values.tolist())) + "]}}").encode()
    pieces = rng.integers(1, 90_000, size=200).tolist()
    assert np.array_equal(parse(text, pieces)["occupancy_grid"]["data"], values)
    values[123_456] = 101
    text = ('{"occupancy_grid": {"data": [' + sep.join(map(str, values.tolist())) + "]}}").encode()
    fault = parse(text, pieces)["occupancy_grid"]["data"]
    assert isinstance(fault, DataFault) and fault.message == "OccupancyGrid data[123456] = 101 is outside -1..100"


def _read_whole(text: bytes, other: int = 1 << 20) -> Any:
    """What read_json gives for a body that came in one piece: the value, or the error as (type, text)."""
    import asyncio

    from service.api.bodyroute import read_json

    async def receive() -> dict[str, Any]:
        return {"type": "http.request", "body": text, "more_body": False}

    got = asyncio.run(read_json(receive, max_cells=10**7, other_bytes=other))
    return (type(got.error).__name__, str(got.error)) if got.error is not None else got.value


def _scanned(text: bytes, other: int = 1 << 20) -> Any:
    try:
        return parse(text, [len(text)], other=other)
    except (ValueError, RecursionError) as exc:
        return (type(exc).__name__, str(exc))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.recursive(
        st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
        lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.sampled_from(["map", "id", "start", "x", "é"]), kids, max_size=4),
        max_leaves=20,
    ),
    st.sampled_from(["", "x", "}", " ,", "[", '"']),
)
def test_a_small_body_without_map_arrays_reads_as_the_scan_reads_it(body: Any, tail: str) -> None:
    """read_json's shortcut (json.loads alone for a small body that names no map array) gives
    the scan's value, or the same error, for any such body, well-formed or not."""
    for ascii_only in (True, False):
        text = json.dumps({"map": {"id": "abc"}, "start": [1, 2.5], "v": body}, ensure_ascii=ascii_only).encode() + tail.encode()
        assert _read_whole(text) == _scanned(text)


def test_the_small_body_shortcut_leaves_map_arrays_and_limits_to_the_scan() -> None:
    grid = json.dumps({"map": {"grid": [[0, 1], [1, 0]]}, "start": [0, 0], "goal": [1, 1]}).encode()
    assert isinstance(_read_whole(grid)["map"]["grid"], np.ndarray)  # the scan read it: an array
    escaped = b'{"map": {"gr\\u0069d": [[0, 1]]}}'
    assert isinstance(_read_whole(escaped)["map"]["grid"], np.ndarray)
    with pytest.raises(BodyTooLarge):  # past other_bytes: the scan's 413, not json.loads
        _read_whole(b'{"map": {"id": "a"}, "x": "' + b"y" * 200 + b'"}', other=100)
