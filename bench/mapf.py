"""MAPF measurements (planners.mapf): the ``mapf`` section of ``make bench`` (:func:`run_mapf`), and by hand
``python -m bench.mapf`` for longer sweeps printed as markdown tables.

Parts, sequential, one process, on the MovingAI MAPF files of ``../shared/data/mapf`` (an instance with N agents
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


# ------------------------------------------------------------------ the recorded section (make bench)

FIRST_MAX_S = 0.3
COVERAGE_MAX_S = 10.0
ANYTIME_MAX = 1.6
CBS_MIN_AGENTS = 30


def run_mapf(cfg: Any, rec: Any) -> None:
    """``make bench``'s ``mapf`` section: the four targets of issue 25, then ``POST /mapf`` through the service."""
    from .stats import fmt_s

    scens = [1, 2] if cfg.quick else [1, 2, 3, 4, 5]
    _run("random-32-32-20", 1, 400, deadline_s=10)  # loads the kernels
    t = rec.table("LaCAM first solution, random-32-32-20, 400 agents (whole solve call, distance tables included)",
                  ["scen", "Wall", "First solution", "SOC ÷ LB"])  # fmt: skip
    walls = []
    for k in scens:
        r, wall = _run("random-32-32-20", k, 400, deadline_s=10)
        walls.append((f"scen {k}", wall))
        t.add(k, fmt_s(wall), fmt_s(r.stats.get("first_solution_s") or float("nan")), _ratio(r))
    rec.target_within("mapf-first", "LaCAM first solution, 400 agents", walls, FIRST_MAX_S, fmt_s, "quick: 2 scen files" if cfg.quick else None)

    t = rec.table("Coverage: LaCAM, 100 … 1000 agents (step 100), scen file 1, 10 s deadline", ["Map", "Instances", "Solved", "Slowest"])
    all_ok, slowest = True, 0.0
    for map_name, lines in MAPS.items():
        counts = range(100, min(lines, 1000) + 1, 100 if not cfg.quick else 300)
        solved, worst = 0, 0.0
        for n in counts:
            r, wall = _run(map_name, 1, n, deadline_s=COVERAGE_MAX_S)
            solved += r.solved
            worst = max(worst, wall)
        all_ok &= solved == len(counts)
        slowest = max(slowest, worst)
        t.add(map_name, len(counts), solved, fmt_s(worst))
    rec.target("mapf-coverage", f"{'every' if all_ok else 'not every'} instance solved within 10 s (slowest {fmt_s(slowest)})", all_ok,
               "quick: every 300 agents" if cfg.quick else None)  # fmt: skip

    budget = 3.0 if cfg.quick else 10.0
    t = rec.table(f"Anytime: random-32-32-20, 200 agents, {budget:g} s budget", ["scen", "LB", "First SOC", "Final SOC", "Final ÷ LB"])
    ratios = []
    for k in scens:
        first_r, _ = _run("random-32-32-20", k, 200, deadline_s=budget)
        r, _ = _run("random-32-32-20", k, 200, deadline_s=budget, anytime_s=budget)
        assert r.sum_of_costs is not None
        ratios.append(r.sum_of_costs / r.sum_of_costs_lower_bound)
        t.add(k, r.sum_of_costs_lower_bound, first_r.sum_of_costs, r.sum_of_costs, f"{ratios[-1]:.3f}")
    med = statistics.median(ratios)
    rec.target("mapf-anytime", f"median sum of costs ÷ lower bound {med:.3f} (target ≤ {ANYTIME_MAX})", med <= ANYTIME_MAX,
               f"quick: {budget:g} s budget" if cfg.quick else None)  # fmt: skip

    t = rec.table("CBS, random-32-32-20, 60 s deadline", ["scen", "Agents", "Proven optimal", "Wall"])
    solved30 = True
    for k in scens:
        r, wall = _run("random-32-32-20", k, CBS_MIN_AGENTS, "cbs", deadline_s=60.0)
        solved30 &= r.proven_optimal
        t.add(k, CBS_MIN_AGENTS, "yes" if r.proven_optimal else r.stopped, fmt_s(wall))
    rec.target("mapf-cbs", f"CBS {'solved' if solved30 else 'did not solve'} {CBS_MIN_AGENTS} agents optimally on every scen file tried",
               solved30)  # fmt: skip
    _service_row(cfg, rec)


def _service_row(cfg: Any, rec: Any) -> None:
    """``POST /mapf`` with the .scen upload, client-seen, against the same solve in this process."""
    import tempfile

    import httpx

    from .service import Server
    from .stats import fmt_s

    text = (DATA / "random-32-32-20.map").read_text()
    scen = _scen("random-32-32-20", 1).read_text()
    t = rec.table("POST /mapf through the service: random-32-32-20, scen 1, LaCAM (median of 5)", ["Agents", "Client-seen", "Job planning_s", "In process"])
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-mapf-") as d:
        srv = Server(Path(d), name="mapf")
        srv.start()
        try:
            with httpx.Client(base_url=srv.base, timeout=120) as c:
                map_id = c.post("/maps", json={"format": "movingai", "text": text}).json()["id"]
                for n in (100, 400):
                    body = {"map": {"id": map_id}, "scen": scen, "agents": n, "timeout_s": 10}
                    c.post("/mapf", json=body, params={"wait": 30})
                    seen, planning, local = [], [], []
                    for _ in range(5):
                        t0 = time.perf_counter()
                        job = c.post("/mapf", json=body, params={"wait": 30}).json()
                        seen.append(time.perf_counter() - t0)
                        planning.append(job["timings"]["planning_s"])
                        local.append(_run("random-32-32-20", 1, n, deadline_s=10)[1])
                    t.add(n, fmt_s(statistics.median(seen)), fmt_s(statistics.median(planning)), fmt_s(statistics.median(local)))
        finally:
            srv.stop()


def _sections() -> list[Any]:
    from .record import SectionSpec, TargetSpec

    return [
        SectionSpec(
            "mapf",
            "14. Many robots: multi-agent path finding on the MovingAI MAPF benchmark (issue 25)",
            run_mapf,
            (330, 120),
            (
                TargetSpec("mapf-first", f"issue 25: LaCAM first solution on random-32-32-20 with 400 agents ≤ {FIRST_MAX_S * 1000:.0f} ms"),
                TargetSpec("mapf-coverage", "issue 25: every instance with 100–1000 agents on the shared maps solved within 10 s"),
                TargetSpec("mapf-anytime", f"issue 25: 10 s budget, 200 agents, median sum of costs ≤ {ANYTIME_MAX}× the lower bound"),
                TargetSpec("mapf-cbs", f"issue 25: the optimal solver solves ≥ {CBS_MIN_AGENTS} agents on random-32-32-20 within 60 s"),
            ),
        )
    ]


SECTIONS = _sections()
