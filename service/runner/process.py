"""Inside a pool worker process: run jobs of every kind, keep maps warm.

Planning is CPU-bound, so it runs here and never on the API's event loop. A worker takes
one job at a time over its pipe: ``("job", seq, spec, cells[, costmaps])`` in, ``("done", seq,
outcome)`` out, where ``cells`` is sent only the first time this worker needs a map
(:class:`~service.runner.problems.MapLRU`). ``("prepare", 0, {"map_id", "parent", "cells"}, cells)`` (a
map version just made, the map it was made from and the box of cells where they differ) builds what
that map's first job would, repairing the parent's mesh where this worker holds it, and answers ``("prepared", 0, None)``.
"""

from __future__ import annotations

import logging
import os
import pickle
import signal
import sys
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from .. import logs
from ..jobs import kinds
from ..jobs.spec import JobSpec, Outcome
from .problems import LayerGone, ProblemCache

__all__ = ["send_message", "warm_up", "worker_main"]

log = logging.getLogger("gridplan.worker")


def send_message(conn: Connection, msg: Any) -> None:
    """``conn.send(msg)`` without multiprocessing's ForkingPickler (made anew for every message,
    with its reducer tables: 18 µs a message against 8 µs); ``conn.recv()`` reads it as before.
    The messages are plain data (tuples, dicts, bytes), nothing the ForkingPickler's reducers serve."""
    conn.send_bytes(pickle.dumps(msg, pickle.HIGHEST_PROTOCOL))


def warm_up() -> list[str]:
    """Plan small problems with every algorithm, at clearance 0 and above (imports modules,
    loads or compiles JIT code; logs each step); returns the algorithms that are available."""
    from planners.warmup import compile_stats
    from planners.warmup import warm_up as warm_planners

    t0 = time.perf_counter()
    available = warm_planners(log.info)
    log.info("planners warm in %.1f s: %s (numba kernels %s)", time.perf_counter() - t0, ", ".join(available), compile_stats())
    return available


def prepare_map(
    problems: ProblemCache, map_id: str, packed: Any, parent: str | None = None,
    cells: tuple[int, int, int, int] | None = None,
) -> None:
    """What the first job on a map would build: its grid, its geometry at clearance 0 and the
    exact planner's mesh (all cached for the jobs).

    For a version made from ``parent`` by a change, the mesh is repaired from the parent's
    when this worker holds it (:func:`planners.anyangle.polyanya.prepare_from`), which is
    local to the change (``cells``, the box of cells where the two differ, spares it comparing the
    maps whole); the geometry then answers connectivity from the mesh."""
    # imported here: the API process imports this module too
    from planners.anyangle.polyanya import prepare as prepare_mesh
    from planners.anyangle.polyanya import prepare_from

    t0 = time.perf_counter()
    try:
        problems.add_or_touch(map_id, packed)
        geo = problems.geometry(map_id, 0.0)
        held = parent is not None and problems.holds(parent)
        mesh = prepare_from(problems.geometry(str(parent), 0.0), geo, cells) if held else prepare_mesh(geo)
        how = f"repaired from {parent}" if mesh.repaired else "built"
        if mesh.repaired and held and cells is not None:
            how += f" around cells {list(cells)}"
        log.info("map %s prepared: mesh %s in %.1f ms", map_id, how, 1e3 * (time.perf_counter() - t0))
    except Exception:  # a hint that failed costs the job its own preparation, nothing more
        log.exception("preparing map %s failed", map_id)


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
    """Entry point of a worker process (see the module docstring).

    ``cancel_seq`` is a shared integer: when the parent writes the running job's ``seq``
    into it, the job's cancel check turns true and the search stops.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the parent decides
    logs.configure(options.get("log_level", "info"), options.get("log_format", "json"))
    preloaded = sys.modules.get("service.runner.preload")
    if preloaded is not None:  # forked from a warm forkserver
        available = list(preloaded.AVAILABLE)
    else:
        available = warm_up() if options.get("warmup", True) else []
    problems = ProblemCache(int(options.get("map_cache_size", 64)), options.get("map_cache_mb"))
    send_message(conn, ("ready", os.getpid(), available))
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if msg is None:
            return
        what, seq, spec_dict, packed, *rest = msg
        if what == "prepare":  # a hint (a new map version): never the worker's end
            prepare_map(problems, spec_dict["map_id"], packed, spec_dict.get("parent"), spec_dict.get("cells"))
            try:
                send_message(conn, ("prepared", seq, None))
            except (BrokenPipeError, OSError):
                return
            continue
        spec = JobSpec.from_dict(spec_dict)
        try:
            problems.add_or_touch(spec.map_id, packed)
            if rest:  # costmap layers: (id, bytes or None, width, height), in the order the parent touched them
                for layer_id, blob, width, height in rest[0]:
                    problems.add_or_touch_costmap(layer_id, blob, width, height)
            outcome = kinds.run(spec, kinds.RunContext(problems, _cancel_check(cancel_seq, seq, conn)))
        except LayerGone as exc:
            outcome = Outcome.failure("not_found", str(exc))
        except Exception as exc:  # noqa: BLE001 - any failure becomes the job's outcome
            outcome = Outcome.failure("internal_error", f"{type(exc).__name__}: {exc}")
        try:
            send_message(conn, ("done", seq, outcome.to_dict()))
        except (BrokenPipeError, OSError):
            return
