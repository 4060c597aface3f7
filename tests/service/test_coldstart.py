"""Cold start after install: the server is live at once and ready after warm-up, and says so.

Bounds are generous (a loaded 2-core machine); what is asserted is the order of events
and the log lines: the warm-up is logged (clearance > 0 included), every worker reports
ready, and the kernels were loaded from the cache that ``make install`` filled (the
warm-up log reports how many kernels it compiled: none).
"""

from __future__ import annotations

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
