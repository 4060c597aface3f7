"""MovingAI .map / .scen parsing: conventions, quirks, refusals, and the shared files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planners.errors import InvalidMap, MapTooLarge
from planners.formats.movingai import (
    ScenarioLine,
    load_map,
    load_scen,
    parse_map,
    parse_scen,
    scenario_map_path,
)

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"
SMALL_SCENS = ("random-32-32-20-random-1.scen", "maze-32-32-2-random-1.scen", "arena.map.scen")
ROOMS_SCEN = "8room_000.map.scen"

MAP = "type octile\nheight 3\nwidth 4\nmap\n.@G.\nSTOW\n....\n"


def test_terrain_and_orientation():
    grid = parse_map(MAP)
    assert grid.dtype == bool and grid.shape == (3, 4)
    # '.', 'G', 'S' passable; '@', 'T', 'O', 'W' blocked; grid[y][x] with row 0 first
    assert grid.astype(int).tolist() == [[0, 1, 0, 0], [0, 1, 1, 1], [0, 0, 0, 0]]
    assert grid[0, 1] and not grid[1, 0]  # x = 1, y = 0 is '@'; x = 0, y = 1 is 'S'


def test_header_order_line_endings_and_trailing_blanks():
    text = "type octile\r\nwidth 4\r\nheight 3\r\nmap\r\n.@G.  \r\nSTOW\r\n....\r\n\r\n"
    assert np.array_equal(parse_map(text), parse_map(MAP))


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "header ended"),
        ("type octile\nheight 2\nmap\n..\n..\n", "lacks width"),
        ("type octile\nheight 2\nwidth 2\nwidth 2\nmap\n..\n..\n", "given twice"),
        ("type hex\nheight 1\nwidth 1\nmap\n.\n", "not supported"),
        ("type octile\nheight two\nwidth 2\nmap\n..\n..\n", "integer"),
        ("type octile\nheight 0\nwidth 2\nmap\n", "positive"),
        ("type octile\nheight 2\nwidth 2\nmap\n..\n", "has 1"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", "width 3"),
        ("type octile\nheight 1\nwidth 2\nmap\n..\n@@\n", "after the last"),
        ("type octile\nheight 1\nwidth 2\nfoo bar\nmap\n..\n", "expected"),
        ("type octile\nheight 1\nwidth 2\nmap\n.\u00e9\n", "non-ASCII"),
    ],
)
def test_malformed_maps_are_refused_with_a_message(text, needle):
    with pytest.raises(InvalidMap) as exc:
        parse_map(text)
    assert exc.value.code == "invalid_map" and needle in exc.value.message


def test_map_size_limit_is_checked_before_reading_rows():
    with pytest.raises(MapTooLarge):
        parse_map("type octile\nheight 5000\nwidth 5000\nmap\n", max_cells=1000)


SCEN = (
    "version 1\n"
    "0\tmaps/dao/arena.map\t49\t49\t1\t11\t1\t12\t1\n"
    "3\trandom-32-32-20.map\t32\t32\t5\t16\t31\t24\t31.31370850\n"
)


def test_scen_fields_and_map_basename_quirk():
    a, b = parse_scen(SCEN)
    assert a == ScenarioLine(0, "maps/dao/arena.map", 49, 49, (1, 11), (1, 12), 1.0)
    assert a.map_basename == "arena.map" and b.map_basename == "random-32-32-20.map"
    assert b.start == (5, 16) and b.goal == (31, 24) and b.optimal_length == pytest.approx(31.3137085)
    # no version line and space separated is accepted too
    assert parse_scen("1 m.map 4 4 0 0 3 3 4.24264\n")[0].goal == (3, 3)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("version 1\n0\tm.map\t4\t4\t0\t0\t3\n", "9 fields"),
        ("0\tm.map\t4\t4\tx\t0\t3\t3\t1\n", "integers"),
        ("0\tm.map\t4\t4\t4\t0\t3\t3\t1\n", "start (4, 0) lies outside"),
        ("0\tm.map\t4\t4\t0\t0\t3\t-1\t1\n", "goal (3, -1) lies outside"),
        ("0\tm.map\t4\t4\t0\t0\t3\t3\t-2\n", "optimal length"),
        ("0\tm.map\t4\t4\t0\t0\t3\t3\tnan\n", "optimal length"),
        ("0\tm.map\t4\t4\t0\t0\t3\t3\t1\nversion 1\n", "only come first"),
        ("version one\n", "bad version"),
    ],
)
def test_malformed_scen_lines_are_refused_naming_the_line(text, needle):
    with pytest.raises(InvalidMap) as exc:
        parse_scen(text)
    assert needle in exc.value.message and "line" in exc.value.message


def test_unreadable_files_are_invalid_maps(tmp_path):
    with pytest.raises(InvalidMap):
        load_map(tmp_path / "missing.map")
    f = tmp_path / "bin.scen"
    f.write_bytes(b"\xff\xfe")
    with pytest.raises(InvalidMap):
        load_scen(f)


@pytest.mark.skipif(not MOVINGAI.is_dir(), reason="shared MovingAI data not present")
@pytest.mark.parametrize(("scen", "count", "shape"), [
    (SMALL_SCENS[0], 409, (32, 32)),
    (SMALL_SCENS[1], 333, (32, 32)),
    (SMALL_SCENS[2], 160, (49, 49)),
    (ROOMS_SCEN, 1940, (512, 512)),
])
def test_shared_files_parse_and_agree_with_each_other(scen, count, shape):
    lines = load_scen(MOVINGAI / scen)
    assert len(lines) == count
    grid = load_map(scenario_map_path(MOVINGAI / scen, lines[0]))
    assert grid.shape == shape
    for ln in lines:
        assert (ln.width, ln.height) == (shape[1], shape[0])
        # every endpoint is a passable cell under the x = column, y = row reading
        assert not grid[ln.start[1], ln.start[0]] and not grid[ln.goal[1], ln.goal[0]]


@pytest.mark.skipif(not MOVINGAI.is_dir(), reason="shared MovingAI data not present")
def test_arena_trees_are_blocked():
    text = (MOVINGAI / "arena.map").read_text()
    rows = text.splitlines()[4:]
    grid = load_map(MOVINGAI / "arena.map")
    ys, xs = np.nonzero(np.array([[c == "T" for c in r] for r in rows]))
    assert len(ys) > 0 and grid[ys, xs].all()
