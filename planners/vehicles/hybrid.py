"""Hybrid-A* (D. Dolgov, S. Thrun, M. Montemerlo, J. Diebel 2008) over (cell, heading bin).

A node is a cell and one of ``headings`` heading bins, and holds the continuous pose
that reached it last with the least cost. Successors drive a motion primitive from that
pose: straight, or an arc of radius ``R`` to the left or right, forward and (for
Reeds–Shepp) in reverse. Every primitive has the length ``R a``, where the arc angle
``a`` is the smallest whole number of heading bins with ``R a >= sqrt(2)``, so that a
successor leaves its cell or changes its bin and headings stay on the start's lattice.
A successor in its parent's own node is dropped; one that reaches a node with a lower
cost than the node's best replaces its pose (closed nodes are final).

**Costs** follow Nav2's Smac Hybrid-A*: a straight move costs its length, a turn its
length times ``non_straight_penalty`` (plus ``change_penalty`` when the previous move
was not the same turn), a reverse move all that times ``reverse_penalty``; under a cost
layer, all that times the factor ``1 + weight·cost/252`` of the cell it ends in.

**Heuristic**: the larger of the obstacle-free curve length to the goal (Dubins or
Reeds–Shepp; the Euclidean distance when the goal's yaw is free or has a tolerance)
(within :data:`CURVE_NEAR` radii of the goal) and a 2-D Dijkstra distance from the goal over the cells the footprint could occupy
(8-connected, no corner cutting, computed once per query and cut off past 1.25 times the
start's distance (plus 20 cells): cells beyond keep the cut-off as their bound).

**Analytic expansion**: every ``max(1, h / analytic_ratio)`` expansions (so more often
near the goal) the curve from the expanded pose to the goal pose is sampled and
checked; the first collision-free one closes the path (Smac's behaviour: the first
path found is returned, not the optimum over the lattice).

The kernel runs in slices of expansions; the driver (:mod:`planners.vehicles`) checks
the deadline between them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..support.heap import heap_pop, heap_push, lazy_pop, lazy_push

__all__ = ["dijkstra_field", "heap_push", "hybrid_kernel", "primitives"]  # heap_push: the driver seeds the heap
from . import curves as cv
from .footprint import motion_free

RUNNING = 0
FOUND = 1
EXHAUSTED = 2
FULL = 3

# counters
C_NODES = 0
C_HEAP = 1
C_EXP = 2
C_SOL = 3
C_SINCE = 4

_SQRT2 = math.sqrt(2.0)
CURVE_NEAR = 6.0
"""The curve-length heuristic is computed within this many turning radii of the goal
(farther, the 2-D distance nearly always dominates it; the Euclidean distance stands in)."""


@njit(cache=True, nogil=True)
def dijkstra_field(free, gx, gy, cap_factor, sx, sy):
    """8-connected distances (1, sqrt 2; no corner cutting) from cell ``(gx, gy)`` over
    ``free`` cells; stops once the popped distance exceeds ``cap_factor`` times the
    distance of ``(sx, sy)`` plus 20, and returns ``(field, cut)`` (``cut`` the last
    popped distance if it stopped early, else inf: cells left at inf beyond a cut are
    at least ``cut`` away)."""
    h, w = free.shape
    n = h * w
    field = np.full(n, np.inf)
    done = np.zeros(n, dtype=np.uint8)
    cap = np.inf
    hf = np.empty(4 * n + 8)
    hh = np.empty(4 * n + 8)
    hn = np.empty(4 * n + 8, dtype=np.int64)
    g0 = gy * w + gx
    field[g0] = 0.0
    size = lazy_push(hf, hh, hn, 0, g0, 0.0, 0.0)
    start = sy * w + sx
    cut = np.inf
    while size > 0:
        u, fu, size = lazy_pop(hf, hh, hn, size)
        if done[u]:
            continue
        if fu > cap:
            cut = fu
            break
        done[u] = 1
        if u == start:
            cap = cap_factor * fu + 20.0
        ux = u % w
        uy = u // w
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                if dx == 0 and dy == 0:
                    continue
                vx = ux + dx
                vy = uy + dy
                if vx < 0 or vy < 0 or vx >= w or vy >= h or not free[vy, vx]:
                    continue
                if dx != 0 and dy != 0 and not (free[uy, vx] and free[vy, ux]):
                    continue
                v = vy * w + vx
                if done[v]:
                    continue
                nd = fu + (_SQRT2 if dx != 0 and dy != 0 else 1.0)
                if nd < field[v]:
                    field[v] = nd
                    if size >= hf.shape[0]:
                        return field.reshape(h, w), fu  # cannot happen: each cell is pushed at most 8 times
                    size = lazy_push(hf, hh, hn, size, v, nd, 0.0)
    return field.reshape(h, w), cut


@njit(cache=True, nogil=True)
def _bin(th, nb):
    b = math.floor(th / (2.0 * math.pi) * nb + 0.5) % nb
    if b < 0:
        b += nb
    return b


@njit(cache=True, nogil=True)
def _heuristic(field, w, h, cut, model, radius, x, y, th, gx, gy, gth, curve_h):
    ix = math.floor(x + 0.5)
    iy = math.floor(y + 0.5)
    if ix < 0 or iy < 0 or ix >= w or iy >= h:
        return np.inf
    hv = field[iy, ix]
    if hv == np.inf:
        if cut == np.inf:
            return np.inf
        hv = cut
    euclid = math.sqrt((gx - x) * (gx - x) + (gy - y) * (gy - y))
    if curve_h and euclid < CURVE_NEAR * radius:
        hv = max(hv, cv.curve_length(model, x, y, th, gx, gy, gth, radius))
    else:
        hv = max(hv, euclid)
    return hv


@njit(cache=True, nogil=True)
def _curve_free(blocked, dist, r, poly, rho, margin, pstep, x0, y0, th0, types, lens, radius, step):
    n = cv.sample_count(lens, radius, step)
    poses = np.empty((n, 3))
    rev = np.empty(n, dtype=np.bool_)
    m = cv.sample_kernel(x0, y0, th0, types, lens, radius, step, poses, rev)
    for i in range(1, m):
        if not motion_free(blocked, dist, r, poly, rho, margin, pstep, poses[i - 1, 0], poses[i - 1, 1], poses[i - 1, 2], poses[i, 0], poses[i, 1], poses[i, 2]):
            return False
    return True


@njit(cache=True, nogil=True)
def _curve_cost(types, lens, radius, nsp, rev_pen):
    c = 0.0
    for i in range(lens.shape[0]):
        d = abs(lens[i]) * radius
        m = 1.0 if types[i] == cv.STRAIGHT else nsp
        if lens[i] < 0.0:
            m *= rev_pen
        c += d * m
    return c


@njit(cache=True, nogil=True)
def _analytic(blocked, dist, r, poly, rho, margin, pstep, model, radius, step, x, y, th, gx, gy, gth, has_yaw, yaw_tol, sol_types, sol_lens, sol_end):
    """Try the curves from ``(x, y, th)`` to the goal, shortest first; on the first free
    one write it into ``sol_*`` and return its length, else return -1."""
    cands = np.empty(4)
    nc = 0
    toward = math.atan2(gy - y, gx - x)
    if has_yaw:
        cands[0] = gth
        nc = 1
        if yaw_tol > 0.0:
            off = cv.wrap(toward - gth)
            cands[1] = gth + min(yaw_tol, max(-yaw_tol, off))
            cands[2] = gth - yaw_tol
            cands[3] = gth + yaw_tol
            nc = 4
    else:
        cands[0] = toward
        cands[1] = th
        nc = 2
    lens_all = np.empty((nc, 5))
    types_all = np.empty((nc, 5), dtype=np.int64)
    total = np.empty(nc)
    for k in range(nc):
        total[k] = cv.curve_kernel(model, x, y, th, gx, gy, cands[k], radius, types_all[k], lens_all[k])
    order = np.argsort(total)
    for oi in range(nc):
        k = order[oi]
        if total[k] == np.inf:
            continue
        if _curve_free(blocked, dist, r, poly, rho, margin, pstep, x, y, th, types_all[k], lens_all[k], radius, step):
            for i in range(5):
                sol_types[i] = types_all[k, i]
                sol_lens[i] = lens_all[k, i]
            sol_end[0] = gx
            sol_end[1] = gy
            sol_end[2] = cands[k]
            return total[k]
    return -1.0


@njit(cache=True, nogil=True)
def hybrid_kernel(
    blocked, dist, field, cut, r, poly, rho, margin, pstep,
    model, radius, nb, step,
    prim_off, prim_n, prim_len, prim_steer, prim_dir,
    gx, gy, gth, has_yaw, yaw_tol, curve_h,
    rev_pen, change_pen, nsp, analytic_ratio, factors, use_cost,
    nx, ny, nth, ng, nh, parent, nprim, nbin, nxt, closed, pos, cell_head,
    hf, hh, hn, counters, sol_types, sol_lens, sol_end, sol_cost, budget,
):
    """Run at most ``budget`` expansions; returns RUNNING, FOUND, EXHAUSTED or FULL.

    With ``use_cost`` a primitive's cost is also multiplied by the cost factor of the cell it
    ends in (``factors[y, x]``, DESIGN §1c; Smac's ``cost_penalty`` on the child's cost):
    factors are at least 1, so the length-based heuristic stays admissible."""
    h, w = blocked.shape
    cap = nx.shape[0]
    n_nodes = counters[C_NODES]
    size = counters[C_HEAP]
    done = 0
    status = EXHAUSTED
    nprims = prim_n.shape[0]
    while size > 0:
        if done >= budget:
            status = RUNNING
            break
        u, size = heap_pop(hf, hh, hn, pos, size)
        closed[u] = 1
        done += 1
        ux = nx[u]
        uy = ny[u]
        uth = nth[u]
        # analytic expansion
        counters[C_SINCE] += 1
        interval = max(1, int(nh[u] / analytic_ratio))
        if counters[C_SINCE] >= interval:
            counters[C_SINCE] = 0
            length = _analytic(blocked, dist, r, poly, rho, margin, pstep, model, radius, step, ux, uy, uth, gx, gy, gth, has_yaw, yaw_tol, sol_types, sol_lens, sol_end)
            if length >= 0.0:
                counters[C_SOL] = u
                sol_cost[0] = ng[u] + _curve_cost(sol_types, sol_lens, radius, nsp, rev_pen)
                status = FOUND
                break
        ucell = math.floor(uy + 0.5) * w + math.floor(ux + 0.5)
        ubin = nbin[u]
        c = math.cos(uth)
        s = math.sin(uth)
        up = nprim[u]
        full = False
        for m in range(nprims):
            k = prim_n[m] - 1
            ex = ux + c * prim_off[m, k, 0] - s * prim_off[m, k, 1]
            ey = uy + s * prim_off[m, k, 0] + c * prim_off[m, k, 1]
            eth = uth + prim_off[m, k, 2]
            ix = math.floor(ex + 0.5)
            iy = math.floor(ey + 0.5)
            if ix < 0 or iy < 0 or ix >= w or iy >= h:
                continue
            b = _bin(eth, nb)
            cell = iy * w + ix
            if cell == ucell and b == ubin:
                continue
            mult = 1.0
            if prim_steer[m] != 0:
                mult = nsp
                if up < 0 or prim_steer[up] != prim_steer[m] or prim_dir[up] != prim_dir[m]:
                    mult += change_pen
            if prim_dir[m] < 0:
                mult *= rev_pen
            if use_cost:
                mult *= factors[iy, ix]
            g_new = ng[u] + prim_len[m] * mult
            v = cell_head[cell]
            while v >= 0 and nbin[v] != b:
                v = nxt[v]
            if v >= 0 and (closed[v] or g_new >= ng[v] - 1e-9):
                continue
            hv = _heuristic(field, w, h, cut, model, radius, ex, ey, eth, gx, gy, gth, curve_h)
            if hv == np.inf:
                continue
            px = ux
            py = uy
            pth = uth
            free = True
            for j in range(prim_n[m]):
                qx = ux + c * prim_off[m, j, 0] - s * prim_off[m, j, 1]
                qy = uy + s * prim_off[m, j, 0] + c * prim_off[m, j, 1]
                qth = uth + prim_off[m, j, 2]
                if not motion_free(blocked, dist, r, poly, rho, margin, pstep, px, py, pth, qx, qy, qth):
                    free = False
                    break
                px = qx
                py = qy
                pth = qth
            if not free:
                continue
            if v < 0:
                if n_nodes >= cap:
                    full = True
                    break
                v = n_nodes
                n_nodes += 1
                nbin[v] = b
                nxt[v] = cell_head[cell]
                cell_head[cell] = v
                closed[v] = 0
                pos[v] = -1
            nx[v] = ex
            ny[v] = ey
            nth[v] = eth
            ng[v] = g_new
            nh[v] = hv
            parent[v] = u
            nprim[v] = m
            size = heap_push(hf, hh, hn, pos, size, v, g_new + hv, hv)
        if full:
            status = FULL
            break
    counters[C_NODES] = n_nodes
    counters[C_HEAP] = size
    counters[C_EXP] += done
    return status


def primitives(model: str, radius: float, headings: int, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Motion primitives ``(offsets (P, S, 3), counts, lengths, steer, direction, length)``:
    straight, left and right (forward; for Reeds–Shepp also reverse), sampled at ``step``."""
    binw = 2.0 * math.pi / headings
    nbins = max(1, math.ceil(math.sqrt(2.0) / radius / binw - 1e-9))
    length = radius * nbins * binw
    n = max(1, math.ceil(length / step - 1e-9))
    dirs = (1, -1) if model == "reeds_shepp" else (1,)
    steer_list = []
    dir_list = []
    for d in dirs:
        for st in (0, 1, -1):
            steer_list.append(st)
            dir_list.append(d)
    p = len(steer_list)
    off = np.zeros((p, n, 3))
    for m, (st, d) in enumerate(zip(steer_list, dir_list)):
        ty = cv.STRAIGHT if st == 0 else (cv.LEFT if st > 0 else cv.RIGHT)
        for j in range(1, n + 1):
            off[m, j - 1] = cv.advance(0.0, 0.0, 0.0, ty, d * length * j / n, radius)
    return off, np.full(p, n, dtype=np.int64), np.full(p, length), np.array(steer_list, dtype=np.int64), np.array(dir_list, dtype=np.int64), length
