"""Section: how soon a fresh ``gridplan serve`` answers (issue 11, item 4).

Each run starts the server (``python -m service serve``, what ``gridplan serve`` runs) as a
new process on a free port with a new SQLite file (:class:`bench.service.Server`: the
embedded default, a local pool of one worker per core) and probes it every 20 ms:
*live* is the wall time from the spawn to the first ``/healthz`` 200, *ready* to the first
``/readyz`` 200 (the database takes writes and a pool worker has warmed up), *all
workers* to the moment every pool worker reports ready. The kernels come from the
on-disk numba cache that ``make install`` (which ``make bench`` runs first) filled; the
warm-up log line says how many it compiled, reported beside the times.
"""

from __future__ import annotations

import re
import tempfile
import time
from pathlib import Path

import httpx

from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import Server, _uptime
from .stats import fmt_s

__all__ = ["SECTIONS", "run_coldstart"]

LIVE_MAX_S = 5.0
READY_MAX_S = 15.0
GIVE_UP_S = 180.0
PROBE_EVERY_S = 0.02

TARGETS = (
    TargetSpec("coldstart-live", f"issue 11: `/healthz` within {LIVE_MAX_S:g} s of `gridplan serve` starting (after `make install`)"),
    TargetSpec("coldstart-ready", f"issue 11: `/readyz` ready within {READY_MAX_S:g} s of `gridplan serve` starting"),
)


def _one_start(tmp: Path, run: int) -> dict[str, float | str]:
    """One fresh server, probed from its spawn until every pool worker is ready (or :data:`GIVE_UP_S`)."""
    srv = Server(tmp, {"GRIDPLAN_LOG_LEVEL": "info"}, name=f"cold{run}")
    out: dict[str, float | str] = {}
    t0 = time.monotonic()
    srv.spawn()
    assert srv.proc is not None
    try:
        with httpx.Client(base_url=srv.base, timeout=2) as c:
            while time.monotonic() - t0 < GIVE_UP_S and srv.proc.poll() is None:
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
        srv.stop()
    text = srv.log_path.read_text(errors="replace")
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
    for target_id, key, limit, what in (("coldstart-live", "live", LIVE_MAX_S, "/healthz 200 after"),
                                        ("coldstart-ready", "ready", READY_MAX_S, "/readyz 200 after")):
        # a start that never answered counts as the give-up time, which fails the target
        rows = [(f"start {i + 1}", float(r.get(key, GIVE_UP_S))) for i, r in enumerate(runs)]
        rec.target_within(target_id, what, rows, limit, fmt_s, partial)


SECTIONS = [SectionSpec("coldstart", "11. Fresh start of `gridplan serve` (issue 11)", run_coldstart, (120, 60), TARGETS)]
