"""Section 7 (issue 3): the service's POST /plan throughput, latency and per-job overhead.

The section starts its own ``python -m service serve`` on a free loopback port with a
temporary SQLite database and the default local pool, drives it with a bounded load
(a fixed number of requests from C concurrent keep-alive clients, each run capped in time;
:mod:`bench.rawhttp`, because an httpx client costs more CPU per request than the server),
then stops it and reads every accepted job's final state back from the database.

Why it measures what it does:

* *plans/s and p50/p99* come from the 16-client runs; the baseline beside them is the
  same plans called in-process with ``planners.plan`` on one core, timed in this process
  right before each run, so the ratio survives a noisy shared machine;
* *overhead* is the issue's definition, total seconds minus planning seconds from the
  job's stored timings. Under 16 clients on 2 workers it is mostly waiting for a worker,
  so it is shown split (queue, after dispatch) and measured again with 1-2 clients,
  where it is the service's own cost (that run decides the target);
* *CPU per plan* (API process and workers, from ``/proc``; the load generator, from
  ``time.process_time``) and the cores other processes took meanwhile (``/proc/stat``)
  say what the 2 cores could give, whatever the load average was.

The server runs in the bench worker's process group (no new session), so the harness
killing a section at its hard cap takes the server and its pool down with it.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from .rawhttp import RawClient, RawResponse, TransportError
from .record import Config, Recorder, SectionSpec, Table, TargetSpec
from .stats import fmt_s, fmt_x, median

__all__ = ["SECTIONS", "TARGETS", "run_service"]

ROOT = Path(__file__).resolve().parent.parent
PRESET = "paper-env1"
LOAD_CLIENTS = 16
RATE_MIN = 200.0
DURABLE_MPSO_MIN = 300.0  # issue 9: throughput with an fsync per group commit
DURABLE_ASTAR_MIN = 600.0
P99_MAX_S = 100e-3
OVERHEAD_MAX_S = 3e-3
WARMUP_REQUESTS = 20
START_TIMEOUT_S = 240.0
HTTP_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class Step:
    """One load run: an algorithm, a number of concurrent clients, a request count, a time cap."""

    algorithm: str
    clients: int
    requests: int
    cap_s: float

    @property
    def label(self) -> str:
        return f"{self.algorithm}, {self.clients} client{'s' if self.clients > 1 else ''}"


def _steps(quick: bool) -> list[Step]:
    """The 16-client runs (throughput, latency), then the low-concurrency ones (overhead)."""
    n_load, n_low, cap_load, cap_low = (300, 100, 12.0, 8.0) if quick else (2000, 400, 40.0, 25.0)
    return [
        Step("mpso", LOAD_CLIENTS, n_load, cap_load),
        Step("astar", LOAD_CLIENTS, n_load, cap_load),
        Step("mpso", 1, n_low, cap_low),
        Step("mpso", 2, n_low, cap_low),
        Step("astar", 1, n_low, cap_low),
    ]


# -- measurements --------------------------------------------------------------------------


@dataclass
class Baseline:
    """The same plans in-process, sequentially (one core)."""

    algorithm: str
    seconds: list[float]
    elapsed_s: float
    statuses: Counter

    @property
    def rate(self) -> float | None:
        return len(self.seconds) / self.elapsed_s if self.seconds and self.elapsed_s > 0 else None


@dataclass
class LoadRun:
    """What one load run measured, per request and in total."""

    step: Step
    elapsed_s: float = 0.0
    capped: bool = False
    latency: list[float] = field(default_factory=list)
    overhead: list[float] = field(default_factory=list)
    """total_s - planning_s of each succeeded job (the issue's definition)."""
    queue: list[float] = field(default_factory=list)
    planning: list[float] = field(default_factory=list)
    client_minus_planning: list[float] = field(default_factory=list)
    """Latency seen by the client minus planning_s: the overhead including HTTP and JSON."""
    http: Counter = field(default_factory=Counter)
    job_status: Counter = field(default_factory=Counter)
    accepted: list[str] = field(default_factory=list)
    transport_errors: int = 0
    service_cpu_s: float | None = None
    loadgen_cpu_s: float = 0.0
    machine_cpu_s: float | None = None
    """Busy CPU seconds of the whole machine (all processes, ``/proc/stat``) during the run."""
    load_start: float = 0.0
    baseline: Baseline | None = None

    @property
    def done(self) -> int:
        return len(self.latency)

    @property
    def rate(self) -> float | None:
        return self.done / self.elapsed_s if self.elapsed_s > 0 and self.done else None

    def notes(self) -> list[str]:
        """What a table's note says of the run: its cap, transport errors, jobs that did not succeed."""
        notes = []
        if self.capped:
            notes.append(f"capped at {self.step.cap_s:.0f} s")
        if self.transport_errors:
            notes.append(f"{self.transport_errors} transport errors")
        bad = {s: n for s, n in self.job_status.items() if s != "succeeded"}
        if bad:
            notes.append("jobs " + ", ".join(f"{s} {n}" for s, n in bad.items()))
        return notes


def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if values else None


def _baseline(algorithm: str, n: int, cap_s: float, seed0: int) -> Baseline:
    """``planners.plan`` on ``paper-env1`` n times in a row (or until ``cap_s``), as a worker would.

    The problem (and its geometry) is built once, as the service's per-worker cache does; the
    deadline is the service's default one.
    """
    from planners import Termination, plan
    from planners.formats.presets import get_preset

    problem = get_preset(PRESET)
    for i in range(3):  # imports, numba compilation
        plan(problem, algorithm, seed=i, termination=Termination(timeout_s=10.0))
    seconds: list[float] = []
    statuses: Counter = Counter()
    t_start = time.perf_counter()
    for i in range(n):
        if time.perf_counter() - t_start > cap_s:
            break
        t0 = time.perf_counter()
        r = plan(problem, algorithm, seed=seed0 + i, termination=Termination(timeout_s=10.0))
        seconds.append(time.perf_counter() - t0)
        statuses[r.status.value] += 1
    return Baseline(algorithm, seconds, time.perf_counter() - t_start, statuses)


# -- the server ------------------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _proc_table() -> dict[int, tuple[int, float]]:
    """``{pid: (ppid, cpu seconds)}`` of every process ``/proc`` shows."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[int, tuple[int, float]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            raw = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = raw[raw.rfind(")") + 2 :].split()
        out[int(entry)] = (int(fields[1]), (int(fields[11]) + int(fields[12])) / tick)
    return out


def _machine_busy_s() -> float | None:
    """Busy CPU seconds of all cores since boot (``/proc/stat``: everything but idle and iowait)."""
    try:
        v = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:9]]
    except (OSError, ValueError, IndexError):
        return None
    return (sum(v) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")


def _descendants(root: int) -> dict[int, float]:
    """CPU seconds of ``root`` and every process below it, by pid."""
    table = _proc_table()
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = {}, [root]
    while todo:
        pid = todo.pop()
        if pid in table:
            found[pid] = table[pid][1]
            todo.extend(children.get(pid, []))
    return found


def _ready_pool(base: str) -> dict[str, Any] | None:
    """``/readyz``'s pool once every pool worker of the service at ``base`` is ready, else None."""
    try:
        r = httpx.get(f"{base}/readyz", timeout=2)
        pool = r.json().get("pool", {}) if r.status_code == 200 else {}
        if pool and pool.get("ready_workers") == pool.get("size"):
            return pool  # type: ignore[no-any-return]
    except (httpx.HTTPError, ValueError):
        pass
    return None


def _stop_tree(proc: subprocess.Popen, grace_s: float = 20.0) -> None:
    """SIGTERM ``proc`` (graceful; SIGKILL after ``grace_s``), then SIGKILL whatever of its
    tree (as it was before the signal) is left in our process group."""
    tree = list(_descendants(proc.pid))
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    me = os.getpgrp()
    for pid in tree:
        try:
            if pid != proc.pid and os.getpgid(pid) == me:  # still one of its, in our group
                os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


class Server:
    """``python -m service serve`` on loopback with a temporary SQLite file; ours to stop."""

    def __init__(self, tmp: Path, env: dict[str, str] | None = None, name: str = "bench") -> None:
        self.db_path = tmp / f"{name}.db"
        self.log_path = tmp / f"{name}.log"
        self.extra_env = dict(env or {})
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.pool_size: int | None = None
        self.start_s: float | None = None

    def spawn(self) -> None:
        """Start the process and return at once (:meth:`start` also waits for every pool worker)."""
        env = {k: v for k, v in os.environ.items() if not k.startswith("GRIDPLAN_")}  # the defaults, not a caller's
        env.update({"GRIDPLAN_DATABASE_URL": f"sqlite:///{self.db_path}", "GRIDPLAN_LOG_LEVEL": "warning", **self.extra_env})
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, *self.command()],
                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
            )

    def start(self) -> None:
        t0 = time.perf_counter()
        self.spawn()
        assert self.proc is not None
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            pool = _ready_pool(self.base)
            if pool is not None:
                self.pool_size = int(pool["size"])
                break
            if self.proc.poll() is not None or time.monotonic() > deadline:
                tail = self.log_path.read_text(errors="replace").strip().splitlines()[-5:]
                self.stop()
                raise RuntimeError(f"the service did not become ready ({' / '.join(tail) or 'no output'})")
            time.sleep(0.2)
        self.start_s = time.perf_counter() - t0

    def command(self) -> list[str]:
        """What runs after ``python``: the service itself (a subclass may run a variant)."""
        return ["-m", "service", "serve", "--host", "127.0.0.1", "--port", str(self.port)]

    def cpu_s(self) -> float | None:
        """CPU seconds used so far by the server and its pool (live processes only)."""
        if self.proc is None or self.proc.poll() is not None:
            return None
        return sum(_descendants(self.proc.pid).values())

    def stop(self) -> None:
        """SIGTERM (graceful), then SIGKILL to whatever of the server's tree is left."""
        if self.proc is not None:
            _stop_tree(self.proc)


@contextmanager
def _serving(tmp: Path, env: dict[str, str] | None = None, name: str = "bench") -> Iterator[Server]:
    server = Server(tmp, env, name)
    server.start()
    try:
        yield server
    finally:
        server.stop()


# -- the load generator ------------------------------------------------------------------------


def _accepted_id(resp: httpx.Response | RawResponse) -> tuple[str | None, dict[str, Any]]:
    """The job id of an accepted request (200 finished, 202 pending, 422 closed environment) and the body."""
    try:
        job = resp.json()
    except ValueError:
        return None, {}
    job_id = (job.get("id") or job.get("job_id")) if isinstance(job, dict) else None
    return (job_id if resp.status_code in (200, 202, 422) else None), (job if isinstance(job, dict) else {})


def _record(run: LoadRun, resp: httpx.Response | RawResponse, latency: float) -> None:
    run.http[resp.status_code] += 1
    job_id, job = _accepted_id(resp)
    if job_id:
        run.accepted.append(job_id)
    if resp.status_code != 200:
        return
    run.job_status[job.get("status")] += 1
    run.latency.append(latency)
    tm = job.get("timings") or {}
    if job.get("status") == "succeeded" and tm.get("total_s") is not None and tm.get("planning_s") is not None:
        run.overhead.append(tm["total_s"] - tm["planning_s"])
        run.queue.append(tm["queue_s"])
        run.planning.append(tm["planning_s"])
        run.client_minus_planning.append(latency - tm["planning_s"])


async def _drive(server: Server, step: Step, seed0: int, run: LoadRun) -> None:
    """``step.clients`` clients (one connection each) share ``step.requests`` requests.

    Wall time and CPU are measured around the timed requests only (not the warm-up).
    """
    body = {"map": {"preset": PRESET}, "algorithm": step.algorithm}
    clients = [RawClient(server.base, HTTP_TIMEOUT_S) for _ in range(step.clients)]
    try:
        for k in range(WARMUP_REQUESTS):  # connections, caches (the jobs still count in the lost check)
            resp = await clients[k % len(clients)].post_json("/plan", {**body, "seed": seed0 - 1 - k})
            job_id, _ = _accepted_id(resp)
            if job_id:
                run.accepted.append(job_id)
        todo = iter(range(step.requests))
        stop_at = time.monotonic() + step.cap_s

        async def client(c: RawClient) -> None:
            for i in todo:
                if time.monotonic() > stop_at:
                    run.capped = True
                    return
                t0 = time.perf_counter()
                try:
                    resp = await c.post_json("/plan", {**body, "seed": seed0 + i})
                except TransportError:
                    run.transport_errors += 1
                    continue
                _record(run, resp, time.perf_counter() - t0)

        cpu0, gen0, all0, t0 = server.cpu_s(), time.process_time(), _machine_busy_s(), time.perf_counter()
        await asyncio.gather(*(client(c) for c in clients))
        run.elapsed_s = time.perf_counter() - t0
        cpu1, run.loadgen_cpu_s, all1 = server.cpu_s(), time.process_time() - gen0, _machine_busy_s()
        run.machine_cpu_s = all1 - all0 if all0 is not None and all1 is not None else None
        run.service_cpu_s = cpu1 - cpu0 if cpu0 is not None and cpu1 is not None else None
    finally:
        for c in clients:
            await c.aclose()


def _measure(server: Server, step: Step, seed0: int, baseline: Baseline) -> LoadRun:
    run = LoadRun(step, load_start=round(os.getloadavg()[0], 2), baseline=baseline)
    asyncio.run(_drive(server, step, seed0, run))
    return run


def _settle(server: Server, timeout_s: float = 30.0) -> int | None:
    """Wait until no job is queued or running; the number still active (None if unknown)."""
    deadline = time.monotonic() + timeout_s
    active = None
    while time.monotonic() < deadline:
        try:
            r = httpx.get(f"{server.base}/jobs", params={"status": ["queued", "running"], "limit": 1}, timeout=10)
            active = int(r.json()["total"])
        except (httpx.HTTPError, ValueError, KeyError):
            active = None
        if active == 0:
            return 0
        time.sleep(0.5)
    return active


def _final_states(db_path: Path, accepted: list[str]) -> tuple[Counter, int, int]:
    """(status of every accepted job, accepted jobs absent from the DB, DB rows in all)."""
    con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    try:
        rows = dict(con.execute("SELECT id, status FROM jobs").fetchall())
    finally:
        con.close()
    states = Counter(rows[j] for j in accepted if j in rows)
    return states, sum(1 for j in accepted if j not in rows), len(rows)


# -- the section --------------------------------------------------------------------------------


def _ms(seconds: float | None) -> str:
    return fmt_s(seconds) if seconds is not None else "—"


def _overhead_cells(run: LoadRun) -> list[str]:
    """Overhead p50 and p99, of which queue p50, after dispatch (overhead − queue) p50."""
    return [
        _ms(_pct(run.overhead, 50)),
        _ms(_pct(run.overhead, 99)),
        _ms(_pct(run.queue, 50)),
        _ms(median(o - q for o, q in zip(run.overhead, run.queue))),
    ]


def _per_plan(cpu_s: float | None, n: int) -> str:
    return fmt_s(cpu_s / n) if cpu_s is not None and n else "—"


def _cores(run: LoadRun) -> str:
    """CPU seconds per wall second of the run: how much of the 2 cores each side took."""
    if run.elapsed_s <= 0 or run.service_cpu_s is None:
        return "—"
    mine = run.service_cpu_s + run.loadgen_cpu_s
    others = "?" if run.machine_cpu_s is None else f"{max(0.0, run.machine_cpu_s - mine) / run.elapsed_s:.2f}"
    return f"{run.service_cpu_s / run.elapsed_s:.2f} / {run.loadgen_cpu_s / run.elapsed_s:.2f} / {others}"


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], check=False, capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def run_service(cfg: Config, rec: Recorder) -> None:
    q = cfg.quick
    steps = _steps(q)
    up_start = _uptime()
    rec.text(
        f"`python -m service serve` on 127.0.0.1 (a free port), a temporary SQLite file, the default local pool "
        f"(`GRIDPLAN_WORKERS` = number of CPUs); the load generator runs in the bench worker: C concurrent "
        f"keep-alive clients (`bench/rawhttp.py`, one connection each, about 0.2 ms of CPU a request where an "
        f"`httpx.AsyncClient` takes about 3 ms, more than the server's own cost) share a fixed number of `POST /plan` requests "
        f"(`{{\"map\": {{\"preset\": \"{PRESET}\"}}, \"algorithm\": …, \"seed\": i}}`, a new seed each, default `wait`), "
        f"each run capped in time, after {WARMUP_REQUESTS} warm-up requests that are not timed. *In-process* is the "
        f"same plans called with `planners.plan` sequentially in this process (one core), timed right before each "
        f"run. *Overhead* is `timings.total_s − timings.planning_s` of each succeeded job (the issue's definition); "
        f"*queue* is `timings.queue_s` (accepted → handed to a worker), *after dispatch* the rest. *Client − planning* "
        f"is the latency the client saw minus `planning_s` (adds HTTP, validation and JSON). CPU per plan: the server "
        f"and its pool from `/proc` (utime + stime), the load generator from `time.process_time()`, other processes "
        f"(other engineers' jobs) from `/proc/stat` minus both; all share the machine's cores.\n\nLoad at start (`uptime`): `{up_start}`."
    )
    runs: list[LoadRun] = []
    accepted: list[str] = []
    states: Counter | None = None
    missing = rows_total = 0
    active = None
    pool_size = None
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-service-") as tmp:
        with _serving(Path(tmp)) as server:
            pool_size = server.pool_size
            rec.text(f"Server ready in {fmt_s(server.start_s)} (migrations, pool of {pool_size} warmed workers).")
            throughput = rec.table(
                "POST /plan throughput and latency on paper-env1",
                ["Run", "Requests", "Wall", "Plans/s", "In-process plans/s (1 core)", "Service ÷ in-process",
                 "p50", "p99", "max", "HTTP", "1-min load at start", "Note"],
            )
            overhead = rec.table(
                "Per-job overhead (total − planning) and CPU cost",
                ["Run", "Overhead p50", "Overhead p99", "of which queue p50", "after dispatch p50", "Client − planning p50",
                 "Planning p50 (service)", "Planning p50 (in-process)", "Server + pool CPU / plan", "Load generator CPU / plan",
                 "Cores busy: server + pool / load generator / other processes"],
            )
            basetab = rec.table(
                "Baseline: the same plans in-process (`planners.plan`, one core)",
                ["Algorithm", "Plans", "Plans/s", "p50", "p99", "Statuses"],
            )
            for k, step in enumerate(steps):
                if rec.budget.expired():
                    throughput.add(step.label, 0, "—", "—", "—", "—", "—", "—", "—", "—", "—", "not run: section budget spent")
                    continue
                seed0 = 1_000_000 * (k + 1)
                bl = _baseline(step.algorithm, max(50, step.requests // 4), min(8.0, step.cap_s / 3), seed0)
                basetab.add(
                    f"{step.algorithm} (before run {step.label})", len(bl.seconds), f"{bl.rate:.0f}" if bl.rate else "—",
                    _ms(_pct(bl.seconds, 50)), _ms(_pct(bl.seconds, 99)), ", ".join(f"{s} {n}" for s, n in bl.statuses.items()),
                )
                run = _measure(server, step, seed0, bl)
                runs.append(run)
                accepted.extend(run.accepted)
                _report_step(throughput, overhead, run)
            active = _settle(server)
        # The server is stopped (gracefully): read every accepted job's final state from its database.
        if accepted:
            states, missing, rows_total = _final_states(server.db_path, accepted)
        if not rec.budget.expired():
            _durability_cost(rec, Path(tmp), [r for r in runs if r.step.clients == LOAD_CLIENTS])
    up_end = _uptime()
    _lost_table(rec, accepted, states, missing, rows_total, active)
    _targets(rec, q, runs, states, missing, len(accepted))
    _closing(rec, runs, states, missing, len(accepted), pool_size, up_start, up_end)


def _durability_cost(rec: Recorder, tmp: Path, durable: list[LoadRun]) -> None:
    """The 16-client runs again on a server with ``GRIDPLAN_SQLITE_SYNCHRONOUS=NORMAL``
    (no fsync per commit): what the default's fsync per group commit costs."""
    table = rec.table(
        "Durability cost: the default (SQLite synchronous=FULL, an fsync per group commit) against NORMAL",
        ["Run", "FULL plans/s", "NORMAL plans/s", "FULL ÷ NORMAL", "FULL p99", "NORMAL p99"],
    )
    if not durable:
        return
    try:
        with _serving(tmp, {"GRIDPLAN_SQLITE_SYNCHRONOUS": "NORMAL"}, name="normal") as server:
            for k, full in enumerate(durable):
                if rec.budget.expired():
                    table.note("budget spent: later runs not made")
                    break
                lax = _measure(server, full.step, 50_000_000 + 1_000_000 * k, full.baseline)
                ratio = full.rate / lax.rate if full.rate and lax.rate else None
                table.add(
                    full.step.label, f"{full.rate:.0f}" if full.rate else "—", f"{lax.rate:.0f}" if lax.rate else "—",
                    fmt_x(ratio) if ratio else "—", _ms(_pct(full.latency, 99)), _ms(_pct(lax.latency, 99)),
                )
    except Exception as exc:  # noqa: BLE001 - the comparison must not hide the main figures
        table.note(f"comparison failed: {type(exc).__name__}: {exc}")


def _report_step(throughput: Table, overhead: Table, run: LoadRun) -> None:
    """One row in each table for one load run."""
    step, bl = run.step, run.baseline
    bl_rate = bl.rate if bl else None
    notes = run.notes()
    throughput.add(
        step.label, f"{run.done}/{step.requests}", fmt_s(run.elapsed_s), f"{run.rate:.0f}" if run.rate else "—",
        f"{bl_rate:.0f}" if bl_rate else "—", fmt_x(run.rate / bl_rate if run.rate and bl_rate else None),
        _ms(_pct(run.latency, 50)), _ms(_pct(run.latency, 99)), _ms(max(run.latency, default=None)),
        ", ".join(f"{c}: {n}" for c, n in sorted(run.http.items())), f"{run.load_start:.2f}", "; ".join(notes) or "ok",
    )
    overhead.add(
        step.label, *_overhead_cells(run), _ms(_pct(run.client_minus_planning, 50)),
        _ms(_pct(run.planning, 50)), _ms(_pct(bl.seconds, 50) if bl else None),
        _per_plan(run.service_cpu_s, run.done), _per_plan(run.loadgen_cpu_s, run.done), _cores(run),
    )


def _lost_table(rec: Recorder, accepted: list[str], states: Counter | None, missing: int, rows_total: int, active: int | None) -> None:
    t = rec.table(
        "Jobs accounted for (every accepted job's final state, read from the database after the server stopped)",
        ["Accepted (200/202/422 with a job id)", "succeeded", "failed", "cancelled", "still queued/running", "absent from the DB",
         "DB rows in all", "Active when the server was stopped"],
    )
    s = states or Counter()
    t.add(len(accepted), s.get("succeeded", 0), s.get("failed", 0), s.get("cancelled", 0), s.get("queued", 0) + s.get("running", 0),
          missing, rows_total, "?" if active is None else active)


def _lost(states: Counter | None, missing: int) -> int | None:
    """Accepted jobs that did not reach a terminal state or are not in the DB."""
    if states is None:
        return None
    return missing + states.get("queued", 0) + states.get("running", 0)


def _targets(rec: Recorder, quick: bool, runs: list[LoadRun], states: Counter | None, missing: int, n_accepted: int) -> None:
    partial = "quick run" if quick else None
    load_mpso = next((r for r in runs if r.step.algorithm == "mpso" and r.step.clients == LOAD_CLIENTS), None)
    load_astar = next((r for r in runs if r.step.algorithm == "astar" and r.step.clients == LOAD_CLIENTS), None)
    one = next((r for r in runs if r.step.algorithm == "mpso" and r.step.clients == 1), None)
    two = next((r for r in runs if r.step.algorithm == "mpso" and r.step.clients == 2), None)
    if load_mpso is None or not load_mpso.rate:
        rec.target("service-rate", "not measured (no 16-client MPSO* run)", None)
        rec.target("service-p99", "not measured (no 16-client MPSO* run)", None)
    else:
        p = partial or ("capped run" if load_mpso.capped else None)
        rec.target(
            "service-rate",
            f"mpso, {LOAD_CLIENTS} clients: {load_mpso.rate:.0f} plans/s over {load_mpso.done} requests "
            f"(target ≥ {RATE_MIN:.0f})" + (f"; astar {load_astar.rate:.0f} plans/s" if load_astar and load_astar.rate else ""),
            load_mpso.rate >= RATE_MIN, p,
        )
        p99 = _pct(load_mpso.latency, 99)
        rec.target(
            "service-p99",
            f"mpso, {LOAD_CLIENTS} clients: p99 {fmt_s(p99)}, p50 {fmt_s(_pct(load_mpso.latency, 50))} (target p99 ≤ {fmt_s(P99_MAX_S)})"
            + (f"; astar p99 {fmt_s(_pct(load_astar.latency, 99))}" if load_astar and load_astar.latency else ""),
            p99 is not None and p99 <= P99_MAX_S, p,
        )
    if load_mpso is None or load_astar is None or not load_mpso.rate or not load_astar.rate:
        rec.target("service-durable-rate", "not measured (no 16-client MPSO* and A* runs)", None)
    else:
        rec.target(
            "service-durable-rate",
            f"durability on (SQLite synchronous=FULL): mpso {load_mpso.rate:.0f} plans/s (target ≥ {DURABLE_MPSO_MIN:.0f}), "
            f"astar {load_astar.rate:.0f} plans/s (target ≥ {DURABLE_ASTAR_MIN:.0f}); the in-process one-core rates "
            f"in the same run were {load_mpso.baseline.rate:.0f} and {load_astar.baseline.rate:.0f}/s"
            if load_mpso.baseline and load_astar.baseline and load_mpso.baseline.rate and load_astar.baseline.rate
            else f"mpso {load_mpso.rate:.0f}, astar {load_astar.rate:.0f} plans/s",
            load_mpso.rate >= DURABLE_MPSO_MIN and load_astar.rate >= DURABLE_ASTAR_MIN, partial,
        )
    if one is None or not one.overhead:
        rec.target("service-overhead", "not measured (no 1-client MPSO* run)", None)
    else:
        o1 = _pct(one.overhead, 50)
        extra = f"; client-seen latency − planning p50 {fmt_s(_pct(one.client_minus_planning, 50))} (adds HTTP and JSON)"
        extra += f"; 2 clients {fmt_s(_pct(two.overhead, 50))}" if two and two.overhead else ""
        extra += f"; {LOAD_CLIENTS} clients {fmt_s(_pct(load_mpso.overhead, 50))} (mostly queueing for a worker)" if load_mpso and load_mpso.overhead else ""
        rec.target(
            "service-overhead",
            f"mpso, 1 client: total − planning p50 {fmt_s(o1)}, p99 {fmt_s(_pct(one.overhead, 99))} (target ≤ {fmt_s(OVERHEAD_MAX_S)}){extra}",
            o1 is not None and o1 <= OVERHEAD_MAX_S, partial,
        )
    lost = _lost(states, missing)
    if lost is None:
        rec.target("service-lost", "not measured (no job accepted or the database was not read)", None)
    else:
        s = states or Counter()
        rec.target(
            "service-lost",
            f"{lost} of {n_accepted} accepted jobs lost (not in the DB or not terminal after the run); "
            f"succeeded {s.get('succeeded', 0)}, failed {s.get('failed', 0)}, cancelled {s.get('cancelled', 0)}",
            lost == 0, partial,
        )


def _closing(
    rec: Recorder, runs: list[LoadRun], states: Counter | None,
    missing: int, n_accepted: int, pool_size: int | None, up_start: str, up_end: str,
) -> None:
    """The note the issue asks for: the figures, quoted."""
    parts = []
    for r in runs:
        if not r.rate:
            continue
        bl = r.baseline
        parts.append(
            f"{r.step.label}: {r.rate:.0f} plans/s"
            + (f" ({fmt_x(r.rate / bl.rate)} the in-process one-core rate of {bl.rate:.0f}/s)" if bl and bl.rate else "")
            + f", p50 {fmt_s(_pct(r.latency, 50))}, p99 {fmt_s(_pct(r.latency, 99))}, overhead p50 {fmt_s(_pct(r.overhead, 50))}"
            + (f" (after dispatch {fmt_s(median(o - qu for o, qu in zip(r.overhead, r.queue)))})" if r.overhead else "")
            + (f", server + pool CPU {_per_plan(r.service_cpu_s, r.done)}/plan" if r.service_cpu_s is not None else "")
            + (f", cores busy (server + pool / load generator / other processes) {_cores(r)}" if r.service_cpu_s is not None else "")
        )
    lost = _lost(states, missing)
    text = "**Figures.** " + "; ".join(parts) + ". "
    text += f"Jobs lost: {lost if lost is not None else '?'} of {n_accepted} accepted. "
    text += (
        f"The pool had {pool_size} workers on {os.cpu_count()} cores shared with the load generator "
        f"(and with other engineers' jobs: `uptime` at start `{up_start}`, at end `{up_end}`), so on a loaded machine "
        "these figures understate an idle one; the CPU-per-plan columns depend much less on it."
    )
    rec.text(text)


T = TargetSpec
TARGETS = {
    "service-rate": T("service-rate", f"service: ≥ {RATE_MIN:.0f} plans/s for MPSO* on `{PRESET}` (POST /plan, {LOAD_CLIENTS} clients, this 2-core machine)"),
    "service-p99": T("service-p99", f"service: p99 latency ≤ {P99_MAX_S * 1e3:.0f} ms (MPSO*, {LOAD_CLIENTS} clients)"),
    "service-overhead": T("service-overhead", f"service: overhead ≤ {OVERHEAD_MAX_S * 1e3:.0f} ms per job (total − planning seconds, median, MPSO* at 1 client)"),
    "service-durable-rate": T("service-durable-rate", f"service (issue 9): with durability on, ≥ {DURABLE_MPSO_MIN:.0f} plans/s MPSO* and ≥ {DURABLE_ASTAR_MIN:.0f} plans/s A* on `{PRESET}`, {LOAD_CLIENTS} clients"),
    "service-lost": T("service-lost", "service: zero jobs lost (every accepted job in the DB in a terminal state)"),
}

SECTIONS = [
    SectionSpec(
        "service", "7. Service: POST /plan throughput, latency and overhead (issue 3)", run_service, (200, 110),
        tuple(TARGETS.values()),
    ),
]
