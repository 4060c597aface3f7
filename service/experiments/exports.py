"""An experiment's exports: one CSV row per run, and an OMPL benchmark log.

The log is the format of OMPL's ``Benchmark`` class, which ``ompl_benchmark_statistics.py``
turns into the database Planner Arena loads.
"""

from __future__ import annotations

import csv
import io
import json
import socket
from typing import Any

from ..jobs.records import TERMINAL, JobStatus
from .service import ExperimentData, JobLine

__all__ = ["CSV_COLUMNS", "ompl_log", "planner_names", "runs_csv"]

CSV_COLUMNS = (
    "experiment_id",
    "configuration",
    "algorithm",
    "variant",
    "params",
    "seed",
    "job_id",
    "status",
    "length",
    "ratio_to_optimum",
    "planning_s",
    "error_code",
)


def _num(x: float | None) -> str:
    return "" if x is None else repr(float(x))


def runs_csv(data: ExperimentData) -> str:
    """One row per run (the optimum's exact plan is configuration -1)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    optimum = data.optimum_length
    rows: list[tuple[int, JobLine]] = []
    if data.optimum is not None:
        rows.append((-1, data.optimum))
    for i, runs in enumerate(data.by_configuration()):
        rows.extend((i, j) for j in runs)
    for i, j in rows:
        ratio = j.length / optimum if (j.length is not None and optimum) else None
        w.writerow(
            (
                data.id,
                i,
                j.algorithm,
                j.variant or "",
                json.dumps(j.params, sort_keys=True),
                j.seed,
                j.id,
                j.status,
                _num(j.length),
                _num(ratio),
                _num(j.planning_s),
                j.error_code or "",
            )
        )
    return buf.getvalue()


OMPL_PROPERTIES = (
    ("time", "REAL"),
    ("solved", "BOOLEAN"),
    ("length", "REAL"),
    ("ratio to optimum", "REAL"),
    ("seed", "INTEGER"),
)


def planner_names(definition: dict[str, Any]) -> list[str]:
    """One OMPL "planner" per configuration: algorithm, variant and its index (names
    without spaces: ompl_benchmark_statistics.py makes table names of them)."""
    out = []
    for i, c in enumerate(definition["configurations"]):
        out.append("_".join(x for x in ("gridplan", c["algorithm"], c["variant"] or "", str(i + 1)) if x))
    return out


def ompl_log(data: ExperimentData, version: str) -> str:
    """The experiment as an OMPL benchmark log (the format of OMPL's ``Benchmark``
    class, which ``ompl_benchmark_statistics.py`` turns into a Planner Arena database)."""
    d = data.definition
    optimum = data.optimum_length
    groups = data.by_configuration()
    total = sum(j.planning_s or 0.0 for runs in groups for j in runs)
    where = d["preset"] or f"map {data.map_id}"
    lines = [
        f"gridplan version {version}",
        f"Experiment gridplan-{data.id}",
        "0 experiment properties",
        f"Running on {socket.gethostname() or 'localhost'}",
        f"Starting at {data.created_at.strftime('%Y-%m-%d %H:%M:%S')}",
        "<<<|",
        f"Problem: {where}, start {tuple(d['start'])}, goal {tuple(d['goal'])}, clearance {d['clearance']}",
        f"Optimum (exact planner): {'none' if optimum is None else repr(optimum)}",
        "Seeds: 1.." + str(d["runs"]) + " per planner",
        "|>>>",
        "<<<|",
        "|>>>",
        "1 is the random seed",
        f"{float(d['timeout_s'])} seconds per run",
        "0 MB per run",
        f"{d['runs']} runs per planner",
        f"{total!r} seconds spent to collect the data",
        "0 enum type",
        f"{len(groups)} planners",
    ]
    for name, c, runs in zip(planner_names(d), d["configurations"], groups, strict=True):
        lines.append(name)
        common = [f"variant = {c['variant'] or 'none'}"] + [f"{k} = {v}" for k, v in sorted(c["params"].items())]
        lines.append(f"{len(common)} common properties")
        lines.extend(common)
        lines.append(f"{len(OMPL_PROPERTIES)} properties for each run")
        lines.extend(f"{n} {t}" for n, t in OMPL_PROPERTIES)
        finished = [j for j in runs if j.status in TERMINAL and j.status != JobStatus.CANCELLED]
        lines.append(f"{len(finished)} runs")
        for j in finished:
            ratio = j.length / optimum if (j.length is not None and optimum) else None
            values = (_num(j.planning_s), "1" if j.length is not None else "0", _num(j.length), _num(ratio), str(j.seed))
            lines.append("".join(f"{v}; " for v in values))
        lines.append(".")
    return "\n".join(lines) + "\n"
