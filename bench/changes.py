"""Maps that change (issue 24): ``PATCH /maps/{id}`` and the first exact query after it.

One ``gridplan serve`` (temporary SQLite, default local pool). On a 1024² map (the generated
street and game maps of :mod:`bench.bigmaps`: no map of ``../shared/data`` is 1024²), the root
version is uploaded and planned on once (a fleet in operation: its map is prepared). Then,
again and again, a 100-cell change (a 10 x 10 rectangle, blocked, somewhere seeded) is
PATCHed onto the latest version, and the next ``exact`` query on the new version is timed
from the moment the PATCH returned. Side by side: preparing the same grid from scratch in
this process (``Problem.create`` and the navigation mesh, what a worker does for a map it has
not seen), and the old way of changing a map: uploading the whole grid again. Last, 1,000
exact queries on the final version in one ``POST /plans`` against ``planners.plan`` on that
grid prepared from scratch here (lengths within 1e-9, no path exactly where there is none).
"""

from __future__ import annotations

import gzip
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from planners import PlanningError, Problem, plan
from planners.anyangle.polyanya import Mesh, build_mesh, repair_mesh
from planners.geometry import Geometry

from .bigmaps import game_map, street_map
from .fleet import _finished, _free_points, _movingai_text, _store
from .rawhttp import BlockingRawClient
from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import Server, _uptime
from .stats import fmt_s, p95

__all__ = ["SECTIONS", "run_changes"]

PATCH_P95_MAX_S = 0.050
NEXT_EXACT_P95_MAX_S = 0.010
SPEEDUP_MIN = 10.0
AGREE_MAX = 1e-9
QUERIES = 1000


def _change(grid: np.ndarray, rng: np.random.Generator) -> tuple[dict[str, Any], np.ndarray]:
    """A 10 x 10 blocked rectangle (100 cells) at a seeded place, and the grid it gives."""
    h, w = grid.shape
    x0, y0 = int(rng.integers(0, w - 10)), int(rng.integers(0, h - 10))
    out = grid.copy()
    out[y0 : y0 + 10, x0 : x0 + 10] = True
    return {"units": "cells", "changes": [{"rect": [x0, y0, x0 + 9, y0 + 9], "blocked": True}]}, out


class _Pairs:
    """Random pairs of free cells of a map's latest version, drawn from the first version's free
    cells (a change blocks a few): no map-sized work on the client between timed requests. That
    work (``np.argwhere`` over 1M cells, 16 MB) ran on the server's machine and made the next
    request 1.5-2.5 ms slower (measured: 6.5 ms p50 against 3.9-5.3 ms with the pairs drawn
    beforehand): the client's traffic through the shared caches, not the service."""

    def __init__(self, grid: np.ndarray, rng: np.random.Generator) -> None:
        self.free, self.rng = np.argwhere(~grid), rng

    def __call__(self, current: np.ndarray) -> tuple[list[float], list[float]]:
        while True:
            a, b = self.free[self.rng.integers(len(self.free), size=2)]
            if not current[a[0], a[1]] and not current[b[0], b[1]]:
                return [float(a[1]), float(a[0])], [float(b[1]), float(b[0])]


def _exact(c: BlockingRawClient, map_id: str, s: list[float], g: list[float]) -> tuple[float, float]:
    """One exact POST /plan: seconds client-seen, and the job's planning_s."""
    t0 = time.perf_counter()
    job = c.request("POST", "/plan", {"map": {"id": map_id}, "start": s, "goal": g, "algorithm": "exact"})
    took = time.perf_counter() - t0
    if job.status_code not in (200, 422):  # 422: closed_environment (the pair is not connected), an answer too
        raise RuntimeError(f"POST /plan answered {job.status_code}: {job.content[:200]!r}")
    return took, float(job.json().get("timings", {}).get("planning_s") or 0.0)


def _patched(c: BlockingRawClient, body: dict[str, Any], map_id: str, times: list[float]) -> str:
    """PATCH a change onto ``map_id``: the new version's id (the seconds appended to ``times``)."""
    t0 = time.perf_counter()
    r = c.request("PATCH", f"/maps/{map_id}", body)
    times.append(time.perf_counter() - t0)
    if r.status_code not in (200, 201):
        raise RuntimeError(f"PATCH answered {r.status_code}: {r.content[:200]!r}")
    return str(r.json()["id"])


def _from_scratch(grid: np.ndarray, s: list[float], g: list[float]) -> tuple[float, Mesh]:
    """Seconds to prepare ``grid`` for exact queries in this process (the problem, its geometry and
    the mesh), and the mesh."""
    t0 = time.perf_counter()
    problem = Problem.create(grid, s, g, 0.0, max_cells=None)
    mesh = build_mesh(problem.geometry)
    return time.perf_counter() - t0, mesh


def _repair_vs_scratch(
    grid: np.ndarray, rng: np.random.Generator, rounds: int, keep: bool
) -> tuple[list[float], list[float]]:
    """In this process, ``rounds`` 100-cell changes in a row: seconds to repair each version's mesh
    from the one before (its geometry included) and to prepare it from scratch, side by side.

    ``keep``: every mesh stays alive, as a worker's cache keeps a map's versions (each new one
    then lands in freshly mapped memory, whose page faults cost milliseconds per 10 MB here);
    else each is dropped at once (its memory is reused: the best case for both sides)."""
    mesh = build_mesh(Geometry(grid))
    pair = _Pairs(grid, rng)
    repairs, scratch, held = [], [], []
    for _ in range(rounds):
        body, grid = _change(grid, rng)
        x0, y0, x1, y1 = body["changes"][0]["rect"]
        cells = (x0, y0, x1, y1)  # what a PATCH hands its worker: the box of the change
        t0 = time.perf_counter()
        repaired = repair_mesh(mesh, Geometry(grid), cells)
        repairs.append(time.perf_counter() - t0)
        seconds, built = _from_scratch(grid, *pair(grid))
        scratch.append(seconds)
        if keep:
            held += [mesh, built]
        mesh = repaired
    return repairs, scratch


def run_changes(cfg: Config, rec: Recorder) -> None:
    rec.text(f"Load at start: `{_uptime()}` (2 cores, shared).")
    maps = [("street-1024 (seed 0)", street_map(1024, 0))]
    if not cfg.quick:
        maps.append(("game-1024 (seed 0)", game_map(1024, 0)))
    rounds = 8 if cfg.quick else 30
    timing = rec.table(
        f"A 100-cell change on a 1024² map, {rounds} times in a row (each PATCH on the latest version); client-seen",
        ["Map", "PATCH p50", "PATCH p95", "Next exact p50", "Next exact p95", "  planning_s p50",
         "Exact 0.2 s later p50", "Exact 0.2 s later p95", "  planning_s p50", "Warm exact p50",
         "From scratch p50", "Whole upload p50"],
    )  # fmt: skip
    local = rec.table(
        "The mesh repaired around each change against the map prepared from scratch, in this process (same grids, "
        "alternating)",
        ["Map", "Meshes", "Changes", "Repair p50", "Repair p95", "From scratch p50", "From scratch ÷ repair (median)"],
    )
    local.note(
        "Dropped: each mesh is freed at once, so the next one reuses its memory (the best case for both sides). "
        "Kept: every mesh stays alive, as a worker's cache keeps a map's versions; each new mesh then lands in "
        "freshly mapped memory. The versions' meshes share their two map-sized grids (VersionedGrid), so a repair "
        "writes only what it changes there."
    )
    agree = rec.table(
        f"{QUERIES} exact queries on the last version (one POST /plans) against the grid prepared from scratch here",
        ["Map", "Compared", "Worst |Δ length|", "No path on one side only"],
    )
    patch_rows: list[tuple[str, float]] = []
    next_rows: list[tuple[str, float]] = []
    speed_rows: list[tuple[str, float]] = []
    later_rows: list[tuple[str, float]] = []
    repair_rows: list[tuple[str, float]] = []
    for name, grid in maps:
        for keep in (False, True):
            repairs, scratch_here = _repair_vs_scratch(grid, np.random.default_rng(25), rounds, keep)
            ratio = statistics.median([b / a for a, b in zip(repairs, scratch_here, strict=True)])
            local.add(name, "kept" if keep else "dropped", rounds, fmt_s(statistics.median(repairs)), fmt_s(p95(repairs)),
                      fmt_s(statistics.median(scratch_here)), f"{ratio:.1f}×")  # fmt: skip
            repair_rows.append((f"{name} ({'kept' if keep else 'dropped'})", ratio))
    agree_ok = True
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-changes-") as d:
        srv = Server(Path(d), name="changes")
        srv.start()
        try:
            lean = BlockingRawClient(srv.base, 600)  # the timed requests (an httpx client adds about 1.5 ms of its own)
            with httpx.Client(base_url=srv.base, timeout=600) as c:
                for name, grid in maps:
                    rng = np.random.default_rng(24)
                    map_id = _store(c, grid)
                    pair = _Pairs(grid, rng)
                    s, g = pair(grid)
                    c.post("/plan", json={"map": {"id": map_id}, "start": s, "goal": g, "algorithm": "exact"})  # prepared
                    patches, nexts, plannings, laters, later_plannings = [], [], [], [], []
                    warms, scratch, uploads = [], [], []
                    current = grid

                    for _ in range(rounds):
                        body, current = _change(current, rng)
                        map_id = _patched(lean, body, map_id, patches)
                        took, planning = _exact(lean, map_id, *pair(current))  # at once
                        nexts.append(took)
                        plannings.append(planning)
                        warms.append(_exact(lean, map_id, *pair(current))[0])  # prepared by now
                        body, current = _change(current, rng)
                        map_id = _patched(lean, body, map_id, patches)
                        time.sleep(0.2)  # a query a moment after the change
                        took, planning = _exact(lean, map_id, *pair(current))
                        laters.append(took)
                        later_plannings.append(planning)
                        scratch.append(_from_scratch(current, *pair(current))[0])
                    for _ in range(3):  # the old way: the whole grid again (its id is the version's: already stored)
                        raw = gzip.compress(json.dumps({"format": "movingai", "text": _movingai_text(current)}).encode())
                        t0 = time.perf_counter()
                        c.post("/maps", content=raw, headers={"Content-Type": "application/json", "Content-Encoding": "gzip"})
                        uploads.append(time.perf_counter() - t0)
                    med = statistics.median
                    p_med, n_med, w_med = med(patches), med(nexts), med(warms)
                    # the old way: upload the whole grid, prepare it from scratch, then a (warm) query
                    old_way = med(uploads) + med(scratch) + w_med
                    speed = old_way / (p_med + n_med)
                    later_rows.append((name, old_way / (p_med + med(laters))))
                    timing.add(name, fmt_s(p_med), fmt_s(p95(patches)), fmt_s(n_med), fmt_s(p95(nexts)),
                               fmt_s(med(plannings)), fmt_s(med(laters)), fmt_s(p95(laters)), fmt_s(med(later_plannings)),
                               fmt_s(w_med), fmt_s(med(scratch)), fmt_s(med(uploads)))  # fmt: skip
                    patch_rows.append((name, float(p95(patches) or 0.0)))
                    next_rows.append((name, float(p95(nexts) or 0.0)))
                    speed_rows.append((name, speed))
                    agree_ok &= _agreement(c, agree, name, map_id, current, QUERIES // (4 if cfg.quick else 1))
        finally:
            lean.close()
            srv.stop()
    timing.note(
        "PATCH and POST /plan are timed on one keep-alive connection of a lean client (bench/rawhttp.py). "
        "Next exact: POST /plan (`exact`, random free cells) on the new version at once after the PATCH's answer; "
        "0.2 s later: the same after a PATCH and a 0.2 s pause; warm: a second query on a version. planning_s: the "
        "job's own planning time. From scratch: Problem.create and the navigation mesh of the grid in this process. "
        "Whole upload: POST /maps of the grid as gzip MovingAI text (already stored: the version has its id). Before it "
        "answers, a PATCH has one idle worker prepare the version (up to 1 s): the worker that holds the parent repairs "
        "the parent's mesh around the change; jobs on that map then go to that worker."
    )
    rec.target_within("changes-patch", "PATCH p95", patch_rows, PATCH_P95_MAX_S, fmt_s)
    rec.target_within("changes-next", "next exact query p95 after the PATCH", next_rows, NEXT_EXACT_P95_MAX_S, fmt_s)
    met = bool(speed_rows) and all(v >= SPEEDUP_MIN for _, v in speed_rows)
    rec.target("changes-speedup", "(whole upload + preparation from scratch + a warm query) ÷ (PATCH + next exact at once): "
               + ("; ".join(f"{n} {v:.1f}×" for n, v in speed_rows) or "not measured")
               + " (with the query 0.2 s after the PATCH: " + "; ".join(f"{n} {v:.1f}×" for n, v in later_rows) + ")",
               met if speed_rows else None)  # fmt: skip
    rec.target("changes-repair", "from scratch ÷ local repair of the mesh (geometry included), median: "
               + "; ".join(f"{n} {v:.1f}×" for n, v in repair_rows) + f" (target ≥ {SPEEDUP_MIN:g}×)",
               all(v >= SPEEDUP_MIN for _, v in repair_rows))  # fmt: skip
    rec.target("changes-agree", "every compared length within 1e-9" if agree_ok else "a length differed (see the table)", agree_ok,
               "quick run: 250 queries" if cfg.quick else None)  # fmt: skip
    rec.text(f"Load at end: `{_uptime()}`.")


def _agreement(c: httpx.Client, t: Any, name: str, map_id: str, grid: np.ndarray, n: int) -> bool:
    pts = _free_points(grid, 2 * n, 31)
    pairs = [(pts[2 * i], pts[2 * i + 1]) for i in range(n)]
    body = {"map": {"id": map_id}, "algorithm": "exact", "pairs": [{"start": s, "goal": g} for s, g in pairs], "timeout_s": 120}
    job = _finished(c, c.post("/plans", json=body, params={"wait": 60}))
    if job.get("status") != "succeeded":
        t.add(name, "failed", str(job.get("error")), "")
        return False
    base = Problem.create(grid, pairs[0][0], pairs[0][1], 0.0, max_cells=None)
    worst, one_sided, compared = 0.0, 0, 0
    for (s, g), got in zip(pairs, job["results"], strict=True):
        try:
            want: float | None = plan(base.with_endpoints(s, g), "exact").length
        except PlanningError:
            want = None
        if (want is None) != (got.get("length") is None):
            one_sided += 1
        elif want is not None:
            worst = max(worst, abs(float(got["length"]) - want))
            compared += 1
    t.add(name, compared, f"{worst:.1e}", one_sided)
    return worst <= AGREE_MAX and one_sided == 0


SECTIONS = [
    SectionSpec(
        "changes",
        "17. Maps that change: versions by PATCH and the next exact query (issue 24)",
        run_changes,
        (300, 120),
        (
            TargetSpec("changes-patch", f"issue 24: PATCH of a 100-cell change on a 1024² map ≤ {PATCH_P95_MAX_S * 1000:g} ms (p95)"),
            TargetSpec("changes-next", f"issue 24: next exact query after the PATCH ≤ {NEXT_EXACT_P95_MAX_S * 1000:g} ms (p95)"),
            TargetSpec("changes-speedup", f"issue 24: PATCH + next query ≥ {SPEEDUP_MIN:g}× faster than uploading and preparing from scratch"),
            TargetSpec("changes-repair", f"issue 24: the mesh repaired locally ≥ {SPEEDUP_MIN:g}× faster than preparing the map from scratch (in process)"),
            TargetSpec("changes-agree", "issue 24: 1,000 lengths on the version equal those of the grid prepared whole (1e-9)"),
        ),
    )
]
