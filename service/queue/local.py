"""The ``local`` backend: a pool of worker processes driven from the event loop.

Why not ``concurrent.futures.ProcessPoolExecutor``: when one of its workers dies the
whole pool breaks and every pending job fails with it. Here each worker has its own
pipe and runs one job at a time, so the parent always knows which job a dead worker
held (that job runs again, up to ``max_attempts``; the others go on) and replaces the worker.

The loop watches each worker's pipe and process sentinel (``add_reader``): no threads,
no polling. Cancel and deadline overrun use a shared integer per worker, polled by the
planner through ``Termination.cancel``; a worker that does not stop within
``kill_grace_s`` is killed and replaced.

A job's claim (``running``, its attempt and holder) is written only once it has run
``CLAIM_AFTER_S``; a shorter job's start and attempt are written with its outcome. A
planning request of a few milliseconds thus costs two writes (accept, finish), not
three, while ``GET /jobs/{id}`` of a longer job says ``running`` within that moment.
Nothing depends on the claim in local mode: this process holds every job it
dispatched, and one that a crash interrupts is queued again at the next start.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing as mp
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from ..jobs import JobRecord
from ..jobs.spec import Outcome
from ..maps.packing import PackedMap
from ..runner.process import MapLRU, worker_main
from ..storage.models import JobStatus, utcnow
from .base import JobQueue
from .fair import LANES as PRIORITIES
from .fair import FairQueue

__all__ = ["LocalQueue"]

CLAIM_AFTER_S = 0.2
"""A job still running after this long has its claim written (see the module docstring)."""

log = logging.getLogger("gridplan.pool")


@contextlib.contextmanager
def _blocking(conn: Any) -> Iterator[None]:
    """The pipe in blocking mode for one message: uvloop's add_reader makes the fd
    non-blocking, and a message over the socket buffer (a 4096² map's cells, ~2 MB) would
    fail half-sent with EAGAIN, which reads as a dead worker."""
    fd = conn.fileno()
    was = os.get_blocking(fd)
    os.set_blocking(fd, True)
    try:
        yield
    finally:
        os.set_blocking(fd, was)


@dataclass
class _Running:
    seq: int
    rec: JobRecord
    timers: list[asyncio.TimerHandle] = field(default_factory=list)
    killed_for: str | None = None
    """Why the parent killed the worker: ``deadline_exceeded`` or ``cancelled``."""
    claimed: bool = False
    """Whether its claim was sent to the database (see CLAIM_AFTER_S)."""


@dataclass(eq=False)
class _Worker:
    proc: Any
    conn: Connection
    cancel_seq: Any
    lru: MapLRU
    ready: bool = False
    dead: bool = False
    running: _Running | None = None
    algorithms: list[str] = field(default_factory=list)


class LocalQueue(JobQueue):
    name = "local"
    sends_cells = True
    dispatches_before_commit = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._ctx = mp.get_context(self.settings.pool_context)
        self._workers: list[_Worker] = []
        self._pending: FairQueue[tuple[JobRecord, PackedMap]] = FairQueue()
        self._seq = 0
        self._stopping = False
        self._cut_off = False
        self._early_deaths = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._tasks: set[asyncio.Task[Any]] = set()
        self.algorithms: list[str] = []

    # -- lifecycle -----------------------------------------------------------------------

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        if not logging.getLogger().handlers and not log.handlers:  # uvicorn configures only its own loggers
            handler = logging.StreamHandler()
            handler.setFormatter(logging.Formatter("%(levelname)s:     %(name)s: %(message)s"))
            log.addHandler(handler)
            log.setLevel(self.settings.log_level.upper())
        log.info("starting %d pool workers (warm-up: %s)", self.settings.workers, "on" if self.settings.warmup else "off")
        if self.settings.pool_context == "forkserver":
            self._ctx.set_forkserver_preload(["service.runner.preload" if self.settings.warmup else "service.runner.process"])
        self._spawn_task(self._start_workers())
        self.start_sweeper()

    async def _start_workers(self) -> None:
        """Start the pool without holding up the server's start-up.

        The forkserver imports its preload (the planners' warm-up) before it forks anything,
        so the first ``Process.start()`` waits for the whole warm-up: about a second when
        ``make install`` filled the kernel cache, a minute or more when it did not. Made in
        a thread, it lets the server answer ``/healthz`` (and accept jobs, which wait in the
        queue) at once, with ``/readyz`` saying ``not_ready`` until a worker is.
        """
        try:
            first = await asyncio.to_thread(self._launch)
            if self._stopping:
                first[0].kill()
                first[0].join(timeout=1)
                return
            self._attach(*first)
            for _ in range(self.settings.workers - 1):  # forked from the warm forkserver at once
                if self._stopping:
                    return
                self._spawn()
        except Exception:  # /readyz stays not_ready; say why
            log.exception("the worker pool could not start")

    async def recover(self) -> int:
        """Run again the jobs a previous process of this server left queued or running
        (oldest first); one given ``max_attempts`` runs already fails ``interrupted``."""
        recs = await self.jobs.take_all_active()
        for rec in recs:
            packed = await asyncio.to_thread(self.find_map, rec.map_id)
            if packed is None:
                await self._fail(rec.id, "internal_error", f"the job's map {rec.map_id} is missing", held=False)
                continue
            self.submit(rec, packed)
        if recs:
            log.info("recovery: %d job(s) queued again", len(recs))
        return len(recs)

    async def stop(self) -> None:
        """Graceful stop: hand out no more jobs, let running ones end within
        ``stop_grace_s`` (their outcomes are stored), then stop the workers. A job still
        running stays ``running`` in the database and runs again at the next start;
        queued ones stay queued."""
        await self.stop_sweeper()
        self._stopping = True
        deadline = time.monotonic() + self.settings.stop_grace_s
        while any(w.running is not None and not w.dead for w in self._workers) and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        if self._tasks:  # outcomes being stored
            await asyncio.wait(list(self._tasks), timeout=max(1.0, deadline - time.monotonic()))
        self._cut_off = True  # a job stopped from here on is not finished: it runs again
        for w in self._workers:
            try:
                w.conn.send(None)
            except OSError:
                pass
        for _ in range(30):
            if all(not w.proc.is_alive() for w in self._workers):
                break
            await asyncio.sleep(0.1)
        for w in list(self._workers):
            if w.proc.is_alive():
                w.proc.kill()
            self._detach(w)
            w.proc.join(timeout=1)
        self._workers.clear()

    def _spawn(self) -> None:
        self._attach(*self._launch())

    def _launch(self) -> tuple[Any, Connection, Any]:
        """A new worker process, its end of the pipe and its cancel integer (blocks while a forkserver warms up)."""
        parent, child = self._ctx.Pipe(duplex=True)
        cancel_seq = self._ctx.RawValue("q", 0)
        options = {
            "warmup": self.settings.warmup,
            "map_cache_size": self.settings.map_cache_size,
            "map_cache_mb": self.settings.map_cache_mb,
            "log_level": self.settings.log_level,
            "log_format": self.settings.log_format,
        }
        proc = self._ctx.Process(
            target=worker_main,
            args=(child, cancel_seq, options),
            name="gridplan-worker",
            daemon=True,
        )
        proc.start()
        child.close()
        return proc, parent, cancel_seq

    def _attach(self, proc: Any, parent: Connection, cancel_seq: Any) -> None:
        """Watch a launched worker's pipe and exit from the event loop."""
        assert self._loop is not None
        w = _Worker(proc, parent, cancel_seq, MapLRU(self.settings.map_cache_size, self.settings.map_cache_mb))
        self._workers.append(w)
        self._loop.add_reader(parent.fileno(), self._on_message, w)
        self._loop.add_reader(proc.sentinel, self._on_exit, w)

    def _detach(self, w: _Worker) -> None:
        if self._loop is not None and not w.dead:
            for fd in (w.conn.fileno(), w.proc.sentinel):
                try:
                    self._loop.remove_reader(fd)
                except (ValueError, OSError):
                    pass
        w.dead = True
        try:
            w.conn.close()
        except OSError:
            pass

    # -- queue ---------------------------------------------------------------------------

    def depth(self) -> int:
        return len(self._pending)

    def unclaimed_running(self, owner: str) -> int:
        return sum(
            1 for w in self._workers
            if w.running is not None and not w.running.claimed and w.running.rec.owner == owner
            and w.running.rec.id not in self._uncommitted  # not in the database yet: not counted there either
        )

    def depths(self) -> dict[str, int]:
        return {lane: self._pending.count(lane) for lane in PRIORITIES}

    def _enqueue(self, rec: JobRecord, packed: PackedMap | None) -> None:
        assert packed is not None, "the local pool sends map cells with the job"
        self._pending.push(rec.id, (rec, packed), owner=rec.owner, priority=rec.priority)
        self._dispatch()

    def _dispatch(self) -> None:
        if self._stopping:
            return
        for w in list(self._workers):  # _send may drop a worker that just died
            if not self._pending:
                return
            if w.ready and not w.dead and w.running is None:
                _, (rec, packed) = self._pending.pop()  # type: ignore[misc]
                self._send(w, rec, packed)

    def _send(self, w: _Worker, rec: JobRecord, packed: PackedMap) -> None:
        assert self._loop is not None
        self._seq += 1
        seq = self._seq
        spec = rec.spec
        missing, _ = w.lru.touch(spec.map_id, packed.width * packed.height)
        cells = (packed.width, packed.height, packed.cells) if missing else None
        started = utcnow()  # before the send: the woken worker may run before this process does
        try:
            # uvloop's add_reader leaves the fd non-blocking: a map over the socket buffer
            # (~200 kB packed, 1.6 M cells) would fail with EAGAIN; the idle worker reads at once
            with _blocking(w.conn):
                w.conn.send(("job", seq, spec.to_dict(), cells))
        except OSError:
            # the worker just died: keep the job, first in line
            self._pending.push(spec.job_id, (rec, packed), owner=rec.owner, priority=rec.priority, front=True)
            self._on_exit(w)
            return
        running = rec.replace(
            status=JobStatus.RUNNING, started_at=started, attempts=rec.attempts + 1, worker_id=self.jobs.worker_id
        )
        self._known[rec.id] = running
        run = _Running(seq, running)
        run.timers.append(
            self._loop.call_later(
                spec.timeout_s + self.settings.kill_grace_s,
                self._kill,
                w,
                seq,
                "deadline_exceeded",
            )
        )
        w.running = run
        # The claim is written only if the job is still running a moment later: a short
        # job's start, attempt and holder go with its outcome, one write instead of two.
        run.timers.append(self._loop.call_later(CLAIM_AFTER_S, self._claim, w, seq))

    def _claim(self, w: _Worker, seq: int) -> None:
        run = w.running
        if run is not None and run.seq == seq and not w.dead and run.rec.started_at is not None:
            run.claimed = True
            self._watch(self.jobs.claim_known(run.rec, run.rec.started_at))

    def _stop_job(self, job_id: str) -> None:
        if self._pending.remove(job_id) is not None:
            return
        for w in self._workers:
            run = w.running
            if run is not None and run.rec.id == job_id:
                w.cancel_seq.value = run.seq
                assert self._loop is not None
                run.timers.append(
                    self._loop.call_later(self.settings.kill_grace_s, self._kill, w, run.seq, "cancelled")
                )

    def _kill(self, w: _Worker, seq: int, why: str) -> None:
        run = w.running
        if run is None or run.seq != seq or w.dead:
            return
        log.warning(
            "worker %s did not stop job %s (%s) in time: killing it",
            w.proc.pid,
            run.rec.id,
            why,
        )
        run.killed_for = why
        w.proc.kill()

    # -- events from workers -------------------------------------------------------------

    def _on_message(self, w: _Worker) -> None:
        try:
            with _blocking(w.conn):  # a long path's "done" message can exceed the socket buffer too
                msg = w.conn.recv()
        except (EOFError, OSError):
            self._on_exit(w)
            return
        kind = msg[0]
        if kind == "done":
            _, seq, outcome = msg
            run = w.running
            if run is None or run.seq != seq:
                return
            for t in run.timers:
                t.cancel()
            w.running = None
            self._dispatch()
            if not self._cut_off:
                self._spawn_task(self._finish(run.rec.id, Outcome(**outcome)))
        elif kind == "ready":
            w.ready, w.algorithms = True, list(msg[2])
            log.info("pool worker %s ready: %s", msg[1], ", ".join(w.algorithms))
            self.algorithms = w.algorithms
            self._early_deaths = 0
            self._dispatch()

    def _on_exit(self, w: _Worker) -> None:
        if w.dead:
            return
        was_ready = w.ready
        self._detach(w)
        w.proc.join(timeout=0.1)
        self._workers.remove(w)
        run = w.running
        if run is not None and not self._stopping:
            for t in run.timers:
                t.cancel()
            if run.killed_for == "deadline_exceeded":
                self._spawn_task(
                    self._fail(
                        run.rec.id,
                        "deadline_exceeded",
                        f"the planner did not stop within {self.settings.kill_grace_s} s of its {run.rec.timeout_s} s deadline; its worker was replaced",
                    )
                )
            elif run.killed_for != "cancelled":  # a cancelled job is already final
                log.error(
                    "worker %s running job %s (attempt %d) died (exit code %s)",
                    w.proc.pid,
                    run.rec.id,
                    run.rec.attempts,
                    w.proc.exitcode,
                )
                why = f"the worker process running this job exited unexpectedly (exit code {w.proc.exitcode})"
                self._spawn_task(self._retry(run.rec, why))
        if self._stopping:
            return
        if not was_ready:
            self._early_deaths += 1
        delay = 0.0 if was_ready else min(30.0, 0.5 * 2 ** min(self._early_deaths, 6))
        assert self._loop is not None
        self._loop.call_later(delay, self._respawn)

    async def _retry(self, rec: JobRecord, why: str) -> None:
        """Its worker died: run the job again (first in line), or give up."""
        try:
            again, stored = await self.jobs.retry(rec, why)
        except Exception:
            log.exception("could not requeue job %s (it runs again at the next start)", rec.id)
            return
        if not again or stored is None or stored.status != JobStatus.QUEUED:
            self._completed(rec.id, stored)
            return
        if self.metrics is not None:
            self.metrics.retries.inc()
        packed = await asyncio.to_thread(self.find_map, rec.map_id)
        if packed is None:
            await self._fail(rec.id, "internal_error", f"the job's map {rec.map_id} is missing", held=False)
            return
        self._known[rec.id] = stored
        self._pending.push(rec.id, (stored, packed), owner=stored.owner, priority=stored.priority, front=True)
        self._dispatch()

    def _respawn(self) -> None:
        if not self._stopping and len(self._workers) < self.settings.workers:
            self._spawn()

    # -- helpers -------------------------------------------------------------------------

    def _spawn_task(self, coro: Any) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    @staticmethod
    def _watch(fut: asyncio.Future[Any]) -> None:
        def done(f: asyncio.Future[Any]) -> None:
            if not f.cancelled() and f.exception() is not None:
                log.error("database write failed: %r", f.exception())

        fut.add_done_callback(done)

    def health(self) -> dict[str, Any]:
        ready = [w for w in self._workers if w.ready and not w.dead]
        return {
            "backend": self.name,
            "ready": bool(ready) and not self._stopping,
            "size": self.settings.workers,
            "alive": sum(1 for w in self._workers if not w.dead),
            "ready_workers": len(ready),
            "busy": sum(1 for w in self._workers if w.running is not None),
            "queued": len(self._pending),
            "algorithms": self.algorithms,
            "workers": [
                {
                    "pid": w.proc.pid,
                    "ready": w.ready,
                    "job_id": w.running.rec.id if w.running else None,
                }
                for w in self._workers
            ],
        }
