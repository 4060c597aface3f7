"""The compiled Polyanya search over a :class:`~planners.anyangle.polyanya.mesh.Mesh`.

Search nodes (Cui, Harabor, Grastien, IJCAI 2017), two kinds:

* an **interval node** ``(root r, interval [L, R] on an edge, next polygon P)``: r sees
  every point of the interval; expanding it projects the cone ``r -> [L, R]`` through P
  onto P's other edges (*observable* successors, root r);
* a **corner node** ``(convex corner X, parent root r)``: the path turns at X. The
  paper's *non-observable* successors. Here they are computed from the geometry of the
  turn instead of from the polygon being entered: the bend ``r -> X -> w`` is taut only
  if the shorter arc between the directions ``X->r`` and ``X->w`` holds X's covered
  quadrant, so w lies in the wedge between the extension of ``r -> X`` and the far wall
  of that quadrant; the wedge is at most 90 degrees and lies in one free quadrant of X,
  whose polygon is known. This also covers the cases where the ray ``r -> X`` runs
  along a mesh edge, which the per-polygon rule misses.

A corner node is created for every convex corner that lies on a boundary ray of the
region being expanded (the interval's ends, vertices the cone's rays graze, and the
ends of edges collinear with the root); corners strictly inside a cone are reached as
interval ends one step later. Edges collinear with the root are never intervals (they
see nothing beyond themselves).

f = g(root) + h, h = the shortest distance from the root through the interval to the
goal, with the goal mirrored across the interval's line when it lies on the root's
side (admissible). A node whose polygon holds the goal (for a corner: any polygon at
the corner) has the exact length of a feasible path as its f, so the search ends when
one is popped. Root-level pruning: a node whose root was since reached with a smaller
g (by more than ``EPS``) is dropped when popped (such a path is never shortest).

**Many targets** (``goal[3] == 1``, the distance matrix's one-to-many search, in the spirit of
Zhao, Harabor and Stuckey's multi-target Polyanya): no goal polygon and no goal point. h is the
larger of the distance from the root to the interval (0 for a corner) and the root's straight-line
distance to the nearest target not yet settled: both bound from below any path through the node
to any target still to be settled. The second grows as targets settle, so a node popped with an
older bound is queued again at its current f; the search then stops widening round the targets
it has settled and heads for the rest (half the expansions of a 100 x 100 matrix on game-1024,
docs/algorithms.md). Every region an expansion makes visible from its root (an interval's cone
in the next polygon, a corner's wedge) is tested against the targets lying in that polygon; a
target seen gets a *target node* whose key is the exact length ``g(root) + |root - target|``.
Keys being lower bounds, a target node popped is that target's shortest distance (A*'s argument
with every target a goal); the search ends when every target in the source's component is popped.
"""

from __future__ import annotations

import math

from numba import njit

from ...support.arrays import BORROWS
from ...support.heap import lazy_pop, lazy_push

__all__ = ["BOUNDED", "CONTINUE", "EPS", "EXHAUSTED", "FOUND", "FULL", "STATE_SIZE", "run"]

_kernel = njit(cache=True, nogil=True, **BORROWS)
"""Compiled without numba's reference counting (``_nrt=False``): the kernels only read and
write arrays their caller owns and never allocate one, and with counting on every helper
call (and every array alias an inlined helper makes) costs an atomic increment and
decrement per array argument (measured: ``docs/algorithms.md``, ``exact``, "Prepared")."""

EPS = 1e-9
"""Geometric slack (absolute distance): coordinates here are line values, exact or nearly."""

CONTINUE, FOUND, EXHAUSTED, FULL, BOUNDED = 0, 1, 2, 3, 4

BOUND_TARGETS = 64
"""The many-target search bounds nodes by the nearest unsettled target once at most this many are left."""

# node int fields: kind, root, poly (a target node: the target), prev, parent; float fields: g, lx, ly, rx, ry
_INTERVAL, _CORNER, _TARGET = 0, 1, 2
# state: heap size, node slots used, expansions, final node, start root id, pushes, query stamp, free slots,
# targets not yet settled, targets' epoch (a number no earlier set of unsettled targets had, see _root_h)
_S_HEAP, _S_NODES, _S_EXP, _S_FINAL, _S_START, _S_PUSH, _S_GEN, _S_FREE, _S_LEFT, _S_EPOCH = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
STATE_SIZE = 10


@_kernel
def _norm(x, y):
    """``|(x, y)|``; libm's ``hypot`` guards against overflow these coordinates never reach, at twice the cost."""
    return math.sqrt(x * x + y * y)


@_kernel
def interval_h(rx, ry, lx, ly, qx, qy, gx, gy):
    """Shortest ``r -> [L, Q] -> goal`` ignoring obstacles, and the side taken: 0 straight, 1 via L, 2 via Q."""
    ex, ey = qx - lx, qy - ly
    sr = ex * (ry - ly) - ey * (rx - lx)
    sg = ex * (gy - ly) - ey * (gx - lx)
    if sr * sg > 0.0:  # the goal is on the root's side: mirror it across the interval's line
        t = ((gx - lx) * ex + (gy - ly) * ey) / (ex * ex + ey * ey)
        fx, fy = lx + t * ex, ly + t * ey
        gx, gy = 2.0 * fx - gx, 2.0 * fy - gy
    ax, ay = gx - rx, gy - ry
    cl = ax * (ly - ry) - ay * (lx - rx)
    cq = ax * (qy - ry) - ay * (qx - rx)
    if cl * cq <= 0.0:
        return _norm(ax, ay), 0
    dl = _norm(lx - rx, ly - ry) + _norm(gx - lx, gy - ly)
    dq = _norm(qx - rx, qy - ry) + _norm(gx - qx, gy - qy)
    if dl <= dq:
        return dl, 1
    return dq, 2


@_kernel
def _segment_distance(rx, ry, lx, ly, qx, qy):
    """Distance from the root to the interval ``[L, Q]``: the many-target search's h (a lower bound to any point beyond)."""
    ex, ey = qx - lx, qy - ly
    t = ((rx - lx) * ex + (ry - ly) * ey) / (ex * ex + ey * ey)
    t = min(1.0, max(0.0, t))
    return _norm(lx + t * ex - rx, ly + t * ey - ry)


@_kernel
def _root_h(r, rx, ry, rem, tpt, hc, state):
    """The many-target search's bound at root r: ``min |r - t|`` over the targets not yet settled
    (``rem[1 : rem[0] + 1]``), a lower bound on any path from r to one of them.

    Cached per root in ``hc[r] = (bound, epoch)``; the epoch changes whenever a target settles,
    so a cached bound is recomputed (larger or equal) only when it may have grown. 0 while more
    than ``BOUND_TARGETS`` are left: the nearest is then close anyway, and the scan costs more
    than it saves (a 1000 x 1000 matrix on street-1024 took 8.1 s with no bound, 9.1 s with it
    scanned every time)."""
    if rem[0] > BOUND_TARGETS:
        return 0.0
    if hc[r, 1] == state[_S_EPOCH]:
        return hc[r, 0]
    best = math.inf
    for k in range(1, rem[0] + 1):
        t = rem[k]
        dx, dy = tpt[t, 0] - rx, tpt[t, 1] - ry
        best = min(best, dx * dx + dy * dy)
    v = math.sqrt(best) if rem[0] > 0 else 0.0
    hc[r, 0] = v
    hc[r, 1] = state[_S_EPOCH]
    return v


@_kernel
def _in_goal(p, goal_polys):
    for k in range(goal_polys.shape[0]):
        if goal_polys[k] == p:
            return True
    return False


@njit(cache=True, nogil=True, inline="always", **BORROWS)
def _slot(state, fs):
    """A node slot: the last one freed (``fs``, a stack of ``state[_S_FREE]`` ids), else a new one.

    A node is freed once popped and expanded (or dropped): nothing reads it after, except the
    final node, which is never freed. So the arrays hold the open list, not every node ever
    queued: 1.09 M slots were 0.1 M on a one-to-many search on the random 1024² map.
    """
    k = state[_S_FREE]
    if k > 0:
        state[_S_FREE] = k - 1
        return fs[k - 1]
    n = state[_S_NODES]
    state[_S_NODES] = n + 1
    return n


@njit(cache=True, nogil=True, inline="always", **BORROWS)
def _free(fs, state, node):
    fs[state[_S_FREE]] = node
    state[_S_FREE] += 1


@_kernel
def _push_interval(ni, nf, hf, hg, hn, fs, state, root, g, rx, ry, ax, ay, bx, by, poly, prev, goal, hr):
    """Queue interval ``[a, b]`` into ``poly`` seen from ``root``; ``hr`` is the root's bound to the
    unsettled targets (many-target mode, :func:`_root_h`; 0 otherwise)."""
    if goal[3] == 0.0:
        h, _ = interval_h(rx, ry, ax, ay, bx, by, goal[0], goal[1])
    else:
        h = max(_segment_distance(rx, ry, ax, ay, bx, by), hr)
    if g + h > goal[2]:
        return  # past the bound: it would never be popped (see run)
    n = _slot(state, fs)
    ni[n, 0], ni[n, 1], ni[n, 2], ni[n, 3], ni[n, 4] = _INTERVAL, root, poly, prev, -1
    nf[n, 0], nf[n, 1], nf[n, 2], nf[n, 3], nf[n, 4] = g, ax, ay, bx, by
    state[_S_HEAP] = lazy_push(hf, hg, hn, state[_S_HEAP], n, g + h, -g)
    state[_S_PUSH] += 1


@_kernel
def _push_corner(ni, nf, hf, hg, hn, fs, state, c, parent, g, rx, ry, cx, cy, cquad, cpoly, blocked, goal,
                 best_g):
    """Queue a turn at corner c reached from root ``parent`` at (rx, ry) with length g.

    Dominated arrivals are dropped (ties keep the first parent: a bend taut for the
    other one only is never shortest). An arrival with no taut turn, or one into a dead
    end, still records its g (any path reaching c later and longer is not shortest
    either) but queues nothing. ``best_g[c]`` is ``(g, query stamp)``: a row stamped by
    another query counts as unreached, so the buffer is reused without a refill.
    """
    if best_g[c, 1] == state[_S_GEN] and g >= best_g[c, 0] - EPS:
        return
    best_g[c, 0] = g
    best_g[c, 1] = state[_S_GEN]
    pf, _, _ = _wedge(c, rx, ry, cx, cy, cquad, cpoly)
    if pf < 0 or blocked[pf]:
        return
    h = _norm(goal[0] - cx[c], goal[1] - cy[c]) if goal[3] == 0.0 else 0.0  # many targets: bounded when popped (run)
    if g + h > goal[2]:
        return  # past the bound (its g is recorded all the same)
    n = _slot(state, fs)
    ni[n, 0], ni[n, 1], ni[n, 2], ni[n, 3], ni[n, 4] = _CORNER, c, -1, -1, parent
    nf[n, 0], nf[n, 1], nf[n, 2], nf[n, 3], nf[n, 4] = g, 0.0, 0.0, 0.0, 0.0
    state[_S_HEAP] = lazy_push(hf, hg, hn, state[_S_HEAP], n, g + h, -g)
    state[_S_PUSH] += 1


@_kernel
def _push_targets(poly, root, g, rx, ry, e1x, e1y, e2x, e2y, tstart, tlist, tpt, tkey, troot, ni, nf, hf, hg, hn, fs,
                  state):
    """Target nodes for the targets of ``poly`` inside the region ``{w : cross(e1, w - r) >= 0, cross(e2, w - r) >= 0}``
    seen from root r (``g`` its length): what the region's polygon being convex and entered whole makes visible.

    ``tkey[t]`` is the smallest key queued for target t so far (a longer one is not queued), its
    length once settled (``troot[t] >= 0``).
    """
    for k in range(tstart[poly], tstart[poly + 1]):
        t = tlist[k]
        if troot[t] >= 0:
            continue
        wx, wy = tpt[t, 0] - rx, tpt[t, 1] - ry
        if e1x * wy - e1y * wx < -EPS or e2x * wy - e2y * wx < -EPS:
            continue
        d = g + _norm(wx, wy)
        if d >= tkey[t]:
            continue
        tkey[t] = d
        n = _slot(state, fs)
        ni[n, 0], ni[n, 1], ni[n, 2], ni[n, 3], ni[n, 4] = _TARGET, root, t, -1, -1
        nf[n, 0], nf[n, 1], nf[n, 2], nf[n, 3], nf[n, 4] = g, d, 0.0, 0.0, 0.0
        state[_S_HEAP] = lazy_push(hf, hg, hn, state[_S_HEAP], n, d, -d)


@_kernel
def _clip(px, py, qx, qy, pa, pb, qa, qb, rx, ry, nb, nbuf, bufi, buff):
    """Buffer the part of edge p -> q inside the region (tests a, b at both ends) as an interval."""
    ex, ey = qx - px, qy - py
    length = abs(ex) + abs(ey)  # mesh edges are axis-parallel
    if abs(ex * (ry - py) - ey * (rx - px)) <= EPS * length:
        return nbuf  # collinear with the root: it sees nothing beyond (its corners are handled)
    if (pa < -EPS and qa < -EPS) or (pb < -EPS and qb < -EPS):
        return nbuf
    t0, t1 = 0.0, 1.0
    if pa < -EPS:
        t0 = pa / (pa - qa)
    elif qa < -EPS:
        t1 = pa / (pa - qa)
    if pb < -EPS:
        t0 = max(t0, pb / (pb - qb))
    elif qb < -EPS:
        t1 = min(t1, pb / (pb - qb))
    if (t1 - t0) * length <= EPS:
        return nbuf
    if t0 * length <= EPS:
        ax, ay = px, py
    else:
        ax, ay = px + t0 * ex, py + t0 * ey
    if (1.0 - t1) * length <= EPS:
        bx, by = qx, qy
    else:
        bx, by = px + t1 * ex, py + t1 * ey
    bufi[nbuf] = nb
    buff[nbuf, 0], buff[nbuf, 1], buff[nbuf, 2], buff[nbuf, 3] = ax, ay, bx, by
    return nbuf + 1


@_kernel
def _emit(poly, skip, root, rx, ry, g, d1x, d1y, d2x, d2y, slots, vx, vy, vcorner, enbr, cx, cy, cquad, cpoly, blocked,
          ni, nf, hf, hg, hn, fs, state, goal, best_g, bufi, buff):
    """Successors of a region of polygon ``poly`` seen from ``root``: the cone
    ``{w : cross(d1, w - r) >= 0 and cross(d2, w - r) >= 0}`` (d1, d2 unit; the caller
    folds each ray's side into its sign).

    Corner nodes go to the heap at once; intervals are written to ``bufi`` / ``buff``
    (polygon, interval) and their number returned, for the caller to push or follow.
    """
    k0, k1 = slots[poly, 0], slots[poly, 1]
    nbuf = 0
    # One pass over the edges p -> q, carrying the region tests of p from the previous edge.
    px, py = vx[k0], vy[k0]
    pa = d1x * (py - ry) - d1y * (px - rx)
    pb = d2x * (py - ry) - d2y * (px - rx)
    a0, b0 = pa, pb
    for k in range(k0, k1):
        if k + 1 < k1:
            kn = k + 1
            qx, qy = vx[kn], vy[kn]
            qa = d1x * (qy - ry) - d1y * (qx - rx)
            qb = d2x * (qy - ry) - d2y * (qx - rx)
        else:
            kn = k0
            qx, qy, qa, qb = vx[k0], vy[k0], a0, b0
        c = vcorner[kn]  # a turn at q if it is a corner on one of the region's boundary rays
        if c >= 0 and qa >= -EPS and qb >= -EPS and (abs(qa) <= EPS or abs(qb) <= EPS):
            dist = _norm(qx - rx, qy - ry)
            if dist > EPS:
                _push_corner(ni, nf, hf, hg, hn, fs, state, c, root, g + dist, rx, ry, cx, cy, cquad, cpoly, blocked, goal,
                             best_g)
        nb = enbr[k]
        if nb >= 0 and nb != skip and not blocked[nb]:
            nbuf = _clip(px, py, qx, qy, pa, pb, qa, qb, rx, ry, nb, nbuf, bufi, buff)
        px, py, pa, pb = qx, qy, qa, qb
    return nbuf


@_kernel
def _flush(nbuf, bufi, buff, root, g, rx, ry, prev, ni, nf, hf, hg, hn, fs, state, goal, hr):
    for b in range(nbuf):
        _push_interval(ni, nf, hf, hg, hn, fs, state, root, g, rx, ry, buff[b, 0], buff[b, 1], buff[b, 2], buff[b, 3],
                       bufi[b], prev, goal, hr)


@_kernel
def _wedge(c, rx, ry, cx, cy, cquad, cpoly):
    """Where the taut turns at corner c after arriving from (rx, ry) go: ``(polygon, far wall)``.

    The polygon is -1 when no bend round c is taut (arriving from the quadrant opposite
    the covered one, or along the line of the far wall: the wedge is empty).
    """
    ux, uy = rx - cx[c], ry - cy[c]
    q = cquad[c]
    for _ in range(q):  # rotate so the covered quadrant is NE (quadrant 0)
        ux, uy = uy, -ux
    if ux <= 0.0 and uy >= 0.0:  # came from NW: turn into SE, far wall E
        if uy <= EPS:
            return -1, 0.0, 0.0
        f_local, axx, axy = 3, 1.0, 0.0
    elif ux >= 0.0 and uy <= 0.0:  # came from SE: turn into NW, far wall N
        if ux <= EPS:
            return -1, 0.0, 0.0
        f_local, axx, axy = 1, 0.0, 1.0
    else:
        return -1, 0.0, 0.0  # from the opposite quadrant no bend round this corner is taut
    for _ in range(q):  # rotate the far wall back (counter-clockwise)
        axx, axy = -axy, axx
    return cpoly[c, (f_local + q) % 4], axx, axy


@_kernel
def _expand_corner(c, parent, g, rx, ry, slots, vx, vy, vcorner, enbr, cx, cy, cquad, cpoly, blocked,
                   ni, nf, hf, hg, hn, fs, state, goal, best_g, bufi, buff, tstart, tlist, tpt, tkey, troot, hr):
    """The taut wedge at corner c after arriving from (rx, ry): see the module docstring."""
    xx, xy = cx[c], cy[c]
    pf, axx, axy = _wedge(c, rx, ry, cx, cy, cquad, cpoly)
    if pf < 0:
        return
    if blocked[pf]:
        return  # a dead end: a shortest path never enters it
    dx, dy = xx - rx, xy - ry
    dn = _norm(dx, dy)
    dx, dy = dx / dn, dy / dn
    cr = dx * axy - dy * axx
    s1 = 1.0 if cr > 0 else -1.0
    if tstart[pf + 1] > tstart[pf]:
        _push_targets(pf, c, g, xx, xy, s1 * dx, s1 * dy, -s1 * axx, -s1 * axy, tstart, tlist, tpt, tkey, troot, ni, nf,
                      hf, hg, hn, fs, state)
    nbuf = _emit(pf, -1, c, xx, xy, g, s1 * dx, s1 * dy, -s1 * axx, -s1 * axy, slots, vx, vy, vcorner, enbr, cx, cy, cquad, cpoly, blocked,
                 ni, nf, hf, hg, hn, fs, state, goal, best_g, bufi, buff)
    _flush(nbuf, bufi, buff, c, g, xx, xy, pf, ni, nf, hf, hg, hn, fs, state, goal, hr)


@_kernel
def _corner_in_goal(c, cpoly, goal_polys):
    for k in range(4):
        p = cpoly[c, k]
        if p >= 0 and _in_goal(p, goal_polys):
            return True
    return False


@_kernel
def start(sx, sy, start_polys, slots, vx, vy, vcorner, enbr, cx, cy, cquad, cpoly, blocked,
          ni, nf, hf, hg, hn, fs, state, goal, best_g):
    """Initial nodes: every edge of every polygon holding the start (a full interval)."""
    root = state[_S_START]
    best_g[root, 0] = 0.0
    best_g[root, 1] = state[_S_GEN]
    for t in range(start_polys.shape[0]):
        p0 = start_polys[t]
        k0, k1 = slots[p0, 0], slots[p0, 1]
        for k in range(k0, k1):
            kn = k + 1 if k + 1 < k1 else k0
            px, py, qx, qy = vx[k], vy[k], vx[kn], vy[kn]
            ex, ey = qx - px, qy - py
            length = _norm(ex, ey)
            if abs(ex * (sy - py) - ey * (sx - px)) <= EPS * length:
                for kk in (k, kn):  # the start lies on this edge's line: turns at its corner ends
                    c = vcorner[kk]
                    dist = _norm(vx[kk] - sx, vy[kk] - sy)
                    if c >= 0 and dist > EPS:
                        _push_corner(ni, nf, hf, hg, hn, fs, state, c, root, dist, sx, sy, cx, cy, cquad, cpoly, blocked, goal,
                                     best_g)
                continue
            if enbr[k] >= 0 and not blocked[enbr[k]]:
                _push_interval(ni, nf, hf, hg, hn, fs, state, root, 0.0, sx, sy, px, py, qx, qy, enbr[k], p0, goal, 0.0)


@_kernel
def run(budget, margin, sx, sy, slots, vx, vy, vcorner, enbr, cx, cy, cquad, cpoly, blocked,
        ni, nf, hf, hg, hn, fs, state, goal, goal_polys, best_g, root_par, bufi, buff, tstart, tlist, tpt, tkey, troot,
        rem, rpos, hc):
    """Pop and expand up to ``budget`` nodes; returns CONTINUE, FOUND, EXHAUSTED, FULL or BOUNDED.

    FULL: fewer than ``margin`` free node slots; the caller grows the arrays and calls again.
    ``goal`` is ``(x, y, bound)``: nodes whose f is above the bound are neither queued nor
    popped (BOUNDED: none is left below it; inf for a shortest-path query). With no goal
    polygons and a finite bound the search settles every corner ``c`` whose
    ``g(c) + |c - goal|`` is within the bound (an ellipse round the route), the
    one-to-many use of :func:`planners.anyangle.polyanya.query.corner_distances`.

    Targets (many-target mode, see the module docstring): polygon ``p`` holds targets
    ``tlist[tstart[p]:tstart[p+1]]`` at ``tpt``; a popped target node settles it: ``tkey[t]`` is
    then its distance and ``troot[t]`` (-1 before) its last corner, or the start's root id; FOUND when ``state[_S_LEFT]``
    reaches 0. A shortest-path query passes ``tstart`` all zeros.

    In that mode a node's h is also at least its root's distance to the nearest unsettled target
    (``rem``, :func:`_root_h`): that bound grows as targets settle, so a node popped with an
    older, smaller one is queued again at its current f instead of being expanded (the search
    then stops widening round targets already settled). ``rpos[t]`` is target t's place in ``rem``.
    """
    start_root = state[_S_START]
    many = goal[3] != 0.0
    for _ in range(budget):
        if state[_S_HEAP] == 0:
            return EXHAUSTED
        if state[_S_NODES] + margin - state[_S_FREE] > ni.shape[0]:
            return FULL  # an expansion takes freed slots first
        if hf[0] > goal[2]:
            return BOUNDED
        node, f, state[_S_HEAP] = lazy_pop(hf, hg, hn, state[_S_HEAP])
        kind, root = ni[node, 0], ni[node, 1]
        g = nf[node, 0]
        if g > best_g[root, 0] + EPS:  # (every root in the heap was reached in this query)
            _free(fs, state, node)
            continue  # the root was reached more cheaply since
        if kind == _TARGET:
            t = ni[node, 2]
            if troot[t] < 0:
                troot[t] = root  # tkey[t] is this node's key: the first popped is the smallest queued
                state[_S_LEFT] -= 1
                k = rpos[t]
                if k > 0:  # no longer among the unsettled: the bounds may grow
                    last = rem[rem[0]]
                    rem[k], rpos[last], rpos[t] = last, k, 0
                    rem[0] -= 1
                    state[_S_EPOCH] += 1
                if state[_S_LEFT] == 0:
                    state[_S_FINAL] = node
                    return FOUND
            _free(fs, state, node)
            continue
        rx = sx if root == start_root else cx[root]  # the root's point (for a corner node, the corner)
        ry = sy if root == start_root else cy[root]
        hr = 0.0
        if many:
            hr = _root_h(root, rx, ry, rem, tpt, hc, state)
            h = hr if kind == _CORNER else max(hr, _segment_distance(rx, ry, nf[node, 1], nf[node, 2], nf[node, 3],
                                                                     nf[node, 4]))
            if g + h > f + EPS:  # its bound grew since it was queued
                state[_S_HEAP] = lazy_push(hf, hg, hn, state[_S_HEAP], node, g + h, -g)
                continue
        state[_S_EXP] += 1
        if kind == _CORNER:
            parent = ni[node, 4]
            root_par[root] = parent
            if _corner_in_goal(root, cpoly, goal_polys):
                state[_S_FINAL] = node
                return FOUND
            px = sx if parent == start_root else cx[parent]
            py = sy if parent == start_root else cy[parent]
            _expand_corner(root, parent, g, px, py, slots, vx, vy, vcorner, enbr, cx, cy, cquad, cpoly, blocked,
                           ni, nf, hf, hg, hn, fs, state, goal, best_g, bufi, buff, tstart, tlist, tpt, tkey, troot, hr)
            _free(fs, state, node)
            continue
        poly, prev = ni[node, 2], ni[node, 3]
        if _in_goal(poly, goal_polys):
            state[_S_FINAL] = node
            return FOUND
        lx, ly, qx, qy = nf[node, 1], nf[node, 2], nf[node, 3], nf[node, 4]
        while True:
            d1x, d1y = lx - rx, ly - ry
            d2x, d2y = qx - rx, qy - ry
            n1, n2 = _norm(d1x, d1y), _norm(d2x, d2y)
            d1x, d1y, d2x, d2y = d1x / n1, d1y / n1, d2x / n2, d2y / n2
            cr = d1x * d2y - d1y * d2x
            if cr == 0.0:
                break
            s1 = 1.0 if cr > 0 else -1.0
            if tstart[poly + 1] > tstart[poly]:
                _push_targets(poly, root, g, rx, ry, s1 * d1x, s1 * d1y, -s1 * d2x, -s1 * d2y, tstart, tlist, tpt, tkey,
                              troot, ni, nf, hf, hg, hn, fs, state)
            pushes = state[_S_PUSH]
            nbuf = _emit(poly, prev, root, rx, ry, g, s1 * d1x, s1 * d1y, -s1 * d2x, -s1 * d2y, slots, vx, vy, vcorner, enbr, cx, cy,
                         cquad, cpoly, blocked, ni, nf, hf, hg, hn, fs, state, goal, best_g, bufi, buff)
            nxt = bufi[0]
            if (nbuf == 1 and state[_S_PUSH] == pushes and not _in_goal(nxt, goal_polys)
                    and tstart[nxt + 1] == tstart[nxt]):
                # one successor only (an intermediate polygon): follow it without the heap. Only
                # then: following eagerly also expands nodes A* would never pop (f above the
                # optimum; docs/algorithms.md, "Measurements behind the code"). Not into a polygon
                # with targets: their nodes need the slots the margin keeps for one expansion.
                prev, poly = poly, nxt
                lx, ly, qx, qy = buff[0, 0], buff[0, 1], buff[0, 2], buff[0, 3]
                state[_S_EXP] += 1
                continue
            _flush(nbuf, bufi, buff, root, g, rx, ry, poly, ni, nf, hf, hg, hn, fs, state, goal, hr)
            break
        _free(fs, state, node)
    return CONTINUE
