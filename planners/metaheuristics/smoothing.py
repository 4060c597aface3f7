"""Path post-processing shared by the enhanced MGA* and MPSO*: shortcut and tighten.

Every pass only ever replaces a piece of a feasible path by a feasible piece that is no
longer, judged by :class:`~planners.geometry.Geometry`, so they preserve feasibility and
never lengthen a path. Together they pull a path toward the locally shortest (taut) path
in its homotopy class, whose bends sit on convex obstacle corners: the any-angle optimum
when the class is the right one.

* :func:`shortcut` — the shortest path through a subsequence of the vertices (all
  vertex pairs tested in one feasibility call, then a small dynamic programme);
* :func:`simplify_many` — visibility Douglas–Peucker over many paths at once (cheap: one
  feasibility call per recursion level for the whole batch); :func:`drop_redundant`
  removes bends whose neighbours see each other;
* :func:`taut_many` — replaces each bend ``a → v → b`` by the convex chain around the
  obstacle corners inside the triangle ``(a, v, b)``; iterated, it converges to the taut
  path of the homotopy class (a locally shortest path in a polygonal domain is the
  shortest in its class);
* :func:`tighten` — the older bisection toward the chord (kept for callers; slower);
* :func:`refine` — the final pass: shortcut, taut, shortcut (:func:`refine_many` for a
  batch), compiled one call per path (:mod:`planners.metaheuristics.refine_kernels`; the batched NumPy
  form is :func:`refine_many_numpy`); :func:`refine_checked` keeps its answer only if it
  passes the checks a planner's result must (the final pass of MPSO* and Theta*).

``geo`` may be a :class:`~planners.geometry.Geometry` or anything answering
``segments_free`` the same way (``planners.metaheuristics.fields.FastGeometry`` does, compiled).
"""

from __future__ import annotations

import math
import threading
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..geometry import TOL, Geometry, path_length
from ..geometry.kernels import as_points
from .refine_kernels import refine_path

__all__ = [
    "CornerIndex",
    "corner_index",
    "dedupe",
    "drop_redundant",
    "refine",
    "refine_checked",
    "refine_many",
    "refine_many_numpy",
    "shortcut",
    "shortcut_many",
    "simplify_many",
    "taut_many",
    "tighten",
]


def dedupe(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop repeated consecutive points (keeps both endpoints)."""
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(pts) <= 2:
        return pts
    step = np.abs(pts[1:] - pts[:-1]).max(axis=1) > TOL
    if step.all():
        return pts
    keep = np.concatenate([[True], step])
    keep[-1] = True
    out = pts[keep]
    if len(out) >= 2 and np.abs(out[-1] - out[-2]).max() <= TOL:
        out = np.delete(out, -2, axis=0)
    return out


def shortcut(geo: Geometry, path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Line-of-sight shortcut: the shortest path through a subsequence of the vertices.

    Short paths (up to ~90 vertices) get the optimum over all vertex pairs, found in one
    feasibility call and a small dynamic programme; longer ones the optimum over jumps
    of up to 24 vertices, repeated while that shrinks them (then the full optimum once
    they are short enough).
    """
    return shortcut_many(geo, [path])[0]


_MAX_PAIRS = 4096


def shortcut_many(geo: Geometry, paths: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """:func:`shortcut` for many paths; all pair tests of the short ones in one call."""
    pts = [dedupe(p) for p in paths]
    out = list(pts)
    small = [k for k, p in enumerate(pts) if len(p) > 2 and len(p) * (len(p) - 1) // 2 <= _MAX_PAIRS]
    if small:
        owners, ii, jj = [], [], []
        for k in small:
            n = len(pts[k])
            i, j = np.triu_indices(n, 2)
            owners.append(np.full(len(i), k))
            ii.append(i)
            jj.append(j)
        own, i_all, j_all = np.concatenate(owners), np.concatenate(ii), np.concatenate(jj)
        a = np.vstack([pts[k][i] for k, i in zip(small, ii)])
        b = np.vstack([pts[k][j] for k, j in zip(small, jj)])
        vis = geo.segments_free(a, b)
        for k in small:
            sel = (own == k) & vis
            out[k] = _best_subsequence(pts[k], i_all[sel], j_all[sel])
    done = set(small)
    for k, p in enumerate(pts):
        if len(p) > 2 and k not in done:
            p = _windowed_shortcut(geo, p)
            out[k] = shortcut_many(geo, [p])[0] if len(p) * (len(p) - 1) // 2 <= _MAX_PAIRS else p
    return out


def _windowed_shortcut(geo: Geometry, pts: NDArray[np.float64], window: int = 24) -> NDArray[np.float64]:
    """Best subsequence with jumps of at most ``window`` vertices, repeated while it shrinks the path."""
    while len(pts) * (len(pts) - 1) // 2 > _MAX_PAIRS:
        n = len(pts)
        i = np.repeat(np.arange(n), window - 1)
        j = i + np.tile(np.arange(2, window + 1), n)
        keep = j < n
        i, j = i[keep], j[keep]
        vis = geo.segments_free(pts[i], pts[j])
        new = _best_subsequence(pts, i[vis], j[vis])
        if len(new) == n:
            break
        pts = new
    return pts


def _best_subsequence(pts: NDArray[np.float64], i: NDArray[np.intp], j: NDArray[np.intp]) -> NDArray[np.float64]:
    """Shortest path from the first to the last vertex using consecutive links and the visible pairs ``(i, j)``."""
    n = len(pts)
    a_all = np.concatenate([np.arange(n - 1), i])
    b_all = np.concatenate([np.arange(1, n), j])
    w_all = np.hypot(*(pts[b_all] - pts[a_all]).T)
    order = np.argsort(a_all, kind="stable")
    a_l, b_l, w_l = a_all[order].tolist(), b_all[order].tolist(), w_all[order].tolist()
    best = [np.inf] * n
    prev = [-1] * n
    best[0] = 0.0
    for a, b, w in zip(a_l, b_l, w_l):  # edges sorted by tail: tails are final when reached
        d = best[a] + w
        if d < best[b] - 1e-12:
            best[b], prev[b] = d, a
    chain = [n - 1]
    while chain[-1] != 0:
        chain.append(prev[chain[-1]])
    return pts[chain[::-1]]


def tighten(geo: Geometry, path: NDArray[np.float64], rounds: int = 30, tol: float = 1e-9) -> NDArray[np.float64]:
    """Slide every bend toward the chord of its neighbours as far as stays feasible.

    Each round moves the odd-indexed bends, then the even-indexed ones (so a moved bend's
    neighbours are fixed), by a bisection on how far along ``v → chord point`` it may go
    (all bends of one parity in one vectorised call per bisection step). Stops when a round
    shortens the path by less than ``tol``.
    """
    pts = dedupe(path).copy()
    if len(pts) <= 2:
        return pts
    best = path_length(pts)
    for _ in range(rounds):
        for parity in (1, 2):
            idx = np.arange(parity, len(pts) - 1, 2)
            if len(idx) == 0:
                continue
            a, v, b = pts[idx - 1], pts[idx], pts[idx + 1]
            ab = b - a
            denom = np.maximum((ab * ab).sum(axis=1), 1e-300)
            t = np.clip(((v - a) * ab).sum(axis=1) / denom, 0.0, 1.0)
            target = a + t[:, None] * ab
            lo = np.zeros(len(idx))
            hi = np.ones(len(idx))
            # try the full move first: often the bend is not needed at all
            ok_full = _both_free(geo, a, target, b)
            lo[ok_full] = 1.0
            open_ = ~ok_full
            for _step in range(22):
                if not open_.any():
                    break
                mid = (lo + hi) / 2
                cand = v + mid[:, None] * (target - v)
                ok = _both_free(geo, a[open_], cand[open_], b[open_])
                sel = np.flatnonzero(open_)
                lo[sel[ok]] = mid[sel[ok]]
                hi[sel[~ok]] = mid[sel[~ok]]
            pts[idx] = v + lo[:, None] * (target - v)
        pts = dedupe(pts)
        length = path_length(pts)
        if best - length < tol:
            best = min(best, length)
            break
        best = length
        if len(pts) <= 2:
            break
    return pts


def _both_free(geo: Geometry, a: NDArray[np.float64], v: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
    n = len(a)
    ok = geo.segments_free(np.vstack([a, v]), np.vstack([v, b]))
    return ok[:n] & ok[n:]


def _snap_to_corners(geo: Geometry, path: NDArray[np.float64], radius: float = 1e-3, corners: CornerIndex | None = None) -> NDArray[np.float64]:
    """Move bends that sit next to (not on) a convex corner onto it, where that stays feasible and no longer."""
    if len(path) <= 2:
        return path
    idx = corners if corners is not None else corner_index(geo)
    out = path.copy()
    for i in range(1, len(out) - 1):
        x, y = out[i]
        near = idx.in_box(x - radius, x + radius, y - radius, y + radius)
        if len(near) == 0:
            continue
        c = idx.points[near]
        d = np.abs(c - out[i]).max(axis=1)
        k = int(np.argmin(d))
        if 0.0 < d[k]:
            cand = out.copy()
            cand[i] = c[k]
            if geo.segments_free(cand[i - 1 : i + 1], cand[i : i + 2]).all() and path_length(cand) <= path_length(out) + TOL:
                out = cand
    return out


def simplify_many(geo: Geometry, paths: list[NDArray[np.float64]], stop: Callable[[], bool] | None = None) -> list[NDArray[np.float64]]:
    """Visibility Douglas–Peucker on many feasible polylines at once, then drop redundant bends.

    A piece ``i..j`` whose chord is feasible collapses to the chord; otherwise it splits at
    the vertex farthest from the chord. Each recursion level is one feasibility call for
    the whole batch, so a population of grid paths costs a handful of calls. The result
    keeps a subset of each path's vertices and is never longer (triangle inequality).
    ``stop`` is polled once per level; when it says so the work done so far is returned.
    """
    pts = [dedupe(p) for p in paths]
    keep = [np.zeros(len(p), dtype=bool) for p in pts]
    pieces: list[tuple[int, int, int]] = []
    for k, p in enumerate(pts):
        keep[k][0] = keep[k][-1] = True
        if len(p) > 2:
            pieces.append((k, 0, len(p) - 1))
    while pieces:
        if stop is not None and stop():
            for k, i, j in pieces:  # unverified chords: keep their vertices
                keep[k][i : j + 1] = True
            return [p[kk] for p, kk in zip(pts, keep)]
        a = np.array([pts[k][i] for k, i, _ in pieces])
        b = np.array([pts[k][j] for k, _, j in pieces])
        free = geo.segments_free(a, b)
        nxt: list[tuple[int, int, int]] = []
        for (k, i, j), ok, pa, pb in zip(pieces, free, a, b):
            if ok or j == i + 1:
                continue
            inner = pts[k][i + 1 : j]
            d = pb - pa
            off = np.abs(d[0] * (inner[:, 1] - pa[1]) - d[1] * (inner[:, 0] - pa[0]))
            m = i + 1 + int(np.argmax(off))
            keep[k][m] = True
            nxt.append((k, i, m))
            nxt.append((k, m, j))
        pieces = nxt
    return drop_redundant(geo, [p[kk] for p, kk in zip(pts, keep)], rounds=1)


def drop_redundant(geo: Geometry, paths: list[NDArray[np.float64]], rounds: int = 100) -> list[NDArray[np.float64]]:
    """Remove bends whose neighbours see each other (alternating parities, batched).

    Each round is two feasibility calls for the whole batch; stops after ``rounds`` or
    when a round removes nothing.
    """
    out = [dedupe(p) for p in paths]
    changed = True
    for _ in range(rounds):
        if not changed:
            break
        changed = False
        for parity in (1, 2):
            ids = [(k, i) for k, p in enumerate(out) for i in range(parity, len(p) - 1, 2)]
            if not ids:
                continue
            a = np.array([out[k][i - 1] for k, i in ids])
            b = np.array([out[k][i + 1] for k, i in ids])
            free = geo.segments_free(a, b)
            drop: dict[int, list[int]] = {}
            for (k, i), ok in zip(ids, free):
                if ok:
                    drop.setdefault(k, []).append(i)
            for k, idx in drop.items():
                out[k] = np.delete(out[k], idx, axis=0)
                changed = True
    return out


_indexes: weakref.WeakKeyDictionary[Geometry, CornerIndex] = weakref.WeakKeyDictionary()
_indexes_lock = threading.Lock()


def corner_index(geo: Geometry) -> CornerIndex:
    """``geo``'s :class:`CornerIndex`, built once per geometry and kept while it lives.

    Why: it depends on the map and clearance only, yet building it was a noticeable share
    of a whole MPSO* plan when each planning call built its own (``docs/algorithms.md``,
    "Measurements behind the code"). A :class:`~planners.metaheuristics.fields.FastGeometry`
    shares its geometry's index.
    """
    base = getattr(geo, "geo", geo)
    with _indexes_lock:
        idx = _indexes.get(base)
    if idx is None:
        idx = CornerIndex(base)
        with _indexes_lock:
            idx = _indexes.setdefault(base, idx)
    return idx


class CornerIndex:
    """The convex corners of a geometry in square buckets, with the covered quadrant of each.

    Built once per planning call; :meth:`material_in_triangle` answers "which obstacle
    corners lie inside this triangle, with their obstacle on the inside" without a
    feasibility call, looking only at the buckets under the triangle's bounding box.
    """

    BUCKET = 4.0
    """Bucket side in cell units."""

    def __init__(self, geo: Geometry) -> None:
        pts = np.asarray(geo.convex_corners, dtype=float).reshape(-1, 2)
        dirs = np.asarray(geo.corner_blocked_direction, dtype=float).reshape(-1, 2)
        self.x0, _, self.y0, _ = geo.bounds
        self.x0 -= 1.0
        self.y0 -= 1.0
        h, w = geo.grid.shape
        self.nbx = int((w + 2) // self.BUCKET) + 2
        self.nby = int((h + 2) // self.BUCKET) + 2
        bid = self._bucket_y(pts[:, 1]) * self.nbx + self._bucket_x(pts[:, 0])
        order = np.argsort(bid, kind="stable")
        self.points = pts[order]
        self.dirs = dirs[order]
        self.starts = np.searchsorted(bid[order], np.arange(self.nbx * self.nby + 1))
        gaps = np.concatenate([np.diff(geo.xs), np.diff(geo.ys)])
        # a probe this far into the covered quadrant stays inside its elementary rectangle
        self.probe = 0.25 * float(gaps.min()) if len(gaps) else 1e-3

    @property
    def arrays(self) -> tuple[Any, ...]:
        """What :func:`planners.metaheuristics.refine_kernels.refine_path` reads: points, dirs, bucket starts, grid and probe."""
        return (
            np.ascontiguousarray(self.points), np.ascontiguousarray(self.dirs), np.ascontiguousarray(self.starts, dtype=np.int64),
            int(self.nbx), int(self.nby), float(self.x0), float(self.y0), float(self.BUCKET), float(self.probe),
        )

    def _bucket_x(self, x: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.clip(np.floor((x - self.x0) / self.BUCKET).astype(np.intp), 0, self.nbx - 1)

    def _bucket_y(self, y: NDArray[np.float64]) -> NDArray[np.intp]:
        return np.clip(np.floor((y - self.y0) / self.BUCKET).astype(np.intp), 0, self.nby - 1)

    def in_box(self, xlo: float, xhi: float, ylo: float, yhi: float) -> NDArray[np.intp]:
        """Indices (into :attr:`points`) of the corners in the closed box."""
        b, nbx, nby = self.BUCKET, self.nbx, self.nby
        bx0 = min(max(math.floor((xlo - TOL - self.x0) / b), 0), nbx - 1)
        bx1 = min(max(math.floor((xhi + TOL - self.x0) / b), 0), nbx - 1)
        by0 = min(max(math.floor((ylo - TOL - self.y0) / b), 0), nby - 1)
        by1 = min(max(math.floor((yhi + TOL - self.y0) / b), 0), nby - 1)
        st = self.starts
        spans = [(int(st[r * nbx + bx0]), int(st[r * nbx + bx1 + 1])) for r in range(by0, by1 + 1)]
        spans = [(lo, hi) for lo, hi in spans if hi > lo]
        if not spans:
            return np.zeros(0, dtype=np.intp)
        idx = np.concatenate([np.arange(lo, hi) for lo, hi in spans]) if len(spans) > 1 else np.arange(*spans[0])
        p = self.points[idx]
        sel = (p[:, 0] >= xlo - TOL) & (p[:, 0] <= xhi + TOL) & (p[:, 1] >= ylo - TOL) & (p[:, 1] <= yhi + TOL)
        return idx[sel]

    def material_in_triangle(self, a: NDArray[np.float64], v: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        """Corners inside the closed triangle ``(a, v, b)`` whose obstacle reaches into it."""
        idx = self.in_box(min(a[0], v[0], b[0]), max(a[0], v[0], b[0]), min(a[1], v[1], b[1]), max(a[1], v[1], b[1]))
        if len(idx) == 0:
            return self.points[:0]
        pts = self.points[idx]
        area = float(_cross(a, v, b))
        if abs(area) <= 1e-12:
            return self.points[:0]
        sgn = 1.0 if area > 0 else -1.0
        e_av = 1e-9 * max(float(np.hypot(*(v - a))), 1.0)
        e_vb = 1e-9 * max(float(np.hypot(*(b - v))), 1.0)
        e_ba = 1e-9 * max(float(np.hypot(*(a - b))), 1.0)
        c_av = sgn * _cross(a, v, pts)
        c_vb = sgn * _cross(v, b, pts)
        c_ba = sgn * _cross(b, a, pts)
        inside = (c_av >= -e_av) & (c_vb >= -e_vb) & (c_ba >= -e_ba)
        if not inside.any():
            return self.points[:0]
        # A corner on the path's own edges a-v or v-b counts only if its obstacle is on
        # the inner side; strictly inside, its obstacle reaches into the triangle anyway
        # (it may straddle the chord a-b, which is what tightening must wrap around).
        on_av = np.abs(c_av) <= e_av
        on_vb = np.abs(c_vb) <= e_vb
        probe = pts + self.probe * self.dirs[idx]
        ok = (~on_av | (sgn * _cross(a, v, probe) > 0)) & (~on_vb | (sgn * _cross(v, b, probe) > 0))
        return pts[inside & ok]


def _cross(o: NDArray[np.float64], p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])


def _in_triangle(pts: NDArray[np.float64], a: NDArray[np.float64], v: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Points inside the closed triangle (any orientation; a degenerate triangle holds nothing)."""
    area = float(_cross(a, v, b))
    if abs(area) <= 1e-12:
        return np.zeros(len(pts), dtype=bool)
    s = np.sign(area)
    eps = -1e-12
    return (s * _cross(a, v, pts) >= eps) & (s * _cross(v, b, pts) >= eps) & (s * _cross(b, a, pts) >= eps)


def _hull_chain(a: NDArray[np.float64], b: NDArray[np.float64], v: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vertices strictly between a and b of the convex hull of ``{a, b} ∪ pts`` (all on one side of ab).

    Andrew's monotone chain in the frame where ``ab`` is the positive u axis and the
    points have w >= 0; the hull's CCW order is then a, b, (upper chain reversed).
    """
    d = b - a
    length = float(np.hypot(*d))
    if length == 0.0 or len(pts) == 0:
        return pts[:0]
    ux, uy = d / length
    rel = pts - a
    u = rel[:, 0] * ux + rel[:, 1] * uy
    w = -rel[:, 0] * uy + rel[:, 1] * ux
    if -(v[0] - a[0]) * uy + (v[1] - a[1]) * ux < 0:  # put the points (v's side) on +w
        w = -w
    keep = w > 1e-12
    if not keep.any():
        return pts[:0]
    if keep.sum() == 1:
        return pts[keep]
    orig = np.vstack([a, pts[keep], b])
    uv = [(0.0, 0.0)] + list(zip(u[keep].tolist(), w[keep].tolist())) + [(length, 0.0)]
    order = sorted(range(len(uv)), key=lambda t: uv[t])

    def half(seq: list[int]) -> list[int]:
        hull: list[int] = []
        for t in seq:
            while len(hull) >= 2:
                (ox, oy), (px, py), (qx, qy) = uv[hull[-2]], uv[hull[-1]], uv[t]
                if (px - ox) * (qy - oy) - (py - oy) * (qx - ox) > 1e-12:
                    break
                hull.pop()
            hull.append(t)
        return hull

    ring = half(order)[:-1] + half(order[::-1])[:-1]  # Andrew's monotone chain, CCW
    ia, ib = ring.index(0), ring.index(len(uv) - 1)
    # CCW from a runs along the chord (w = 0) to b, then over the top (w > 0) back to a
    arc = []
    k = (ib + 1) % len(ring)
    while k != ia:
        arc.append(ring[k])
        k = (k + 1) % len(ring)
    return orig[arc[::-1]] if arc else pts[:0]


def taut_many(
    geo: Geometry,
    paths: list[NDArray[np.float64]],
    rounds: int = 50,
    corners: CornerIndex | None = None,
    stop: Callable[[], bool] | None = None,
) -> list[NDArray[np.float64]]:
    """Pull each path taut around obstacle corners, many paths at once.

    Each step takes every other bend ``v`` (its neighbours ``a``, ``b`` stay fixed), and
    replaces it by the convex chain around the obstacle corners lying inside the triangle
    ``(a, v, b)`` — the shortest way from ``a`` to ``b`` that keeps those obstacles on the
    same side, hence in the same homotopy class. The new segments of all bends of all
    paths are checked in one feasibility call; a replacement that fails (an obstacle
    touching the triangle along an edge rather than at a corner) or does not shorten is
    skipped. Only bends next to a change are looked at again; stops when none is left
    (or when ``stop``, polled once per step, says so).
    """
    idx = corners if corners is not None else corner_index(geo)
    out = [dedupe(p) for p in paths]
    dirty = []
    for p in out:
        d = np.ones(len(p), dtype=bool)
        d[0] = d[-1] = False
        dirty.append(d)
    parity = 1
    for _ in range(2 * rounds):
        if stop is not None and stop():
            break
        cands: list[tuple[int, int, NDArray[np.float64]]] = []
        any_dirty = False
        for k, p in enumerate(out):
            dk = dirty[k]
            for i in (np.flatnonzero(dk[parity : len(p) - 1 : 2]) * 2 + parity).tolist():
                any_dirty = True
                dk[i] = False
                a, v, b = p[i - 1], p[i], p[i + 1]
                chain = _hull_chain(a, b, v, idx.material_in_triangle(a, v, b))
                if len(chain) == 1 and abs(chain[0, 0] - v[0]) <= TOL and abs(chain[0, 1] - v[1]) <= TOL:
                    continue
                new_len = path_length(np.vstack([a, chain, b]))
                if new_len < np.hypot(*(v - a)) + np.hypot(*(b - v)) - 1e-12:
                    cands.append((k, i, chain))
        if not any_dirty and not any(d.any() for d in dirty):
            break
        if cands:
            segs_p, segs_q, owner = [], [], []
            for c, (k, i, chain) in enumerate(cands):
                p = out[k]
                new = np.vstack([p[i - 1], chain, p[i + 1]])
                segs_p.append(new[:-1])
                segs_q.append(new[1:])
                owner.append(np.full(len(new) - 1, c))
            ok = geo.segments_free(np.vstack(segs_p), np.vstack(segs_q))
            good = np.bincount(np.concatenate(owner), weights=~ok, minlength=len(cands)) == 0
            repl: dict[int, dict[int, NDArray[np.float64]]] = {}
            for (k, i, chain), g in zip(cands, good):
                if g:
                    repl.setdefault(k, {})[i] = chain
            for k, r in repl.items():
                p, dk = out[k], dirty[k]
                parts, flags = [], []
                for j in range(len(p)):
                    if j in r:
                        parts.append(r[j])
                        flags.append(np.ones(len(r[j]), dtype=bool))
                        flags[-2][-1] = True  # the fixed neighbours must be looked at again
                    else:
                        parts.append(p[j : j + 1])
                        flags.append(dk[j : j + 1].copy())
                        if j - 1 in r:
                            flags[-1][0] = True
                newp, newd = np.vstack(parts), np.concatenate(flags)
                keep = _dedupe_mask(newp)
                newd = newd[keep]
                newd[0] = newd[-1] = False
                out[k], dirty[k] = newp[keep], newd
        parity = 3 - parity
    return out


def _dedupe_mask(pts: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Mask of :func:`dedupe` (first of each run of repeated points; the last point kept)."""
    keep = np.ones(len(pts), dtype=bool)
    if len(pts) <= 2:
        return keep
    keep[1:] = np.abs(np.diff(pts, axis=0)).max(axis=1) > TOL
    last = np.flatnonzero(keep)[-1]
    if last != len(pts) - 1:
        keep[last] = False
        keep[-1] = True
    return keep


def refine(geo: Geometry, path: NDArray[np.float64], *, taut_first: bool = False, window: int = 0) -> NDArray[np.float64]:
    """Shortcut, pull taut around corners, shortcut again: the final pass of the enhanced variants.

    Never longer than ``path`` and feasible whenever ``path`` is (every step is checked
    by the geometry); the result bends only at convex obstacle corners unless a bend
    could not be resolved exactly.
    """
    return refine_many(geo, [path], taut_first=taut_first, window=window)[0]


def refine_checked(geo: Geometry, path: NDArray[np.float64], *, taut_first: bool = False, window: int = 0) -> NDArray[np.float64]:
    """:func:`refine`, or ``path`` itself unless the refined path is a no longer, feasible path between the same ends.

    A planner's final pass must never cost it a valid answer; the check is one
    feasibility call over the few segments of the refined path.
    """
    refined = refine(geo, path, taut_first=taut_first, window=window)
    if (
        len(refined) >= 2
        and np.array_equal(refined[0], path[0])
        and np.array_equal(refined[-1], path[-1])
        and path_length(refined) <= path_length(path)
        and geo.path_free(refined)
    ):
        return refined
    return path


def refine_many(
    geo: Geometry,
    paths: list[NDArray[np.float64]],
    corners: CornerIndex | None = None,
    stop: Callable[[], bool] | None = None,
    *,
    taut_first: bool = False,
    window: int = 0,
) -> list[NDArray[np.float64]]:
    """:func:`refine` for many paths, each one compiled call (:mod:`planners.metaheuristics.refine_kernels`).

    ``stop`` is polled between paths; paths not reached are returned as they came.
    ``taut_first`` / ``window``: see :func:`planners.metaheuristics.refine_kernels.refine_path`.
    """
    corners = corners if corners is not None else corner_index(geo)
    bx, by = geo.bands
    g = (geo.xs, geo.ys, bx, by, geo.covered, float(TOL))
    c = corners.arrays
    out: list[NDArray[np.float64]] = []
    for p in paths:
        pts = as_points(p)
        if len(out) and stop is not None and stop():
            out.append(dedupe(pts))
            continue
        out.append(refine_path(pts, g, c, taut_first, int(window)) if len(pts) > 2 else dedupe(pts))
    return out


def refine_many_numpy(
    geo: Geometry,
    paths: list[NDArray[np.float64]],
    corners: CornerIndex | None = None,
    stop: Callable[[], bool] | None = None,
) -> list[NDArray[np.float64]]:
    """The batched NumPy form of :func:`refine_many` (kept as the reference the tests compare with)."""
    original = [dedupe(p) for p in paths]
    corners = corners if corners is not None else corner_index(geo)
    cur = shortcut_many(geo, original)
    for _ in range(4):
        if stop is not None and stop():
            break
        before = np.array([path_length(p) for p in cur])
        cur = shortcut_many(geo, taut_many(geo, cur, corners=corners, stop=stop))
        if (before - np.array([path_length(p) for p in cur])).max() <= 1e-9:
            break
    cur = [_snap_to_corners(geo, p, corners=corners) for p in cur]
    return [p if path_length(p) <= path_length(o) else o for p, o in zip(cur, original)]
