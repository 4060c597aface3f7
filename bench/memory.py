"""Section 6: peak memory of one plan on the random 1024² map, each in a fresh subprocess.

Measured as the process's peak resident set (Linux ``VmHWM``), which counts everything:
numpy, numba's runtime, scipy's C code. The probe imports and warms up the planner on a
small map first (numba's compiler needs memory of its own), builds the 1024² problem,
then resets the peak counter (writing ``5`` to ``/proc/self/clear_refs``) and plans once:
the peak read afterwards is the plan's, including the resident baseline. Where the reset
is refused, the lifetime peak is used and the row says so. (``ru_maxrss`` is not used: on
Linux it survives ``execve``, so a fresh subprocess inherits its parent's peak.)

Run as ``python -m bench.memory ALGORITHM [VARIANT]`` it is the probe itself.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

from .record import Config, Recorder
from .runs import Planner, catalogue
from .stats import fmt_s

__all__ = ["MAX_MB", "run_memory"]

MAX_MB = 500.0


def _status_kb(key: str) -> int | None:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return None


def _probe(algorithm: str, variant: str | None) -> dict:
    from planners import Problem

    from .cases import prepare, random_grid, tiny_problems
    from .runs import run

    out: dict = {"algorithm": algorithm, "variant": variant}
    pl = Planner(algorithm, variant) if algorithm != "none" else None
    if pl is not None:
        for prob in tiny_problems()[:1]:
            run(prob, pl, seed=1)
    grid, s, g = random_grid(1024, 0)
    prob = Problem.create(grid, s, g)
    prepare(prob)
    out["rss_before_mb"] = (_status_kb("VmRSS") or 0) / 1024
    out["hwm_before_mb"] = (_status_kb("VmHWM") or 0) / 1024
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        out["reset"] = True
    except OSError:
        out["reset"] = False
    if pl is not None:
        r = run(prob, pl, seed=1, timeout_s=float(sys.argv[3]) if len(sys.argv) > 3 else 60.0)
        out.update(status=r.status, seconds=r.seconds, error=r.error)
    else:
        out.update(status="(no plan)", seconds=0.0, error=None)
    out["peak_mb"] = (_status_kb("VmHWM") or 0) / 1024
    return out


def run_memory(cfg: Config, rec: Recorder) -> None:
    q = cfg.quick
    planners, missing = catalogue()
    wanted = [Planner("astar"), Planner("thetastar"), Planner("mpso", "enhanced"), Planner("exact"), Planner("mga", "enhanced")]
    if q:
        wanted = wanted[:3]
    avail = {p.label for p in planners}
    plan_timeout = 10.0 if q else 20.0
    rec.text(
        "One plan per fresh subprocess on the random 1024² map (seed 0, corner to corner). *Peak during plan* is the "
        "process's peak resident set (`VmHWM`) from just before the plan (counter reset through `/proc/self/clear_refs`) "
        "to its end: it includes the interpreter, numpy, the map and its geometry (the *RSS before* column). *Peak before "
        "plan* is the process's peak up to then (imports, numba compilation or cache loading, building the map)."
    )
    table = rec.table(
        "Peak memory of one plan on 1024²",
        ["Planner", "Status", "Plan time", "RSS before plan", "Peak during plan", "Plan's own peak (Δ)", "Peak before plan", "Notes"],
    )
    worst: tuple[float, str] | None = None
    for pl in [Planner("none")] + wanted:
        label = "baseline (no plan)" if pl.algorithm == "none" else pl.label
        if pl.algorithm != "none" and pl.label not in avail:
            table.add(label, "—", "—", "—", "—", "—", "—", f"not available: {missing.get(pl.algorithm, 'variant not offered')}")
            continue
        if rec.budget.expired():
            table.add(label, "—", "—", "—", "—", "—", "—", "not run: section budget spent")
            continue
        cmd = [sys.executable, "-m", "bench.memory", pl.algorithm, pl.variant or "", str(plan_timeout)]
        t0 = time.perf_counter()
        try:
            cp = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=max(20.0, min(plan_timeout * 3, rec.budget.left() + 5)))
            data = json.loads(cp.stdout.strip().splitlines()[-1]) if cp.returncode == 0 and cp.stdout.strip() else None
            err = None if data else (cp.stderr.strip().splitlines() or ["no output"])[-1][:160]
        except subprocess.TimeoutExpired:
            data, err = None, f"probe killed after {time.perf_counter() - t0:.0f} s"
        if data is None:
            table.add(label, "error", "—", "—", "—", "—", "—", err)
            continue
        peak = data["peak_mb"]
        note = "" if data["reset"] else "peak reset refused: lifetime peak shown"
        if data.get("error"):
            note = (note + "; " if note else "") + data["error"]
        shown_peak = peak
        table.add(
            label, data["status"], fmt_s(data["seconds"]) if pl.algorithm != "none" else "—", f"{data['rss_before_mb']:.0f} MB",
            f"{shown_peak:.0f} MB", f"{max(shown_peak - data['rss_before_mb'], 0):.0f} MB" if data["reset"] else "—", f"{data['hwm_before_mb']:.0f} MB", note,
        )
        if pl.algorithm != "none" and data["status"] != "error" and (worst is None or shown_peak > worst[0]):
            worst = (shown_peak, label)
    if worst is None:
        rec.target("memory-1024", "no planner measured on 1024²", None)
    else:
        rec.target(
            "memory-1024",
            f"largest peak RSS during one plan on 1024²: {worst[0]:.0f} MB ({worst[1]}; whole process, target ≤ {MAX_MB:g} MB)",
            worst[0] <= MAX_MB, "quick run: exact and mga skipped" if q else None,
        )


if __name__ == "__main__":
    algo = sys.argv[1]
    var = sys.argv[2] if len(sys.argv) > 2 and sys.argv[2] else None
    print(json.dumps(_probe(algo, var)))
