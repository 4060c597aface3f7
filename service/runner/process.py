"""Inside a pool worker process: run jobs with ``planners.plan``, keep maps warm.

Planning is CPU-bound, so it runs here and never on the API's event loop. A worker
takes one job at a time over its pipe; the parent sends a map's cells only the first
time this worker needs it (both sides keep the same LRU, :class:`MapLRU`), so a busy
map is never pickled twice to the same worker.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
from collections.abc import Callable, Hashable
from multiprocessing.connection import Connection
from typing import Any

from planners import (
    PlanningError,
    Problem,
    Result,
    Status,
    Termination,
    plan,
)

from .. import logs
from ..jobs.spec import JobSpec, Outcome
from ..maps.budget import GRID_SHARE, BudgetLRU, grid_bytes, problem_bytes
from ..maps.packing import unpack

__all__ = ["MapLRU", "ProblemCache", "outcome_of", "run_spec", "warm_up", "worker_main"]

log = logging.getLogger("gridplan.worker")


class MapLRU(BudgetLRU):
    """Which map ids a worker holds. The parent and the worker apply the same calls in
    the same order, so the parent knows, without asking, when to send a map's cells.
    Bounded in entries and in megabytes (the grids' share of ``GRIDPLAN_MAP_CACHE_MB``)."""

    def __init__(self, capacity: int, budget_mb: float | None = None) -> None:
        super().__init__(capacity, None if budget_mb is None else budget_mb * 2**20 * GRID_SHARE)

    def touch(self, map_id: Hashable, cells: int = 0) -> tuple[bool, list[Hashable]]:  # type: ignore[override]
        """Use ``map_id`` (a map of ``cells`` cells): (was it missing, the ids evicted to make room)."""
        return super().touch(map_id, grid_bytes(cells, 1))


class ProblemCache:
    """Grids by map id, and validated problems (with their geometry) by (map id, clearance)."""

    def __init__(self, capacity: int, budget_mb: float | None = None) -> None:
        self.lru = MapLRU(capacity, budget_mb)
        self._grids: dict[str, Any] = {}
        self._problems: dict[tuple[str, float], Problem] = {}
        self._problem_lru = BudgetLRU(capacity, None if budget_mb is None else budget_mb * 2**20 * (1 - GRID_SHARE))

    def add_or_touch(self, map_id: str, packed: tuple[int, int, bytes] | None) -> None:
        grid = self._grids.get(map_id)
        cells = packed[0] * packed[1] if packed is not None else (0 if grid is None else grid.size)
        missing, evicted = self.lru.touch(map_id, cells)
        for old in evicted:
            self._grids.pop(str(old), None)
        if missing:
            if packed is None:
                raise RuntimeError(f"map {map_id} was not sent to this worker")  # a bug: the LRUs diverged
            width, height, cells_bytes = packed
            self._grids[map_id] = unpack(width, height, cells_bytes)

    def problem(self, spec: JobSpec) -> Problem:
        key = (spec.map_id, float(spec.clearance))
        base = self._problems.get(key)
        if base is None:
            grid = self._grids[spec.map_id]
            base = Problem.create(grid, spec.start, spec.goal, spec.clearance, max_cells=None)
            self._problems[key] = base
            for old in self._problem_lru.touch(key, problem_bytes(grid.shape[1], grid.shape[0]))[1]:
                self._problems.pop(old, None)  # type: ignore[call-overload]
            return base
        self._problem_lru.touch(key)
        return base.with_endpoints(spec.start, spec.goal)


def outcome_of(result: Result) -> Outcome:
    """Job status from planner status: a path (solved or best-at-deadline) is success."""
    data = result.to_dict()
    error = data.pop("error")
    if result.status.has_path:
        return Outcome("succeeded", data, planning_s=result.elapsed_s)
    status = "cancelled" if result.status == Status.CANCELLED else "failed"
    return Outcome(status, data, error["code"], error["message"], planning_s=result.elapsed_s)


def run_spec(spec: JobSpec, problems: ProblemCache, cancel: Callable[[], bool] | None = None) -> Outcome:
    """Run one job; every failure becomes an :class:`Outcome`, never an exception."""
    t0 = time.perf_counter()
    try:
        problem = problems.problem(spec)
        result = plan(
            problem,
            spec.algorithm,
            variant=spec.variant,
            params=spec.params,
            seed=spec.seed,
            termination=Termination(timeout_s=spec.timeout_s, cancel=cancel),
        )
    except PlanningError as exc:
        return Outcome("failed", None, exc.code, exc.message, planning_s=time.perf_counter() - t0)
    except Exception as exc:  # a planner bug must not take the worker down
        log.exception("job %s failed", spec.job_id)
        return Outcome(
            "failed",
            None,
            "internal_error",
            f"{type(exc).__name__}: {exc}",
            planning_s=time.perf_counter() - t0,
        )
    return outcome_of(result)


def warm_up() -> list[str]:
    """Plan small problems with every algorithm, at clearance 0 and above (imports modules,
    loads or compiles JIT code; logs each step); returns the algorithms that are available."""
    from planners.warmup import compile_stats
    from planners.warmup import warm_up as warm_planners

    t0 = time.perf_counter()
    available = warm_planners(log.info)
    log.info("planners warm in %.1f s: %s (numba kernels %s)", time.perf_counter() - t0, ", ".join(available), compile_stats())
    return available


def _cancel_check(cancel_seq: Any, seq: int, conn: Connection, every_s: float = 0.05) -> Callable[[], bool]:
    """True once the parent asks this job to stop, or the parent is gone (its pipe has
    EOF or a message: the parent never writes while a job runs, except to stop)."""
    next_poll = time.perf_counter() + every_s

    def cancelled() -> bool:
        nonlocal next_poll
        if cancel_seq.value == seq:
            return True
        now = time.perf_counter()
        if now < next_poll:
            return False
        next_poll = now + every_s
        return conn.poll()

    return cancelled


def worker_main(conn: Connection, cancel_seq: Any, options: dict[str, Any]) -> None:
    """Entry point of a worker process: ``("job", seq, spec, packed)`` in, ``("done", seq, outcome)`` out.

    ``cancel_seq`` is a shared integer: when the parent writes the running job's ``seq``
    into it, the planner's cancel check turns true and the search stops.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the parent decides
    logs.configure(options.get("log_level", "info"), options.get("log_format", "json"))
    preloaded = sys.modules.get("service.runner.preload")
    if preloaded is not None:  # forked from a warm forkserver
        available = list(preloaded.AVAILABLE)
    else:
        available = warm_up() if options.get("warmup", True) else []
    problems = ProblemCache(int(options.get("map_cache_size", 64)), options.get("map_cache_mb"))
    conn.send(("ready", os.getpid(), available))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if msg is None:
            return
        _, seq, spec_dict, packed = msg
        spec = JobSpec(**spec_dict)
        try:
            problems.add_or_touch(spec.map_id, packed)
            outcome = run_spec(spec, problems, cancel=_cancel_check(cancel_seq, seq, conn))
        except Exception as exc:  # noqa: BLE001 - any failure becomes the job's outcome
            outcome = Outcome("failed", None, "internal_error", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(("done", seq, outcome.to_dict()))
        except (BrokenPipeError, OSError):
            return
