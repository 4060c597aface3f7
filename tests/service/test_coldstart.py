"""Cold start after install: the server is live at once and ready after warm-up, and says so.

Bounds are generous (a loaded 2-core machine); what is asserted is the order of events
and the log lines: the server serves before the pool's warm-up ends (so ``/healthz``
never waits for it), the warm-up is logged (clearance > 0 included), every worker
reports ready, the kernels were loaded from the cache that ``make install`` filled (the
warm-up log reports how many kernels it compiled: none), and the server, the pool's
forkserver and its workers all write the one JSON log format.
"""

from __future__ import annotations

import json
import re
import time

import httpx


def test_serve_answers_healthz_then_readyz_and_logs_the_warmup(make_server):
    srv = make_server(GRIDPLAN_WORKERS="1", GRIDPLAN_LOG_LEVEL="info")
    t0 = time.monotonic()
    srv.start(timeout=180)
    ready_after = time.monotonic() - t0
    assert httpx.get(f"{srv.base_url}/healthz", timeout=5).status_code == 200
    log = srv.log()
    assert "warming the planners" in log, log
    assert "clearance 0.3" in log, log
    assert re.search(r"pool worker \d+ ready: .*exact", log), log
    compiled = [int(m) for m in re.findall(r"'compiled': (\d+)", log)]
    assert compiled and compiled[-1] == 0, log  # make install compiled them; serve only loads
    assert ready_after < 180
    whole = srv.log_path.read_text()  # (log() is its tail)
    records = [json.loads(line) for line in whole.splitlines() if line.strip()]  # every line is JSON
    msgs = [r["msg"] for r in records]
    serving = next(i for i, m in enumerate(msgs) if m.startswith("Application startup complete"))
    warmed = next(i for i, m in enumerate(msgs) if m.startswith("planners warm in"))
    first_ready = next(i for i, m in enumerate(msgs) if re.match(r"pool worker \d+ ready", m))
    assert serving < warmed < first_ready, msgs  # start-up does not wait for the warm-up
    assert {r["logger"] for r in records} >= {"uvicorn.error", "gridplan.pool", "gridplan.worker"}
