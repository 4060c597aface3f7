"""The fleet's hot path (issue 22): plans by map id on a warehouse of more than 2 M cells.

A fleet uploads its map once and then asks by id, many robots at once. One ``gridplan serve``
(temporary SQLite, default local pool) holds the shared ``nav2_warehouse`` map resampled to
1.2 times its resolution (nearest cell: 1207 x 2008, 2,423,656 cells; the issue's own warehouse
has 2.3 M), uploaded once as MovingAI text. Then, on seeded pairs of free cells that
``planners.plan`` connects:

* ``POST /plan`` (``exact``) by map id from 1 client, then 16 concurrent clients, each a
  keep-alive connection of :mod:`bench.rawhttp` (an ``httpx`` client costs more CPU a
  request than the server does: see the service section);
* ``POST /plans`` with 1,000 of the pairs in one request;
* beside them, the same plans called with ``planners.plan`` in this process (one core), timed
  in the same run: the ratios are what a noisy shared machine can compare.
"""

from __future__ import annotations

import asyncio
import gzip
import json
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import yaml

from planners import PlanningError, Problem, plan
from planners.formats.maps import parse_ros_map

from .fleet import _movingai_text
from .rawhttp import RawClient
from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import Server, _uptime
from .stats import fmt_s

__all__ = ["SECTIONS", "run_fleet_hot"]

ROS = Path(__file__).resolve().parents[2] / "shared" / "data" / "ros"
SCALE = 1.2
P50_MAX_S = 0.005
RATE_MIN = 400.0
PLANS_1000_MAX_S = 1.0
CLIENTS = 16


def warehouse(scale: float = SCALE) -> np.ndarray:
    """``nav2_warehouse`` resampled by ``scale`` (each new cell takes the old cell under its corner)."""
    text = (ROS / "nav2_warehouse" / "warehouse.yaml").read_text()
    md = parse_ros_map(text, (ROS / "nav2_warehouse" / yaml.safe_load(text)["image"]).read_bytes())
    grid = np.asarray(md.grid, dtype=bool)
    h, w = grid.shape
    ys = (np.arange(int(h * scale)) / scale).astype(int)
    xs = (np.arange(int(w * scale)) / scale).astype(int)
    return np.ascontiguousarray(grid[np.ix_(ys, xs)])


def _connected_pairs(grid: np.ndarray, n: int, seed: int) -> tuple[list[tuple[list[float], list[float]]], list[float]]:
    """``n`` seeded pairs of free cells with a path, and the seconds ``planners.plan`` took on each here."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~grid)
    base = Problem.create(
        grid, [float(free[0][1]), float(free[0][0])], [float(free[0][1]), float(free[0][0])], max_cells=None
    )
    plan(base, "exact")  # the mesh, built once, as a worker does on a map's first job
    pairs: list[tuple[list[float], list[float]]] = []
    seconds: list[float] = []
    while len(pairs) < n:
        (ay, ax), (by, bx) = free[rng.integers(len(free))], free[rng.integers(len(free))]
        s, g = [float(ax), float(ay)], [float(bx), float(by)]
        try:
            p = base.with_endpoints(s, g)
        except PlanningError:
            continue
        t0 = time.perf_counter()
        r = plan(p, "exact")
        took = time.perf_counter() - t0
        if r.ok:
            pairs.append((s, g))
            seconds.append(took)
    return pairs, seconds


async def _drive(
    base: str, map_id: str, pairs: list[tuple[list[float], list[float]]], clients: int, n: int
) -> dict[str, Any]:
    """``n`` exact ``POST /plan`` by map id shared by ``clients`` connections: latencies, wall, statuses, planning_s."""
    latencies: list[float] = []
    planning: list[float] = []
    statuses: dict[int, int] = {}
    todo = iter(range(n))

    async def client(c: RawClient) -> None:
        for i in todo:
            s, g = pairs[i % len(pairs)]
            t0 = time.perf_counter()
            r = await c.post_json("/plan", {"map": {"id": map_id}, "start": s, "goal": g, "algorithm": "exact"})
            latencies.append(time.perf_counter() - t0)
            statuses[r.status_code] = statuses.get(r.status_code, 0) + 1
            if r.status_code == 200:
                planning.append(float(r.json()["timings"]["planning_s"]))

    conns = [RawClient(base, 60.0) for _ in range(clients)]
    t0 = time.perf_counter()
    try:
        await asyncio.gather(*(client(c) for c in conns))
    finally:
        for c in conns:
            await c.aclose()
    return {"wall": time.perf_counter() - t0, "lat": latencies, "planning": planning, "statuses": statuses}


def _q(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def run_fleet_hot(cfg: Config, rec: Recorder) -> None:
    rec.text(f"Load at start: `{_uptime()}` (2 cores, shared).")
    grid = warehouse()
    n_single, n_many = (150, 800) if cfg.quick else (500, 3000)
    t0 = time.perf_counter()
    pairs, inproc = _connected_pairs(grid, 1000, seed=22)
    rec.text(
        f"Map: `nav2_warehouse` × {SCALE:g} ({grid.shape[1]} × {grid.shape[0]}, {grid.size:,} cells, {int((~grid).sum()):,} free); "
        f"{len(pairs)} seeded connected pairs of free cells (found and planned here in {time.perf_counter() - t0:.1f} s)."
    )
    runs = 3 if cfg.quick else 5
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-fleethot-") as d:
        srv = Server(Path(d), name="fleethot")
        srv.start()
        try:
            with httpx.Client(base_url=srv.base, timeout=120) as c:
                body = gzip.compress(json.dumps({"format": "movingai", "text": _movingai_text(grid)}).encode())
                t1 = time.perf_counter()
                r = c.post(
                    "/maps", content=body, headers={"Content-Type": "application/json", "Content-Encoding": "gzip"}
                )
                upload_s = time.perf_counter() - t1
                r.raise_for_status()
                map_id = str(r.json()["id"])
                for s, g in pairs[:40]:  # every worker meets the map (its mesh is built once per worker)
                    c.post(
                        "/plan", json={"map": {"id": map_id}, "start": s, "goal": g, "algorithm": "exact"}
                    ).raise_for_status()
                cpu0 = srv.cpu_s()
                one = asyncio.run(_drive(srv.base, map_id, pairs, 1, n_single))
                cpu1 = srv.cpu_s()
                many = asyncio.run(_drive(srv.base, map_id, pairs, CLIENTS, n_many))
                cpu2 = srv.cpu_s()
                batch = {
                    "map": {"id": map_id},
                    "algorithm": "exact",
                    "pairs": [{"start": s, "goal": g} for s, g in pairs],
                }
                c.post("/plans", json=batch, params={"wait": 60}).raise_for_status()  # warm
                e2e, jobs = [], []
                for _ in range(runs):
                    t1 = time.perf_counter()
                    resp = c.post("/plans", json=batch, params={"wait": 60})
                    e2e.append(time.perf_counter() - t1)
                    jobs.append(resp.json())
        finally:
            srv.stop()

    inproc_p50 = statistics.median(inproc)
    t = rec.table(
        f"POST /plan (exact) by map id on the {grid.size / 1e6:.1f} M-cell warehouse, client-seen",
        ["Clients", "Requests", "Plans/s", "p50", "p95", "p99", "Job planning_s p50", "In-process plan p50",
         "p50 ÷ in-process", "Server + pool CPU / plan", "HTTP"],
    )  # fmt: skip
    cpu = [None if a is None or b is None else (b - a) for a, b in ((cpu0, cpu1), (cpu1, cpu2))]
    for label, run, n, spent in (("1", one, n_single, cpu[0]), (str(CLIENTS), many, n_many, cpu[1])):
        t.add(label, n, f"{n / run['wall']:.0f}", fmt_s(_q(run["lat"], 50)), fmt_s(_q(run["lat"], 95)), fmt_s(_q(run["lat"], 99)),
              fmt_s(statistics.median(run["planning"])) if run["planning"] else "-", fmt_s(inproc_p50),
              f"{_q(run['lat'], 50) / inproc_p50:.1f}×", "-" if spent is None else fmt_s(spent / n),
              ", ".join(f"{k}: {v}" for k, v in sorted(run["statuses"].items())))  # fmt: skip
    t.note(f"The map's upload (gzip MovingAI text, {len(body) / 1e3:.0f} KB) took {fmt_s(upload_s)}; it is stored once and "
           "named by its id after that. In-process: `planners.plan(problem.with_endpoints(s, g), \"exact\")` on the same pairs, "
           "one core, mesh built.")  # fmt: skip
    ok = all(j.get("status") == "succeeded" and len(j.get("results") or []) == len(pairs) for j in jobs)
    med = statistics.median(e2e)
    inproc_sum = sum(inproc)
    b = rec.table(f"POST /plans: {len(pairs)} exact pairs by map id in one request (median of {runs})",
                  ["What", "Time", "Per pair", "÷ in-process"])  # fmt: skip
    b.add("POST /plans, client-seen", fmt_s(med), fmt_s(med / len(pairs)), f"{med / inproc_sum:.2f}×")
    b.add("  the job (total_s)", fmt_s(statistics.median(j["timings"]["total_s"] for j in jobs)), "", "")
    b.add("  its planning_s", fmt_s(statistics.median(j["timings"]["planning_s"] for j in jobs)), "", "")
    b.add(
        "planners.plan in this process (one core, the same pairs)",
        fmt_s(inproc_sum),
        fmt_s(inproc_sum / len(pairs)),
        "1×",
    )
    b.note("Every job succeeded with one result per pair." if ok else "A job did not succeed or lacked results.")
    rec.text(f"Load at end: `{_uptime()}`.")

    one_p50 = _q(one["lat"], 50)
    rate = n_many / many["wall"]
    partial = "quick run" if cfg.quick else None
    rec.target("fleet-plan-p50", f"POST /plan by map id, 1 client: p50 {fmt_s(one_p50)} (target ≤ {fmt_s(P50_MAX_S)})",
               one_p50 <= P50_MAX_S and one["statuses"] == {200: n_single}, partial)  # fmt: skip
    rec.target("fleet-plan-rate", f"{CLIENTS} clients: {rate:.0f} exact plans/s (target ≥ {RATE_MIN:.0f})",
               rate >= RATE_MIN and many["statuses"] == {200: n_many}, partial)  # fmt: skip
    rec.target("fleet-plans-1000", f"POST /plans with {len(pairs)} pairs: {fmt_s(med)} client-seen (target ≤ {fmt_s(PLANS_1000_MAX_S)})",
               med <= PLANS_1000_MAX_S and ok, partial)  # fmt: skip


SECTIONS = [
    SectionSpec(
        "fleethot",
        "13b. Fleet hot path: plans by map id on a 2.4 M-cell warehouse (issue 22)",
        run_fleet_hot,
        (240, 120),
        (
            TargetSpec(
                "fleet-plan-p50",
                f"issue 22: POST /plan by map id on a warehouse of ≥ 2 M cells, client-seen p50 ≤ {P50_MAX_S * 1000:g} ms",
            ),
            TargetSpec("fleet-plan-rate", f"issue 22: ≥ {RATE_MIN:.0f} exact plans/s at {CLIENTS} clients on that map"),
            TargetSpec(
                "fleet-plans-1000",
                f"issue 22: POST /plans with 1,000 pairs on that map ≤ {PLANS_1000_MAX_S:g} s end to end",
            ),
        ),
    )
]
