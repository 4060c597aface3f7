"""Section 8 (issue 5): MGA* plans/s with 1 and 2 Celery workers against the local pool.

Each configuration starts its own ``gridplan serve`` (``python -m service serve``) on a free
loopback port against one fresh PostgreSQL database (created here, dropped at the end);
the Celery ones add ``GRIDPLAN_QUEUE=celery``, a spare Redis database as broker and one
``gridplan worker --concurrency N``, as ``docker-compose.yml`` runs them. The load and the
per-request bookkeeping are the service section's (:mod:`bench.service`), imported: a fixed
number of ``POST /plan`` requests from C concurrent httpx clients, capped in time.

Why it measures what it does: the local pool with the same N beside each Celery run on the
same machine is the only fair comparison on 2 shared cores; *overhead* is the issue's
definition (job ``total_s − planning_s``), which for Celery adds the broker round trip and
the worker's database writes. Every process started here stays in the bench worker's
process group and is stopped (SIGTERM, then SIGKILL to its tree) before the section ends.
"""

from __future__ import annotations

import asyncio
import os
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import httpx

from .record import Config, Recorder, SectionSpec, Table
from .service import (
    ROOT,
    Baseline,
    LoadRun,
    Step,
    _baseline,
    _descendants,
    _drive,
    _free_port,
    _ms,
    _overhead_cells,
    _pct,
    _ready_pool,
    _settle,
    _stop_tree,
    _uptime,
)
from .stats import fmt_s, fmt_x, median

__all__ = ["SECTIONS", "run_celery"]

PRESET = "paper-env1"
ALGORITHM = "mga"
CLIENTS = 8
REDIS = ("127.0.0.1", 6379)
PG_ADMIN = "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
READY_TIMEOUT_S = 120.0
WORKER_WARM_S = 90.0


@dataclass(frozen=True)
class Mode:
    """One configuration: the queue backend and N planning processes."""

    queue: str
    n: int

    @property
    def label(self) -> str:
        return f"{self.queue}, {self.n} worker process{'es' if self.n > 1 else ''}"


MODES = (Mode("local", 1), Mode("celery", 1), Mode("local", 2), Mode("celery", 2))


# -- the external services -----------------------------------------------------------------


def _redis_cmd(*lines: str) -> bytes:
    with socket.create_connection(REDIS, timeout=2) as s:
        s.sendall("".join(f"{ln}\r\n" for ln in lines).encode())
        time.sleep(0.05)
        return s.recv(4096)


def _missing_services() -> str | None:
    """Why Redis or PostgreSQL cannot be used, or None."""
    try:
        if not _redis_cmd("PING").startswith(b"+PONG"):
            return "Redis at 127.0.0.1:6379 does not answer PING"
    except OSError as exc:
        return f"Redis at 127.0.0.1:6379 is not reachable ({exc})"
    try:
        _pg("SELECT 1")
    except Exception as exc:  # noqa: BLE001 - any failure means "absent"
        return f"PostgreSQL at 127.0.0.1:5432 (user postgres) is not reachable ({type(exc).__name__})"
    return None


def _spare_redis_db() -> int:
    """An empty Redis database number (highest first, away from the tests' random picks)."""
    for db in range(15, 0, -1):
        if _redis_cmd(f"SELECT {db}", "DBSIZE").split(b"\r\n")[1] == b":0":
            return db
    raise RuntimeError("no empty Redis database among 1..15")


def _pg(sql: str) -> None:
    from sqlalchemy import create_engine, text

    engine = create_engine(PG_ADMIN, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(sql))
    engine.dispose()


# -- the processes ----------------------------------------------------------------------------


class Stack:
    """``gridplan serve`` and, for Celery, ``gridplan worker --concurrency N``; ours to stop.

    Quacks like :class:`bench.service.Server` for :func:`bench.service._drive` (``base``,
    ``cpu_s``).
    """

    def __init__(self, mode: Mode, db_url: str, redis_db: int, tmp: Path) -> None:
        self.mode = mode
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.tmp = tmp
        env = {k: v for k, v in os.environ.items() if not k.startswith("GRIDPLAN_")}
        env.update(
            GRIDPLAN_DATABASE_URL=db_url,
            GRIDPLAN_LOG_LEVEL="warning",
            GRIDPLAN_WORKERS=str(mode.n),
            GRIDPLAN_MAX_TIMEOUT_S="120",
            GRIDPLAN_VISIBILITY_TIMEOUT_S="300",
        )
        if mode.queue == "celery":
            env.update(GRIDPLAN_QUEUE="celery", GRIDPLAN_BROKER_URL=f"redis://127.0.0.1:{REDIS[1]}/{redis_db}")
        self.env = env
        self.procs: list[subprocess.Popen] = []
        self.start_s: float | None = None

    def _spawn(self, name: str, args: list[str]) -> subprocess.Popen:
        with open(self.tmp / f"{name}.log", "ab") as log:
            p = subprocess.Popen(
                [sys.executable, "-m", "service", *args], cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT
            )
        self.procs.append(p)
        return p

    def _tail(self) -> str:
        return (
            " / ".join(
                ln
                for f in sorted(self.tmp.glob("*.log"))
                for ln in f.read_text(errors="replace").strip().splitlines()[-3:]
            )
            or "no output"
        )

    def start(self) -> None:
        t0 = time.perf_counter()
        api = self._spawn("api", ["serve", "--host", "127.0.0.1", "--port", str(self.port)])
        deadline = time.monotonic() + READY_TIMEOUT_S
        while _ready_pool(self.base) is None:
            if api.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{self.mode.label}: the API did not become ready ({self._tail()})")
            time.sleep(0.2)
        if self.mode.queue == "celery":
            self._spawn("worker", ["worker", "--concurrency", str(self.mode.n)])
            self._warm_worker()
        self.start_s = time.perf_counter() - t0

    def _warm_worker(self) -> None:
        """Until N concurrent plans come back finished: the worker is up and its processes warm."""
        body = {"map": {"preset": PRESET}, "algorithm": ALGORITHM}
        deadline = time.monotonic() + WORKER_WARM_S
        with httpx.Client(base_url=self.base, timeout=30) as c:
            k = 0
            while True:
                oks = 0
                for _ in range(2 * self.mode.n):
                    k += 1
                    r = c.post("/plan", params={"wait": 20}, json={**body, "seed": 10_000 + k})
                    oks += r.status_code == 200 and r.json().get("status") == "succeeded"
                if oks == 2 * self.mode.n:
                    return
                if self.procs[-1].poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"{self.mode.label}: the worker did not answer ({self._tail()})")

    def cpu_s(self) -> float | None:
        """CPU seconds so far of the API, the worker and their children."""
        if any(p.poll() is not None for p in self.procs):
            return None
        return sum(sum(_descendants(p.pid).values()) for p in self.procs)

    def stop(self) -> None:
        """SIGTERM each (worker first), then SIGKILL whatever of their trees is left."""
        for p in reversed(self.procs):
            _stop_tree(p)
        self.procs.clear()


def _measure(stack: Stack, step: Step, seed0: int, bl: Baseline) -> LoadRun:
    run = LoadRun(step, load_start=round(os.getloadavg()[0], 2), baseline=bl)
    asyncio.run(_drive(stack, step, seed0, run))  # type: ignore[arg-type]
    return run


# -- the section --------------------------------------------------------------------------------


def run_celery(cfg: Config, rec: Recorder) -> None:
    why = _missing_services()
    if why:
        rec.text(f"**Skipped:** {why}. This section needs Redis on 127.0.0.1:6379 and PostgreSQL on 127.0.0.1:5432.")
        return
    n_req, cap_s = (60, 15.0) if cfg.quick else (200, 30.0)
    redis_db = _spare_redis_db()
    db_name = f"gridplan_bench_{uuid.uuid4().hex[:10]}"
    db_url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{db_name}"
    up_start = _uptime()
    rec.text(
        f'MGA* (`"algorithm": "{ALGORITHM}"`, default variant and parameters) on `{PRESET}`, `POST /plan` with the default '
        f"`wait`, {n_req} requests per configuration from {CLIENTS} concurrent `httpx.AsyncClient`s (one connection each, "
        f"a new seed each, capped at {cap_s:.0f} s) after untimed warm-up requests; the load generator is "
        f"`bench.service`'s. Every configuration is its own `gridplan serve` on 127.0.0.1 against the same fresh "
        f"PostgreSQL database (`{db_name}`, dropped afterwards). *local*: the in-process pool, `GRIDPLAN_WORKERS=N`. "
        f"*celery*: `GRIDPLAN_QUEUE=celery`, broker `redis://127.0.0.1:6379/{redis_db}` (flushed before and after), plus one "
        f"`gridplan worker --concurrency N`. *Overhead* is `timings.total_s − timings.planning_s` of each succeeded job. "
        f"*In-process* is the same plans called with `planners.plan` sequentially in this process (one core).\n\n"
        f"Load at start (`uptime`): `{up_start}`."
    )
    _redis_cmd(f"SELECT {redis_db}", "FLUSHDB")
    _pg(f'CREATE DATABASE "{db_name}"')
    try:
        _run_modes(cfg, rec, db_url, redis_db, n_req, cap_s)
    finally:
        try:
            _redis_cmd(f"SELECT {redis_db}", "FLUSHDB")
        except OSError:
            pass
        _pg(f'DROP DATABASE IF EXISTS "{db_name}" WITH (FORCE)')


def _run_modes(cfg: Config, rec: Recorder, db_url: str, redis_db: int, n_req: int, cap_s: float) -> None:
    """Every configuration in turn: its stack up, the 8-client run, the 1-client run, its stack down."""
    bl = _baseline(ALGORITHM, 60 if not cfg.quick else 30, 10.0, 7_000_000)
    rec.text(
        f"In-process baseline: {len(bl.seconds)} plans, {bl.rate:.1f} plans/s, p50 {_ms(_pct(bl.seconds, 50))}, "
        f"statuses {dict(bl.statuses)}."
        if bl.rate
        else "In-process baseline: no plan finished."
    )
    table = rec.table(
        f"MGA* on {PRESET}: Celery workers against the local pool ({CLIENTS} clients)",
        [
            "Configuration",
            "Requests",
            "Wall",
            "Plans/s",
            "÷ in-process (1 core)",
            "p50",
            "p99",
            "Overhead p50",
            "Overhead p99",
            "of which queue p50",
            "after dispatch p50",
            "Planning p50",
            "CPU / plan (API + workers)",
            "Ready in",
            "Note",
        ],
    )
    low = rec.table(
        "Per-job overhead without queueing: the same configurations at 1 client",
        [
            "Configuration",
            "Requests",
            "Plans/s",
            "p50",
            "Overhead p50",
            "Overhead p99",
            "of which queue p50",
            "after dispatch p50",
            "Client − planning p50",
            "Planning p50",
        ],
    )
    runs: dict[Mode, LoadRun] = {}
    lows: dict[Mode, LoadRun] = {}
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-celery-") as tmp:
        for k, mode in enumerate(MODES):
            if rec.budget.expired():
                table.add(mode.label, 0, *["—"] * 12, "not run: section budget spent")
                continue
            d = Path(tmp) / f"{mode.queue}-{mode.n}"
            d.mkdir()
            stack = Stack(mode, db_url, redis_db, d)
            try:
                stack.start()
                run = _measure(stack, Step(ALGORITHM, CLIENTS, n_req, cap_s), 1_000_000 * (k + 1), bl)
                one = _measure(
                    stack, Step(ALGORITHM, 1, max(20, n_req // 4), cap_s / 3), 1_000_000 * (k + 1) + 500_000, bl
                )
                _settle(stack)  # type: ignore[arg-type]
            except RuntimeError as exc:
                table.add(mode.label, 0, *["—"] * 12, f"failed: {exc}"[:300])
                continue
            finally:
                stack.stop()
            runs[mode], lows[mode] = run, one
            _row(table, mode, run, bl, stack.start_s)
            low.add(
                mode.label,
                f"{one.done}/{one.step.requests}",
                f"{one.rate:.1f}" if one.rate else "—",
                _ms(_pct(one.latency, 50)),
                *_overhead_cells(one),
                _ms(_pct(one.client_minus_planning, 50)),
                _ms(_pct(one.planning, 50)),
            )
    _closing(rec, cfg, runs, lows, _uptime())


def _row(table: Table, mode: Mode, run: LoadRun, bl: Baseline, start_s: float | None) -> None:
    notes = run.notes()
    other = {c: n for c, n in run.http.items() if c != 200}
    if other:
        notes.append("HTTP " + ", ".join(f"{c}: {n}" for c, n in sorted(other.items())))
    table.add(
        mode.label,
        f"{run.done}/{run.step.requests}",
        fmt_s(run.elapsed_s),
        f"{run.rate:.1f}" if run.rate else "—",
        fmt_x(run.rate / bl.rate if run.rate and bl.rate else None),
        _ms(_pct(run.latency, 50)),
        _ms(_pct(run.latency, 99)),
        *_overhead_cells(run),
        _ms(_pct(run.planning, 50)),
        fmt_s(run.service_cpu_s / run.done) if run.service_cpu_s is not None and run.done else "—",
        _ms(start_s),
        "; ".join(notes) or "ok",
    )


def _closing(rec: Recorder, cfg: Config, runs: dict[Mode, LoadRun], lows: dict[Mode, LoadRun], up_end: str) -> None:
    """The note the issue asks for. Issue 5 sets no threshold here, so no target verdicts: the figures, quoted."""
    parts = []
    for n in (1, 2):
        loc, cel = runs.get(Mode("local", n)), runs.get(Mode("celery", n))
        if cel is None or not cel.rate:
            parts.append(f"celery {n}: not measured")
            continue
        ratio = cel.rate / loc.rate if loc and loc.rate else None
        text = f"celery {n}: {cel.rate:.1f} plans/s" + (f" vs local {loc.rate:.1f} ({fmt_x(ratio)})" if ratio else "")
        c1, l1 = lows.get(Mode("celery", n)), lows.get(Mode("local", n))
        parts.append(
            text
            + f", overhead p50 at {CLIENTS} clients {_ms(_pct(cel.overhead, 50))}"
            + (f" (local {_ms(_pct(loc.overhead, 50))})" if loc and loc.overhead else "")
            + (f", at 1 client {_ms(_pct(c1.overhead, 50))}" if c1 and c1.overhead else "")
            + (f" (local {_ms(_pct(l1.overhead, 50))})" if l1 and l1.overhead else "")
        )
    cel = [r for m, r in lows.items() if m.queue == "celery" and r.overhead]
    loc1 = [r for m, r in lows.items() if m.queue == "local" and r.overhead]
    if cel:
        o = median(x for r in cel for x in r.overhead)
        ol = median(x for r in loc1 for x in r.overhead) if loc1 else None
        parts.append(
            f"per-job overhead of the Celery path (total − planning, median over both 1-client Celery runs) {_ms(o)}"
            + (f" against {_ms(ol)} for the local pool" if ol is not None else "")
        )
    loc2, cel2 = runs.get(Mode("local", 2)), runs.get(Mode("celery", 2))
    if loc2 and cel2 and loc2.planning and cel2.planning:
        parts.append(
            f"at 2 processes the planning p50 itself was {_ms(_pct(cel2.planning, 50))} under Celery against "
            f"{_ms(_pct(loc2.planning, 50))} locally (a longer planning time is less CPU per worker process: "
            f"API, broker polling, load generator and workers share {os.cpu_count()} cores)"
        )
    rec.text(
        "**Figures.** " + ("; ".join(parts) or "none") + ". "
        f"All on {os.cpu_count()} cores shared with the load generator and other engineers' jobs "
        f"(`uptime` at end `{up_end}`); the ratio Celery ÷ local at the same N, measured minutes apart, is the figure that survives that best, and even it moves with the load (compare two runs before drawing conclusions).\n\n"
        "**Across several machines.** Run one Redis and one PostgreSQL reachable from every machine; on each "
        "machine set the same `GRIDPLAN_QUEUE=celery`, `GRIDPLAN_BROKER_URL=redis://<redis host>:6379/0` and "
        "`GRIDPLAN_DATABASE_URL=postgresql+psycopg://…@<postgres host>:5432/gridplan`, run `gridplan db upgrade` once, "
        "then `gridplan serve` on the machine(s) that take requests and `gridplan worker --concurrency <cores>` on "
        "every machine that plans (or `docker compose up --scale worker=N` per host with those URLs). Keep "
        "`GRIDPLAN_MAX_TIMEOUT_S` below `GRIDPLAN_VISIBILITY_TIMEOUT_S` so that a job cut off by a lost worker is "
        "redelivered rather than run twice."
    )


SECTIONS = [
    SectionSpec("celery", "8. Scale-out: Celery workers vs the local pool (issue 5)", run_celery, (180, 90)),
]
