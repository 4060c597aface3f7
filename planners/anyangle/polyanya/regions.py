"""Components and dead-end trees of a repaired mesh, updated around the change only.

A full pass over the polygon graph (:func:`~.mesh._components`, :func:`~.mesh._dead_ends`)
costs most of a small repair on a 1024² map (0.65 of 1.7 ms on game-1024), though a change
of a few cells moves few labels. Both are updated from the parent mesh's instead, given the
polygons whose edges changed (``changed``: every other polygon keeps its edge list, so edges
between two unchanged polygons are the parent's):

* **Components.** Every polygon of an old component that touched a changed polygon still
  reaches one of the *seeds* (the changed polygons and their unchanged neighbours) through
  unchanged edges. A breadth-first search from all seeds at once, one group per seed, joins
  groups where they meet; a group whose frontier runs out is a whole component. It stops when
  at most one group still grows: the polygons it did not reach of the old components it touched
  are that group's, and components that touched no seed keep their labels. A change that
  closes nothing costs a few polygons around it; one that cuts a component in two costs twice
  the smaller side.
* **Dead ends** (the 2-core's complement). A polygon outside the parent's 2-core, in a tree
  that touches no changed polygon, keeps its single way to the core, so it stays dead with its
  parent pointer. The changed polygons and the dead trees touching them are set alive, and
  peeling starts from them (a degree is counted when a peel first reaches a polygon): peeling
  from any superset of the 2-core ends at the 2-core.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .mesh import _live_degree, _peel

__all__ = ["update_components", "update_dead_ends"]


@njit(cache=True, nogil=True)
def _find(up, g):
    while up[g] != g:
        up[g] = up[up[g]]
        g = up[g]
    return g


@njit(cache=True, nogil=True)
def _seed(group, queue, tail, q):
    """Queue polygon ``q`` (if any, and not queued yet) as a group of its own; returns the new tail."""
    if q >= 0 and group[q] < 0:
        group[q] = tail
        queue[tail] = q
        tail += 1
    return tail


@njit(cache=True, nogil=True)
def _relabel(comp, slots, enbr, changed):
    """The breadth-first search of the module docstring, then the labels it implies (``comp``
    updated in place: the groups that ran out and the one still growing get new labels)."""
    n = slots.shape[0]
    is_changed = np.zeros(n, dtype=np.bool_)
    group = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    for p in changed:
        is_changed[p] = True
    tail = 0
    for p in changed:  # the seeds: the changed polygons and their neighbours, one group each
        tail = _seed(group, queue, tail, p)
        for k in range(slots[p, 0], slots[p, 1]):
            tail = _seed(group, queue, tail, enbr[k])
    m = tail
    up = np.arange(m, dtype=np.int64)
    front = np.ones(m, dtype=np.int64)
    live = m
    head = 0
    while head < tail and live > 1:
        p = queue[head]
        head += 1
        r = _find(up, group[p])
        front[r] -= 1
        for k in range(slots[p, 0], slots[p, 1]):
            q = enbr[k]
            if q < 0:
                continue
            if group[q] < 0:
                group[q] = r
                front[r] += 1
                queue[tail] = q
                tail += 1
            else:
                r2 = _find(up, group[q])
                if r2 != r:  # two growing groups meet (one that ran out has no unreached neighbour)
                    up[r2] = r
                    front[r] += front[r2]
                    live -= 1
        if front[r] == 0:
            live -= 1  # a whole component
    old_labels = 0
    for p in range(n):
        old_labels = max(old_labels, comp[p] + 1)
    fresh = np.full(m, -1, dtype=np.int64)  # a new label for each group (indexed by its root)
    growing = -1
    next_label = old_labels
    for s in range(m):
        r = _find(up, s)
        if fresh[r] < 0:
            fresh[r] = next_label
            next_label += 1
            if front[r] > 0:
                growing = r  # at most one
    if growing >= 0:  # the unreached rest of the old components the growing group touched is its
        touched = np.zeros(old_labels, dtype=np.bool_)
        for t in range(tail):
            q = queue[t]
            if not is_changed[q] and comp[q] >= 0 and _find(up, group[q]) == growing:
                touched[comp[q]] = True
        for p in range(n):
            if comp[p] >= 0 and touched[comp[p]]:
                comp[p] = fresh[growing]
    for t in range(tail):
        q = queue[t]
        comp[q] = fresh[_find(up, group[q])]


def update_components(
    old_comp: NDArray[np.int32], slots: NDArray[np.int64], enbr: NDArray[np.int32], changed: NDArray[np.int64]
) -> NDArray[np.int32]:
    """Component labels of the repaired graph (``slots``, ``enbr``) from the parent's labels
    ``old_comp`` (shorter when the repair added polygons) and the polygons whose edges changed.

    Labels are equal exactly for connected polygons; new ones count up from the parent's largest."""
    n = len(slots)
    comp = np.full(n, -1, dtype=np.int32)
    k = min(n, len(old_comp))
    comp[:k] = old_comp[:k]
    _relabel(comp, slots, enbr, np.asarray(changed, dtype=np.int64))
    return comp


@njit(cache=True, nogil=True)
def _restart_peel(slots, enbr, dead, parent, changed, old_dead):
    """Set alive the changed polygons and the dead trees touching them, then peel from there
    (``dead``, ``parent`` updated in place)."""
    n = slots.shape[0]
    in_r = np.zeros(n, dtype=np.bool_)
    stack = np.empty(n, dtype=np.int64)
    top = 0
    for p in changed:
        if not in_r[p]:
            in_r[p] = True
            stack[top] = p
            top += 1
    count = 0
    order = np.empty(n, dtype=np.int64)
    while top > 0:  # the changed polygons and, through dead unchanged polygons, the trees they touch
        top -= 1
        p = stack[top]
        order[count] = p
        count += 1
        for k in range(slots[p, 0], slots[p, 1]):
            q = enbr[k]
            if q >= 0 and not in_r[q] and old_dead[q]:
                in_r[q] = True
                stack[top] = q
                top += 1
    region = order[:count]
    for p in region:
        dead[p] = False
        parent[p] = -1
    deg = np.full(n, -1, dtype=np.int64)
    for p in region:
        deg[p] = _live_degree(slots, enbr, dead, p)
        if deg[p] <= 1:
            stack[top] = p
            top += 1
    _peel(slots, enbr, dead, parent, deg, stack, top)


def update_dead_ends(
    old_dead: NDArray[np.bool_], old_parent: NDArray[np.int32], slots: NDArray[np.int64], enbr: NDArray[np.int32],
    changed: NDArray[np.int64],
) -> tuple[NDArray[np.bool_], NDArray[np.int32]]:
    """Dead-end flags and parents of the repaired graph from the parent's (see the module docstring)."""
    n = len(slots)
    k = min(n, len(old_dead))
    dead = np.ones(n, dtype=np.bool_)
    parent = np.full(n, -1, dtype=np.int32)
    dead[:k], parent[:k] = old_dead[:k], old_parent[:k]
    _restart_peel(slots, enbr, dead, parent, np.asarray(changed, dtype=np.int64), dead.copy())
    return dead, parent
