"""Feasibility rules of docs/design.md §1, by hand and against an independent point test."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.geometry import TOL, Geometry, path_length


def grid_of(rows: list[str]) -> np.ndarray:
    """Rows as strings, row 0 first ('#' blocked)."""
    return np.array([[c == "#" for c in r] for r in rows])


# ---------------------------------------------------------------- hand cases

def test_pinch_point_blocks_diagonal_squeeze():
    geo = Geometry(grid_of(["#.", ".#"]))
    assert not geo.points_free([[0.5, 0.5]])[0]
    assert not geo.segments_free([[1, 0]], [[0, 1]])[0]


def test_touching_a_single_corner_is_allowed():
    geo = Geometry(grid_of(["...", ".#.", "..."]))
    assert geo.points_free([[0.5, 0.5]])[0]
    assert geo.segments_free([[0, 1]], [[1, 0]])[0]  # touches (0.5, 0.5) only


def test_running_along_a_shared_edge_is_forbidden_but_along_a_face_is_allowed():
    geo = Geometry(grid_of(["...", "##.", "..."]))
    # x = 0.5 between the two blocked cells (0,1) and (1,1)
    assert not geo.segments_free([[0.5, 0.6]], [[0.5, 1.4]])[0]
    assert not geo.points_free([[0.5, 1.0]])[0]
    # along the lower face of the wall, y = 0.5, from the map edge to past its end
    assert geo.segments_free([[-0.5, 0.5]], [[2.0, 0.5]])[0]
    # along the face and around its end corner
    assert geo.segments_free([[1.5, 0.5]], [[1.5, 1.5]])[0]


def test_vertical_and_steep_segments_are_checked():
    geo = Geometry(grid_of(["...", "#..", "..."]))
    assert not geo.segments_free([[0, 0]], [[0, 2]])[0]  # vertical through (0, 1)
    # steep: the paper's DA samples x every 0.5 and would see only the endpoints here
    assert not geo.segments_free([[0, 0]], [[0.4, 2]])[0]
    assert geo.segments_free([[1, 0]], [[1, 2]])[0]


def test_clearance_dilates_obstacles_and_shrinks_bounds():
    grid = grid_of(["...", ".#.", "..."])
    seg = ([[0, 0]], [[2, 0]])  # y = 0, under the blocked centre cell
    assert Geometry(grid, 0.25).segments_free(*seg)[0]
    assert Geometry(grid, 0.49).segments_free(*seg)[0]
    # d = 0.5: the square reaches y = 0, the bounds shrink to y = 0: a zero-width corridor
    assert not Geometry(grid, 0.5).segments_free(*seg)[0]
    g = Geometry(grid, 0.25)
    assert g.bounds == (-0.25, 2.25, -0.25, 2.25)
    assert g.points_free([[-0.25, 0]])[0] and not g.points_free([[-0.3, 0]])[0]
    assert not g.points_free([[0.3, 1.0]])[0]  # within 0.25 of the cell [0.5, 1.5]
    assert g.points_free([[0.24, 1.0]])[0]


def test_clearance_closes_a_diagonal_gap_with_an_overlap_not_a_pinch():
    geo = Geometry(grid_of(["#.", ".#"]), 0.1)
    assert not geo.points_free([[0.5, 0.5]])[0]
    assert not geo.points_free([[0.55, 0.45]])[0]


def test_bounds_are_closed():
    geo = Geometry(grid_of(["..", ".."]))
    assert geo.points_free([[-0.5, 0.0], [1.5, 1.5]]).all()
    assert not geo.points_free([[-0.5 - 10 * TOL, 0.0]])[0]
    assert not geo.segments_free([[0, 0]], [[2, 0]])[0]


def test_tolerance_is_applied():
    geo = Geometry(grid_of(["...", ".#.", "..."]))
    assert geo.points_free([[0.5 + TOL / 2, 1.0]])[0]
    assert not geo.points_free([[0.5 + 5 * TOL, 1.0]])[0]


def test_nan_and_infinite_points_are_never_free():
    geo = Geometry(grid_of([".."]))
    assert not geo.points_free([[math.nan, 0.0], [math.inf, 0.0]]).any()


def test_connectivity_respects_pinch_points():
    # the only way from the lower-left room to the upper-right one is through a pinch point
    geo = Geometry(grid_of(["..#", "..#", "##.", ]))
    assert not geo.connected([0, 0], [2, 2])
    geo = Geometry(grid_of(["...", "...", "##."]))
    assert geo.connected([0, 0], [2, 2])


def test_convex_corners_of_a_single_block():
    geo = Geometry(grid_of(["...", ".#.", "..."]))
    got = sorted(map(tuple, geo.convex_corners.tolist()))
    assert got == [(0.5, 0.5), (0.5, 1.5), (1.5, 0.5), (1.5, 1.5)]


def test_path_length_is_the_polyline_length():
    assert path_length([[0, 0], [3, 4], [3, 0]]) == pytest.approx(9.0)


# ----------------------------------------------- independent point reference

def quadrant_blocked(grid: np.ndarray, d: float, p: tuple[float, float]) -> bool:
    """Blocked by the definition: all four quadrants around p covered, or exactly a diagonal pair.

    A quadrant (sx, sy) is covered near p when some dilated square, or the outside of the
    bounds, contains a small piece of it next to p. Written from docs/design.md, not from the code.
    """
    h, w = grid.shape
    x, y = p
    rects = [(i - 0.5 - d, i + 0.5 + d, j - 0.5 - d, j + 0.5 + d) for j in range(h) for i in range(w) if grid[j, i]]
    x0, x1, y0, y1 = -0.5 + d, w - 0.5 - d, -0.5 + d, h - 0.5 - d
    big = 1e9
    rects += [(-big, x0, -big, big), (x1, big, -big, big), (-big, big, -big, y0), (-big, big, y1, big)]

    def covers(r, sx, sy) -> bool:
        a, b, c, e = r
        okx = (a - TOL <= x < b - TOL) if sx > 0 else (a + TOL < x <= b + TOL)
        oky = (c - TOL <= y < e - TOL) if sy > 0 else (c + TOL < y <= e + TOL)
        return okx and oky

    q = {(sx, sy): any(covers(r, sx, sy) for r in rects) for sx in (1, -1) for sy in (1, -1)}
    if all(q.values()):
        return True
    diag = (q[(1, 1)] and q[(-1, -1)] and not q[(1, -1)] and not q[(-1, 1)]) or (
        q[(1, -1)] and q[(-1, 1)] and not q[(1, 1)] and not q[(-1, -1)]
    )
    return diag


grids = st.integers(2, 6).flatmap(
    lambda w: st.integers(2, 6).flatmap(
        lambda h: st.lists(st.lists(st.booleans(), min_size=w, max_size=w), min_size=h, max_size=h)
    )
)
# quarter-unit lattice points hit centres, edges, corners and dilated corners alike
coords = st.integers(-3, 26).map(lambda k: k / 4)


@settings(max_examples=150, deadline=None)
@given(grid=grids, d=st.sampled_from([0.0, 0.25, 0.5, 0.3]), pts=st.lists(st.tuples(coords, coords), min_size=1, max_size=20))
def test_points_free_matches_the_definition(grid, d, pts):
    g = np.array(grid, dtype=bool)
    if 2 * d >= min(g.shape):
        return
    geo = Geometry(g, d)
    got = geo.points_free(np.array(pts, dtype=float))
    want = [not quadrant_blocked(g, d, p) for p in pts]
    assert got.tolist() == want


def dense_segment_free(geo_ref, p, q, step=2e-3):
    """Reference segment test: the point definition at dense samples plus every line crossing."""
    grid, d = geo_ref
    p, q = np.asarray(p, float), np.asarray(q, float)
    ts = list(np.linspace(0, 1, int(np.hypot(*(q - p)) / step) + 2))
    h, w = grid.shape
    lines_x = [i + s * (0.5 + d) for i in range(w) for s in (-1, 1)] + [-0.5 + d, w - 0.5 - d]
    lines_y = [j + s * (0.5 + d) for j in range(h) for s in (-1, 1)] + [-0.5 + d, h - 0.5 - d]
    for axis, lines in ((0, lines_x), (1, lines_y)):
        if q[axis] != p[axis]:
            ts += [(L - p[axis]) / (q[axis] - p[axis]) for L in lines]
    for t in ts:
        if 0 <= t <= 1 and quadrant_blocked(grid, d, tuple(p + t * (q - p))):
            return False
    return True


@settings(max_examples=60, deadline=None)
@given(grid=grids, d=st.sampled_from([0.0, 0.25]), segs=st.lists(st.tuples(coords, coords, coords, coords), min_size=1, max_size=6))
def test_segments_free_matches_a_dense_reference(grid, d, segs):
    g = np.array(grid, dtype=bool)
    if 2 * d >= min(g.shape):
        return
    geo = Geometry(g, d)
    s = np.array(segs, dtype=float)
    got = geo.segments_free(s[:, :2], s[:, 2:])
    want = [dense_segment_free((g, d), a[:2], a[2:]) for a in s]
    assert got.tolist() == want
