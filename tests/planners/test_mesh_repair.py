"""The navigation mesh repaired after a change (issue 24 item 3) against independent answers.

Answer keys: the brute-force visibility-graph optimum of ``tests.planners.reference`` on small
maps, a mesh built from scratch on the changed grid (its queries checked against references in
test_polyanya.py), and the free space itself (every free rectangle in exactly one polygon whose
box holds it; neighbours across every edge, both ways). Chains of changes repair the repaired
mesh, as a map's versions do one after another.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners.anyangle import polyanya
from planners.anyangle.polyanya import Mesh, build_mesh, repair_mesh
from planners.geometry import Geometry
from tests.planners.reference import reference_path_feasible, reference_shortest_length


def _change(rng: np.random.Generator, grid: np.ndarray) -> np.ndarray:
    """A rectangle of up to 5 x 5 cells set blocked or free at a random place."""
    h, w = grid.shape
    x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
    x1, y1 = min(w - 1, x0 + int(rng.integers(0, 5))), min(h - 1, y0 + int(rng.integers(0, 5)))
    out = grid.copy()
    out[y0 : y1 + 1, x0 : x1 + 1] = rng.random() < 0.6
    return out


def _assert_decomposes(mesh: Mesh, geo: Geometry) -> None:
    """Every free rectangle lies in exactly one live polygon whose box holds it; covered ones in none;
    each edge's neighbour has an edge back along the same line."""
    cov = geo.covered
    rp = mesh.rect_poly.array()
    assert ((rp >= 0) == ~cov).all()
    counts = mesh.degree
    live = np.flatnonzero(counts > 0)
    for p in live:
        a, b, jb, jt = mesh.box[p]
        assert (rp[jb : jt + 1, a : b + 1] == p).all()
    assert len(np.unique(rp[rp >= 0])) == len(live)  # each live polygon holds rectangles, and only its own
    for p in live:
        for k in range(mesh.slots[p, 0], mesh.slots[p, 1]):
            q = mesh.enbr[k]
            if q >= 0:
                assert p in mesh.enbr[mesh.slots[q, 0] : mesh.slots[q, 1]]
    corners = np.column_stack([mesh.cx, mesh.cy])[mesh.cquad >= 0]
    at = mesh.corner_at.array()
    expect = np.column_stack([geo.xs[np.nonzero(at >= 0)[1]], geo.ys[np.nonzero(at >= 0)[0]]])
    assert sorted(map(tuple, corners)) == sorted(map(tuple, expect)) == sorted(map(tuple, geo.convex_corners))


def _assert_regions(mesh: Mesh) -> None:
    """Components and dead ends against the polygon graph itself: labels equal exactly within
    scipy's connected components; dead exactly outside the 2-core (peeled here with sets); a dead
    polygon's parents lead through neighbours to the core or end at the root of a tree."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    counts = mesh.degree
    live = np.flatnonzero(counts > 0)
    owner = np.repeat(np.arange(mesh.n_polygons), counts)
    across = np.concatenate([mesh.enbr[a:b] for a, b in mesh.slots] + [np.zeros(0, dtype=np.int32)])
    edge = across >= 0
    graph = coo_matrix((np.ones(int(edge.sum())), (owner[edge], across[edge])), shape=(mesh.n_polygons,) * 2)
    _, labels = connected_components(graph, directed=False)
    pairs = set(zip(mesh.pcomp[live].tolist(), labels[live].tolist()))
    assert len(pairs) == len(set(mesh.pcomp[live].tolist())) == len(set(labels[live].tolist()))
    nbrs = {int(p): {int(q) for q in mesh.enbr[mesh.slots[p, 0] : mesh.slots[p, 1]] if q >= 0} for p in live}
    core = set(nbrs)
    while leaves := [p for p in core if len(nbrs[p] & core) <= 1]:
        core -= set(leaves)
    assert {int(p) for p in live if not mesh.pdead[p]} == core
    for p in live:
        q, steps = int(p), 0
        while q >= 0 and mesh.pdead[q]:
            up = int(mesh.pparent[q])
            assert up < 0 or up in nbrs[q]
            q, steps = up, steps + 1
            assert steps <= len(live)


def _length(mesh: Mesh, s: np.ndarray, g: np.ndarray, grid: np.ndarray) -> float:
    route = polyanya.shortest_path(mesh, s, g)
    if route.path is None:
        return math.inf
    assert reference_path_feasible(grid, route.path)
    return route.length


@pytest.mark.parametrize("seed", range(6))
def test_a_chain_of_repairs_decomposes_the_free_space_and_keeps_the_optimum(seed: int) -> None:
    """Ten changes in a row on a random map, each repaired from the mesh before it: the free space is
    decomposed exactly; 3 random queries a version equal the brute-force optimum and 20 more the
    answer on a mesh built from scratch (1e-9); components and dead ends are those of the graph."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(5, 10)), int(rng.integers(5, 10))
    grid = rng.random((h, w)) < rng.uniform(0.1, 0.35)
    mesh = build_mesh(Geometry(grid))
    for _ in range(10):
        grid = _change(rng, grid)
        geo = Geometry(grid)
        mesh = repair_mesh(mesh, geo)
        _assert_decomposes(mesh, geo)
        _assert_regions(mesh)
        full = build_mesh(geo)
        free = np.argwhere(~grid)
        for k in range(23 if len(free) >= 2 else 0):
            s = free[rng.integers(len(free))][::-1] + rng.uniform(-0.5, 0.5, 2) * (k % 2)
            g = free[rng.integers(len(free))][::-1].astype(float)
            got = _length(mesh, s, g, grid)
            want = reference_shortest_length(grid, s, g) if k < 3 else polyanya.shortest_path(full, s, g).length
            assert (math.isinf(want) and math.isinf(got)) or abs(got - want) <= 1e-9, (s, g, got, want)


def test_repairs_on_a_large_map_answer_as_a_mesh_built_from_scratch() -> None:
    """A 200 x 200 map of rooms and 25 changes of 10 x 10 cells (blocked, then freed): after each,
    the repaired mesh answers 25 random queries as a full build of that grid does, and the
    repair stays local (it does not fall back to a build: the boxes it kept are the old ones)."""
    rng = np.random.default_rng(7)
    grid = np.zeros((200, 200), dtype=bool)
    grid[::20, :] = grid[:, ::20] = True
    grid[rng.random(grid.shape) < 0.05] = True
    for k in range(0, 200, 20):  # doors
        grid[k, 10::20] = grid[10::20, k] = False
    mesh = build_mesh(Geometry(grid))
    for step in range(25):
        x0, y0 = (int(v) for v in rng.integers(0, 190, 2))
        changed = grid.copy()
        changed[y0 : y0 + 10, x0 : x0 + 10] = step % 2 == 0
        geo = Geometry(changed)
        repaired = repair_mesh(mesh, geo)
        assert repaired.repaired  # not the fallback to a whole build
        _assert_regions(repaired)
        far = (mesh.box[:, 2] > y0 + 11) | (mesh.box[:, 3] < y0 - 1)  # polygons far from the change's rows
        untouched = far & (mesh.degree > 0)  # (empty ids are reused anywhere)
        assert (repaired.box[: len(mesh.box)][untouched] == mesh.box[untouched]).all()
        full = build_mesh(geo)
        free = np.argwhere(~changed)
        for _ in range(25):
            s = free[rng.integers(len(free))][::-1] + rng.uniform(-0.5, 0.5, 2)
            g = free[rng.integers(len(free))][::-1].astype(float)
            a, b = polyanya.shortest_path(repaired, s, g).length, polyanya.shortest_path(full, s, g).length
            assert a == b or abs(a - b) <= 1e-9
        grid, mesh = changed, repaired


def _same_mesh(a: Mesh, b: Mesh) -> bool:
    """The same decomposition under the same ids: grids, boxes, corners, regions and every polygon's slots."""
    grids = all(np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f))) for f in ("rect_poly", "corner_at"))
    arrays = all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=f in ("cx", "cy"))
                 for f in ("box", "cx", "cy", "cquad", "cpoly", "pcomp", "pdead", "pparent"))
    sa, sb = _polygon_slots(a), _polygon_slots(b)
    return grids and arrays and sa.keys() == sb.keys() and all(
        all(np.array_equal(x, y) for x, y in zip(sa[p], sb[p], strict=True)) for p in sa)


@pytest.mark.parametrize("clearance", [0.0, 0.35, 1.3])
def test_a_repair_told_the_box_of_the_change_compares_only_there_and_makes_the_same_mesh(clearance: float) -> None:
    """The box a PATCH knows (the change's cells, here sometimes a few cells wider, as a rectangle
    that blocks cells already blocked is) gives the very mesh of a repair that compares the two maps
    whole, at clearance 0 and above it (where a cell's change reaches the rectangles within the
    clearance of it), and that mesh still answers as one built from scratch."""
    rng = np.random.default_rng(int(clearance * 100) + 5)
    grid = rng.random((30, 34)) < 0.22
    told = plain = build_mesh(Geometry(grid, clearance))
    for step in range(16):
        h, w = grid.shape
        x0, y0 = int(rng.integers(0, w - 4)), int(rng.integers(0, h - 4))
        x1, y1 = x0 + int(rng.integers(0, 4)), y0 + int(rng.integers(0, 4))
        changed = grid.copy()
        changed[y0 : y1 + 1, x0 : x1 + 1] = step % 3 != 0
        geo = Geometry(changed, clearance)
        wide = int(rng.integers(0, 3)) * (step % 2)
        box = (max(x0 - wide, 0), max(y0 - wide, 0), min(x1 + wide, w - 1), min(y1 + wide, h - 1))
        told, plain = repair_mesh(told, geo, box), repair_mesh(plain, geo)
        assert told.repaired == plain.repaired
        assert _same_mesh(told, plain)
        _assert_decomposes(told, geo)
        full = build_mesh(geo)
        free = np.argwhere(~geo.covered[1:-1, 1:-1]) if clearance == 0 else np.argwhere(~changed)
        for _ in range(10):
            s, t = free[rng.integers(len(free))][::-1].astype(float), free[rng.integers(len(free))][::-1].astype(float)
            if geo.points_free([s, t]).all():
                a, b = polyanya.shortest_path(told, s, t).length, polyanya.shortest_path(full, s, t).length
                assert a == b or abs(a - b) <= 1e-9
        grid = changed
    unchanged = repair_mesh(told, Geometry(grid, clearance), (0, 0, 3, 3))
    assert unchanged is told  # nothing differs in the box: the mesh itself


def test_the_old_mesh_is_left_as_it_was_and_a_change_of_nothing_is_the_old_mesh() -> None:
    grid = np.random.default_rng(3).random((30, 30)) < 0.25
    mesh = build_mesh(Geometry(grid))
    before = {f: np.array(getattr(mesh, f)) for f in ("rect_poly", "slots", "enbr", "vcorner", "corner_at", "box")}
    changed = grid.copy()
    changed[10:14, 10:14] = True
    child = repair_mesh(mesh, Geometry(changed))
    assert child.repaired and child.rect_poly.array()[11, 11] == -1  # the grids it shares with its parent changed for it
    assert all((np.array(getattr(mesh, f)) == v).all() for f, v in before.items())  # and back for the parent
    assert child.rect_poly.array()[11, 11] == -1
    assert repair_mesh(mesh, Geometry(grid)) is mesh


def _polygon_slots(mesh: Mesh) -> dict[int, tuple[np.ndarray, ...]]:
    """Each live polygon's vertex slots as read through its range (what a search reads)."""
    return {
        int(p): tuple(np.array(a[s:e]) for a in (mesh.vx, mesh.vy, mesh.vcorner, mesh.enbr))
        for p, (s, e) in enumerate(mesh.slots.tolist()) if e > s
    }


def test_versions_sharing_slots_keep_their_own_and_answer_as_full_builds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Versions made by repair share their parent's vertex slots (slots.py): two children of one
    parent and a chain after them append to the same pool, and a pool too small for a repair
    gives a compacted one. Every version still reads exactly the slots it had when made, and
    answers 20 random queries as a mesh built from scratch on its grid does."""
    from planners.anyangle.polyanya import slots

    monkeypatch.setattr(slots, "ROOM", 0.02)  # a pool fills after a few repairs: compactions happen
    rng = np.random.default_rng(11)
    grid = rng.random((40, 40)) < 0.25
    versions = [(grid, build_mesh(Geometry(grid)))]
    seen = {id(versions[0][1]): _polygon_slots(versions[0][1])}
    pools = set()
    for step in range(24):
        parent_grid, parent = versions[int(rng.integers(len(versions)))] if step % 3 == 0 else versions[-1]
        changed = parent_grid.copy()
        x, y = (int(v) for v in rng.integers(0, 36, 2))
        changed[y : y + 3, x : x + 3] = rng.random() < 0.6
        child = repair_mesh(parent, Geometry(changed))
        if child is not parent:
            assert child.repaired
            pools.add(id(child.pool))
            versions.append((changed, child))
            seen[id(child)] = _polygon_slots(child)
    shared = [sum(1 for _, m in versions if m.pool is pool) for pool in {id(m.pool): m.pool for _, m in versions}.values()]
    assert len(pools) >= 2 and max(shared) >= 3  # compactions, and appends to shared pools between them
    for g, m in versions:
        assert all(all(np.array_equal(a, b) for a, b in zip(v, _polygon_slots(m)[p], strict=True))
                   for p, v in seen[id(m)].items())
        full = build_mesh(Geometry(g))
        free = np.argwhere(~g)
        for _ in range(20):
            s, t = free[rng.integers(len(free))][::-1].astype(float), free[rng.integers(len(free))][::-1].astype(float)
            a, b = polyanya.shortest_path(m, s, t).length, polyanya.shortest_path(full, s, t).length
            assert a == b or abs(a - b) <= 1e-9


def test_another_size_or_clearance_is_built_from_scratch() -> None:
    grid = np.zeros((12, 12), dtype=bool)
    mesh = build_mesh(Geometry(grid))
    wider = repair_mesh(mesh, Geometry(np.zeros((12, 14), dtype=bool)))
    assert not wider.repaired
    assert wider.rect_poly.shape == Geometry(np.zeros((12, 14), dtype=bool)).covered.shape
    padded = repair_mesh(mesh, Geometry(grid, 0.5))
    assert np.array_equal(padded.xs, Geometry(grid, 0.5).xs)


def test_prepare_from_repairs_the_parents_cached_mesh_and_connectivity_follows_the_mesh() -> None:
    """prepare_from uses the parent's cached mesh; the version's geometry then answers connectivity
    from its polygons, in agreement with scipy's labelling of the free rectangles."""
    from scipy import ndimage

    polyanya.clear_cache()
    grid = np.zeros((40, 40), dtype=bool)
    grid[:, 20] = True
    grid[5, 20] = False  # one door
    parent = Geometry(grid)
    polyanya.prepare(parent)
    closed = grid.copy()
    closed[5, 20] = True
    geo = Geometry(closed)
    mesh = polyanya.prepare_from(parent, geo)
    assert polyanya.cached(geo) is mesh
    assert not geo.connected((2, 2), (30, 2)) and geo.connected((2, 2), (2, 30))
    labels, _ = ndimage.label(~geo.covered)
    ours = geo._labels
    pairs = np.unique(np.column_stack([labels.ravel(), ours.ravel()]), axis=0)
    assert len(pairs) == len(np.unique(labels)) == len(np.unique(ours))  # the same partition, other numbers


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.integers(0, 2**32 - 1),
    st.lists(st.tuples(st.integers(0, 9), st.integers(0, 9), st.integers(0, 3), st.integers(0, 3), st.booleans()),
             min_size=1, max_size=6),
)
def test_any_sequence_of_rectangle_changes(seed: int, changes: list[tuple[int, int, int, int, bool]]) -> None:
    """Hypothesis: any changes on a 10 x 10 map, repaired in turn, give the free space exactly and the
    components of a fresh labelling, and the components and dead ends of the polygon graph."""
    grid = np.random.default_rng(seed).random((10, 10)) < 0.3
    mesh = build_mesh(Geometry(grid))
    for x, y, dx, dy, blocked in changes:
        grid = grid.copy()
        grid[y : y + dy + 1, x : x + dx + 1] = blocked
        geo = Geometry(grid)
        mesh = repair_mesh(mesh, geo)
        _assert_decomposes(mesh, geo)
        _assert_regions(mesh)
        fresh = Geometry(grid)
        free = np.argwhere(~grid)
        for a, b in zip(free[::3], free[1::3]):
            s, g = a[::-1].astype(float), b[::-1].astype(float)
            same = mesh.pcomp[mesh.rect_poly[a[0] + 1, a[1] + 1]] == mesh.pcomp[mesh.rect_poly[b[0] + 1, b[1] + 1]]
            assert same == fresh.connected(s, g)
