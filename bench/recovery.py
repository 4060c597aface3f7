"""Section 9 (issue 9): how long the service takes to recover from each fault.

Each fault is injected into processes this section starts (never the shared Redis or
PostgreSQL servers): a local pool worker SIGKILLed mid-job, the SQLite file locked by
another process (``BEGIN EXCLUSIVE``), and, when Redis and PostgreSQL answer, a whole
Celery worker SIGKILLed while it holds a job (default lease, ``GRIDPLAN_LEASE_S=15``), a
Celery worker SIGKILLed while it holds prefetched messages, and one of two API processes
SIGKILLed while it holds jobs back for fair shares (issue 20; the broker's own redelivery
is put out of reach, so only the leases can bring the jobs back).

Why these figures: *recovery* is the wall time from the fault (or its end) until the
affected job is stored as done, minus nothing: it includes the job's own re-run, whose
planning time is shown beside it, so the service's share is the difference.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

import httpx

from .record import Config, Recorder, SectionSpec, Table, TargetSpec
from .service import ROOT, _descendants, _free_port, _ready_pool, _stop_tree, _uptime
from .stats import fmt_s

__all__ = ["SECTIONS", "run_recovery"]

LONG = {
    "map": {"preset": "paper-env1"},
    "algorithm": "mga",
    "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
}
QUICK = {"map": {"preset": "paper-env1"}, "algorithm": "astar"}


class _Server:
    """``python -m service serve`` (and optionally ``worker``), in this process group."""

    def __init__(self, tmp: Path, **env: str) -> None:
        self.tmp = tmp
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("GRIDPLAN_")}
        self.env.update({"GRIDPLAN_LOG_LEVEL": "warning", "GRIDPLAN_WORKERS": "2", **env})
        self.procs: list[subprocess.Popen[bytes]] = []

    def spawn(self, name: str, *args: str) -> subprocess.Popen[bytes]:
        with open(self.tmp / f"{name}.log", "ab") as log:
            p = subprocess.Popen([sys.executable, "-m", "service", *args], cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT)
        self.procs.append(p)
        return p

    def start(self) -> None:
        self.spawn("api", "serve", "--host", "127.0.0.1", "--port", str(self.port))
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            if _ready_pool(self.base) is not None:
                return
            time.sleep(0.2)
        raise RuntimeError("the server did not become ready")

    def start_workers(self) -> subprocess.Popen[bytes]:
        """Two ``gridplan worker`` processes, a and b; returns a."""
        a = self.spawn("worker-a", "worker")
        self.spawn("worker-b", "worker")
        return a

    def kill_tree(self, p: subprocess.Popen[bytes]) -> None:
        """SIGKILL ``p`` and every process below it; it is no longer ours to stop."""
        for pid in [*_descendants(p.pid)]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.wait(10)
        self.procs.remove(p)

    def stop(self) -> None:
        for p in reversed(self.procs):
            _stop_tree(p, grace_s=30)
        self.procs.clear()


def _warm(c: httpx.Client) -> None:
    """Until a quick plan comes back (at most 60 tries): the workers are up and warm."""
    for _ in range(60):
        if c.post("/plan", params={"wait": 30}, json=QUICK).status_code == 200:
            break


def _wait_done(c: httpx.Client, job_id: str, timeout: float) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job = c.get(f"/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "cancelled"):
            return job  # type: ignore[no-any-return]
        if time.monotonic() > deadline:
            raise RuntimeError(f"job {job_id} still {job['status']} after {timeout} s")
        time.sleep(0.05)


def _wait_running_pid(c: httpx.Client, job_id: str) -> int:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        for w in c.get("/readyz").json()["pool"]["workers"]:
            if w["job_id"] == job_id:
                return int(w["pid"])
        time.sleep(0.05)
    raise RuntimeError("the job never ran")


def _pool_worker_kill(tmp: Path, table: Table) -> None:
    srv = _Server(tmp, GRIDPLAN_DATABASE_URL=f"sqlite:///{tmp / 'pool.db'}")
    srv.start()
    try:
        with httpx.Client(base_url=srv.base, timeout=30) as c:
            job_id = c.post("/plan", params={"wait": 0}, json={**LONG, "timeout_s": 2, "seed": 1}).json()["id"]
            pid = _wait_running_pid(c, job_id)
            time.sleep(0.5)
            t0 = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            job = _wait_done(c, job_id, 60)
            took = time.monotonic() - t0
        table.add(
            "local pool worker SIGKILL mid-job", f"{job['status']}, attempt {job['attempts']}", fmt_s(took),
            fmt_s(job["timings"]["planning_s"]), "the pool sees the death at once and runs the job again",
        )
    finally:
        srv.stop()


def _sqlite_lock(tmp: Path, table: Table, hold_s: float) -> None:
    db = tmp / "lock.db"
    srv = _Server(tmp, GRIDPLAN_DATABASE_URL=f"sqlite:///{db}")
    srv.start()
    probes: list[float] = []
    codes: list[int] = []
    stop = threading.Event()

    def probe() -> None:
        with httpx.Client(base_url=srv.base, timeout=30) as c:
            while not stop.is_set():
                t0 = time.monotonic()
                c.get("/healthz")
                probes.append(time.monotonic() - t0)
                time.sleep(0.05)

    try:
        with httpx.Client(base_url=srv.base, timeout=60) as c:
            c.post("/plan", json=QUICK)
            th = threading.Thread(target=probe)
            th.start()
            lock = sqlite3.connect(db, timeout=10, isolation_level=None)
            lock.execute("BEGIN EXCLUSIVE")
            t_end = time.monotonic() + hold_s
            while time.monotonic() < t_end:
                codes.append(c.post("/plan", params={"wait": 0}, json=QUICK).status_code)
            lock.execute("ROLLBACK")
            lock.close()
            t0 = time.monotonic()
            while c.post("/plan", params={"wait": 0}, json=QUICK).status_code != 202:
                time.sleep(0.05)
            first = time.monotonic() - t0
            while c.get("/readyz").status_code != 200:
                time.sleep(0.1)
            ready = time.monotonic() - t0
            stop.set()
            th.join(30)
        summary = ", ".join(f"{k}×{codes.count(k)}" for k in sorted(set(codes)))
        table.add(
            f"SQLite held by BEGIN EXCLUSIVE for {hold_s:.0f} s", f"POST answers during it: {summary}",
            f"{fmt_s(first)} to the first 202, {fmt_s(ready)} to /readyz 200", "—",
            f"/healthz max {fmt_s(max(probes))} over {len(probes)} probes during and after",
        )
    finally:
        srv.stop()


def _celery_worker_kill(tmp: Path, table: Table) -> None:
    from .celery import _missing_services

    why = _missing_services()
    if why:
        table.add("Celery worker SIGKILL (whole worker)", "not run", "—", "—", why)
        return
    stack = _CeleryStack()
    srv = _Server(tmp, **stack.env(broker_redelivery=True, GRIDPLAN_WORKERS="1"))
    try:
        srv.start()
        a = srv.start_workers()
        with httpx.Client(base_url=srv.base, timeout=60) as c:
            _warm(c)
            # long enough to be caught running on both workers, even when the second one is still warming up
            ids = [c.post("/plan", params={"wait": 0}, json={**LONG, "timeout_s": 20, "seed": i}).json()["id"] for i in range(2)]
            deadline = time.monotonic() + 240  # the second worker may still be warming up on a loaded machine
            while len({j["id"] for j in c.get("/jobs", params={"status": "running"}).json()["items"]} & set(ids)) < 2:
                if time.monotonic() > deadline:
                    raise RuntimeError("two jobs never ran at once")
                time.sleep(0.05)
            t0 = time.monotonic()
            srv.kill_tree(a)
            jobs = [_wait_done(c, j, 120) for j in ids]
            took = time.monotonic() - t0
        again = [j for j in jobs if j["attempts"] == 2]
        table.add(
            "Celery worker SIGKILL (parent and pool) holding a job",
            ", ".join(f"{j['status']} (attempt {j['attempts']})" for j in jobs), fmt_s(took),
            fmt_s(again[0]["timings"]["planning_s"]) if again else "—",
            "lease 15 s (default) + sweep every 5 s + the re-run; broker visibility timeout 300 s unused",
        )
    finally:
        srv.stop()
        stack.close()


MGA_QUICK = {"map": {"preset": "paper-env1"}, "algorithm": "mga", "params": {"iterations": 20}, "timeout_s": 5}
NO_BROKER_REDELIVERY = {"GRIDPLAN_VISIBILITY_TIMEOUT_S": "3600"}


class _CeleryStack:
    """A fresh PostgreSQL database and a spare Redis database for one Celery run."""

    def __init__(self) -> None:
        from .celery import _pg, _redis_cmd, _spare_redis_db

        self._pg, self._redis_cmd = _pg, _redis_cmd
        self.redis_db = _spare_redis_db()
        self.name = f"gridplan_bench_{uuid.uuid4().hex[:10]}"
        _pg(f'CREATE DATABASE "{self.name}"')
        _redis_cmd(f"SELECT {self.redis_db}", "FLUSHDB")

    def env(self, broker_redelivery: bool = False, **extra: str) -> dict[str, str]:
        """The service's settings for this run; the broker's own redelivery put out of reach
        unless ``broker_redelivery``."""
        return {
            "GRIDPLAN_DATABASE_URL": f"postgresql+psycopg://postgres@127.0.0.1:5432/{self.name}",
            "GRIDPLAN_QUEUE": "celery",
            "GRIDPLAN_BROKER_URL": f"redis://127.0.0.1:6379/{self.redis_db}",
            **({} if broker_redelivery else NO_BROKER_REDELIVERY),
            **extra,
        }

    def close(self) -> None:
        try:
            self._redis_cmd(f"SELECT {self.redis_db}", "FLUSHDB")
        except OSError:
            pass
        self._pg(f'DROP DATABASE IF EXISTS "{self.name}" WITH (FORCE)')


def _wait_all(c: httpx.Client, ids: list[str], timeout: float) -> list[dict[str, Any]]:
    deadline = time.monotonic() + timeout
    done: dict[str, dict[str, Any]] = {}
    while len(done) < len(ids) and time.monotonic() < deadline:
        for j in ids:
            if j not in done:
                job = c.get(f"/jobs/{j}").json()
                if job["status"] in ("succeeded", "failed", "cancelled"):
                    done[j] = job
        time.sleep(0.1)
    return list(done.values())


def _celery_prefetch_kill(tmp: Path, table: Table, rec: Recorder, runs: int) -> None:
    """40 MGA* jobs, two workers of 2 processes each, SIGKILL of one worker 1 s in; `runs` times."""
    from .celery import _missing_services

    why = _missing_services()
    if why:
        table.add("Celery worker SIGKILL with prefetched jobs", "not run", "—", "—", why)
        return
    times: list[float] = []
    complete = 0
    for run in range(runs):
        stack = _CeleryStack()
        srv = _Server(tmp / f"prefetch-{run}", **stack.env(GRIDPLAN_WORKERS="2"))
        srv.tmp.mkdir(parents=True, exist_ok=True)
        try:
            srv.start()
            a = srv.start_workers()
            with httpx.Client(base_url=srv.base, timeout=60) as c:
                _warm(c)
                ids = [c.post("/plan", params={"wait": 0}, json={**MGA_QUICK, "seed": i}).json()["id"] for i in range(40)]
                time.sleep(1.0)
                t0 = time.monotonic()
                srv.kill_tree(a)
                jobs = _wait_all(c, ids, 120)
                took = time.monotonic() - t0
            ok = len(jobs) == len(ids) and all(j["status"] == "succeeded" for j in jobs)
            complete += ok
            times.append(took if ok else float("inf"))
        finally:
            srv.stop()
            stack.close()
    worst = max(times) if times else float("inf")
    table.add(
        f"Celery worker SIGKILL 1 s into 40 MGA* jobs (2 workers × 2 processes), {runs} runs",
        f"all 40 done in {complete} of {runs} runs", f"max {fmt_s(worst)}, median {fmt_s(sorted(times)[len(times) // 2])}",
        "—", "unclaimed messages sent again after GRIDPLAN_DISPATCH_TIMEOUT_S (15 s); broker redelivery 1 h (out of reach)",
    )
    rec.target(
        "issue20-prefetch",
        f"SIGKILL of one of two Celery workers holding prefetched jobs: every job done within {fmt_s(worst)} of the kill "
        f"in the worst of {runs} runs ({complete} of {runs} complete; target ≤ 30 s in each)",
        complete == runs and worst <= 30.0,
    )


def _celery_api_kill(tmp: Path, table: Table, rec: Recorder) -> None:
    """Two APIs (in flight 1), two workers of 1 process, 30 jobs to API 1, SIGKILL of API 1."""
    from .celery import _missing_services

    why = _missing_services()
    if why:
        table.add("Celery API SIGKILL holding jobs back", "not run", "—", "—", why)
        return
    stack = _CeleryStack()
    env = stack.env(GRIDPLAN_WORKERS="1", GRIDPLAN_CELERY_IN_FLIGHT="1")
    api1 = _Server(tmp / "api1", **env)
    api2 = _Server(tmp / "api2", **env)
    for s in (api1, api2):
        s.tmp.mkdir(parents=True, exist_ok=True)
    try:
        api1.start()
        api2.start()
        api2.start_workers()
        with httpx.Client(base_url=api1.base, timeout=60) as c1:
            _warm(c1)
            ids = [c1.post("/plan", params={"wait": 0}, json={**MGA_QUICK, "seed": i}).json()["id"] for i in range(30)]
            held = c1.get("/readyz").json()["pool"]["held"]
        t0 = time.monotonic()
        api1.kill_tree(api1.procs[0])
        with httpx.Client(base_url=api2.base, timeout=60) as c2:
            jobs = _wait_all(c2, ids, 120)
        took = time.monotonic() - t0
        ok = len(jobs) == len(ids) and all(j["status"] == "succeeded" for j in jobs)
        table.add(
            "one of two Celery API processes SIGKILLed holding jobs back (in flight 1)",
            f"{len(jobs)} of 30 done ({held} held back at the kill)", fmt_s(took), "—",
            "its lease (15 s) runs out, the other API's or a worker's sweeper takes the jobs over",
        )
        rec.target(
            "issue20-api-kill",
            f"SIGKILL of one of two API processes holding {held} jobs back: {len(jobs)} of 30 accepted jobs done "
            f"{fmt_s(took)} after the kill (target: all within 30 s)",
            ok and took <= 30.0,
        )
    finally:
        api1.stop()
        api2.stop()
        stack.close()


def run_recovery(cfg: Config, rec: Recorder) -> None:
    rec.text(
        "Each fault hits processes this section starts: `gridplan serve` on a free port with a temporary SQLite file "
        "(local pool of 2), and for Celery one API and two `gridplan worker --concurrency 1` on a fresh PostgreSQL "
        "database and a spare Redis database. *Recovery* is the wall time from the fault (for the lock: from its end) "
        f"until the affected jobs are stored as done; it includes their re-run. Load at start: `{_uptime()}`."
    )
    table = rec.table("Recovery after faults", ["Fault", "Outcome", "Recovery", "Re-run planning", "Note"])
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-recovery-") as d:
        tmp = Path(d)
        for fn in (lambda: _pool_worker_kill(tmp, table), lambda: _sqlite_lock(tmp, table, 5.0 if cfg.quick else 20.0),
                   lambda: _celery_worker_kill(tmp, table),
                   lambda: _celery_prefetch_kill(tmp, table, rec, 2 if cfg.quick else 5),
                   lambda: _celery_api_kill(tmp, table, rec)):
            if rec.budget.expired():
                table.note("budget spent: later faults not run")
                break
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - one fault's failure must not hide the others
                table.note(f"a fault run failed: {type(exc).__name__}: {exc}")
    rec.text(f"Load at end: `{_uptime()}`.")


TARGETS = (
    TargetSpec(
        "issue20-prefetch",
        "issue 20: SIGKILL of one of two Celery workers holding prefetched jobs: every job done within 30 s of the kill, in each of 5 runs",
    ),
    TargetSpec("issue20-api-kill", "issue 20: SIGKILL of one of two API processes holding jobs back: every accepted job done within 30 s"),
)

SECTIONS = [SectionSpec("recovery", "9. Recovery after faults (issues 9 and 20)", run_recovery, (900, 400), TARGETS)]
