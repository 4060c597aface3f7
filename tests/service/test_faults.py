"""Faults injected into a real server (local pool, SQLite): a database locked by another
process, read-only database files, a planning worker killed mid-job, and the fsync that
makes an answered job durable. Every process here is the test's own."""

from __future__ import annotations

import os
import re
import shutil
import signal
import sqlite3
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.conftest import ServerProcess
from tests.support import LONG_JOB, assert_problem, job_count, until, wait_running, wait_terminal

# A pool worker killed mid-job runs it again: tests/service/test_durability.py.

QUICK = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}


def _sqlite_path(srv: ServerProcess) -> Path:
    assert srv.database_url.startswith("sqlite:///"), "these faults are SQLite's"
    return Path(srv.database_url.removeprefix("sqlite:///"))


class LiveServer(ServerProcess):
    """A server that may start unready (its database refuses writes): wait for /healthz only."""

    def wait_ready(self, timeout: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}; log:\n{self.log()}")
            try:
                if httpx.get(f"{self.base_url}/healthz", timeout=2).status_code == 200:
                    return {}
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server not up after {timeout} s; log:\n{self.log()}")


def test_locked_database_answers_503_or_later_never_500_and_healthz_stays_fast(
    make_server: Any, tmp_path: Path
) -> None:
    # sweeps every second: /readyz trusts writes again 2 sweeps + 1 s after the last failure
    srv = make_server(database_url=f"sqlite:///{tmp_path / 'locked.db'}", GRIDPLAN_SWEEP_S="1").start()
    with srv.client() as c:
        assert c.post("/plan", json=QUICK).json()["status"] == "succeeded"
        before = job_count(c)
    probes: list[tuple[int, float, float]] = []  # status, seconds taken, when it ended (monotonic)
    posts: list[httpx.Response] = []
    stop = threading.Event()

    def probe() -> None:
        with srv.client(timeout=30) as c:
            while not stop.is_set():
                t0 = time.monotonic()
                r = c.get("/healthz")
                probes.append((r.status_code, time.monotonic() - t0, time.monotonic()))
                time.sleep(0.05)

    def post() -> None:
        with srv.client(timeout=60) as c:
            while not stop.is_set():
                posts.append(c.post("/plan", params={"wait": 0}, json={**QUICK, "seed": len(posts)}))

    lock = sqlite3.connect(_sqlite_path(srv), timeout=10, isolation_level=None)
    lock.execute("BEGIN EXCLUSIVE")
    locked_at = time.monotonic()
    threads = [threading.Thread(target=probe), threading.Thread(target=post)]
    for t in threads:
        t.start()
    with srv.client() as c:  # hold the lock until the service has felt it: 503s answered, /readyz unready

        def felt() -> httpx.Response | None:
            if not any(r.status_code == 503 for r in posts):
                return None
            ready = c.get("/readyz")
            return ready if ready.status_code == 503 else None

        locked_ready = until(felt, timeout=60, every=0.2, what="the lock being felt")
        time.sleep(2)  # and a while longer, with the probes and posts still going
    unlocked_at = time.monotonic()
    lock.execute("ROLLBACK")
    lock.close()
    time.sleep(1)
    stop.set()
    for t in threads:
        t.join(60)

    assert probes and all(code == 200 for code, _, _ in probes)
    slowest = max(s for _, s, _ in probes)
    # /healthz never waits on the database: probes kept ending while the lock was held (one that
    # waited would end only after the rollback). Counted, not timed: a slow machine cannot fail it.
    during = [end for _, _, end in probes if locked_at + 0.5 < end < unlocked_at]
    assert len(during) >= 3, f"{len(during)} /healthz probes ended in the {unlocked_at - locked_at:.1f} s the database was locked (slowest {slowest:.3f} s)"
    print(f"lock: {len(probes)} /healthz probes, slowest {slowest * 1000:.0f} ms; POST answers {sorted(set(codes := [r.status_code for r in posts]))}")
    codes = [r.status_code for r in posts]
    assert 503 in codes, codes  # the lock was felt, and answered
    assert set(codes) <= {202, 503}, [(r.status_code, r.text[:200]) for r in posts if r.status_code not in (202, 503)]
    for r in posts:
        if r.status_code == 503:
            assert_problem(r, 503, "storage_unavailable")
            assert int(r.headers["retry-after"]) >= 1
    assert locked_ready.status_code == 503, locked_ready.text
    accepted = [r.json()["id"] for r in posts if r.status_code == 202]
    with srv.client() as c:
        # every 202 is stored and runs; no 503 left a job behind
        assert job_count(c) == before + len(accepted)
        for job_id in accepted:
            assert wait_terminal(c, job_id, timeout=60)["status"] == "succeeded"
        assert c.post("/plan", json=QUICK).status_code == 200  # writes flow again
        deadline = time.monotonic() + 30
        while c.get("/readyz").status_code != 200:
            assert time.monotonic() < deadline, "/readyz never recovered"
            time.sleep(0.2)


def test_read_only_database_gives_503_and_an_unready_readyz(make_server: Any, tmp_path: Path) -> None:
    if shutil.which("chattr") is None:
        pytest.skip("chattr is not installed")
    url = f"sqlite:///{tmp_path / 'ro.db'}"
    first = make_server(database_url=url).start()
    with first.client() as c:
        job = c.post("/plan", json=QUICK).json()
    first.stop()
    db = tmp_path / "ro.db"
    if subprocess.run(["chattr", "+i", str(db)], capture_output=True, check=False).returncode != 0:
        pytest.skip("this filesystem does not support chattr +i (immutable files)")
    try:
        ro = LiveServer(url, tmp_path / "ro.log", GRIDPLAN_WORKERS="1")
        try:
            ro.start()
            with ro.client() as c:
                ready = c.get("/readyz")
                assert ready.status_code == 503, ready.text
                assert ready.json()["code"] == "not_ready" and ready.json()["database"] is False
                r = c.post("/plan", json=QUICK)
                assert_problem(r, 503, "storage_unavailable")
                assert r.headers["retry-after"]
                assert c.get(f"/jobs/{job['id']}").json()["status"] == "succeeded"  # reads go on
                assert c.get("/healthz").status_code == 200
        finally:
            ro.stop()
    finally:
        subprocess.run(["chattr", "-i", str(db)], check=False)


def test_pool_worker_killed_too_often_gives_up(make_server: Any) -> None:
    srv = make_server(GRIDPLAN_MAX_ATTEMPTS="1").start()
    with srv.client() as c:
        victim = c.post("/plan", params={"wait": 0}, json=LONG_JOB).json()["id"]
        os.kill(wait_running(c, victim)["pid"], signal.SIGKILL)
        job = wait_terminal(c, victim, timeout=30)
        assert job["status"] == "failed" and job["error"]["code"] == "worker_lost", job
        assert job["attempts"] == 1


def _fsyncs_while_accepting(srv: ServerProcess, n: int) -> tuple[int, list[str]]:
    """fsync/fdatasync calls by the server (all its threads) while it accepts ``n`` jobs
    one after another (each in its own group commit: nothing else is waiting)."""
    assert srv.proc is not None
    out = srv.log_path.with_suffix(".strace")
    tracer = subprocess.Popen(
        ["strace", "-f", "-qq", "-e", "trace=fsync,fdatasync", "-o", str(out), "-p", str(srv.proc.pid)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ids = []
    try:
        time.sleep(2)  # strace attaches to every thread
        with srv.client() as c:
            for i in range(n):
                r = c.post("/plan", params={"wait": 0}, json={**LONG_JOB, "timeout_s": 60, "seed": i})
                assert r.status_code == 202, r.text
                ids.append(r.json()["id"])
        time.sleep(0.5)
    finally:
        tracer.send_signal(signal.SIGINT)
        tracer.wait(10)
        with srv.client() as c:
            for job_id in ids:
                c.delete(f"/jobs/{job_id}")
    lines = [ln for ln in out.read_text().splitlines() if re.search(r"\b(fsync|fdatasync)\(", ln)]
    return len(lines), lines


@pytest.mark.skipif(shutil.which("strace") is None, reason="strace is not installed")
def test_every_group_commit_of_an_accepted_job_is_fsynced(make_server: Any, tmp_path: Path) -> None:
    durable = make_server(database_url=f"sqlite:///{tmp_path / 'full.db'}", GRIDPLAN_WORKERS="1").start()
    n = 20
    count, lines = _fsyncs_while_accepting(durable, n)
    if count == 0 and "attach" in durable.log():
        pytest.skip("strace cannot attach here (no ptrace)")
    # each accepted job was answered after its own commit: at least one fsync each
    assert count >= n, (count, lines[:5])
    durable.stop()
    # control: NORMAL (not durable on power loss) does not fsync per commit, so the
    # count above measures the setting, not some unrelated fsync
    lax = make_server(
        database_url=f"sqlite:///{tmp_path / 'normal.db'}", GRIDPLAN_WORKERS="1", GRIDPLAN_SQLITE_SYNCHRONOUS="NORMAL"
    ).start()
    lax_count, _ = _fsyncs_while_accepting(lax, n)
    assert lax_count < n // 2, lax_count
