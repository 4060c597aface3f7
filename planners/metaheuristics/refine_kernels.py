"""The final refine pass of :mod:`planners.metaheuristics.smoothing`, compiled: one call per path.

Why. The batched NumPy version spends most of a small map's MPSO* plan in Python and
in many tiny array calls (a bend's corners, its hull, its feasibility call). This is the
same pass as one numba function per path:

* **shortcut** — the shortest path through a subsequence of the vertices, a dynamic
  programme over the vertex pairs with the pairs tested *lazily*: a pair is tested only
  when it would shorten the best route to its far end found so far (the same optimum as
  testing every pair first, with far fewer tests); paths of more than ~90 vertices first
  go through windows of 24 vertices, as before;
* **taut** — each bend ``a -> v -> b`` replaced by the convex chain around the obstacle
  corners inside the triangle ``(a, v, b)`` (every other bend per step, so a bend's
  neighbours stay fixed; only bends next to a change are looked at again); a bend that
  already wraps a convex corner's covered quadrant is left alone without looking up the
  corners in its triangle (its chain is the corner itself);
* **snap** — a bend next to (not on) a convex corner moved onto it;

every replacement checked with the exact segment test of :mod:`planners.geometry.kernels` (the
one ``Geometry.segments_free`` runs) and kept only if it is no longer, so the result is
feasible whenever the input is, and never longer.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from ..geometry import kernels

__all__ = ["refine_path"]

_MAX_PAIRS = 4096
_WINDOW = 24


@nb.njit(cache=True, nogil=True)
def _length(p: Any) -> float:
    s = 0.0
    for i in range(p.shape[0] - 1):
        s += math.hypot(p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1])
    return s


@nb.njit(cache=True, nogil=True)
def _dedupe_mask(p: Any, tol: float) -> Any:
    """Which points to keep: the first of each run of repeated points (within ``tol``), and the last point."""
    n = p.shape[0]
    keep = np.ones(n, dtype=np.bool_)
    last = 0
    for i in range(1, n):
        keep[i] = max(abs(p[i, 0] - p[i - 1, 0]), abs(p[i, 1] - p[i - 1, 1])) > tol
        if keep[i]:
            last = i
    if last != n - 1:
        keep[last] = False
        keep[n - 1] = True
    return keep


@nb.njit(cache=True, nogil=True)
def _dedupe(p: Any, tol: float) -> Any:
    """``p`` without repeated points (:func:`_dedupe_mask`); two points or fewer are kept as they are."""
    if p.shape[0] <= 2:
        return p.copy()
    return p[_dedupe_mask(p, tol)]


@nb.njit(cache=True, nogil=True)
def _free(px: float, py: float, qx: float, qy: float, g: Any) -> bool:
    xs, ys, bx, by, cov, tol = g
    return kernels.segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol)


@nb.njit(cache=True, nogil=True)
def _best_subsequence(p: Any, window: int, g: Any) -> Any:
    """Shortest route from the first to the last vertex over consecutive links and visible jumps of <= ``window``."""
    n = p.shape[0]
    best = np.full(n, np.inf)
    prev = np.full(n, -1, dtype=np.int64)
    best[0] = 0.0
    for a in range(n - 1):
        ba = best[a]
        ax, ay = p[a, 0], p[a, 1]
        d = ba + math.hypot(p[a + 1, 0] - ax, p[a + 1, 1] - ay)
        if d < best[a + 1] - 1e-12:
            best[a + 1] = d
            prev[a + 1] = a
        for b in range(a + 2, min(n, a + window + 1)):
            d = ba + math.hypot(p[b, 0] - ax, p[b, 1] - ay)
            if d < best[b] - 1e-12 and _free(ax, ay, p[b, 0], p[b, 1], g):
                best[b] = d
                prev[b] = a
    m = 1
    k = n - 1
    while k != 0:
        k = prev[k]
        m += 1
    out = np.empty((m, 2))
    k = n - 1
    for i in range(m - 1, -1, -1):
        out[i, 0], out[i, 1] = p[k, 0], p[k, 1]
        k = prev[k] if k > 0 else 0
    return out


@nb.njit(cache=True, nogil=True)
def _shortcut(p: Any, g: Any, window: int = 0) -> Any:
    """:func:`planners.metaheuristics.smoothing.shortcut`: all pairs for short paths, windows of 24 first for long ones.

    ``window > 0``: jumps over at most that many vertices only, repeated while it shrinks the path.
    """
    if p.shape[0] <= 2:
        return p
    if window > 0:
        while True:
            q = _best_subsequence(p, window, g)
            if q.shape[0] == p.shape[0]:
                return q
            p = q
    while p.shape[0] * (p.shape[0] - 1) // 2 > _MAX_PAIRS:
        q = _best_subsequence(p, _WINDOW, g)
        if q.shape[0] == p.shape[0]:
            return q
        p = q
    return _best_subsequence(p, p.shape[0], g)


@nb.njit(cache=True, nogil=True)
def _cross(ox: float, oy: float, px: float, py: float, qx: float, qy: float) -> float:
    return (px - ox) * (qy - oy) - (py - oy) * (qx - ox)


@nb.njit(cache=True, nogil=True)
def _in_box(xlo: float, xhi: float, ylo: float, yhi: float, c: Any, tol: float) -> Any:
    """Corner indices in the closed box (:meth:`planners.metaheuristics.smoothing.CornerIndex.in_box`)."""
    pts, starts, nbx, nby, x0, y0, bucket = c[0], c[2], c[3], c[4], c[5], c[6], c[7]
    bx0 = min(max(math.floor((xlo - tol - x0) / bucket), 0), nbx - 1)
    bx1 = min(max(math.floor((xhi + tol - x0) / bucket), 0), nbx - 1)
    by0 = min(max(math.floor((ylo - tol - y0) / bucket), 0), nby - 1)
    by1 = min(max(math.floor((yhi + tol - y0) / bucket), 0), nby - 1)
    cnt = 0
    for r in range(by0, by1 + 1):
        cnt += starts[r * nbx + bx1 + 1] - starts[r * nbx + bx0]
    out = np.empty(cnt, dtype=np.int64)
    m = 0
    for r in range(by0, by1 + 1):
        for k in range(starts[r * nbx + bx0], starts[r * nbx + bx1 + 1]):
            x, y = pts[k, 0], pts[k, 1]
            if x >= xlo - tol and x <= xhi + tol and y >= ylo - tol and y <= yhi + tol:
                out[m] = k
                m += 1
    return out[:m]


@nb.njit(cache=True, nogil=True)
def _material(ax: float, ay: float, vx: float, vy: float, bx_: float, by_: float, c: Any, tol: float) -> Any:
    """Corners inside the closed triangle (a, v, b) whose obstacle reaches into it (:meth:`CornerIndex.material_in_triangle`)."""
    pts, dirs = c[0], c[1]
    probe = c[8]
    idx = _in_box(min(ax, vx, bx_), max(ax, vx, bx_), min(ay, vy, by_), max(ay, vy, by_), c, tol)
    area = _cross(ax, ay, vx, vy, bx_, by_)
    if idx.shape[0] == 0 or abs(area) <= 1e-12:
        return np.empty((0, 2))
    sgn = 1.0 if area > 0 else -1.0
    e_av = 1e-9 * max(math.hypot(vx - ax, vy - ay), 1.0)
    e_vb = 1e-9 * max(math.hypot(bx_ - vx, by_ - vy), 1.0)
    e_ba = 1e-9 * max(math.hypot(ax - bx_, ay - by_), 1.0)
    out = np.empty((idx.shape[0], 2))
    m = 0
    for k in idx:
        px, py = pts[k, 0], pts[k, 1]
        c_av = sgn * _cross(ax, ay, vx, vy, px, py)
        c_vb = sgn * _cross(vx, vy, bx_, by_, px, py)
        c_ba = sgn * _cross(bx_, by_, ax, ay, px, py)
        if not (c_av >= -e_av and c_vb >= -e_vb and c_ba >= -e_ba):
            continue
        qx, qy = px + probe * dirs[k, 0], py + probe * dirs[k, 1]
        if abs(c_av) <= e_av and not sgn * _cross(ax, ay, vx, vy, qx, qy) > 0:
            continue
        if abs(c_vb) <= e_vb and not sgn * _cross(vx, vy, bx_, by_, qx, qy) > 0:
            continue
        out[m, 0], out[m, 1] = px, py
        m += 1
    return out[:m]


@nb.njit(cache=True, nogil=True)
def _half(order: Any, u: Any, w: Any) -> Any:
    hull = np.empty(order.shape[0], dtype=np.int64)
    h = 0
    for t in order:
        while h >= 2:
            o, p = hull[h - 2], hull[h - 1]
            if (u[p] - u[o]) * (w[t] - w[o]) - (w[p] - w[o]) * (u[t] - u[o]) > 1e-12:
                break
            h -= 1
        hull[h] = t
        h += 1
    return hull[:h]


@nb.njit(cache=True, nogil=True)
def _hull_chain(ax: float, ay: float, bx_: float, by_: float, vx: float, vy: float, pts: Any) -> Any:
    """Vertices strictly between a and b of the convex hull of {a, b} and ``pts`` (:func:`planners.metaheuristics.smoothing._hull_chain`)."""
    dx, dy = bx_ - ax, by_ - ay
    length = math.hypot(dx, dy)
    if length == 0.0 or pts.shape[0] == 0:
        return np.empty((0, 2))
    ux, uy = dx / length, dy / length
    flip = -(vx - ax) * uy + (vy - ay) * ux < 0
    k = 0
    keep = np.zeros(pts.shape[0], dtype=np.bool_)
    for i in range(pts.shape[0]):
        rx, ry = pts[i, 0] - ax, pts[i, 1] - ay
        wi = -rx * uy + ry * ux
        if flip:
            wi = -wi
        if wi > 1e-12:
            keep[i] = True
            k += 1
    if k == 0:
        return np.empty((0, 2))
    kept = pts[keep]
    if k == 1:
        return kept
    m = k + 2
    orig = np.empty((m, 2))
    u = np.zeros(m)
    w = np.zeros(m)
    orig[0, 0], orig[0, 1] = ax, ay
    orig[m - 1, 0], orig[m - 1, 1] = bx_, by_
    u[m - 1] = length
    for i in range(k):
        rx, ry = kept[i, 0] - ax, kept[i, 1] - ay
        orig[i + 1, 0], orig[i + 1, 1] = kept[i, 0], kept[i, 1]
        u[i + 1] = rx * ux + ry * uy
        wi = -rx * uy + ry * ux
        w[i + 1] = -wi if flip else wi
    o1 = np.argsort(w, kind="mergesort")
    order = o1[np.argsort(u[o1], kind="mergesort")]  # lexicographic (u, w)
    lo = _half(order, u, w)
    hi = _half(order[::-1], u, w)
    ring = np.concatenate((lo[:-1], hi[:-1]))
    nr = ring.shape[0]
    ia = -1
    ib = -1
    for i in range(nr):
        if ring[i] == 0:
            ia = i
        elif ring[i] == m - 1:
            ib = i
    arc = np.empty(nr, dtype=np.int64)
    na = 0
    j = (ib + 1) % nr
    while j != ia:
        arc[na] = ring[j]
        na += 1
        j = (j + 1) % nr
    out = np.empty((na, 2))
    for i in range(na):
        out[i, 0], out[i, 1] = orig[arc[na - 1 - i], 0], orig[arc[na - 1 - i], 1]
    return out


@nb.njit(cache=True, nogil=True)
def _taut_at_corner(ax: float, ay: float, vx: float, vy: float, bx_: float, by_: float, c: Any, tol: float) -> bool:
    """Whether ``v`` is a convex corner and the bend ``a -> v -> b`` wraps its covered quadrant (is locally shortest).

    Then the hull chain of the bend's triangle is ``v`` itself, so the bend can be skipped
    without the (large, for long edges) corner query. The quadrant must lie in the shorter
    arc between the directions to ``a`` and to ``b`` (boundaries included).
    """
    near = _in_box(vx, vx, vy, vy, c, tol)
    if near.shape[0] == 0:
        return False
    k = near[0]
    sx, sy = c[1][k, 0], c[1][k, 1]
    d1x, d1y, d2x, d2y = ax - vx, ay - vy, bx_ - vx, by_ - vy
    turn = d1x * d2y - d1y * d2x
    if abs(turn) <= 1e-12 * (1.0 + abs(d1x) + abs(d1y)) * (1.0 + abs(d2x) + abs(d2y)):
        return False
    sgn = 1.0 if turn > 0 else -1.0
    for rx, ry in ((sx, 0.0), (0.0, sy)):
        if sgn * (d1x * ry - d1y * rx) < -1e-12 or sgn * (rx * d2y - ry * d2x) < -1e-12:
            return False
    return True


@nb.njit(cache=True, nogil=True)
def _taut(p: Any, g: Any, c: Any, rounds: int) -> Any:
    """:func:`planners.metaheuristics.smoothing.taut_many` for one path."""
    tol = g[5]
    p = _dedupe(p, tol)
    n = p.shape[0]
    dirty = np.ones(n, dtype=np.bool_)
    dirty[0] = False
    dirty[n - 1] = False
    parity = 1
    for _ in range(2 * rounds):
        n = p.shape[0]
        if not dirty.any():
            break
        buf = np.empty((64, 2))  # the accepted chains, back to back
        used = 0
        nrep = 0
        at = np.full(n, -1, dtype=np.int64)
        alen = np.zeros(n, dtype=np.int64)
        for i in range(parity, n - 1, 2):
            if not dirty[i]:
                continue
            dirty[i] = False
            ax, ay, vx, vy, bx_, by_ = p[i - 1, 0], p[i - 1, 1], p[i, 0], p[i, 1], p[i + 1, 0], p[i + 1, 1]
            if _taut_at_corner(ax, ay, vx, vy, bx_, by_, c, tol):
                continue
            chain = _hull_chain(ax, ay, bx_, by_, vx, vy, _material(ax, ay, vx, vy, bx_, by_, c, tol))
            if chain.shape[0] == 1 and abs(chain[0, 0] - vx) <= tol and abs(chain[0, 1] - vy) <= tol:
                continue
            new_len = 0.0
            qx, qy = ax, ay
            for k in range(chain.shape[0]):
                new_len += math.hypot(chain[k, 0] - qx, chain[k, 1] - qy)
                qx, qy = chain[k, 0], chain[k, 1]
            new_len += math.hypot(bx_ - qx, by_ - qy)
            if not new_len < math.hypot(vx - ax, vy - ay) + math.hypot(bx_ - vx, by_ - vy) - 1e-12:
                continue
            ok = True
            qx, qy = ax, ay
            for k in range(chain.shape[0] + 1):
                rx, ry = (chain[k, 0], chain[k, 1]) if k < chain.shape[0] else (bx_, by_)
                if not _free(qx, qy, rx, ry, g):
                    ok = False
                    break
                qx, qy = rx, ry
            if ok:
                if used + chain.shape[0] > buf.shape[0]:
                    bigger = np.empty((2 * (used + chain.shape[0]), 2))
                    bigger[:used] = buf[:used]
                    buf = bigger
                buf[used : used + chain.shape[0]] = chain
                at[i] = used
                alen[i] = chain.shape[0]
                used += chain.shape[0]
                nrep += 1
        if nrep:
            total = n - nrep + used
            q = np.empty((total, 2))
            qd = np.zeros(total, dtype=np.bool_)
            m = 0
            for j in range(n):
                if at[j] >= 0:
                    if m > 0:
                        qd[m - 1] = True  # the fixed neighbours are looked at again
                    for k in range(at[j], at[j] + alen[j]):
                        q[m, 0], q[m, 1] = buf[k, 0], buf[k, 1]
                        qd[m] = True
                        m += 1
                else:
                    q[m, 0], q[m, 1] = p[j, 0], p[j, 1]
                    qd[m] = dirty[j] or (j > 0 and at[j - 1] >= 0)
                    m += 1
            q = q[:m]
            qd = qd[:m]
            keep = _dedupe_mask(q, tol)
            p = q[keep]
            dirty = qd[keep]
            dirty[0] = False
            dirty[p.shape[0] - 1] = False
        parity = 3 - parity
    return p


@nb.njit(cache=True, nogil=True)
def _snap(p: Any, g: Any, c: Any, radius: float) -> Any:
    """Move bends next to (not on) a convex corner onto it, where that stays feasible and no longer."""
    tol = g[5]
    out = p.copy()
    pts = c[0]
    for i in range(1, out.shape[0] - 1):
        x, y = out[i, 0], out[i, 1]
        near = _in_box(x - radius, x + radius, y - radius, y + radius, c, tol)
        if near.shape[0] == 0:
            continue
        best = np.inf
        kb = -1
        for k in near:
            dk = max(abs(pts[k, 0] - x), abs(pts[k, 1] - y))
            if dk < best:
                best, kb = dk, k
        if not 0.0 < best:
            continue
        nx, ny = pts[kb, 0], pts[kb, 1]
        ax, ay, bx_, by_ = out[i - 1, 0], out[i - 1, 1], out[i + 1, 0], out[i + 1, 1]
        old = math.hypot(x - ax, y - ay) + math.hypot(bx_ - x, by_ - y)
        new = math.hypot(nx - ax, ny - ay) + math.hypot(bx_ - nx, by_ - ny)
        if new <= old + tol and _free(ax, ay, nx, ny, g) and _free(nx, ny, bx_, by_, g):
            out[i, 0], out[i, 1] = nx, ny
    return out


@nb.njit(cache=True, nogil=True)
def refine_path(path: Any, g: Any, c: Any, taut_first: bool = False, window: int = 0) -> Any:
    """Shortcut, then (taut, shortcut) until no gain (at most 4 times), then snap; the input if that is longer.

    ``g = (xs, ys, bx, by, covered, tol)`` are the exact segment test's arrays;
    ``c`` is :attr:`planners.metaheuristics.smoothing.CornerIndex.arrays`. ``taut_first`` pulls the path
    taut before the first shortcut, and ``window > 0`` bounds the shortcuts' jumps: for a
    long path that already follows the right corners (guided by exact distances), where
    long chords cost much and almost never help.
    """
    tol = g[5]
    orig = _dedupe(np.ascontiguousarray(path), tol)
    cur = _taut(orig, g, c, 50) if taut_first else orig
    cur = _shortcut(cur, g, window)
    for _ in range(4):
        before = _length(cur)
        cur = _shortcut(_taut(cur, g, c, 50), g, window)
        if before - _length(cur) <= 1e-9:
            break
    cur = _snap(cur, g, c, 1e-3)
    return cur if _length(cur) <= _length(orig) else orig
