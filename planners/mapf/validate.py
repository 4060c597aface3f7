"""The §5 validity check every solver passes its answer through before returning it.

A solution is one timed path per agent: ``paths[i][t]`` is agent ``i``'s cell ``[x, y]``
at time ``t``, from its start at ``t = 0`` to its goal at its last step; afterwards it
rests at the goal (a shorter path is padded with its goal up to the longest one). Valid
iff every path starts and ends where it must, every step is a wait or a move to a
4-neighbour, every cell visited is free and in bounds, and no two agents share a cell
at one time (vertex conflict) or swap cells between ``t`` and ``t + 1`` (edge conflict).

Vectorised over the padded ``(T, n)`` table so that 1,000 agents check in milliseconds;
the tests hold a separate plain-Python validator (``tests/planners/mapf_reference.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .instance import Instance

__all__ = ["InvalidSolution", "costs", "pad", "validate"]

_MAX_REPORTED = 20


class InvalidSolution(AssertionError):
    """A solver produced paths :func:`validate` rejects (a bug: the paths are withheld)."""


def pad(paths: Sequence[NDArray[np.integer]]) -> NDArray[np.int64]:
    """``(T, n, 2)``: every path padded with its last cell to the longest length ``T``."""
    horizon = max(len(p) for p in paths)
    out = np.empty((horizon, len(paths), 2), dtype=np.int64)
    for i, p in enumerate(paths):
        a = np.asarray(p, dtype=np.int64).reshape(-1, 2)
        out[: len(a), i] = a
        out[len(a) :, i] = a[-1]
    return out


def costs(paths: Sequence[NDArray[np.integer]], goals: NDArray[np.integer]) -> NDArray[np.int64]:
    """Each agent's cost: the time of its last arrival at its goal (0 if it starts there and never leaves)."""
    out = np.zeros(len(paths), dtype=np.int64)
    for i, p in enumerate(paths):
        a = np.asarray(p).reshape(-1, 2)
        away = np.flatnonzero(np.any(a != goals[i], axis=1))
        out[i] = away[-1] + 1 if away.size else 0
    return out


def validate(instance: Instance, paths: Sequence[NDArray[np.integer]] | None) -> list[str]:
    """Every way ``paths`` breaks §5 (at most 20 messages; empty list: valid)."""
    n = instance.n_agents
    if paths is None or len(paths) != n:
        return [f"expected {n} paths, got {None if paths is None else len(paths)}"]
    errors: list[str] = []
    for i, p in enumerate(paths):
        a = np.asarray(p)
        if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] == 0 or a.dtype.kind not in "iu":
            errors.append(f"agent {i}: path must be a non-empty (T, 2) integer array, got {a.dtype} {a.shape}")
    if errors:
        return errors
    table = pad(paths)  # (T, n, 2)
    horizon = table.shape[0]
    h, w = instance.grid.shape
    for i in range(n):
        if not np.array_equal(table[0, i], instance.starts[i]):
            errors.append(f"agent {i}: starts at {table[0, i].tolist()}, not its start {instance.starts[i].tolist()}")
        if not np.array_equal(table[-1, i], instance.goals[i]):
            errors.append(f"agent {i}: ends at {table[-1, i].tolist()}, not its goal {instance.goals[i].tolist()}")
    x, y = table[..., 0], table[..., 1]
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    for t, i in np.argwhere(~inside)[:_MAX_REPORTED].tolist():
        errors.append(f"agent {i}: outside the map at t={t}: {table[t, i].tolist()}")
    if not inside.all():
        return errors[:_MAX_REPORTED]
    blocked = instance.grid[y, x]
    for t, i in np.argwhere(blocked)[:_MAX_REPORTED].tolist():
        errors.append(f"agent {i}: on a blocked cell at t={t}: {table[t, i].tolist()}")
    if horizon > 1:
        step = np.abs(table[1:] - table[:-1]).sum(axis=2)  # (T-1, n)
        for t, i in np.argwhere(step > 1)[:_MAX_REPORTED].tolist():
            errors.append(f"agent {i}: jumps from {table[t, i].tolist()} to {table[t + 1, i].tolist()} at t={t}")
    key = y * w + x  # (T, n) cell ids
    cells = h * w
    flat = (np.arange(horizon)[:, None] * cells + key).reshape(-1)  # (t, cell) at index t * n + i
    order = np.argsort(flat, kind="stable")  # one sort serves both conflict checks
    sflat = flat[order]
    for d in np.flatnonzero(sflat[1:] == sflat[:-1])[:_MAX_REPORTED].tolist():
        t, i = divmod(int(order[d]), n)
        j = int(order[d + 1]) % n
        errors.append(f"vertex conflict: agents {min(i, j)} and {max(i, j)} at {table[t, i].tolist()} at t={t}")
    if len(errors) >= _MAX_REPORTED or horizon == 1:
        return errors[:_MAX_REPORTED]
    a, b = key[:-1], key[1:]  # moves a -> b between t and t + 1
    ts, ags = np.nonzero(a != b)
    query = ts * cells + b[ts, ags]  # who stood at b at time t?
    at = np.minimum(np.searchsorted(sflat, query), sflat.size - 1)
    hit = sflat[at] == query
    ts, ags, other = ts[hit], ags[hit], order[at[hit]] % n
    swap = key[ts + 1, other] == a[ts, ags]  # ... and moves to a: a swap
    for t, i, j in zip(ts[swap].tolist(), ags[swap].tolist(), other[swap].tolist(), strict=True):
        if i < j:
            errors.append(f"swap conflict: agents {i} and {j} swap {table[t, i].tolist()} and {table[t, j].tolist()} at t={t}")
            if len(errors) >= _MAX_REPORTED:
                break
    return errors[:_MAX_REPORTED]
