"""Timed, crash-proof calls of ``planners.plan`` and the planner catalogue.

The algorithm modules are written in parallel with this harness, so nothing here assumes
one exists: :func:`catalogue` says which import, and :func:`run` turns any exception into
a failed run with its message, never a crashed benchmark.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
import time
import traceback
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners import Problem, Termination, plan
from planners.registry import ALGORITHMS, get_algorithm

__all__ = ["STOCHASTIC", "Planner", "Run", "catalogue", "ensure_warm", "param_name", "run", "unavailable", "warm_up"]

STOCHASTIC = ("mga", "mpso")
"""Algorithms whose result depends on the seed (run over many seeds)."""

# Parameter names differ between modules written by different people: the first
# candidate the module's Params actually has wins.
_PARAM_CANDIDATES: dict[str, tuple[str, ...]] = {
    "iterations": ("iterations", "max_iterations", "n_iterations", "generations"),
    "population": ("population", "population_size", "initial_population", "pop_size"),
    "max_population": ("max_population", "max_population_size", "population_max", "max_pop"),
    "particles": ("particles", "n_particles", "swarm_size", "num_particles"),
}


HARD_FACTOR = 1.5
HARD_MARGIN_S = 2.0
"""A call still running at ``HARD_FACTOR * timeout + HARD_MARGIN_S`` ignored its deadline: it is interrupted."""


class _HardTimeout(BaseException):
    """Raised by the alarm in a call that overran its deadline (BaseException: planners' ``except Exception`` cannot eat it)."""


@contextmanager
def _alarm(seconds: float | None) -> Iterator[None]:
    """Interrupt the block after ``seconds`` (main thread only; Python code is interrupted
    between bytecodes, a numba kernel when it returns)."""
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def fire(signum: int, frame: object) -> None:
        raise _HardTimeout

    old = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@dataclass(frozen=True)
class Planner:
    """One algorithm and variant, as the report names it."""

    algorithm: str
    variant: str | None = None

    @property
    def label(self) -> str:
        return f"{self.algorithm} ({self.variant})" if self.variant else self.algorithm

    @property
    def stochastic(self) -> bool:
        return self.algorithm in STOCHASTIC


@dataclass
class Run:
    """One timed planning call."""

    status: str
    ok: bool
    length: float | None
    seconds: float
    iterations: int = 0
    error: str | None = None
    path: np.ndarray | None = None

    @property
    def deadline(self) -> bool:
        return self.status in ("deadline_reached", "deadline_exceeded")


def _import_error(algorithm: str) -> str | None:
    try:
        _ = get_algorithm(algorithm).params  # imports the module
    except Exception as exc:  # noqa: BLE001 - any import failure means "not available"
        return f"{type(exc).__name__}: {exc}".splitlines()[0][:160]
    return None


def catalogue() -> tuple[list[Planner], dict[str, str]]:
    """Every importable (algorithm, variant), and why the others are missing."""
    planners: list[Planner] = []
    missing: dict[str, str] = {}
    for name in ALGORITHMS:
        err = _import_error(name)
        if err is not None:
            missing[name] = err
            continue
        for v in get_algorithm(name).variants:
            planners.append(Planner(name, v))
    return planners, missing


def unavailable(algorithm: str) -> str | None:
    """None if the module imports, else the reason it does not."""
    return _import_error(algorithm)


def param_name(algorithm: str, concept: str) -> str | None:
    """The module's own name for a concept (``iterations``, ``particles``...), or None."""
    try:
        fields = {f.name for f in dataclasses.fields(get_algorithm(algorithm).params)}
    except Exception:  # noqa: BLE001
        return None
    for cand in _PARAM_CANDIDATES[concept]:
        if cand in fields:
            return cand
    return None


def run(
    problem: Problem,
    planner: Planner,
    *,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    timeout_s: float | None = None,
    max_iterations: int | None = None,
    precheck: bool = True,
) -> Run:
    """Plan once and time the whole ``plan()`` call (validation, pre-check, re-check).

    A call that overruns its ``timeout_s`` by far (see :data:`HARD_FACTOR`) is interrupted
    and reported as status ``ignored_deadline``: the benchmark must stay bounded even when a
    planner does not poll its termination condition.
    """
    term = Termination(timeout_s=timeout_s, max_iterations=max_iterations)
    t0 = time.perf_counter()
    try:
        with _alarm(timeout_s * HARD_FACTOR + HARD_MARGIN_S if timeout_s else None):
            res = plan(problem, planner.algorithm, variant=planner.variant, params=params, seed=seed, termination=term, precheck=precheck)
    except _HardTimeout:
        dt = time.perf_counter() - t0
        return Run("ignored_deadline", False, None, dt, error=f"ignored its {timeout_s:g} s deadline: interrupted at {dt:.1f} s")
    except Exception as exc:  # noqa: BLE001 - a crash is a failed run, reported
        dt = time.perf_counter() - t0
        where = traceback.extract_tb(exc.__traceback__)[-1]
        return Run("error", False, None, dt, error=f"{type(exc).__name__}: {exc} ({where.filename.rsplit('/', 1)[-1]}:{where.lineno})"[:200])
    dt = time.perf_counter() - t0
    ok = bool(res.ok and res.feasible and res.length is not None and math.isfinite(res.length))
    return Run(res.status.value, ok, res.length if ok else None, dt, res.iterations, path=res.path if ok else None)


def warm_up(planners: list[Planner], problems: list[Problem]) -> list[tuple[Planner, float, float, str]]:
    """Run every planner twice on each warm-up problem before anything is timed.

    Numba compiles on the first call; the first-call time minus the second-call time on
    the first problem is reported as the compile (and import) overhead.
    Returns ``(planner, first_s, second_s, status)`` per planner.
    """
    out = []
    for pl in planners:
        first = second = 0.0
        status = "ok"
        for i, prob in enumerate(problems):
            r1 = run(prob, pl, seed=1, timeout_s=60.0)
            r2 = run(prob, pl, seed=1, timeout_s=60.0)
            if i == 0:
                first, second = r1.seconds, r2.seconds
            if r1.error:
                status = r1.error
        out.append((pl, first, second, status))
    return out


_WARM: dict[str, list[tuple[Planner, float, float, str]]] = {}
"""Per-process memo: sections sharing a worker process warm up once."""


def ensure_warm() -> list[tuple[Planner, float, float, str]]:
    """Warm every available planner once per process (see :func:`warm_up`)."""
    if "done" not in _WARM:
        from .cases import tiny_problems

        planners, _ = catalogue()
        _WARM["done"] = warm_up(planners, tiny_problems())
    return _WARM["done"]
