"""Section: how soon a fresh ``gridplan serve`` answers (issue 11, item 4).

Each run starts ``gridplan serve`` as a new process on a free port with a new SQLite
file (the embedded default: local pool, one worker per core) and probes it every 20 ms:
*live* is the wall time from the spawn to the first ``/healthz`` 200, *ready* to the first
``/readyz`` 200 (the database takes writes and a pool worker has warmed up), *all
workers* to the moment every pool worker reports ready. The kernels come from the
on-disk numba cache that ``make install`` (which ``make bench`` runs first) filled; the
warm-up log line says how many it compiled, reported beside the times.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import ROOT, _free_port, _uptime
from .stats import fmt_s, median

__all__ = ["SECTIONS", "run_coldstart"]

LIVE_MAX_S = 5.0
READY_MAX_S = 15.0
GIVE_UP_S = 180.0
PROBE_EVERY_S = 0.02

TARGETS = (
    TargetSpec("coldstart-live", f"issue 11: `/healthz` within {LIVE_MAX_S:g} s of `gridplan serve` starting (after `make install`)"),
    TargetSpec("coldstart-ready", f"issue 11: `/readyz` ready within {READY_MAX_S:g} s of `gridplan serve` starting"),
)


def _command() -> list[str]:
    """The installed console script when there is one (what users run), else the module."""
    script = Path(sys.executable).with_name("gridplan")
    found = str(script) if script.exists() else shutil.which("gridplan")
    return [found] if found else [sys.executable, "-m", "service"]


def _one_start(tmp: Path, run: int) -> dict[str, float | str]:
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRIDPLAN_")}
    env.update({"GRIDPLAN_LOG_LEVEL": "info", "GRIDPLAN_DATABASE_URL": f"sqlite:///{tmp / f'cold{run}.db'}"})
    log_path = tmp / f"serve{run}.log"
    out: dict[str, float | str] = {}
    with open(log_path, "wb") as log:
        t0 = time.monotonic()
        proc = subprocess.Popen([*_command(), "serve", "--host", "127.0.0.1", "--port", str(port)],
                                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        with httpx.Client(base_url=base, timeout=2) as c:
            while time.monotonic() - t0 < GIVE_UP_S and proc.poll() is None:
                try:
                    if "live" not in out and c.get("/healthz").status_code == 200:
                        out["live"] = time.monotonic() - t0
                    if "live" in out:
                        r = c.get("/readyz")
                        if r.status_code == 200:
                            out.setdefault("ready", time.monotonic() - t0)
                            pool = r.json().get("pool", {})
                            if pool.get("ready_workers") == pool.get("size"):
                                out["all"] = time.monotonic() - t0
                                out["workers"] = str(pool.get("size"))
                                break
                except httpx.HTTPError:
                    pass
                time.sleep(PROBE_EVERY_S)
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
    text = log_path.read_text(errors="replace")
    compiled = re.findall(r"'compiled': (\d+)", text)
    out["compiled"] = ",".join(compiled) if compiled else "?"
    out["warming"] = "yes" if "warming the planners" in text else "no"
    return out


def run_coldstart(cfg: Config, rec: Recorder) -> None:
    rec.text(
        "Each run: a new `gridplan serve` process (new SQLite file, default local pool) probed every 20 ms from its spawn. "
        f"Load at start: `{_uptime()}`."
    )
    table = rec.table(
        "Fresh `gridplan serve`: time from spawn",
        ["Run", "/healthz 200", "/readyz 200", "all workers ready", "Workers", "Kernels compiled at warm-up", "Warm-up logged"],
    )
    runs = []
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-cold-") as d:
        for i in range(1 if cfg.quick else 3):
            if rec.budget.expired():
                table.note("budget spent: later runs not made")
                break
            r = _one_start(Path(d), i)
            runs.append(r)
            table.add(i + 1, fmt_s(r.get("live")), fmt_s(r.get("ready")), fmt_s(r.get("all")), r.get("workers", "—"),
                      r["compiled"], r["warming"])
    partial = "quick run (1 start)" if cfg.quick else None
    for target_id, key, limit, what in (("coldstart-live", "live", LIVE_MAX_S, "/healthz 200"),
                                        ("coldstart-ready", "ready", READY_MAX_S, "/readyz 200")):
        if not runs:
            rec.target(target_id, "not measured (no run)", None)
        elif any(key not in r for r in runs):
            rec.target(target_id, f"{sum(key not in r for r in runs)} of {len(runs)} starts never answered {what}", False, partial)
        else:
            values = [float(r[key]) for r in runs]
            rec.target(target_id, f"{what} after median {fmt_s(median(values))}, worst {fmt_s(max(values))} over {len(runs)} "
                       f"starts (target ≤ {limit:g} s on each); every worker ready: median "
                       f"{fmt_s(median([r.get('all') for r in runs]))}", max(values) <= limit, partial)

SECTIONS = [SectionSpec("coldstart", "11. Fresh start of `gridplan serve` (issue 11)", run_coldstart, (120, 60), TARGETS)]
