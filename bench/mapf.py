"""MAPF measurements (planners.mapf): run by hand, ``python -m bench.mapf``; prints markdown tables.

Standalone on purpose (not a section of ``bench/sections.py``). Sections, sequential, one
process, on the MovingAI MAPF files of ``../shared/data/mapf`` (an instance with N agents
is the first N lines of a scen file):

* ``first``: LaCAM's first solution on random-32-32-20 with 400 agents, each scen file
  (target: <= 300 ms). The time is the whole ``solve`` call, distance tables included, after
  one warm-up call that loads the compiled kernels (the cold call is reported apart).
* ``coverage``: every map, 100 .. 1000 agents in steps of 100 (as far as the scen file
  goes), scen files ``--scens`` (default 1): solved within 10 s? (target: all).
* ``anytime``: random-32-32-20, 200 agents, 10 s anytime budget, each scen file: sum of
  costs / lower bound (target: median <= 1.6).
* ``cbs``: random-32-32-20, CBS with a 60 s deadline: 30 agents on each scen file, and on
  scen 1 the largest agent count solved, in steps of 5 (target: >= 30 agents).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any

import planners  # noqa: F401 - configures the kernel cache before planners.mapf compiles
from planners.mapf import MapfResult, load_instance, solve

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "mapf"
MAPS = {  # map -> lines in its scen files
    "random-32-32-20": 409,
    "room-32-32-4": 341,
    "warehouse-10-20-10-2-1": 1000,
    "den520d": 1000,
    "empty-32-32": 512,
}


def _scen(map_name: str, k: int) -> Path:
    return DATA / f"{map_name}-random-{k}.scen"


def _ratio(r: MapfResult) -> str:
    return "-" if r.sum_of_costs is None else f"{r.sum_of_costs / r.sum_of_costs_lower_bound:.3f}"


def _run(map_name: str, k: int, n: int, solver: str = "lacam", **kw: Any) -> tuple[MapfResult, float]:
    inst = load_instance(None, _scen(map_name, k), n)
    t = time.perf_counter()
    r = solve(inst, solver, **kw)
    return r, time.perf_counter() - t


def first(scens: list[int]) -> None:
    t = time.perf_counter()
    r, _ = _run("random-32-32-20", 1, 400, deadline_s=10)
    print(f"cold call (loads or compiles the kernels): {time.perf_counter() - t:.2f} s\n")
    print("### LaCAM first solution, random-32-32-20, 400 agents (target <= 300 ms)\n")
    print("| scen | solve wall (s) | first solution (s) | LaCAM iterations | SOC / LB |")
    print("|---|---|---|---|---|")
    walls = []
    for k in scens:
        r, wall = _run("random-32-32-20", k, 400, deadline_s=10)
        walls.append(wall)
        print(f"| {k} | {wall:.3f} | {r.stats.get('first_solution_s') or float('nan'):.3f} | {r.stats['iterations']} | {_ratio(r)} |")
    print(f"\nmedian wall {statistics.median(walls):.3f} s, max {max(walls):.3f} s\n", flush=True)


def coverage(scens: list[int]) -> None:
    print("### Coverage: 100 .. 1000 agents, LaCAM, 10 s deadline (target: all solved)\n")
    print("| map | scen | agents | solved | wall (s) | SOC / LB | makespan / LB |")
    print("|---|---|---|---|---|---|---|")
    total = ok = 0
    worst = 0.0
    for map_name, lines in MAPS.items():
        for k in scens:
            for n in range(100, min(lines, 1000) + 1, 100):
                r, wall = _run(map_name, k, n, deadline_s=10)
                total += 1
                ok += r.solved
                worst = max(worst, wall)
                ms = "-" if r.makespan is None else f"{r.makespan / r.makespan_lower_bound:.2f}"
                print(f"| {map_name} | {k} | {n} | {'yes' if r.solved else r.stopped} | {wall:.2f} | {_ratio(r)} | {ms} |", flush=True)
    print(f"\n{ok} / {total} solved, slowest {worst:.2f} s\n")


def anytime(scens: list[int], budget: float) -> None:
    print(f"### Anytime: random-32-32-20, 200 agents, {budget:g} s budget (target: median SOC / LB <= 1.6)\n")
    print("| scen | LB | first SOC | LaCAM* SOC | final SOC | final SOC / LB | LNS iterations | wall (s) |")
    print("|---|---|---|---|---|---|---|---|")
    ratios = []
    for k in scens:
        first_r, _ = _run("random-32-32-20", k, 200, deadline_s=budget)
        r, wall = _run("random-32-32-20", k, 200, deadline_s=budget, anytime_s=budget)
        assert r.sum_of_costs is not None
        ratios.append(r.sum_of_costs / r.sum_of_costs_lower_bound)
        print(
            f"| {k} | {r.sum_of_costs_lower_bound} | {first_r.sum_of_costs} | {r.stats.get('lacam_sum_of_costs')} | "
            f"{r.sum_of_costs} | {ratios[-1]:.3f} | {r.stats.get('lns_iterations', 0)} | {wall:.1f} |",
            flush=True,
        )
    print(f"\nmedian SOC / LB {statistics.median(ratios):.3f}\n")


def cbs(scens: list[int], deadline: float, step: int) -> None:
    print(f"### CBS, random-32-32-20, {deadline:g} s deadline (target: >= 30 agents)\n")
    print("| scen | agents | solved (optimal) | wall (s) | CT nodes expanded | SOC / LB |")
    print("|---|---|---|---|---|---|")
    for k in scens:
        r, wall = _run("random-32-32-20", k, 30, "cbs", deadline_s=deadline)
        print(f"| {k} | 30 | {'yes' if r.proven_optimal else r.stopped} | {wall:.2f} | {r.stats['nodes_expanded']} | {_ratio(r)} |", flush=True)
    n = 30
    best = 0
    while True:
        n += step
        r, wall = _run("random-32-32-20", 1, n, "cbs", deadline_s=deadline)
        print(f"| 1 | {n} | {'yes' if r.proven_optimal else r.stopped} | {wall:.2f} | {r.stats['nodes_expanded']} | {_ratio(r)} |", flush=True)
        if not r.proven_optimal:
            break
        best = n
    print(f"\nscen 1: largest solved in steps of {step} beyond 30: {best or 'none'}\n")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m bench.mapf", description=__doc__.splitlines()[0])
    ap.add_argument("--sections", default="first,coverage,anytime,cbs", help="comma-separated: first,coverage,anytime,cbs")
    ap.add_argument("--scens", default="1", help="scen files for coverage, e.g. 1,2,3,4,5")
    ap.add_argument("--budget", type=float, default=10.0, help="anytime budget in seconds")
    ap.add_argument("--cbs-deadline", type=float, default=60.0)
    ap.add_argument("--cbs-step", type=int, default=5)
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        raise SystemExit(f"no MAPF data at {DATA}")
    every = [1, 2, 3, 4, 5]
    sections = args.sections.split(",")
    if "first" in sections:
        first(every)
    if "coverage" in sections:
        coverage([int(s) for s in args.scens.split(",")])
    if "anytime" in sections:
        anytime(every, args.budget)
    if "cbs" in sections:
        cbs(every, args.cbs_deadline, args.cbs_step)


if __name__ == "__main__":
    main()
