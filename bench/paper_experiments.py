"""The paper's Tables 1-6 as experiment definitions, run through ``POST /experiments``.

Each table is one definition per environment (the closed tables cover two maps: one
experiment each), with the paper's figures beside ours. The paper reports its best run
(MATLAB R2012a, 2.5 GHz Core i5); we report min and median over seeds 1..runs, so the
*Distance* columns compare paper-best with our min, and times compare in shape only.
Tables 3 and 6 (closed environments): the service always runs the connectivity
pre-check, so "no path" is answered at once (sub-millisecond) where the paper searched
until it gave up; ``bench/paper.py`` runs those tables with the pre-check off.

    python -m bench.paper_experiments --url http://127.0.0.1:8000 --runs 5 [--tables 1,4]
    python -m bench.paper_experiments --print        # the definitions as JSON
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import httpx

__all__ = ["TABLES", "Table", "definitions", "main"]


@dataclass(frozen=True)
class Table:
    """One table of the paper: its experiments and, per configuration, the paper's row."""

    number: int
    title: str
    experiments: list[dict[str, Any]]
    paper: list[list[str]] = field(default_factory=list)
    """Per experiment, per configuration: the paper's figures as printed."""
    paper_columns: str = ""


def _exp(preset: str, algorithm: str, variant: str, params: list[dict[str, Any]], timeout_s: float) -> dict[str, Any]:
    return {
        "map": {"preset": preset},
        "configurations": [{"algorithm": algorithm, "variant": variant, "params": p} for p in params],
        "runs": 10,
        "timeout_s": timeout_s,
    }


MGA_ITERS = [20, 10, 5, 3, 2, 1]
T1 = {20: ("36.6815", "14.0"), 10: ("36.7174", "9.5"), 5: ("37.9303", "5.63"), 3: ("38.6729", "4.5"), 2: ("38.9300", "4.4"), 1: ("39.4776", "3.0")}
T2 = {2: ("19", "67.76"), 1: ("20.099", "44.10")}
MAX_POP = [500, 1000, 2000, 5000, 10000]
T3 = {500: ("4.663363", "0.390006"), 1000: ("5.202287", "0.560971"), 2000: ("7.287891", "1.357995"), 5000: ("20.430164", "6.895290"), 10000: ("67.191626", "26.559073")}
T4 = {5: ("33", "39.4558", "0.95"), 10: ("31", "39.4558", "0.97"), 50: ("30", "39.4558", "1.14"), 100: ("31", "39.4558", "1.41")}
T5 = {2: ("26", "27", "1.19"), 3: ("29", "25", "1.23"), 5: ("20", "23", "1.25"), 7: ("23", "21", "1.35"), 10: ("20", "19", "1.41")}
T6_KEYS = [(p, it) for it in (10, 50, 100) for p in (5, 10, 50, 100)]
T6 = {
    (5, 10): ("0.567463", "0.348209"), (10, 10): ("0.624700", "0.350721"), (50, 10): ("0.661831", "0.674306"), (100, 10): ("0.682113", "0.946107"),
    (5, 50): ("0.639178", "0.385743"), (10, 50): ("0.696363", "0.578581"), (50, 50): ("1.223272", "1.856159"), (100, 50): ("1.636615", "2.946691"),
    (5, 100): ("0.669309", "0.460107"), (10, 100): ("0.753709", "0.709233"), (50, 100): ("1.656838", "2.655063"), (100, 100): ("2.893451", "3.499064"),
}

TABLES: list[Table] = [
    Table(1, "MGA* on the 1st environment (population 100, by iterations)",
          [_exp("paper-env1", "mga", "paper", [{"population": 100, "iterations": i} for i in MGA_ITERS], 60)],
          [[f"distance {T1[i][0]}, {T1[i][1]} s" for i in MGA_ITERS]]),
    Table(2, "MGA* on the 2nd environment (population 100, by iterations)",
          [_exp("paper-env2", "mga", "paper", [{"population": 100, "iterations": i} for i in (2, 1)], 60)],
          [[f"distance {T2[i][0]}, {T2[i][1]} s" for i in (2, 1)]]),
    Table(3, "MGA* on the closed environments (by maximum population): no path, time to say so",
          [_exp(p, "mga", "paper", [{"max_population": m} for m in MAX_POP], 60) for p in ("paper-env1-closed", "paper-env2-closed")],
          [[f"{T3[m][k]} s" for m in MAX_POP] for k in (0, 1)]),
    Table(4, "MPSO* on the 1st environment (by particles)",
          [_exp("paper-env1", "mpso", "paper", [{"particles": n} for n in T4], 30)],
          [[f"{T4[n][0]} iterations, distance {T4[n][1]}, {T4[n][2]} s" for n in T4]]),
    Table(5, "MPSO* on the 2nd environment (by particles)",
          [_exp("paper-env2", "mpso", "paper", [{"particles": n} for n in T5], 30)],
          [[f"{T5[n][0]} iterations, distance {T5[n][1]}, {T5[n][2]} s" for n in T5]]),
    Table(6, "MPSO* on the closed environments (by particles and iterations): no path, time to say so",
          [_exp(p, "mpso", "paper", [{"particles": n, "iterations": it} for n, it in T6_KEYS], 30) for p in ("paper-env1-closed", "paper-env2-closed")],
          [[f"{T6[k][j]} s" for k in T6_KEYS] for j in (0, 1)]),
]


def definitions(runs: int | None = None) -> dict[int, list[dict[str, Any]]]:
    """Table number -> its experiment definitions (``runs`` overrides the default 10)."""
    out = {}
    for t in TABLES:
        out[t.number] = [{**e, "runs": runs or e["runs"]} for e in t.experiments]
    return out


def _wait(client: httpx.Client, exp_id: str, timeout_s: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout_s
    while True:
        body = client.get(f"/experiments/{exp_id}").json()
        if body["status"] in ("done", "cancelled") or time.monotonic() > deadline:
            return body  # type: ignore[no-any-return]
        time.sleep(1.0)


def _f(v: float | None, unit: str = "") -> str:
    return "–" if v is None else f"{v:.4g}{unit}"


def run_table(client: httpx.Client, t: Table, runs: int, timeout_s: float) -> list[str]:
    """Markdown lines: one row per configuration, the paper's figures beside ours."""
    lines = [f"### Table {t.number}: {t.title}", ""]
    for exp_def, paper in zip(definitions(runs)[t.number], t.paper, strict=True):
        r = client.post("/experiments", json=exp_def)
        r.raise_for_status()
        body = _wait(client, r.json()["id"], timeout_s)
        opt = body["optimum"]["length"]
        lines += [
            f"`{exp_def['map']['preset']}`, {runs} seeds, optimum {_f(opt)} (experiment `{body['id']}`, {body['status']})",
            "",
            "| params | paper | solved | min length | median length | median ratio | median time | p95 time |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c, p in zip(body["configurations"], paper, strict=True):
            shown = ", ".join(f"{k}={c['params'][k]}" for k in exp_def["configurations"][0]["params"])
            lines.append(
                f"| {shown} | {p} | {c['succeeded']}/{c['runs']} | {_f(c['length']['min'])} | {_f(c['length']['median'])} "
                f"| {_f(c['ratio_to_optimum']['median'])} | {_f(c['planning_s']['median'], ' s')} | {_f(c['planning_s']['p95'], ' s')} |"
            )
        lines.append("")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="http://127.0.0.1:8000")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--tables", default="1,2,3,4,5,6")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds to wait for each experiment")
    ap.add_argument("--print", action="store_true", help="print the definitions as JSON and exit")
    a = ap.parse_args(argv)
    if a.print:
        json.dump(definitions(a.runs), sys.stdout, indent=1)
        print()
        return 0
    wanted = {int(x) for x in a.tables.split(",")}
    with httpx.Client(base_url=a.url, timeout=60) as client:
        for t in TABLES:
            if t.number in wanted:
                print("\n".join(run_table(client, t, a.runs, a.timeout)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
