"""MGA*: the Modified Genetic Algorithm of the paper, §3 (faithful and enhanced variants).

MGA* evolves a population of real-valued waypoint paths from the start to the goal:
random paths filtered by the feasibility test (the paper's Distinguish Algorithm, here
the exact :meth:`Geometry.segments_free`), an adaptive population ("generation
algorithm", §3.7), elitism (§3.5), no selection, single-point crossover with
probability ``Pc`` (§3.6), no mutation, and fitness ``1 / length`` (eqs. 3–5).

``variant="paper"`` follows the text; where it is silent the reading is written down in
``docs/algorithms.md`` and next to the code. ``variant="enhanced"`` (the default)
keeps that identity but draws its random paths from geodesic distance fields (so they
are feasible in mazes and on large maps, and the first one is the grid optimum), crosses
parents over where they meet (so offspring stay feasible), and ends with the
:func:`~planners.metaheuristics.smoothing.refine_many` pass toward the any-angle optimum. Places where
it departs from the paper are marked "enhanced" in the comments.

**Mesh roadmap.** On large maps (``roadmap="auto"``, at least :data:`planners.metaheuristics.roadmap.LARGE_CELLS`
cells) or when asked (``roadmap="mesh"``) the enhanced variant's roadmap is the convex corners
of the map's prepared Polyanya mesh, the one ``exact`` uses, instead of the cell centres: the
two fields are one-to-many Polyanya searches from the start and from the goal
(:func:`planners.anyangle.polyanya.corner_distances`), cut off where no via node within ``spread`` can
lie, and a via-node route is the two chains of predecessors. That roadmap's shortest route is
the any-angle optimum itself, so the initial population's elite is already optimal and the
final refinement pass is skipped; the generation algorithm, elitism and crossover run as before
on the other via-node routes (which are not simplified: they are chains of visible segments
already). ``roadmap="corners"`` takes the corners of the prepared visibility graph instead
(:mod:`planners.metaheuristics.roadmap`; slow to build on large maps). Without a route (a search the deadline
cut short) the cell-centre fields are used as before.

Both variants judge feasibility with ``Geometry.segments_free`` (compiled,
:mod:`planners.geometry.kernels`); ``plan()`` re-checks the final path with it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..anyangle import polyanya
from ..anyangle.visgraph import VisGraph
from ..context import SearchContext, SolverOutput
from ..errors import InvalidParameter
from ..geometry import TOL, Geometry, path_length
from ..params import bounded
from ..problem import Problem
from ..termination import StopReason
from .fields import distance_field
from .roadmap import LARGE_CELLS, MODES, build_stop, corner_field, corner_graph
from .smoothing import corner_index, dedupe, refine_many, simplify_many

__all__ = ["VARIANTS", "Params", "solve"]

VARIANTS: tuple[str, ...] = ("enhanced", "paper")

Path = NDArray[np.float64]

_DRAW_BATCH = 2048
"""Random paths drawn and DA-checked per vectorised batch (paper variant)."""


@dataclass(frozen=True)
class Params:
    """MGA* parameters; the defaults are the paper's (§5.1: population 100, Pc 0.5)."""

    population: int = bounded(100, 2, 2000, "desired number of feasible paths in the population (paper: 100)")
    crossover_probability: float = bounded(0.5, 0.0, 1.0, "Pc: chance that a non-elite path is a crossover candidate (paper: 0.5)")
    iterations: int = bounded(5, 1, 1000, "generations (paper's Table 1: 1 to 20; best time/length trade-off at 5)")
    max_population: int = bounded(
        100_000,
        2,
        1_000_000,
        "random paths the generation algorithm may draw per generation before it makes do with the "
        "feasible ones it has, or gives up if it has none (paper's Table 3 sweeps 500 to 10000); "
        "the enhanced variant draws only `population` paths",
    )
    waypoints: int = bounded(3, 2, 64, "paper variant: intermediate waypoints (genes between start and goal) per path")
    spread: float = bounded(
        0.15, 0.0, 2.0, "enhanced variant: random paths may be up to this fraction longer than the grid optimum"
    )
    refine: bool = bounded(True, doc="enhanced variant: finish with the taut/shortcut pass toward the any-angle optimum")
    roadmap: str = bounded(
        "auto",
        choices=MODES,
        doc="enhanced variant: via nodes and fields on the cell centres ('cells'), on the prepared visibility graph's "
        "corners ('corners'), on the corners of the prepared Polyanya mesh ('mesh'), or on the mesh on large maps only ('auto')",
    )
    finalists: int = bounded(
        12, 1, 200, "enhanced variant: best paths of the last generation that the final pass pulls taut (the shortest wins)"
    )

    def __post_init__(self) -> None:
        if self.max_population < self.population:
            raise InvalidParameter(
                f"parameter max_population ({self.max_population}) must be >= population ({self.population})",
                details={"parameter": "max_population"},
            )


def solve(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """Run MGA* in the context's variant (``enhanced`` unless ``paper`` is asked for)."""
    if ctx.variant == "paper":
        return _solve_paper(problem, params, ctx)
    return _solve_enhanced(problem, params, ctx)


def _lengths(paths: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eqs. 3–4 for a stack of equal-length paths ``(n, m, 2)``: total Euclidean length."""
    return np.hypot(*np.moveaxis(np.diff(paths, axis=1), -1, 0)).sum(axis=1)


# ============================================================================ paper variant


class _PaperGenerator:
    """Random chromosomes ``[start, w_1 … w_k, goal]`` and the DA filter (§3.2, §3.3, §3.7).

    Reading of the gaps: genes are grid points (cell centres, §5.1 "points falling on the
    grids"), drawn uniformly over the whole map and ordered by their projection on the
    start→goal line, so a random path heads for the goal instead of zig-zagging back.
    """

    def __init__(self, geo: Geometry, start: Path, goal: Path, waypoints: int, rng: np.random.Generator) -> None:
        self.geo, self.start, self.goal, self.k, self.rng = geo, start, goal, waypoints, rng
        h, w = geo.grid.shape
        self.w, self.h = w, h
        self.axis = goal - start

    def draw(self, n: int) -> NDArray[np.float64]:
        """``n`` random chromosomes, shape ``(n, k + 2, 2)``."""
        pts = np.stack(
            [self.rng.integers(0, self.w, (n, self.k)), self.rng.integers(0, self.h, (n, self.k))], axis=-1
        ).astype(float)
        order = np.argsort((pts - self.start) @ self.axis, axis=1, kind="stable")
        pts = np.take_along_axis(pts, order[:, :, None], axis=1)
        ends_s = np.broadcast_to(self.start, (n, 1, 2))
        ends_g = np.broadcast_to(self.goal, (n, 1, 2))
        return np.concatenate([ends_s, pts, ends_g], axis=1)

    def feasible(self, paths: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The DA (§3.3), made exact: link by link, only the survivors of earlier links are checked."""
        ok = np.ones(len(paths), dtype=bool)
        for i in range(paths.shape[1] - 1):
            alive = np.flatnonzero(ok)
            if len(alive) == 0:
                break
            ok[alive] = self.geo.segments_free(paths[alive, i], paths[alive, i + 1])
        return ok

    def generate(self, need: int, budget: int, ctx: SearchContext) -> tuple[NDArray[np.float64], int, str | None]:
        """Generation algorithm (§3.7): draw until ``need`` feasible paths or ``budget`` draws.

        Returns the feasible paths found (possibly fewer than ``need``), the number drawn,
        and a stop reason if the deadline or a cancel interrupted it.
        """
        found: list[NDArray[np.float64]] = []
        have = drawn = 0
        while have < need and drawn < budget:
            stop = ctx.stop_reason()
            if stop in (StopReason.DEADLINE, StopReason.CANCELLED):
                return self._stack(found), drawn, stop
            n = min(_DRAW_BATCH, budget - drawn, max(64, 4 * (need - have)) if have else _DRAW_BATCH)
            batch = self.draw(n)
            drawn += n
            ctx.count(n)
            good = batch[self.feasible(batch)]
            found.append(good[: need - have])
            have += min(len(good), need - have)
        return self._stack(found), drawn, None

    def _stack(self, parts: list[NDArray[np.float64]]) -> NDArray[np.float64]:
        return np.concatenate(parts) if parts else np.zeros((0, self.k + 2, 2))


def _solve_paper(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """MGA* as written (§3, Fig. 1)."""
    geo = problem.geometry  # the exact DA, compiled (planners.geometry.kernels)
    start, goal = np.array(problem.start), np.array(problem.goal)
    gen = _PaperGenerator(geo, start, goal, params.waypoints, ctx.rng)
    m = params.waypoints + 2

    # §3.2 + §3.7: initial population; give up if the budget yields no feasible path at all.
    pop, _, stop = gen.generate(params.population, params.max_population, ctx)
    if len(pop) == 0:
        if stop is not None:
            return SolverOutput(None, stopped=stop)
        return SolverOutput(
            None,
            message=f"no feasible path among {params.max_population} random paths (maximum population size reached)",
        )
    lengths = _lengths(pop)

    for _ in range(params.iterations):
        stop = ctx.stop_reason()
        if stop is not None:
            return SolverOutput(pop[int(np.argmin(lengths))], stopped=stop)
        # §3.5 elitism: the best path moves on unchanged; the rest, sorted by fitness, all
        # stand for crossover (no selection operator). Fitness F = 1 / dist (eq. 5), so
        # ascending length is descending fitness.
        order = np.argsort(lengths, kind="stable")
        pop, lengths = pop[order], lengths[order]
        rest = np.arange(1, len(pop))
        cand = rest[ctx.rng.random(len(rest)) < params.crossover_probability]
        n_pairs = len(cand) // 2
        if n_pairs:
            # §3.6: one random crossover point per generation; genes after it are swapped,
            # and the offspring replace their parents.
            cut = int(ctx.rng.integers(2, m - 1))
            fa, mo = cand[0 : 2 * n_pairs : 2], cand[1 : 2 * n_pairs : 2]
            kids_a, kids_b = pop[fa].copy(), pop[mo].copy()
            kids_a[:, cut:-1], kids_b[:, cut:-1] = pop[mo][:, cut:-1], pop[fa][:, cut:-1]
            kids = np.concatenate([kids_a, kids_b])
            slots = np.concatenate([fa, mo])
            ok = gen.feasible(kids)  # the DA on the new offspring
            ctx.count(len(kids))
            bad = np.flatnonzero(~ok)
            if len(bad):
                # §3.7: the generation algorithm draws new paths in place of infeasible
                # offspring; if its budget runs out, the parent stays (our reading).
                fresh, _, stop = gen.generate(len(bad), params.max_population, ctx)
                kids[bad[: len(fresh)]] = fresh
                keep_parent = bad[len(fresh) :]
                kids[keep_parent] = pop[slots[keep_parent]]
            pop[slots] = kids
            lengths[slots] = _lengths(kids)
        ctx.end_iteration(float(lengths.min()), len(pop))
        if stop is not None:
            return SolverOutput(pop[int(np.argmin(lengths))], stopped=stop)
    return SolverOutput(dedupe(pop[int(np.argmin(lengths))]))


# ========================================================================= enhanced variant


@dataclass
class _Fields:
    """Geodesic distances from the start and from the goal over one roadmap, with their trees.

    ``succ_s[u]`` is the next node from ``u`` toward the start (``u`` itself at a node
    that sees the start), ``succ_g`` likewise toward the goal; ``total = dist_s + dist_g``
    is the length of the roadmap's shortest route through each node.
    """

    points: NDArray[np.float64]  # (N, 2) node coordinates
    total: NDArray[np.float64]  # (N,)
    succ_s: list[int]
    succ_g: list[int]
    best: float
    corners: bool = False
    """True for the corners of the prepared visibility graph (:func:`_corner_fields`)."""

    @classmethod
    def make(cls, points: NDArray[np.float64], ds: NDArray[np.float64], dg: NDArray[np.float64], succ_s: NDArray[np.intp], succ_g: NDArray[np.intp]) -> _Fields | None:
        total = ds + dg
        best = float(total.min()) if len(total) else np.inf
        if not np.isfinite(best):
            return None
        return cls(points, total, succ_s.tolist(), succ_g.tolist(), best)

    def via_nodes(self, node: int) -> list[int]:
        """Roadmap nodes of the shortest start → node → goal route."""
        back = [node]
        s = self.succ_s
        while s[back[-1]] != back[-1]:
            back.append(s[back[-1]])
        fwd = []
        g = self.succ_g
        k = node
        while g[k] != k:
            k = g[k]
            fwd.append(k)
        return back[::-1] + fwd


def _cell_fields(geo: Geometry, start: Path, goal: Path) -> _Fields | None:
    """Octile fields over the free cell centres (:mod:`planners.metaheuristics.fields`, MovingAI convention)."""
    fs = distance_field(geo, (float(start[0]), float(start[1])))
    fg = distance_field(geo, (float(goal[0]), float(goal[1])))
    h, w = fs.dist.shape
    ys, xs = np.mgrid[0:h, 0:w]
    points = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    return _Fields.make(points, fs.dist.ravel(), fg.dist.ravel(), fs.successor, fg.successor)


def _corner_fields(graph: VisGraph, start: Path, goal: Path, spread: float) -> _Fields | None:
    """Exact any-angle fields over the corners of the prepared visibility graph (:mod:`planners.metaheuristics.roadmap`).

    Each is an A* toward the other endpoint cut off past ``1 + spread`` times the optimum,
    so every via node the generator may draw (detour at most ``spread``) is kept.
    """
    factor = (1.0 + spread) * (1.0 + 1e-9)
    fs, g_adj = corner_field(graph, start, targets=goal, factor=factor)
    fg, _ = corner_field(graph, goal, targets=start, factor=factor, sources=g_adj, target_sources=fs.sources)
    fields = _Fields.make(fs.xy, fs.dist, fg.dist, fs.succ, fg.succ)
    if fields is not None:
        fields.corners = True
    return fields


def _mesh_fields(geo: Geometry, start: Path, goal: Path, spread: float, stop: Callable[[], str | None]) -> _Fields | None:
    """Exact any-angle fields over the convex corners of the map's prepared Polyanya mesh (the one ``exact`` uses).

    The shortest route's length ``L`` first, then a one-to-many Polyanya search from each
    endpoint toward the other, cut off past ``(1 + spread) L``
    (:func:`planners.anyangle.polyanya.query.corner_distances`): every via corner the generator may
    draw is settled at its exact distances. None if stopped, or no route.
    """
    mesh = polyanya.prepare(geo)
    route = polyanya.shortest_path(mesh, start, goal, stop=stop)
    if route.path is None:
        return None
    bound = route.length * (1.0 + spread) * (1.0 + 1e-9)
    fs = polyanya.corner_distances(mesh, start, goal, bound, stop)
    fg = polyanya.corner_distances(mesh, goal, start, bound, stop) if fs is not None else None
    if fs is None or fg is None:
        return None
    own = np.arange(mesh.n_corners)
    (ds, ps), (dg, pg) = fs, fg
    # a corner that sees its source (predecessor -1) is its own successor, as _Fields expects
    fields = _Fields.make(np.column_stack([mesh.cx, mesh.cy]), ds, dg, np.where(ps >= 0, ps, own), np.where(pg >= 0, pg, own))
    if fields is not None:
        fields.corners = True
    return fields


def _rect_fields(geo: Geometry, start: Path, goal: Path) -> _Fields | None:
    """Fallback: centres of the free elementary rectangles and the midpoints of their shared edges.

    Its components are exactly those of the free space (``Geometry.connected``), so it
    finds a path wherever one exists, e.g. through a gap that holds no cell centre at a
    large clearance. Edges run centre → edge midpoint inside one closed free rectangle.
    """
    cov = geo.covered
    xs, ys = geo.xs, geo.ys
    ny, nx = cov.shape
    free = ~cov
    cx = np.concatenate([[np.nan], (xs[:-1] + xs[1:]) / 2, [np.nan]])
    cy = np.concatenate([[np.nan], (ys[:-1] + ys[1:]) / 2, [np.nan]])
    rid = -np.ones(cov.shape, dtype=np.intp)
    rr, cc = np.nonzero(free)
    rid[rr, cc] = np.arange(len(rr))
    centres = np.column_stack([cx[cc], cy[rr]])
    pts = [centres]
    rows, cols, vals = [], [], []
    n = len(rr)
    for dr, dc in ((0, 1), (1, 0)):
        pair = free[: ny - dr, : nx - dc] & free[dr:, dc:]
        r0, c0 = np.nonzero(pair)
        if len(r0) == 0:
            continue
        # the shared edge: vertical at x = xs[c0] (dc = 1) or horizontal at y = ys[r0] (dr = 1)
        mid = np.column_stack([xs[c0], cy[r0]]) if dc else np.column_stack([cx[c0], ys[r0]])
        mids = np.arange(n, n + len(r0))
        n += len(r0)
        pts.append(mid)
        for node in (rid[r0, c0], rid[r0 + dr, c0 + dc]):
            d = np.hypot(*(centres[node] - mid).T)
            rows += [node, mids]
            cols += [mids, node]
            vals += [d, d]
    points = np.vstack(pts)
    mat = csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))

    def sources(p: Path) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        """Rectangle centres that ``p`` sees (those of the rectangles it touches, within TOL)."""
        i, j = int(np.searchsorted(xs, p[0])), int(np.searchsorted(ys, p[1]))
        ids = sorted({int(rid[jj, ii]) for jj in (j - 1, j, j + 1) for ii in (i - 1, i, i + 1) if 0 <= jj < ny and 0 <= ii < nx} - {-1})
        near = np.array(ids, dtype=np.intp)
        if len(near) == 0:
            return near, np.zeros(0)
        near = near[geo.segments_free(np.repeat(p[None], len(near), axis=0), points[near])]
        return near, np.hypot(*(points[near] - p).T)

    out = []
    for p in (start, goal):
        src, off = sources(p)
        if len(src) == 0:
            return None
        # a virtual source node joined to the visible centres by their distances
        m = n + 1
        aug = csr_matrix(
            (np.concatenate([mat.data, off]), (np.concatenate([mat.tocoo().row, np.full(len(src), n)]), np.concatenate([mat.indices, src]))),
            shape=(m, m),
        )
        dist, pred = dijkstra(aug, directed=True, indices=n, return_predecessors=True)
        succ = np.where((pred >= 0) & (pred != n), pred, np.arange(m))[:n]
        out.append((dist[:n], succ))
    (ds, ss), (dg, sg) = out
    return _Fields.make(points, ds, dg, ss, sg)


class _EnhancedGenerator:
    """Random feasible paths from the distance fields (the enhanced generation algorithm).

    A random path is the roadmap's shortest path through a random via node whose detour
    (``d_start + d_goal`` over the optimum) is at most ``spread`` of the optimum: every
    such path is feasible, and different via nodes pass obstacles on different sides.
    Each is then simplified (visibility Douglas–Peucker).
    """

    def __init__(self, geo: Geometry, fields: _Fields, start: Path, goal: Path, spread: float, rng: np.random.Generator) -> None:
        self.geo, self.fields, self.start, self.goal, self.rng = geo, fields, start, goal, rng
        limit = fields.best * (1.0 + spread) + 1e-9
        self.candidates = np.flatnonzero(fields.total <= limit)
        self.corners = corner_index(geo)

    def route(self, nodes: list[int]) -> Path:
        """start → roadmap nodes → goal, without the cells in the middle of straight runs."""
        return _turns(np.vstack([self.start, self.fields.points[nodes], self.goal]))

    def first(self) -> Path:
        """The roadmap's shortest route: feasible, and no longer than the grid optimum."""
        return self.route(self.fields.via_nodes(int(np.argmin(self.fields.total))))

    def draw(self, n: int) -> list[Path]:
        """Up to ``n`` random paths through distinct via nodes, each off the earlier ones' routes.

        A via node on an already drawn route mostly reproduces that route, so nodes of
        drawn routes are skipped: the draws spread over the corridor of near-optimal
        routes instead of repeating the best one.
        """
        covered = np.zeros(len(self.fields.points), dtype=bool)
        out: list[Path] = []
        for v in self.rng.permutation(self.candidates).tolist():
            if len(out) >= n:
                break
            if covered[v]:
                continue
            ids = self.fields.via_nodes(v)
            covered[ids] = True
            out.append(self.route(ids))
        return out

    def polish(self, paths: list[Path], stop: Callable[[], bool] | None = None) -> list[Path]:
        """Simplify (visibility Douglas–Peucker) and drop repeated shapes.

        Routes over the corner roadmap are already chains of visibility-graph edges that
        bend at corners: they are kept as they are (the long chords of Douglas–Peucker
        would cost more than the whole search).
        """
        if self.fields.corners:
            return _distinct(paths)
        return _distinct(simplify_many(self.geo, paths, stop=stop))

    def smooth(self, kids: list[Kid]) -> list[Path]:
        """Offspring clean-up: cut the corner each makes at its crossover point."""
        return _mend(self.geo, kids)


def _turns(path: Path) -> Path:
    """Drop the vertices in the middle of straight runs (a grid path's cells between its turns)."""
    path = dedupe(path)
    if len(path) <= 2:
        return path
    d = np.diff(path, axis=0)
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = (d[:-1] * d[1:]).sum(axis=1)
    keep = np.ones(len(path), dtype=bool)
    keep[1:-1] = (np.abs(cross) > 1e-12) | (dot <= 0)
    return path[keep]


def _key(path: Path) -> bytes:
    """Identity of a path shape (vertices rounded well below any cell size)."""
    return np.round(path, 6).tobytes()


def _distinct(paths: list[Path], seen: set[bytes] | None = None) -> list[Path]:
    seen = set() if seen is None else seen
    out = []
    for p in paths:
        k = _key(p)
        if k not in seen:
            seen.add(k)
            out.append(p)
    return out


def _crossings(a: Path, b: Path) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """Points where polylines ``a`` and ``b`` meet: segment of a, segment of b, point.

    Includes shared vertices, excludes the common start and goal. Cutting both paths at
    such a point and swapping tails gives two offspring made of feasible pieces.
    """
    return _crossings_kernel(np.ascontiguousarray(a, dtype=np.float64), np.ascontiguousarray(b, dtype=np.float64))


@nb.njit(cache=True, nogil=True)
def _crossings_kernel(a, b):
    """:func:`_crossings`, compiled: every pair of segments, in row-major order, with the
    arithmetic of the outer-product form it replaced (the same floats)."""
    na, nb_ = a.shape[0] - 1, b.shape[0] - 1
    eps = 1e-9
    ii = np.empty(max(na * nb_, 0), dtype=np.intp)
    jj = np.empty(max(na * nb_, 0), dtype=np.intp)
    xs = np.empty((max(na * nb_, 0), 2))
    k = 0
    for i in range(na):
        px, py = a[i, 0], a[i, 1]
        rx, ry = a[i + 1, 0] - px, a[i + 1, 1] - py
        for j in range(nb_):
            qx, qy = b[j, 0], b[j, 1]
            sx, sy = b[j + 1, 0] - qx, b[j + 1, 1] - qy
            rxs = rx * sy - ry * sx
            if abs(rxs) <= 1e-12:
                continue
            qpx = px - qx
            qpy = py - qy
            t = (qpy * sx - qpx * sy) / rxs
            u = (qpy * rx - qpx * ry) / rxs
            if not (t >= -eps and t <= 1 + eps and u >= -eps and u <= 1 + eps):
                continue
            tc = min(max(t, 0.0), 1.0)
            x = px + tc * rx
            y = py + tc * ry
            if max(abs(x - a[0, 0]), abs(y - a[0, 1])) <= 1e-7 or max(abs(x - a[-1, 0]), abs(y - a[-1, 1])) <= 1e-7:
                continue
            ii[k], jj[k], xs[k, 0], xs[k, 1] = i, j, x, y
            k += 1
    return ii[:k], jj[:k], xs[:k]


def _close_pairs(a: Path, b: Path, radius: float) -> list[tuple[int, int]]:
    """Interior vertex pairs (i of a, j of b) closer than ``radius``: candidate joins."""
    if len(a) < 3 or len(b) < 3:
        return []
    d = np.hypot(*(a[1:-1, None, :] - b[None, 1:-1, :]).transpose(2, 0, 1))
    ii, jj = np.nonzero(d <= radius)
    return [(int(i) + 1, int(j) + 1) for i, j in zip(ii, jj)]


Kid = tuple[Path, int, int]
"""An offspring and the span ``[lo, hi]`` of its vertices at the crossover point."""


def _crossover(geo: Geometry, pairs: list[tuple[Path, Path]], rng: np.random.Generator, radius: float) -> list[tuple[Kid, Kid] | None]:
    """Single-point crossover where parents meet (or come within ``radius`` and see each other).

    For each pair the crossing point is chosen at random among the places the parents
    meet; failing those, among close vertex pairs whose joining segment is feasible (all
    joins of the generation checked in one call). ``None``: the pair cannot be crossed.
    """
    out: list[tuple[Kid, Kid] | None] = [None] * len(pairs)
    joins: list[tuple[int, int, int]] = []
    for k, (a, b) in enumerate(pairs):
        ci, cj, cx = _crossings(a, b)
        if len(ci):
            h = int(rng.integers(len(ci)))
            i, j, x = int(ci[h]), int(cj[h]), cx[h : h + 1]
            out[k] = (_splice(a[: i + 1], x, b[j + 1 :]), _splice(b[: j + 1], x, a[i + 1 :]))
        else:
            joins += [(k, i, j) for i, j in _close_pairs(a, b, radius)]
    if joins:
        pa = np.array([pairs[k][0][i] for k, i, _ in joins])
        pb = np.array([pairs[k][1][j] for k, _, j in joins])
        ok = geo.segments_free(pa, pb)
        by_pair: dict[int, list[tuple[int, int]]] = {}
        for (k, i, j), good in zip(joins, ok):
            if good:
                by_pair.setdefault(k, []).append((i, j))
        for k, opts in by_pair.items():
            i, j = opts[int(rng.integers(len(opts)))]
            a, b = pairs[k]
            out[k] = (_splice(a[: i + 1], b[j : j + 1], b[j + 1 :], True), _splice(b[: j + 1], a[i : i + 1], a[i + 1 :], True))
    return out


def _splice(head: Path, point: Path, tail: Path, join: bool = False) -> Kid:
    """``head + point + tail`` without repeated points, and the span of the crossover.

    The span is the crossing point itself, or for a ``join`` both ends of the joining
    segment ``head[-1] → point``.
    """
    if not join and np.abs(head[-1] - point[0]).max() <= TOL:
        head = head[:-1]
    if len(tail) and np.abs(tail[0] - point[0]).max() <= TOL:
        tail = tail[1:]
    path = np.vstack([head, point, tail])
    at = len(head)
    return path, (at - 1 if join else at), at


def _mend(geo: Geometry, kids: list[Kid], reach: int = 3) -> list[Path]:
    """Cut the corner an offspring makes at its crossover point (one feasibility call for all).

    Tries chords from up to ``reach`` vertices before the crossover span to up to
    ``reach`` after it and keeps the feasible one that saves the most length.
    """
    tries: list[tuple[int, int, int]] = []
    for k, (p, lo, hi) in enumerate(kids):
        for i in range(max(lo - reach, 0), lo):
            for j in range(hi + 1, min(hi + reach, len(p) - 1) + 1):
                tries.append((k, i, j))
    if not tries:
        return [p for p, _, _ in kids]
    a = np.array([kids[k][0][i] for k, i, _ in tries])
    b = np.array([kids[k][0][j] for k, _, j in tries])
    ok = geo.segments_free(a, b)
    cum = {k: np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(kids[k][0], axis=0).T))]) for k in {t[0] for t in tries}}
    chord = np.hypot(*(b - a).T)
    best: dict[int, tuple[float, int, int]] = {}
    for (k, i, j), good, c in zip(tries, ok.tolist(), chord.tolist()):
        if not good:
            continue
        saving = cum[k][j] - cum[k][i] - c
        if saving > 1e-12 and saving > best.get(k, (0.0, 0, 0))[0]:
            best[k] = (saving, i, j)
    out = []
    for k, (p, _, _) in enumerate(kids):
        if k in best:
            _, i, j = best[k]
            p = np.vstack([p[: i + 1], p[j:]])
        out.append(p)
    return out


def _solve_enhanced(problem: Problem, params: Params, ctx: SearchContext) -> SolverOutput:
    """MGA* with field-drawn paths, meeting-point crossover and taut paths (see module docstring)."""
    stop = ctx.stop_reason()
    if stop in (StopReason.DEADLINE, StopReason.CANCELLED):
        return SolverOutput(None, stopped=stop)
    geo = problem.geometry  # the exact test, compiled: many small checks are cheap
    start, goal = np.array(problem.start), np.array(problem.goal)

    fields = None
    mesh = params.roadmap == "mesh" or (params.roadmap == "auto" and geo.grid.size >= LARGE_CELLS)
    graph = corner_graph(geo, build_stop(ctx)) if params.roadmap == "corners" else None
    if mesh or graph is not None:  # enhanced: the corners of a prepared structure as the roadmap
        if geo.segments_free(start[None], goal[None])[0]:
            ctx.end_iteration(path_length(np.array([start, goal])), 1)
            return SolverOutput(np.array([start, goal]))  # no corner between them: the straight line
        if mesh:
            stop_fields = build_stop(ctx)
            fields = _mesh_fields(geo, start, goal, params.spread, lambda: "stopped" if stop_fields() else None)
        elif graph is not None:
            fields = _corner_fields(graph, start, goal, params.spread)
    if fields is None:
        fields = _cell_fields(geo, start, goal)
    if fields is None:  # no cell-centre route (a gap too narrow for centres, or closed)
        fields = _rect_fields(geo, start, goal)
    if fields is None:
        return SolverOutput(None, message="the start and the goal are not connected (closed environment)")

    gen = _EnhancedGenerator(geo, fields, start, goal, params.spread, ctx.rng)
    first = gen.first()  # feasible from here on: every stop returns a path

    def halted() -> bool:  # deadline or cancel (an iteration cap only ends the loop)
        return ctx.stop_reason() in (StopReason.DEADLINE, StopReason.CANCELLED)

    stop = ctx.stop_reason()
    if stop in (StopReason.DEADLINE, StopReason.CANCELLED):
        return SolverOutput(first, stopped=stop)

    # §3.2 / §3.7 initial population: the grid optimum plus random via-node paths,
    # simplified; only distinct shapes count toward the desired population size.
    drawn = [first] + gen.draw(params.population - 1)
    ctx.count(len(drawn))
    pop = gen.polish(drawn, stop=halted)
    keys = [_key(p) for p in pop]
    archive = dict(zip(keys, pop))  # every distinct path generated so far
    lengths = np.array([path_length(p) for p in pop])
    radius = 2.0 + geo.clearance

    for _ in range(params.iterations):
        stop = ctx.stop_reason()
        if stop is not None:
            break
        order = np.argsort(lengths, kind="stable")  # by fitness 1 / length (eq. 5)
        pop, keys, lengths = [pop[i] for i in order], [keys[i] for i in order], lengths[order]
        # §3.5 elitism and no selection; §3.6 every non-elite path is a crossover
        # candidate with probability Pc; candidates pair up in fitness order.
        rest = np.arange(1, len(pop))
        cand = rest[ctx.rng.random(len(rest)) < params.crossover_probability]
        if len(cand) % 2 and len(pop) > 1:
            cand = np.append(cand, 0)  # enhanced: the elite may lend genes (it stays as it is)
        slots = [(int(cand[i]), int(cand[i + 1])) for i in range(0, len(cand) - 1, 2)]
        kids = _crossover(geo, [(pop[a], pop[b]) for a, b in slots], ctx.rng, radius)
        flat: list[Kid] = []
        where: list[int] = []
        for (a, b), kk in zip(slots, kids):
            if kk is not None:
                for slot, kid in zip((a, b), kk):
                    if slot != 0:  # elitism: the best path never changes
                        flat.append(kid)
                        where.append(slot)
        ctx.count(len(flat))
        if flat:
            for slot, mended in zip(where, gen.smooth(flat)):
                pop[slot], keys[slot], lengths[slot] = mended, _key(mended), path_length(mended)
                archive.setdefault(keys[slot], mended)
            _diversify(pop, keys, lengths, archive, ctx.rng)
        ctx.end_iteration(float(lengths.min()), len(pop))

    order = np.argsort(lengths, kind="stable")
    if stop in (StopReason.DEADLINE, StopReason.CANCELLED) or not params.refine or fields.corners:
        # On the corner roadmap the elite is the graph's shortest route, which is the
        # any-angle optimum (see the module docstring): no refinement can shorten it.
        return SolverOutput(pop[int(order[0])], stopped=stop)
    # Final pass: the best few of the last generation pulled taut (a longer path may lie
    # in a shorter homotopy class), then the shortest of them; a deadline meanwhile
    # keeps what is done.
    finalists = [pop[int(i)] for i in order[: params.finalists]]
    top = refine_many(geo, finalists, corners=gen.corners, stop=halted)
    late = ctx.stop_reason()
    return SolverOutput(min(top, key=path_length), stopped=late if late in (StopReason.DEADLINE, StopReason.CANCELLED) else stop)



def _diversify(
    pop: list[Path], keys: list[bytes], lengths: NDArray[np.float64], archive: dict[bytes, Path], rng: np.random.Generator
) -> None:
    """Enhanced §3.7: a duplicate in the population gives way to a generated path not in it.

    The offspring are feasible by construction, so there are no infeasible ones to
    replace; duplicates (stagnation) are replaced instead, by paths from the archive of
    everything generated so far that the population has lost.
    """
    present: set[bytes] = set()
    dup = []
    for i, k in enumerate(keys):
        if k in present:
            dup.append(i)
        present.add(k)
    if not dup:
        return
    spare = [k for k in archive if k not in present]
    if not spare:
        return
    for i, s in zip(dup, rng.permutation(len(spare))[: len(dup)].tolist()):
        k = spare[s]
        pop[i], keys[i], lengths[i] = archive[k], k, path_length(archive[k])
