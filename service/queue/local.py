"""The ``local`` backend: a pool of worker processes driven from the event loop.

Why not ``concurrent.futures.ProcessPoolExecutor``: when one of its workers dies the
whole pool breaks and every pending job fails with it. Here each worker has its own
pipe and runs one job at a time, so the parent always knows which job a dead worker
held (that job runs again, up to ``max_attempts``; the others go on) and replaces the worker.

The loop watches each worker's pipe and process sentinel (``add_reader``): no threads,
no polling. Cancel and deadline overrun use a shared integer per worker, polled by the
planner through ``Termination.cancel``; a worker that does not stop within
``kill_grace_s`` is killed and replaced (the deadline rule of :mod:`.base`).

One server owns a local-mode database: at start it takes back every job a previous
process left active. Workers get jobs (and map cells) from memory, so a job may start
while its accept commits.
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
from typing import Any, ClassVar

from ..jobs.records import JobRecord
from ..jobs.spec import Outcome
from ..maps.packing import PackedMap
from ..runner.problems import MapLRU, costmap_ids
from ..runner.process import send_message, worker_main
from ..settings import Settings
from .base import Events, Handover, QueueBackend, QueueStatus, kill_after_s, overrun_message
from .fair import LANES, FairQueue

__all__ = ["LocalQueue"]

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
    packed: PackedMap
    timers: list[asyncio.TimerHandle] = field(default_factory=list)
    killed_for: str | None = None
    """Why the parent killed the worker: ``deadline_exceeded`` or ``cancelled``."""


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
    preparing: asyncio.Future[None] | None = None
    """Set while it builds a map sent by :meth:`LocalQueue.prepare`: no job is sent until it says ``prepared``
    (a job's kill timer must not run while the worker is busy with something else)."""


class LocalQueue(QueueBackend):
    name: ClassVar[str] = "local"
    memory_jobs: ClassVar[bool] = True

    def __init__(self, settings: Settings) -> None:
        super().__init__(settings)
        self._ctx: Any = mp.get_context(settings.pool_context)  # forkserver or spawn, as the settings say
        self._workers: list[_Worker] = []
        self._pending: FairQueue[tuple[JobRecord, PackedMap]] = FairQueue()
        self._seq = 0
        self._stopping = False
        self._cut_off = False
        self._early_deaths = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._events: Events | None = None
        self._tasks: set[asyncio.Task[Any]] = set()
        self.algorithms: list[str] = []

    @property
    def events(self) -> Events:
        assert self._events is not None, "the pool is not started"
        return self._events

    # -- lifecycle -----------------------------------------------------------------------

    async def start(self, events: Events) -> None:
        self._loop = asyncio.get_running_loop()
        self._events = events
        if not logging.getLogger().handlers and not log.handlers:  # uvicorn configures only its own loggers
            handler = logging.StreamHandler()
            handler.setFormatter(logging.Formatter("%(levelname)s:     %(name)s: %(message)s"))
            log.addHandler(handler)
            log.setLevel(self.settings.log_level.upper())
        log.info("starting %d pool workers (warm-up: %s)", self.settings.workers, "on" if self.settings.warmup else "off")
        if self.settings.pool_context == "forkserver":
            self._ctx.set_forkserver_preload(["service.runner.preload" if self.settings.warmup else "service.runner.process"])
        self._spawn_task(self._start_workers())
        for job in await events.recover_all():  # this server owns its database
            self.submit(job)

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
            while len(self._workers) < self.settings.workers and not self._stopping:
                self._spawn()  # forked from the warm forkserver at once
        except Exception:  # /readyz stays not_ready; say why
            log.exception("the worker pool could not start")

    async def stop(self) -> None:
        """Graceful stop: hand out no more jobs, let running ones end within
        ``stop_grace_s`` (their outcomes are stored), then stop the workers. A job still
        running stays active in the database and runs again at the next start."""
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
        proc = self._ctx.Process(target=worker_main, args=(child, cancel_seq, options), name="gridplan-worker", daemon=True)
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

    # -- the seam ------------------------------------------------------------------------

    def submit(self, job: Handover) -> None:
        if job.packed is None:  # recovered or taken over: its cells come from the database
            self._spawn_task(self._submit_stored(job.rec))
            return
        self._pending.push(job.rec.id, (job.rec, job.packed), owner=job.rec.owner, priority=job.rec.priority)
        self._dispatch()

    async def _submit_stored(self, rec: JobRecord) -> None:
        packed = await asyncio.to_thread(self.events.find_map, rec.map_id)
        if packed is None:
            await self.events.failed(rec.id, "internal_error", f"the job's map {rec.map_id} is missing")
            return
        self._pending.push(rec.id, (rec, packed), owner=rec.owner, priority=rec.priority)
        self._dispatch()

    def cancel(self, job_id: str) -> None:
        if self._pending.remove(job_id) is not None:
            return
        for w in self._workers:
            run = w.running
            if run is not None and run.rec.id == job_id:
                w.cancel_seq.value = run.seq
                assert self._loop is not None
                run.timers.append(self._loop.call_later(self.settings.kill_grace_s, self._kill, w, run.seq, "cancelled"))

    def status(self) -> QueueStatus:
        ready = [w for w in self._workers if w.ready and not w.dead]
        is_ready = bool(ready) and not self._stopping
        details = {
            "backend": self.name,
            "ready": is_ready,
            "size": self.settings.workers,
            "alive": sum(1 for w in self._workers if not w.dead),
            "ready_workers": len(ready),
            "busy": sum(1 for w in self._workers if w.running is not None),
            "queued": len(self._pending),
            "algorithms": self.algorithms,
            "workers": [
                {"pid": w.proc.pid, "ready": w.ready, "job_id": w.running.rec.id if w.running else None}
                for w in self._workers
            ],
        }
        by_priority = {lane: self._pending.count(lane) for lane in LANES}
        return QueueStatus(is_ready, len(self._pending), by_priority, details)

    # -- dispatching ---------------------------------------------------------------------

    def _dispatch(self) -> None:
        """Send waiting jobs to idle workers, each to one that holds its map if one does (its
        grid, geometry and mesh are warm there: a version prepared by :meth:`prepare`, say)."""
        if self._stopping:
            return
        while self._pending:
            idle = [w for w in self._workers if w.ready and not w.dead and w.running is None and not w.preparing]
            if not idle:
                return
            got = self._pending.pop()
            assert got is not None
            _, (rec, packed) = got
            w = next((w for w in idle if rec.spec.map_id in w.lru), idle[0])
            self._send(w, rec, packed)  # a worker that just died is dropped and the job kept first in line

    def prepare(
        self, packed: PackedMap, parent: str | None = None, cells: tuple[int, int, int, int] | None = None
    ) -> asyncio.Future[None] | None:
        """Send the map to one idle worker to prepare (geometry, connectivity, the exact mesh at
        clearance 0) while no job waits; the future resolves when it answers ``prepared``, and
        jobs on that map then go to it (:meth:`_dispatch`). No job is sent to it meanwhile;
        another idle worker is always left for jobs, and only one core is spent. A worker that
        holds ``parent`` (the map the version was made from) is preferred: it repairs the
        parent's mesh around the change instead of building the version's from scratch."""
        if self._stopping or self._pending or self._loop is None:
            return None  # jobs are waiting: they come first
        idle = [w for w in self._workers if w.ready and not w.dead and w.running is None and not w.preparing]
        if len(idle) < (2 if len(self._workers) > 1 else 1):
            return None  # keep a worker for the jobs (or, alone, the one)
        w = next((w for w in idle if packed.id in w.lru), None)
        w = w or next((w for w in idle if parent is not None and parent in w.lru), idle[0])
        missing, _ = w.lru.touch(packed.id, packed.width * packed.height)
        grid = (packed.width, packed.height, packed.cells) if missing else None
        try:
            with _blocking(w.conn):
                send_message(w.conn, ("prepare", 0, {"map_id": packed.id, "parent": parent, "cells": cells}, grid))
        except OSError:
            self._on_exit(w)
            return None
        w.preparing = self._loop.create_future()
        return w.preparing

    def _send(self, w: _Worker, rec: JobRecord, packed: PackedMap) -> None:
        assert self._loop is not None
        self._seq += 1
        seq = self._seq
        spec = rec.spec
        missing, _ = w.lru.touch(spec.map_id, packed.width * packed.height)
        cells = (packed.width, packed.height, packed.cells) if missing else None
        message: tuple[Any, ...] = ("job", seq, spec.to_dict(), cells)
        costmaps = self._costmaps_for(w, spec.inputs, packed)
        if costmaps:
            message += (costmaps,)
        self.events.started(rec.id)  # before the send: the woken worker may run before this process does
        try:
            with _blocking(w.conn):
                send_message(w.conn, message)
        except OSError:
            # the worker just died: keep the job, first in line
            self._pending.push(rec.id, (rec, packed), owner=rec.owner, priority=rec.priority, front=True)
            self._on_exit(w)
            return
        run = _Running(seq, rec, packed)
        run.timers.append(
            self._loop.call_later(kill_after_s(spec.timeout_s, self.settings), self._kill, w, seq, "deadline_exceeded")
        )
        w.running = run

    def _costmaps_for(self, w: _Worker, inputs: Any, packed: PackedMap) -> list[tuple[str, bytes | None, int, int]]:
        """The job's costmap layers for ``w``, in order: their values where ``w`` lacks them (touched
        in its LRU as the worker will); a layer deleted meanwhile (or unreadable) is sent as ``b""``: the job fails."""
        out: list[tuple[str, bytes | None, int, int]] = []
        for layer_id in costmap_ids(inputs):
            missing, _ = w.lru.touch(layer_id, packed.width * packed.height * 4)
            blob = None
            if missing:
                try:
                    blob = (self.costmap_blob(layer_id) if self.costmap_blob is not None else None) or b""
                except Exception:  # the database cannot answer now: the job fails, the pool goes on
                    log.exception("reading costmap layer %s for a worker failed", layer_id)
                    blob = b""
                if not blob:
                    w.lru.discard(layer_id)  # the worker discards it too
            out.append((layer_id, blob, packed.width, packed.height))
        return out

    def _kill(self, w: _Worker, seq: int, why: str) -> None:
        run = w.running
        if run is None or run.seq != seq or w.dead:
            return
        log.warning("worker %s did not stop job %s (%s) in time: killing it", w.proc.pid, run.rec.id, why)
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
            if not self._cut_off and run.killed_for != "cancelled":
                self._spawn_task(self.events.finished(run.rec.id, Outcome(**outcome)))
        elif kind == "prepared":
            self._prepared(w)
            self._dispatch()
        elif kind == "ready":
            w.ready, w.algorithms = True, list(msg[2])
            log.info("pool worker %s ready: %s", msg[1], ", ".join(w.algorithms))
            self.algorithms = w.algorithms
            self._early_deaths = 0
            self._dispatch()

    def _prepared(self, w: _Worker) -> None:
        fut, w.preparing = w.preparing, None
        if fut is not None and not fut.done():
            fut.set_result(None)

    def _on_exit(self, w: _Worker) -> None:
        self._prepared(w)  # whoever waits for it stops waiting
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
                msg = overrun_message(run.rec.timeout_s, self.settings) + "; its worker was replaced"
                self._spawn_task(self.events.failed(run.rec.id, "deadline_exceeded", msg))
            elif run.killed_for != "cancelled":  # a cancelled job is final already
                why = f"the worker process running this job exited unexpectedly (exit code {w.proc.exitcode})"
                self._spawn_task(self._retry(run, why))
        if self._stopping:
            return
        if not was_ready:
            self._early_deaths += 1
        delay = 0.0 if was_ready else min(30.0, 0.5 * 2 ** min(self._early_deaths, 6))
        assert self._loop is not None
        self._loop.call_later(delay, self._respawn)

    async def _retry(self, run: _Running, why: str) -> None:
        """Its worker died: run the job again (first in line), or it has failed for good."""
        again = await self.events.lost(run.rec.id, why)
        if again is not None:
            self._pending.push(again.id, (again, run.packed), owner=again.owner, priority=again.priority, front=True)
            self._dispatch()

    def _respawn(self) -> None:
        if not self._stopping and len(self._workers) < self.settings.workers:
            self._spawn()

    def _spawn_task(self, coro: Any) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
