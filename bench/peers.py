"""Section 3: our ``astar`` side by side with PyPI peers on the same maps, in the same process.

* ``pathfinding`` (pure Python) A* with ``DiagonalMovement.only_when_no_obstacle``: the
  MovingAI convention (a diagonal step needs both orthogonal cells free), so its lengths
  should equal ours.
* ``pyastar2d`` (C++) with ``allow_diagonal=True``: it lets a diagonal step cut a blocked
  corner and charges a diagonal step like a straight one, so its paths may be infeasible
  under docs/design.md §1 and its lengths differ; both are reported, not hidden.
* ``scipy.sparse.csgraph.dijkstra`` (C) from the start on the same 8-connected graph (no
  corner cutting): single-source, no early exit. Building the graph is timed separately.

Per query the tools alternate (ours, pyastar2d, scipy, ours, ...) so that noise hits them
alike; each time is a median over repetitions and each ratio a median over queries.
Grid/graph construction for the peers is excluded from their times, as map preparation
is excluded from ours.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from planners import path_length

from .cases import MOVINGAI, Case, movingai_cases, prepare, preset_case, random_case
from .record import Config, Recorder
from .runs import Planner, catalogue, ensure_warm, run
from .stats import fmt_pct, fmt_s, fmt_x, median

__all__ = ["PF_MIN_SPEEDUP", "SCIPY_MAX_RATIO", "grid_graph_8", "run_peers"]

PF_MIN_SPEEDUP = 10.0
SCIPY_MAX_RATIO = 2.0
LEN_TOL = 1e-6
SQRT2 = math.sqrt(2.0)


def grid_graph_8(blocked: np.ndarray) -> csr_matrix:
    """The MovingAI 8-connected graph on cell centres: diagonals need both orthogonal cells free."""
    h, w = blocked.shape
    free = ~blocked
    idx = np.arange(h * w).reshape(h, w)
    rows, cols, vals = [], [], []
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        ys, xs = np.mgrid[0:h, 0:w]
        nx, ny = xs + dx, ys + dy
        ok = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
        ok[ok] &= free[ys[ok], xs[ok]] & free[ny[ok], nx[ok]]
        if dx and dy:
            ok[ok] &= free[ys[ok], nx[ok]] & free[ny[ok], xs[ok]]
        rows.append(idx[ok])
        cols.append(idx[ny[ok], nx[ok]])
        vals.append(np.full(int(ok.sum()), SQRT2 if dx and dy else 1.0))
    return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(h * w, h * w))


@dataclass
class _MapTools:
    """Per-map structures the peers need, built once and timed."""

    pf_grid: object | None
    pf_build_s: float | None
    weights: np.ndarray
    graph: csr_matrix
    graph_build_s: float


def _tools(case: Case, with_pf: bool) -> _MapTools:
    blocked = np.asarray(case.problem.grid, dtype=bool)
    pf_grid, pf_s = None, None
    if with_pf:
        from pathfinding.core.grid import Grid

        t0 = time.perf_counter()
        pf_grid = Grid(matrix=(~blocked).astype(np.int8))
        pf_s = time.perf_counter() - t0
    weights = np.where(blocked, np.inf, 1.0).astype(np.float32)
    t0 = time.perf_counter()
    graph = grid_graph_8(blocked)
    return _MapTools(pf_grid, pf_s, weights, graph, time.perf_counter() - t0)


def _pathfinding(tools: _MapTools, s: tuple[int, int], g: tuple[int, int], cap_s: float) -> tuple[float, float | None, str]:
    """(seconds, length or None, note) of one pathfinding A* call, capped by its own time limit."""
    from pathfinding.core.diagonal_movement import DiagonalMovement
    from pathfinding.finder.a_star import AStarFinder

    grid = tools.pf_grid
    grid.cleanup()  # type: ignore[attr-defined]  # reset node state from the previous query (not timed)
    finder = AStarFinder(diagonal_movement=DiagonalMovement.only_when_no_obstacle, time_limit=cap_s, max_runs=math.inf)
    t0 = time.perf_counter()
    try:
        path, _ = finder.find_path(grid.node(*s), grid.node(*g), grid)  # type: ignore[attr-defined]
    except Exception as exc:  # noqa: BLE001 - ExecutionTimeException at the cap
        return time.perf_counter() - t0, None, f"pathfinding stopped: {type(exc).__name__}"
    dt = time.perf_counter() - t0
    if not path:
        return dt, None, "pathfinding found no path"
    return dt, path_length(np.array([[n.x, n.y] for n in path], dtype=float)), ""


@dataclass
class _Row:
    ours: list[float] = field(default_factory=list)
    pf: list[float] = field(default_factory=list)
    pf_ratio: list[float] = field(default_factory=list)
    pf_capped: int = 0
    pf_same: int = 0
    pf_n: int = 0
    pya: list[float] = field(default_factory=list)
    pya_ratio: list[float] = field(default_factory=list)
    pya_same: int = 0
    pya_feasible: int = 0
    pya_shorter: int = 0
    pya_n: int = 0
    sp: list[float] = field(default_factory=list)
    sp_ratio: list[float] = field(default_factory=list)
    sp_same: int = 0
    sp_n: int = 0
    graph_s: list[float] = field(default_factory=list)
    pf_build_s: list[float] = field(default_factory=list)
    notes: set[str] = field(default_factory=set)


@dataclass
class _Group:
    name: str
    cases: Callable[[], list[Case]]
    reps: int
    pf: bool
    pf_cap_s: float
    pf_note: str = ""


def _groups(quick: bool) -> list[_Group]:
    q = quick
    n_lines = 5 if q else 50
    out = [
        _Group("paper-env1", lambda: [preset_case("paper-env1")], 5 if q else 21, True, 30),
        _Group("paper-env2", lambda: [preset_case("paper-env2")], 5 if q else 21, True, 30),
    ]
    for name, scen in MOVINGAI:
        out.append(_Group(name, (lambda name=name, scen=scen: movingai_cases(name, scen, n_lines)), 3 if q else 5, True, 30))
    out += [
        _Group("random-64²", lambda: [random_case(64, s) for s in range(2 if q else 5)], 3 if q else 7, True, 30),
        _Group("random-256²", lambda: [random_case(256, s) for s in range(1 if q else 3)], 3 if q else 5, True, 60),
        _Group(
            "random-1024²", lambda: [random_case(1024, 0)], 3 if q else 5, not q, 300,
            "quick run: pathfinding skipped on 1024² (pure Python); see the 256² row" if q else "",
        ),
    ]
    return out


def run_peers(cfg: Config, rec: Recorder) -> None:
    q = cfg.quick
    _, missing = catalogue()
    ensure_warm()
    try:
        import pathfinding  # noqa: F401
        has_pf = True
    except ImportError:
        has_pf = False
    try:
        import pyastar2d
    except ImportError:
        pyastar2d = None  # type: ignore[assignment]
    if "astar" in missing:
        rec.text(f"not available: `planners.grid.astar` does not import ({missing['astar']}); the peers are timed alone below.")
    rec.text(
        "*X / ours* is the peer's time divided by our `astar`'s on the same query (higher: ours is faster), "
        "except *ours / scipy* (lower: ours is faster). *same length*: within 1e-6 of our `astar`. "
        "pyastar2d's *feasible*: its path (cell centres) passes our exact feasibility test. pyastar2d lets a diagonal "
        "step pass a blocked cell's corner: MovingAI (and our `astar`) forbid that; our geometry accepts it when only one "
        "of the two orthogonal cells is blocked (the path touches the corner) and rejects it at a pinch point (both "
        "blocked). It also charges a diagonal step like a straight one, so its paths and lengths differ from ours."
    )
    table = rec.table(
        "astar vs pathfinding, pyastar2d and scipy.sparse.csgraph.dijkstra",
        ["Map", "Queries", "astar (ours)", "pathfinding", "pathfinding / ours", "pf same length",
         "pyastar2d", "pyastar2d / ours", "pya same length", "pya feasible", "scipy dijkstra", "ours / scipy", "scipy same length",
         "scipy graph build", "pf grid build", "Notes"],
    )
    have_ours = "astar" not in missing
    rows: dict[str, _Row] = {}
    for group in _groups(q):
        if rec.budget.expired():
            table.add(group.name, 0, *["—"] * 13, "not run: section budget spent")
            continue
        try:
            cases = group.cases()
        except Exception as exc:  # noqa: BLE001
            table.add(group.name, 0, *["—"] * 13, f"not available: {type(exc).__name__}: {exc}")
            continue
        row = rows.setdefault(group.name, _Row())
        if group.pf_note:
            row.notes.add(group.pf_note)
        tools_by_map: dict[int, _MapTools] = {}
        for case in cases:
            if rec.budget.expired():
                row.notes.add("cut by the section budget")
                break
            prepare(case.problem)
            key = id(case.problem.geometry)
            if key not in tools_by_map:
                tools_by_map[key] = _tools(case, has_pf and group.pf)
                row.graph_s.append(tools_by_map[key].graph_build_s)
                if tools_by_map[key].pf_build_s is not None:
                    row.pf_build_s.append(tools_by_map[key].pf_build_s)
            tools = tools_by_map[key]
            s = tuple(round(v) for v in case.problem.start)
            g = tuple(round(v) for v in case.problem.goal)
            w = case.problem.width
            ours_t, pya_t, sp_t = [], [], []
            ours_len = pya_path = sp_len = None
            for _ in range(group.reps):
                if have_ours:
                    r = run(case.problem, Planner("astar"), timeout_s=60.0)
                    ours_t.append(r.seconds)
                    ours_len = r.length
                if pyastar2d is not None:
                    t0 = time.perf_counter()
                    p = pyastar2d.astar_path(tools.weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True)
                    pya_t.append(time.perf_counter() - t0)
                    pya_path = p
                t0 = time.perf_counter()
                dist = dijkstra(tools.graph, directed=True, indices=s[1] * w + s[0])
                sp_t.append(time.perf_counter() - t0)
                sp_len = float(dist[g[1] * w + g[0]])
            t_ours = median(ours_t)
            if t_ours is not None:
                row.ours.append(t_ours)
            if pya_t:
                t = median(pya_t)
                row.pya.append(t)
                if t_ours:
                    row.pya_ratio.append(t / t_ours)
                row.pya_n += 1
                if pya_path is not None and len(pya_path):
                    xy = np.asarray(pya_path, dtype=float)[:, ::-1]
                    plen = path_length(xy)
                    row.pya_feasible += int(case.problem.geometry.path_free(xy))
                    if ours_len is not None:
                        row.pya_same += int(abs(plen - ours_len) <= LEN_TOL)
                        row.pya_shorter += int(plen < ours_len - LEN_TOL)
            t = median(sp_t)
            row.sp.append(t)
            row.sp_n += 1
            if t_ours and t:
                row.sp_ratio.append(t_ours / t)
            if ours_len is not None and math.isfinite(sp_len):
                row.sp_same += int(abs(sp_len - ours_len) <= LEN_TOL)
            if tools.pf_grid is not None and not rec.budget.expired():
                dt, plen, note = _pathfinding(tools, s, g, group.pf_cap_s)
                row.pf_n += 1
                row.pf.append(dt)
                if note:
                    row.notes.add(note)
                    row.pf_capped += int("stopped" in note)
                if t_ours:
                    row.pf_ratio.append(dt / t_ours)
                if plen is not None and ours_len is not None:
                    row.pf_same += int(abs(plen - ours_len) <= LEN_TOL)
        n = len(cases)
        if row.pya_n and row.pya_shorter:
            row.notes.add(f"pyastar2d shorter than ours on {row.pya_shorter} (corner cutting)")
        pf_ratio = fmt_x(median(row.pf_ratio))
        if row.pf_capped:
            pf_ratio = "≥ " + pf_ratio
        table.add(
            group.name, n, fmt_s(median(row.ours)),
            fmt_s(median(row.pf)) if row.pf_n else ("— (not installed)" if not has_pf else "—"), pf_ratio,
            fmt_pct(row.pf_same, row.pf_n) if have_ours else "—",
            fmt_s(median(row.pya)) if row.pya_n else "— (not installed)", fmt_x(median(row.pya_ratio)),
            fmt_pct(row.pya_same, row.pya_n) if have_ours else "—", fmt_pct(row.pya_feasible, row.pya_n),
            fmt_s(median(row.sp)), fmt_x(median(row.sp_ratio)), fmt_pct(row.sp_same, row.sp_n) if have_ours else "—",
            fmt_s(median(row.graph_s)), fmt_s(median(row.pf_build_s)), "; ".join(sorted(row.notes)),
        )
    _targets(cfg, rec, rows, have_ours, missing.get("astar"))


def _targets(cfg: Config, rec: Recorder, rows: dict[str, _Row], have_ours: bool, why: str | None) -> None:
    big = rows.get("random-1024²")
    if not have_ours or big is None or not big.ours:
        reason = f"planners.grid.astar not available ({why})" if not have_ours else "1024² row not measured (section budget)"
        rec.target("astar-pathfinding", reason, None)
        rec.target("astar-scipy", reason, None)
        return
    partial = "quick run" if cfg.quick else None
    src, name = big, "1024²"
    if not big.pf_ratio and "random-256²" in rows and rows["random-256²"].pf_ratio:
        src, name = rows["random-256²"], "256² (pathfinding not run on 1024² in this run)"
        partial = partial or "measured on 256²"
    pf = median(src.pf_ratio)
    if pf is None:
        rec.target("astar-pathfinding", "pathfinding not measured", None)
    else:
        lower = "≥ " if src.pf_capped else ""
        rec.target(
            "astar-pathfinding",
            f"random {name}: astar {fmt_s(median(src.ours))}, pathfinding {fmt_s(median(src.pf))}: {lower}{fmt_x(pf)} faster "
            f"(target ≥ {PF_MIN_SPEEDUP:g}×); same length {fmt_pct(src.pf_same, src.pf_n)}",
            pf >= PF_MIN_SPEEDUP, partial,
        )
    sp = median(big.sp_ratio)
    pya = (
        f"; pyastar2d {fmt_s(median(big.pya))} ({fmt_x(median(big.pya_ratio))} of ours), its paths feasible under our test "
        f"{fmt_pct(big.pya_feasible, big.pya_n)}, same length {fmt_pct(big.pya_same, big.pya_n)}"
        if big.pya_n else "; pyastar2d not installed"
    )
    rec.target(
        "astar-scipy",
        f"random 1024²: astar {fmt_s(median(big.ours))}, scipy dijkstra {fmt_s(median(big.sp))}: astar/scipy {fmt_x(sp)} "
        f"(target ≤ {SCIPY_MAX_RATIO:g}×){pya}",
        sp is not None and sp <= SCIPY_MAX_RATIO, "quick run" if cfg.quick else None,
    )
