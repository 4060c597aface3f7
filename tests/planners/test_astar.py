"""A* against the MovingAI answer key, hand-computed grids and an independent Dijkstra."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np
import pytest

from planners import Problem, Status, Termination, plan
from planners.errors import InvalidParameter
from planners.geometry import Geometry
from planners.grid import gridgraph
from planners.grid.gridgraph import DX, DY, link_radius, mask_clearance, mask_d0

SMALL_SCENS = ("random-32-32-20-random-1.scen", "maze-32-32-2-random-1.scen", "arena.map.scen")
SQ2 = math.sqrt(2)


def grid_of(rows: list[str]) -> np.ndarray:
    """Rows as strings, row 0 first ('#' blocked)."""
    return np.array([[c == "#" for c in r] for r in rows])


def legal_moves(grid: np.ndarray, path: np.ndarray) -> bool:
    """Each piece is a straight run of MovingAI moves: free cells, no corner cutting."""
    for p, q in itertools.pairwise(path):
        dx, dy = q - p
        if not (p == np.round(p)).all() or not (q == np.round(q)).all():
            return False
        if dx and dy and abs(dx) != abs(dy):
            return False
        sx, sy = int(np.sign(dx)), int(np.sign(dy))
        x, y = int(p[0]), int(p[1])
        for _ in range(int(max(abs(dx), abs(dy)))):
            if grid[y + sy, x + sx] or (sx and sy and (grid[y, x + sx] or grid[y + sy, x])):
                return False
            x, y = x + sx, y + sy
    return True


# ------------------------------------------------------------------ answer key


@pytest.mark.parametrize("scen", SMALL_SCENS)
def test_reproduces_every_scen_optimum_on_the_small_maps(scen, movingai, path_checker):
    grid, base, lines = movingai(scen)
    for ln in lines:
        r = plan(base.with_endpoints(ln.start, ln.goal), "astar", seed=0)
        assert r.status == Status.SOLVED
        assert r.length == pytest.approx(ln.optimal_length, abs=1e-3), ln
        assert tuple(r.path[0]) == ln.start and tuple(r.path[-1]) == ln.goal
        assert legal_moves(grid, r.path), ln
        assert path_checker(grid, r.path, step=0.05), ln


def test_reproduces_a_sample_of_the_rooms_scen(movingai):
    grid, base, lines = movingai("8room_000.map.scen")
    for ln in lines[::25]:  # 78 of 1940, every bucket
        r = plan(base.with_endpoints(ln.start, ln.goal), "astar", seed=0)
        assert r.length == pytest.approx(ln.optimal_length, abs=1e-3), ln
        assert legal_moves(grid, r.path), ln


# ---------------------------------------------------------------- hand grids


def test_corner_cutting_is_forbidden():
    r = plan(Problem.create(grid_of([".#", ".."]), (0, 0), (1, 1)), "astar", seed=0)
    assert r.length == pytest.approx(2.0)
    assert r.path.tolist() == [[0, 0], [0, 1], [1, 1]]


def test_open_diagonal_and_collinear_merge():
    r = plan(Problem.create(np.zeros((3, 3), bool), (0, 0), (2, 2)), "astar", seed=0)
    assert r.path.tolist() == [[0, 0], [2, 2]] and r.length == pytest.approx(2 * SQ2)


def test_detour_around_a_wall_without_cutting_its_corners():
    # the diagonals past the wall ends would cut (1,1) and (3,1): 1 up, 4 along, 1 down
    r = plan(Problem.create(grid_of([".....", ".###.", "....."]), (0, 1), (4, 1)), "astar", seed=0)
    assert r.length == pytest.approx(6.0)


def test_pinch_point_is_impassable():
    p = Problem.create(grid_of([".#", "#."]), (0, 0), (1, 1))
    assert plan(p, "astar", seed=0, precheck=False).status == Status.NO_PATH_FOUND
    assert plan(p, "astar", seed=0).status == Status.CLOSED_ENVIRONMENT


def test_walled_in_goal_without_precheck_is_no_path_found():
    p = Problem.create(grid_of([".....", "..###", "..#.#", "..###"]), (0, 0), (3, 2))
    r = plan(p, "astar", seed=0, precheck=False)
    assert r.status == Status.NO_PATH_FOUND and r.path is None


def gap_wall() -> np.ndarray:
    """7 x 9, a wall at x = 3 with a 1-cell gap (y = 1) and a 3-cell gap (y = 5..7)."""
    g = np.zeros((9, 7), bool)
    g[[0, 2, 3, 4, 8], 3] = True
    return g


def test_clearance_closes_the_narrow_gap():
    assert plan(Problem.create(gap_wall(), (1, 1), (5, 1)), "astar", seed=0).length == pytest.approx(4.0)
    # d = 0.6: only (3,6) passes the wide gap, and (2,6), (4,6) have no diagonal moves
    # (their vertical neighbours are too close to the wall): up 5, across 4, down 5.
    r = plan(Problem.create(gap_wall(), (1, 1), (5, 1), 0.6), "astar", seed=0)
    assert r.length == pytest.approx(14.0)
    assert r.path.tolist() == [[1, 1], [1, 6], [5, 6], [5, 1]]


def test_non_centre_endpoints_link_by_straight_segments():
    r = plan(Problem.create(np.zeros((1, 5), bool), (0.4, 0), (3.6, 0)), "astar", seed=0)
    assert r.length == pytest.approx(3.2) and r.path[0].tolist() == [0.4, 0] and r.path[-1].tolist() == [3.6, 0]
    r = plan(Problem.create(np.zeros((3, 3), bool), (0.5, 0.5), (2, 2)), "astar", seed=0)
    assert r.length == pytest.approx(1.5 * SQ2)


def test_endpoint_without_a_usable_centre_falls_back_to_the_straight_segment():
    # a two-row strip at d = 0.6 is 0.8 wide and holds no valid centre
    g = np.ones((4, 10), bool)
    g[1:3, :] = False
    r = plan(Problem.create(g, (1, 1.5), (8, 1.5), 0.6), "astar", seed=0)
    assert r.status == Status.SOLVED and r.length == pytest.approx(7.0)
    g2 = g.copy()
    g2[:, 5] = True  # cut the strip: no straight segment, no centres
    r = plan(Problem.create(g2, (1, 1.5), (8, 1.5), 0.6), "astar", seed=0, precheck=False)
    assert r.status == Status.NO_PATH_FOUND and "cell centre" in r.message


# ------------------------------------------------------- independent Dijkstra


def brute_graph(grid: np.ndarray, d: float) -> tuple[set, dict]:
    """Nodes and moves of the documented graph rule, each move judged by the geometry.

    Built straight from docs/design.md's rule (a node is a free centre, a move a feasible
    segment, a diagonal also needs the four straight moves around its square), with
    no code from planners.grid.gridgraph.
    """
    geo = Geometry(grid, d)
    h, w = grid.shape
    ys, xs = np.mgrid[0:h, 0:w]
    centres = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    ok_node = geo.points_free(centres)
    nodes = {(int(x), int(y)) for x, y in centres[ok_node]}
    step: dict = {}
    for dx, dy in zip(DX.tolist(), DY.tolist()):
        b = centres + (dx, dy)
        free = geo.segments_free(centres, b)
        for (x, y), f in zip(centres.astype(int).tolist(), free.tolist()):
            step[(x, y), (x + dx, y + dy)] = f and (x, y) in nodes and (x + dx, y + dy) in nodes
    adj: dict = {n: [] for n in nodes}
    for x, y in nodes:
        for dx, dy in zip(DX.tolist(), DY.tolist()):
            b = (x + dx, y + dy)
            ok = step[(x, y), b]
            if dx and dy:
                a1, a2 = (x + dx, y), (x, y + dy)
                ok = ok and step[(x, y), a1] and step[(x, y), a2] and step[a1, b] and step[a2, b]
            if ok:
                adj[(x, y)].append((b, SQ2 if dx and dy else 1.0))
    return nodes, adj


def brute_shortest(grid: np.ndarray, d: float, start, goal, graph=None) -> float:
    """heapq Dijkstra with endpoints linked as documented in planners.grid.gridgraph."""
    geo = Geometry(grid, d)
    nodes, adj = graph or brute_graph(grid, d)
    r = link_radius(d)

    def links(p):
        if tuple(p) in nodes:
            return [(tuple(p), 0.0)]
        near = [n for n in sorted(nodes) if max(abs(n[0] - p[0]), abs(n[1] - p[1])) <= r]
        if not near:
            return []
        vis = geo.segments_free(np.repeat([p], len(near), axis=0), np.array(near, dtype=float))
        return [(n, math.hypot(n[0] - p[0], n[1] - p[1])) for n, v in zip(near, vis) if v]

    goal_links = dict(links(goal))
    dist = {"S": 0.0}
    heap = [(0.0, 0, "S")]
    count = 1
    while heap:
        dv, _, v = heapq.heappop(heap)
        if v == "G":
            return dv
        if dv > dist.get(v, math.inf):
            continue
        nbrs = links(start) if v == "S" else list(adj[v]) + ([("G", goal_links[v])] if v in goal_links else [])
        for b, c in nbrs:
            if dv + c < dist.get(b, math.inf):
                dist[b] = dv + c
                heapq.heappush(heap, (dv + c, count, b))
                count += 1
    return math.inf


@pytest.mark.parametrize(("d", "density"), [(0.0, 0.25), (0.3, 0.15), (0.7, 0.06)])
def test_optimal_on_the_documented_graph_against_an_independent_dijkstra(d, density):
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(10):
        grid = rng.random((12, 14)) < density
        graph = brute_graph(grid, d)
        centres = sorted(graph[0])
        for _ in range(5):
            (sx, sy), (gx, gy) = (centres[i] for i in rng.choice(len(centres), 2, replace=False))
            start = (float(sx), float(sy))
            goal = (float(gx), float(gy))
            if rng.random() < 0.5:  # a non-centre endpoint
                start = (sx + rng.uniform(-0.3, 0.3), sy + rng.uniform(-0.3, 0.3))
            if not Geometry(grid, d).points_free([start])[0]:  # inside the dilated obstacles
                continue
            p = Problem.create(grid, start, goal, d)
            want = brute_shortest(grid, d, start, goal, graph)
            r = plan(p, "astar", seed=0, precheck=False)
            if math.isinf(want):
                assert r.status == Status.NO_PATH_FOUND or r.length <= math.dist(start, goal) + 1e-9
            else:
                assert r.status == Status.SOLVED and r.length == pytest.approx(want, abs=1e-9)
                checked += 1
    assert checked >= 15


@pytest.mark.parametrize("d", [0.0, 0.25, 0.5, 0.7, 1.0, 1.3])
def test_clearance_graph_matches_the_geometry_move_by_move(d):
    rng = np.random.default_rng(3)
    for _ in range(3):
        grid = rng.random((10, 12)) < 0.18
        nodes, adj = brute_graph(grid, d)
        valid, mask = mask_clearance(Geometry(grid, d))
        h, w = grid.shape
        assert {(i % w, i // w) for i in np.nonzero(valid)[0]} == nodes
        for i in range(h * w):
            x, y = i % w, i // w
            got = {(x + int(DX[k]), y + int(DY[k])) for k in range(8) if (mask[i] >> k) & 1}
            want = {b for b, _ in adj.get((x, y), [])}
            assert got == want, (d, x, y)


def test_d0_graph_is_the_movingai_rule():
    rng = np.random.default_rng(5)
    grid = rng.random((15, 17)) < 0.3
    h, w = grid.shape
    mask = mask_d0(grid)
    assert np.array_equal(mask, mask_clearance(Geometry(grid, 0.0))[1])
    for y in range(h):
        for x in range(w):
            for k in range(8):
                bx, by = x + DX[k], y + DY[k]
                inside = 0 <= bx < w and 0 <= by < h
                ok = inside and not grid[y, x] and not grid[by, bx]
                if ok and DX[k] and DY[k]:
                    ok = not grid[y, bx] and not grid[by, x]
                assert bool((mask[y * w + x] >> k) & 1) == ok


# ------------------------------------------------------------- contract bits


def test_same_seed_same_result_and_the_seed_does_not_matter():
    rng = np.random.default_rng(11)
    grid = rng.random((40, 40)) < 0.2
    grid[:3, :3] = grid[-3:, -3:] = False
    p = Problem.create(grid, (0, 0), (39, 39))
    a, b, c = (plan(p, "astar", seed=s) for s in (1, 1, 2))
    assert a.status == b.status == c.status == Status.SOLVED
    assert np.array_equal(a.path, b.path) and np.array_equal(a.path, c.path)


@pytest.mark.parametrize("algorithm", ["astar", "thetastar"])
def test_search_resumes_exactly_across_slices(algorithm, monkeypatch):
    rng = np.random.default_rng(13)
    grid = rng.random((30, 30)) < 0.25
    grid[:2, :2] = grid[-2:, -2:] = False
    p = Problem.create(grid, (0.3, 0.2), (29, 29))
    whole = plan(p, algorithm, seed=0)
    monkeypatch.setattr(gridgraph, "SLICE", 3)  # thetastar's slices become 1 expansion
    sliced = plan(p, algorithm, seed=0)
    assert whole.status == sliced.status == Status.SOLVED
    assert np.array_equal(whole.path, sliced.path)


def test_stop_requests_are_honoured():
    p = Problem.create(np.zeros((50, 50), bool), (0, 0), (49, 49))
    for algorithm in ("astar", "thetastar"):
        stop = Termination(cancel=lambda: True)
        assert plan(p, algorithm, seed=0, termination=stop).status == Status.CANCELLED


def test_has_no_parameters():
    p = Problem.create(np.zeros((3, 3), bool), (0, 0), (2, 2))
    with pytest.raises(InvalidParameter):
        plan(p, "astar", params={"heuristic_weight": 2.0})
