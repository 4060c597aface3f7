"""Shared fixtures for the planner tests."""

from __future__ import annotations

import itertools
from functools import cache
from typing import TYPE_CHECKING

import numpy as np
import pytest
from hypothesis import strategies as st

from tests.planners.movingai_data import MOVINGAI
from tests.planners.reference import reference_point_feasible

if TYPE_CHECKING:
    from planners.geometry import Geometry

# ----------------------------------------------------------- MovingAI answer keys

SMALL_SCENS = ("random-32-32-20-random-1.scen", "maze-32-32-2-random-1.scen", "arena.map.scen")
ROOMS_SCEN = "8room_000.map.scen"


@cache
def _scenario(name: str):  # type: ignore[no-untyped-def]
    from planners.formats.movingai import load_map, load_scen, scenario_map_path
    from planners.problem import Problem

    path = MOVINGAI / name
    lines = load_scen(path)
    grid = load_map(scenario_map_path(path, lines[0]))
    base = Problem.create(grid, lines[0].start, lines[0].goal)  # shares one geometry with every line
    return grid, base, lines


@pytest.fixture
def movingai():  # type: ignore[no-untyped-def]
    """``movingai(scen_name) -> (grid, base_problem, lines)``; skips without the shared data."""
    if not MOVINGAI.is_dir():
        pytest.skip("shared MovingAI data not present")
    return _scenario


# ------------------------------------------------- independent feasibility check


def _segment_params(p: np.ndarray, q: np.ndarray, lines_x: np.ndarray, lines_y: np.ndarray, step: float) -> np.ndarray:
    """Parameters to test on p->q: a dense grid, every line crossing, and midpoints between."""
    length = float(np.hypot(*(q - p)))
    ts = [np.linspace(0.0, 1.0, max(2, int(np.ceil(length / step)) + 1))]
    for axis, lines in ((0, lines_x), (1, lines_y)):
        if q[axis] != p[axis]:
            t = (lines - p[axis]) / (q[axis] - p[axis])
            ts.append(t[(t > 0) & (t < 1)])
    t = np.unique(np.concatenate(ts))
    return np.concatenate([t, (t[1:] + t[:-1]) / 2])


def _blocked_d0(grid: np.ndarray, pts: np.ndarray, eps: float) -> np.ndarray:
    """docs/design.md §1 at d = 0, point by point: interiors, shared edges, corners."""
    h, w = grid.shape
    padded = np.ones((h + 2, w + 2), dtype=bool)
    padded[1:-1, 1:-1] = grid  # outside the map counts as blocked

    def cell(ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        return padded[np.clip(iy, -1, h) + 1, np.clip(ix, -1, w) + 1]

    fx, fy = pts[:, 0] + 0.5, pts[:, 1] + 0.5
    kx, ky = np.rint(fx).astype(int), np.rint(fy).astype(int)  # nearest grid line index
    on_x, on_y = np.abs(fx - kx) <= eps, np.abs(fy - ky) <= eps
    ix, iy = np.floor(fx).astype(int), np.floor(fy).astype(int)  # containing cell
    out = np.zeros(len(pts), dtype=bool)
    inner = ~on_x & ~on_y
    out[inner] = cell(ix, iy)[inner]
    ex = on_x & ~on_y  # on a vertical line: blocked if both sides are
    out[ex] = (cell(kx - 1, iy) & cell(kx, iy))[ex]
    ey = on_y & ~on_x
    out[ey] = (cell(ix, ky - 1) & cell(ix, ky))[ey]
    c = on_x & on_y
    a, b = cell(kx - 1, ky - 1), cell(kx, ky - 1)
    cc, e = cell(kx - 1, ky), cell(kx, ky)
    pinch = (a & e & ~b & ~cc) | (b & cc & ~a & ~e)
    out[c] = ((a & b & cc & e) | pinch)[c]
    outside = (pts[:, 0] < -0.5 - eps) | (pts[:, 0] > w - 0.5 + eps) | (pts[:, 1] < -0.5 - eps) | (pts[:, 1] > h - 0.5 + eps)
    return out | outside


def _blocked_dilated(grid: np.ndarray, pts: np.ndarray, d: float, eps: float) -> np.ndarray:
    """Inside a dilated square (strictly) or outside the shrunk bounds.

    For ``d`` not a multiple of 1/2 no two dilated edges coincide, so the interior of
    the union is the union of the interiors and there are no pinch points.
    """
    h, w = grid.shape
    by, bx = np.nonzero(grid)
    half = 0.5 + d - eps
    out = (
        (pts[:, 0] < -0.5 + d - eps)
        | (pts[:, 0] > w - 0.5 - d + eps)
        | (pts[:, 1] < -0.5 + d - eps)
        | (pts[:, 1] > h - 0.5 - d + eps)
    )
    for chunk in np.array_split(np.arange(len(pts)), max(1, len(pts) // 2000)):
        px, py = pts[chunk, 0:1], pts[chunk, 1:2]
        inside = (np.abs(px - bx[None, :]) < half) & (np.abs(py - by[None, :]) < half)
        out[chunk] |= inside.any(axis=1)
    return out


def independent_path_free(grid: np.ndarray, path: np.ndarray, clearance: float = 0.0, step: float = 1e-3) -> bool:
    """Feasibility under docs/design.md §1, written without :mod:`planners.geometry`.

    Every segment is tested at points ``step`` apart, at each crossing of an obstacle
    edge line and half-way between crossings; each point is classified by the rules
    directly (d = 0) or by containment in the dilated squares (d > 0, not a multiple of 1/2).
    """
    grid = np.asarray(grid, dtype=bool)
    path = np.asarray(path, dtype=float)
    h, w = grid.shape
    d = float(clearance)
    eps = 1e-9
    if d == 0.0:
        lines_x, lines_y = np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5
    else:
        assert abs(2 * d - round(2 * d)) > 1e-6, "the dilated checker needs d off multiples of 1/2"
        lines_x = np.concatenate([np.arange(w) - 0.5 - d, np.arange(w) + 0.5 + d, [-0.5 + d, w - 0.5 - d]])
        lines_y = np.concatenate([np.arange(h) - 0.5 - d, np.arange(h) + 0.5 + d, [-0.5 + d, h - 0.5 - d]])
    pts = [path]
    for p, q in itertools.pairwise(path):
        t = _segment_params(p, q, lines_x, lines_y, step)
        pts.append(p + t[:, None] * (q - p))
    allp = np.concatenate(pts)
    blocked = _blocked_d0(grid, allp, eps) if d == 0.0 else _blocked_dilated(grid, allp, d, eps)
    return not bool(blocked.any())


@pytest.fixture
def path_checker():  # type: ignore[no-untyped-def]
    """The independent checker ``(grid, path, clearance=0, step=1e-3) -> bool``."""
    return independent_path_free


# ------------------------------------------- the plain all-pairs visibility graph


def all_pairs_visibility_length(geo: Geometry, s: np.ndarray, g: np.ndarray) -> float:
    """Dijkstra on the full visibility graph (every pair tested with segments_free)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    pts = np.vstack([s, g, geo.convex_corners])
    i, j = np.triu_indices(len(pts), 1)
    ok = geo.segments_free(pts[i], pts[j])
    i, j = i[ok], j[ok]
    w = np.hypot(*(pts[i] - pts[j]).T)
    graph = coo_matrix((np.r_[w, w], (np.r_[i, j], np.r_[j, i])), shape=(len(pts), len(pts))).tocsr()
    return float(dijkstra(graph, indices=0)[1])


# ------------------------------------------------- end points for property tests


def free_lattice(grid: np.ndarray, clearance: float, per_cell: int) -> np.ndarray:
    """Points ``1 / per_cell`` apart over the map, from just outside it (cell centres, edges,
    corners and between), kept where the independent reference finds them feasible."""
    h, w = grid.shape
    xs, ys = np.meshgrid(np.arange(-2, per_cell * w - 1) / per_cell, np.arange(-2, per_cell * h - 1) / per_cell)
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    return pts[reference_point_feasible(grid, pts, clearance)]


def draw_endpoints(data: st.DataObject, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A start and a goal drawn from ``pts`` (labelled in hypothesis's reports)."""
    s = pts[data.draw(st.integers(0, len(pts) - 1), label="start")]
    g = pts[data.draw(st.integers(0, len(pts) - 1), label="goal")]
    return s, g
