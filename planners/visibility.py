"""Numba kernels of the exact planner: a visibility sweep, A* over corners, a bound.

Line of sight is the shared exact test of :mod:`planners.kernels` (re-exported here as
:func:`segment_free` and :func:`point_free`; ``planners/__init__.py`` keeps numba's disk
cache consistent across files). ``tol`` is passed in rather than read as a global.

Everything works on the elementary-rectangle grid of :mod:`planners.geometry`
(``xs``, ``ys``, ``covered``; rectangle ``(j, i)`` spans ``[xs[i-1], xs[i]] x
[ys[j-1], ys[j]]``; index 0 and the last index are the outside, always covered):

* :func:`segment_free` decides one segment exactly as ``Geometry.segments_free`` does
  (it is the same kernel). It stops at the first blocked check point, so a segment
  that runs into a wall near its start costs a few steps instead of a walk across the map.
* :func:`sweep` lists the convex corners that *may* be visible from a convex corner
  ``u`` inside an arc of directions. It visits the rectangles in rings of growing
  index distance around ``u`` (along any ray from ``u`` the ring index never
  decreases) and keeps the still-open directions as sorted closed intervals of
  pseudo-angles (:func:`_angle`). A ring's corners are tested against the directions
  left open by the rings inside it; then the ring's covered rectangles close the
  directions they block. A run of covered rectangles consecutive in the ring blocks
  the open angular span of its union (their shared edges are inside the union), each
  rectangle first shrunk by ``ERODE = 2 TOL``: a ray through the shrunk part meets a
  point that ``segments_free`` classifies as blocked, so nothing truly visible is
  dropped. The rays along the two grid lines through ``u`` touch no rectangle's
  interior; they are closed where a pinch point lies on them. The list is a superset
  of the visible corners; each candidate is confirmed with :func:`segment_free`. Cost
  grows with the visible area, not with the map.
* :func:`search` runs chunks of A* over start, goal and the corners (see
  :mod:`planners.exact` for why it is exact), with an indexed binary heap of its own:
  its keys are the node arrays ``fk`` and ``g`` that :mod:`planners.exact` keeps
  (smaller f first, then larger g), not the slot keys of :mod:`planners.kernels`.
* :func:`upper_bound_path` gives a feasible path (A* over free rectangles, then
  string-pulled), whose length prunes the search.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .geometry import TOL, Geometry
from .kernels import as_segments, bisect_left, locate, point_free, segment_free, segments_free_many

__all__ = [
    "CONTINUE",
    "EXHAUSTED",
    "FOUND",
    "UB_OPTIMAL",
    "GridArrays",
    "corner_allowed_arc",
    "corner_tangent",
    "heap_push",
    "point_free",
    "search",
    "segment_free",
    "segments_free",
    "sweep",
    "upper_bound_path",
]

FULL = 4.0
"""A full turn in pseudo-angle units (see :func:`_angle`); a quarter turn is 1."""
ERODE = 2.0 * TOL
"""Each covered rectangle is shrunk by this much before it may block directions."""
THICK = 8.0 * TOL
"""Thinner rectangles never block directions (conservative: fewer blocked rays)."""
ANG_EPS = 1e-7
"""Slack (pseudo-angle units, about radians) on the taut-path tests: they only prune, so err on keeping."""


# ----------------------------------------------------------------------------- arrays

class GridArrays:
    """The plain arrays the kernels read, built from a :class:`Geometry` (a few ms).

    Attributes
    ----------
    xs, ys : line coordinates; bx, by : band edges (lines +- TOL, sorted).
    cov : covered elementary rectangles, bool ``(len(ys)+1, len(xs)+1)`` (``Geometry.covered``).
    cx, cy : convex corner coordinates; ci, cj : their line indices.
    q0 : pseudo-angle where each corner's covered quadrant starts (0, 1, 2 or 3).
    cid : ``(len(ys), len(xs))`` int32, corner number at each line crossing or -1.
    """

    def __init__(self, geo: Geometry) -> None:
        self.xs = geo.xs
        self.ys = geo.ys
        self.bx, self.by = geo.bands
        self.cov = geo.covered
        corners = np.asarray(geo.convex_corners, dtype=np.float64).reshape(-1, 2)
        signs = np.asarray(geo.corner_blocked_direction, dtype=np.int64).reshape(-1, 2)
        self.cx = np.ascontiguousarray(corners[:, 0])
        self.cy = np.ascontiguousarray(corners[:, 1])
        # Corner coordinates are copied from xs/ys, so searchsorted finds them exactly.
        self.ci = np.searchsorted(self.xs, self.cx).astype(np.int64)
        self.cj = np.searchsorted(self.ys, self.cy).astype(np.int64)
        if len(corners) and not (np.array_equal(self.xs[self.ci], self.cx) and np.array_equal(self.ys[self.cj], self.cy)):
            raise AssertionError("convex corners do not lie on line crossings")  # pragma: no cover
        sx, sy = signs[:, 0], signs[:, 1]  # covered quadrant (+,+) -> 0, (-,+) -> 1, (-,-) -> 2, (+,-) -> 3
        self.q0 = np.where(sy > 0, np.where(sx > 0, 0.0, 1.0), np.where(sx < 0, 2.0, 3.0))
        self.cid = np.full((len(self.ys), len(self.xs)), -1, dtype=np.int32)
        self.cid[self.cj, self.ci] = np.arange(len(corners))
        self.tol = float(TOL)

    @property
    def n(self) -> int:
        return len(self.cx)


# ----------------------------------------------------------------- points & segments

def segments_free(arrays: GridArrays, p: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.bool_]:
    """:func:`segment_free` over ``(N, 2)`` arrays (for tests and batch callers)."""
    p, q = as_segments(p, q)
    a = arrays
    return segments_free_many(p, q, a.xs, a.ys, a.bx, a.by, a.cov, a.tol)


# ------------------------------------------------------------------ taut directions

@njit(cache=True)
def _angle(dx, dy):
    """Pseudo-angle of direction (dx, dy) != 0 in [0, 4): the diamond angle.

    Strictly increasing with the true angle, exactly 0, 1, 2, 3 on the axes, and
    exactly shifted by 1 (2) under a quarter (half) turn, so the taut tests below read
    as they would in radians; and it needs one division instead of an atan2.
    """
    if dy >= 0.0:
        if dx > 0.0:
            return dy / (dx + dy)
        return 1.0 + (-dx) / (dy - dx)
    if dx <= 0.0:
        return 2.0 + (-dy) / (-dx - dy)
    return 3.0 + dx / (dx - dy)


@njit(cache=True)
def _direction(a):
    """A direction vector (not unit) whose pseudo-angle is ``a`` in [0, 4]."""
    if a < 1.0:
        return 1.0 - a, a
    if a < 2.0:
        return 1.0 - a, 2.0 - a
    if a < 3.0:
        return a - 3.0, 2.0 - a
    return a - 3.0, a - 4.0


@njit(cache=True)
def corner_allowed_arc(ux, uy, q0, px, py):
    """Directions in which a taut path may leave convex corner u after arriving from p.

    Angles are pseudo-angles (a quarter turn is 1). In the frame of u's covered
    quadrant Q = (0, 1), with A the direction from u back to p: the bend at u is
    locally shortest iff the shorter arc from A to the outgoing direction B contains Q,
    i.e. A in [1, 2) and B in (A + 2, 4], or A in (3, 4] and B in [1, A - 2). Any other
    A (p in the open quadrant opposite Q, or on the two lines extending Q's edges)
    admits no taut bend at u. Returns (ok, lo, hi) in absolute pseudo-angles,
    lo <= hi, hi possibly above 4; the arc is widened by ANG_EPS. ``p == u`` gives the
    whole circle.
    """
    if px == ux and py == uy:
        return True, 0.0, FULL
    a = _angle(px - ux, py - uy) - q0
    if a < 0.0:
        a += FULL
    if 1.0 - ANG_EPS <= a <= 2.0 + ANG_EPS:
        return True, q0 + a + 2.0 - ANG_EPS, q0 + FULL
    if a >= 3.0 - ANG_EPS or a <= ANG_EPS:
        if a <= 2.0:
            a += FULL
        return True, q0 + 1.0, q0 + a - 2.0 + ANG_EPS
    return False, 0.0, 0.0


@njit(cache=True)
def corner_tangent(vx, vy, q0, ux, uy):
    """True if a path arriving at convex corner v from u can bend there tautly at all.

    That is the ``ok`` of :func:`corner_allowed_arc` (u must lie in one of the two
    quadrants at v adjacent to its covered quadrant, off the extensions of its edges).
    """
    a = _angle(ux - vx, uy - vy) - q0
    if a < 0.0:
        a += FULL
    return (1.0 - ANG_EPS <= a <= 2.0 + ANG_EPS) or a >= 3.0 - ANG_EPS or a <= ANG_EPS


# ------------------------------------------------------------------------- the sweep

@njit(cache=True)
def _line(i, lines):
    """Line coordinate, extended by unit steps beyond the map (outside is covered)."""
    n = lines.shape[0]
    if i < 0:
        return lines[0] + i
    if i >= n:
        return lines[n - 1] + (i - n + 1)
    return lines[i]


@njit(cache=True)
def _is_covered(j, i, cov):
    if i <= 0 or j <= 0 or i >= cov.shape[1] - 1 or j >= cov.shape[0] - 1:
        return True
    return cov[j, i] != 0


@njit(cache=True)
def _ring_rect(k, pos, iu, ju):
    """Rectangle (j, i) at position ``pos`` of ring k, counter-clockwise from the +x axis."""
    if pos < k:
        return ju + 1 + pos, iu + k
    pos -= k
    if pos < 2 * k - 1:
        return ju + k, iu + k - 1 - pos
    pos -= 2 * k - 1
    if pos < 2 * k - 1:
        return ju + k - 1 - pos, iu + 1 - k
    pos -= 2 * k - 1
    if pos < 2 * k - 1:
        return ju + 1 - k, iu + 2 - k + pos
    pos -= 2 * k - 1
    return ju + 2 - k + pos, iu + k


@njit(cache=True)
def _half_angle(dx, dy, upper):
    """Pseudo-angle of a point in the closed upper ([0, 2]) or lower ([2, 4]) half-plane."""
    if not upper and dy == 0.0:
        return FULL if dx > 0.0 else 2.0
    return _angle(dx, dy)


@njit(cache=True)
def _rect_extent(x0, x1, y0, y1, ux, uy, upper):
    a = _half_angle(x0 - ux, y0 - uy, upper)
    b = _half_angle(x1 - ux, y0 - uy, upper)
    c = _half_angle(x0 - ux, y1 - uy, upper)
    d = _half_angle(x1 - ux, y1 - uy, upper)
    return min(min(a, b), min(c, d)), max(max(a, b), max(c, d))


@njit(cache=True)
def _index_of(c, lines):
    """Extended interval index j with ``_line(j - 1) <= c <= _line(j)``."""
    n = lines.shape[0]
    if c <= lines[0]:
        return -math.floor(lines[0] - c)
    if c >= lines[n - 1]:
        return n + math.floor(c - lines[n - 1])
    return bisect_left(lines, c)


@njit(cache=True)
def _ring_pos(k, j, i, iu, ju):
    """Inverse of :func:`_ring_rect`."""
    if i == iu + k and j >= ju + 1:
        return j - ju - 1
    if j == ju + k:
        return k + (iu + k - 1 - i)
    if i == iu + 1 - k:
        return 3 * k - 1 + (ju + k - 1 - j)
    if j == ju + 1 - k:
        return 5 * k - 2 + (i - (iu + 2 - k))
    return 7 * k - 3 + (j - (ju + 2 - k))


@njit(cache=True)
def _ray_pos(k, th, c, s, box, iu, ju, ux, uy, xs, ys):
    """Ring-k position of the rectangle where the ray at angle th crosses ring box ``box``.

    ``box`` is k - 1 (the ring's inner box) or k (its outer box); (c, s) is a
    direction vector of th.
    """
    xl = _line(iu - box, xs)
    xr = _line(iu + box, xs)
    yb = _line(ju - box, ys)
    yt = _line(ju + box, ys)
    tx = math.inf
    if c > 0.0:
        tx = (xr - ux) / c
    elif c < 0.0:
        tx = (xl - ux) / c
    ty = math.inf
    if s > 0.0:
        ty = (yt - uy) / s
    elif s < 0.0:
        ty = (yb - uy) / s
    if tx <= ty:
        j = min(max(_index_of(uy + tx * s, ys), ju + 1 - k), ju + k)
        if c > 0.0:  # right side; keep to th's half-plane so 0 and 2 pi do not swap
            if th < 2.0:
                j = max(j, ju + 1)
            else:
                j = min(j, ju)
            return _ring_pos(k, j, iu + k, iu, ju)
        return _ring_pos(k, j, iu + 1 - k, iu, ju)
    i = min(max(_index_of(ux + ty * c, xs), iu + 1 - k), iu + k)
    if s > 0.0:
        return _ring_pos(k, ju + k, i, iu, ju)
    return _ring_pos(k, ju + 1 - k, i, iu, ju)


@njit(cache=True)
def _axis_pinch(jc, ic, cov):
    """True if line crossing (ic, jc) is a pinch point (two diagonal rectangles covered)."""
    a = _is_covered(jc, ic, cov)
    b = _is_covered(jc, ic + 1, cov)
    c = _is_covered(jc + 1, ic, cov)
    e = _is_covered(jc + 1, ic + 1, cov)
    return (a and e and not b and not c) or (b and c and not a and not e)


@njit(cache=True)
def _in_intervals(th, ilo, ihi, n):
    lo, hi = 0, n
    while lo < hi:  # last interval with ilo <= th
        mid = (lo + hi) >> 1
        if ilo[mid] <= th:
            lo = mid + 1
        else:
            hi = mid
    return lo > 0 and th <= ihi[lo - 1]


@njit(cache=True)
def _remove(ilo, ihi, n, a, b, tlo, thi):
    """Remove the open interval (a, b) from the closed intervals; result into tlo/thi."""
    m = 0
    for r in range(n):
        lo = ilo[r]
        hi = ihi[r]
        if b <= lo or a >= hi:
            tlo[m] = lo
            thi[m] = hi
            m += 1
        else:
            if a >= lo:
                tlo[m] = lo
                thi[m] = a
                m += 1
            if b <= hi:
                tlo[m] = b
                thi[m] = hi
                m += 1
    return m


@njit(cache=True)
def _grow(a, need):
    if a.shape[0] >= need:
        return a
    out = np.empty(max(need, 2 * a.shape[0]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@njit(cache=True)
def _close_run(j0, i0, j1, i1, first, last, iu, ju, ux, uy, xs, ys, erode, rlo, rhi, rfirst, rlast, nruns):
    """Record the directions blocked by the run of covered rectangles first..last."""
    lo0, hi0 = _rect_extent(_line(i0 - 1, xs) + erode, _line(i0, xs) - erode, _line(j0 - 1, ys) + erode, _line(j0, ys) - erode, ux, uy, j0 >= ju + 1)
    lo1, hi1 = _rect_extent(_line(i1 - 1, xs) + erode, _line(i1, xs) - erode, _line(j1 - 1, ys) + erode, _line(j1, ys) - erode, ux, uy, j1 >= ju + 1)
    rlo = _grow(rlo, nruns + 1)
    rhi = _grow(rhi, nruns + 1)
    rfirst = _grow(rfirst, nruns + 1)
    rlast = _grow(rlast, nruns + 1)
    rlo[nruns] = min(lo0, lo1)  # extents are monotone along the ring
    rhi[nruns] = max(hi0, hi1)
    rfirst[nruns] = first
    rlast[nruns] = last
    return rlo, rhi, rfirst, rlast, nruns + 1


@njit(cache=True)
def sweep(u, iu, ju, ux, uy, arc_lo, arc_hi, rmax, xs, ys, cov, cid, tol, stamp, sv, cand, stats, fwork, iwork):
    """Corners possibly visible from corner ``u`` in directions ``[arc_lo, arc_hi]``.

    Pseudo-angles (:func:`_angle`): ``arc_hi - arc_lo <= 4``, ``0 <= arc_lo < 4``.
    Corners farther than ``rmax`` (measured to the ring's outer box, so a lower bound)
    may be left out. Writes the candidates into ``cand`` and returns their number;
    ``stamp[v] = sv`` marks corners already looked at; ``stats`` (int64[3]) accumulates
    rings, rectangles visited and the largest number of open intervals; ``fwork``
    (float64 (6, m)) and ``iwork`` (int64 (4, m)) are scratch space, m >= 4. See the
    module docstring for why the list is a superset.
    """
    nxl = xs.shape[0]
    nyl = ys.shape[0]
    erode = 2.0 * tol  # ERODE
    thick = 8.0 * tol  # THICK
    ilo = fwork[0]  # scratch rows; grown into private copies if ever too short
    ihi = fwork[1]
    tlo = fwork[2]
    thi = fwork[3]
    rlo = fwork[4]
    rhi = fwork[5]
    rfirst = iwork[0]
    rlast = iwork[1]
    plo = iwork[2]
    phi = iwork[3]
    if arc_hi - arc_lo >= FULL:
        ilo[0] = 0.0
        ihi[0] = FULL
        nint = 1
    elif arc_hi <= FULL:
        ilo[0] = arc_lo
        ihi[0] = arc_hi
        nint = 1
    else:
        ilo[0] = 0.0
        ihi[0] = arc_hi - FULL
        ilo[1] = arc_lo
        ihi[1] = FULL
        nint = 2
    ncand = 0
    kmax = max(nxl, nyl) + 2
    k = 1
    while nint > 0 and k <= kmax:
        r_out = min(min(ux - _line(iu - k, xs), _line(iu + k, xs) - ux), min(uy - _line(ju - k, ys), _line(ju + k, ys) - uy))
        if k > 1 and r_out > rmax:
            break
        npos = 8 * k - 4
        stats[0] += 1
        stats[2] = max(stats[2], nint)
        # Ring positions to visit: those whose rectangles the open directions reach.
        plo = _grow(plo, nint + 2)
        phi = _grow(phi, nint + 2)
        nr = 0
        if k == 1:
            plo[0] = 0
            phi[0] = npos - 1
            nr = 1
        else:
            touches_axis = ilo[0] == 0.0 or ihi[nint - 1] == FULL
            if touches_axis and ilo[0] != 0.0:
                plo[0] = 0  # the +x axis ray lies between positions 0 and npos - 1
                phi[0] = 0
                nr = 1
            for r in range(nint):
                a = ilo[r]
                b = ihi[r]
                if a == 0.0:
                    first = 0
                else:
                    ca, sa = _direction(a)
                    first = min(_ray_pos(k, a, ca, sa, k - 1, iu, ju, ux, uy, xs, ys), _ray_pos(k, a, ca, sa, k, iu, ju, ux, uy, xs, ys)) - 1
                if b == FULL:
                    last = npos - 1
                else:
                    cb, sb = _direction(b)
                    last = max(_ray_pos(k, b, cb, sb, k - 1, iu, ju, ux, uy, xs, ys), _ray_pos(k, b, cb, sb, k, iu, ju, ux, uy, xs, ys)) + 1
                plo[nr] = max(first, 0)
                phi[nr] = min(last, npos - 1)
                nr += 1
            if touches_axis and ihi[nint - 1] != FULL:
                plo[nr] = npos - 1
                phi[nr] = npos - 1
                nr += 1
        nruns = 0
        run_open = False
        run_first = 0
        run_last = -2
        j0 = 0
        i0 = 0
        jl = 0
        il = 0
        nextpos = 0
        for r in range(nr):
            for pos in range(max(plo[r], nextpos), phi[r] + 1):
                stats[1] += 1
                j, i = _ring_rect(k, pos, iu, ju)
                x0 = _line(i - 1, xs)
                x1 = _line(i, xs)
                y0 = _line(j - 1, ys)
                y1 = _line(j, ys)
                # Corners of this ring: the rectangle's crossings on the ring's outer box.
                for c in range(4):
                    ic = i - 1 + (c & 1)
                    jc = j - 1 + (c >> 1)
                    if ic < 0 or jc < 0 or ic >= nxl or jc >= nyl:
                        continue
                    if max(max(abs(ic - iu), 1), max(abs(jc - ju), 1)) != k:
                        continue
                    v = cid[jc, ic]
                    if v < 0 or v == u or stamp[v] == sv:
                        continue
                    stamp[v] = sv
                    th = _angle(xs[ic] - ux, ys[jc] - uy)
                    if _in_intervals(th, ilo, ihi, nint) or (th == 0.0 and _in_intervals(FULL, ilo, ihi, nint)):
                        cand[ncand] = v
                        ncand += 1
                # Covered and thick enough: part of a run that closes directions.
                if _is_covered(j, i, cov) and x1 - x0 >= thick and y1 - y0 >= thick:
                    if run_open and run_last == pos - 1:
                        run_last = pos
                        jl = j
                        il = i
                    else:
                        if run_open:
                            rlo, rhi, rfirst, rlast, nruns = _close_run(j0, i0, jl, il, run_first, run_last, iu, ju, ux, uy, xs, ys, erode, rlo, rhi, rfirst, rlast, nruns)
                        run_open = True
                        run_first = pos
                        run_last = pos
                        j0 = j
                        i0 = i
                        jl = j
                        il = i
                elif run_open:
                    rlo, rhi, rfirst, rlast, nruns = _close_run(j0, i0, jl, il, run_first, run_last, iu, ju, ux, uy, xs, ys, erode, rlo, rhi, rfirst, rlast, nruns)
                    run_open = False
            nextpos = max(nextpos, phi[r] + 1)
        if run_open:
            rlo, rhi, rfirst, rlast, nruns = _close_run(j0, i0, jl, il, run_first, run_last, iu, ju, ux, uy, xs, ys, erode, rlo, rhi, rfirst, rlast, nruns)
        # An axis ray through u runs along grid lines, so no rectangle straddles it;
        # a pinch point on it blocks it (runs on both sides are merged elsewhere).
        if k >= 2:
            for ax in range(4):
                if ax == 0:
                    jc, ic, th, rin = ju, iu + k, 0.0, _line(iu + k - 1, xs) - ux
                elif ax == 1:
                    jc, ic, th, rin = ju + k, iu, 1.0, _line(ju + k - 1, ys) - uy
                elif ax == 2:
                    jc, ic, th, rin = ju, iu - k, 2.0, ux - _line(iu - k + 1, xs)
                else:
                    jc, ic, th, rin = ju - k, iu, 3.0, uy - _line(ju - k + 1, ys)
                if _axis_pinch(jc, ic, cov):
                    w = 2.0 * erode / rin
                    rlo = _grow(rlo, nruns + 2)
                    rhi = _grow(rhi, nruns + 2)
                    rfirst = _grow(rfirst, nruns + 2)
                    rlast = _grow(rlast, nruns + 2)
                    if ax == 0:
                        rlo[nruns] = -1.0
                        rhi[nruns] = w
                        rlo[nruns + 1] = FULL - w
                        rhi[nruns + 1] = FULL + 1.0
                        rfirst[nruns] = -1
                        rlast[nruns] = -1
                        rfirst[nruns + 1] = -1
                        rlast[nruns + 1] = -1
                        nruns += 2
                    else:
                        rlo[nruns] = th - w
                        rhi[nruns] = th + w
                        rfirst[nruns] = -1
                        rlast[nruns] = -1
                        nruns += 1
        # Close the directions this ring blocks.
        if nruns >= 1 and rfirst[0] == 0 and rlast[0] == npos - 1:
            nint = 0  # the whole ring is one covered band
        else:
            # Runs at the two ends of the ring meet across the +x axis.
            r_end = -1
            for r in range(nruns):
                if rlast[r] == npos - 1:
                    r_end = r
            wrap = r_end >= 0 and nruns >= 2 and rfirst[0] == 0 and r_end != 0
            for r in range(nruns):
                a = rlo[r]
                b = rhi[r]
                if wrap and r == 0:
                    a = -1.0  # the run continues below the +x axis
                elif wrap and r == r_end:
                    b = FULL + 1.0
                tlo = _grow(tlo, nint + 1)
                thi = _grow(thi, nint + 1)
                nint = _remove(ilo, ihi, nint, a, b, tlo, thi)
                ilo, tlo = tlo, ilo
                ihi, thi = thi, ihi
        k += 1
    return ncand


CONTINUE, FOUND, EXHAUSTED, UB_OPTIMAL = 0, 1, 2, 3
"""Return codes of :func:`search`."""


# ------------------------------------------------------------------- A* over corners

@njit(cache=True)
def _before(a, b, fk, g):
    """Heap order: smaller f first, then larger g (deeper first), then smaller id."""
    if fk[a] != fk[b]:
        return fk[a] < fk[b]
    if g[a] != g[b]:
        return g[a] > g[b]
    return a < b


@njit(cache=True)
def _sift_up(heap, hpos, i, fk, g):
    v = heap[i]
    while i > 0:
        p = (i - 1) >> 1
        w = heap[p]
        if not _before(v, w, fk, g):
            break
        heap[i] = w
        hpos[w] = i
        i = p
    heap[i] = v
    hpos[v] = i


@njit(cache=True)
def _sift_down(heap, hpos, i, size, fk, g):
    v = heap[i]
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _before(heap[c + 1], heap[c], fk, g):
            c += 1
        w = heap[c]
        if not _before(w, v, fk, g):
            break
        heap[i] = w
        hpos[w] = i
        i = c
    heap[i] = v
    hpos[v] = i


@njit(cache=True)
def heap_push(v, heap, hpos, state, fk, g):
    """Insert v, or restore order after its key decreased."""
    if hpos[v] < 0:
        size = state[0]
        heap[size] = v
        hpos[v] = size
        state[0] = size + 1
        _sift_up(heap, hpos, size, fk, g)
    else:
        _sift_up(heap, hpos, hpos[v], fk, g)


@njit(cache=True)
def _pop(heap, hpos, state, fk, g):
    v = heap[0]
    hpos[v] = -1
    size = state[0] - 1
    state[0] = size
    if size > 0:
        w = heap[size]
        heap[0] = w
        hpos[w] = 0
        _sift_down(heap, hpos, 0, size, fk, g)
    return v


# ------------------------------------------------------------------------- search

@njit(cache=True)
def _relax(u, v, vx, vy, q0, xs, ys, bx, by, cov, tol, g, parent, closed, fk, heap, hpos, state, ubs):
    """Offer corner v as a successor of u (taut test, UB ellipse, then line of sight)."""
    if closed[v]:
        return
    ux = vx[u]
    uy = vy[u]
    d = math.hypot(vx[v] - ux, vy[v] - uy)
    if d <= 1e-12:
        return  # a duplicate of u's position is never a useful bend
    gn = g[u] + d
    if gn >= g[v]:
        return
    t = vx.shape[0] - 1
    f = gn + math.hypot(vx[t] - vx[v], vy[t] - vy[v])
    if f > ubs:
        return
    if not corner_tangent(vx[v], vy[v], q0[v], ux, uy):
        return
    state[2] += 1
    if not segment_free(ux, uy, vx[v], vy[v], xs, ys, bx, by, cov, tol):
        return
    g[v] = gn
    parent[v] = u
    fk[v] = f
    heap_push(v, heap, hpos, state, fk, g)


@njit(cache=True)
def search(max_exp, vx, vy, q0, ci, cj, xs, ys, bx, by, cov, cid, tol, g, parent, closed, fk, heap, hpos, stamp, cand, state, stats, ubs):
    """Run up to ``max_exp`` A* expansions; state = [heap size, expansions, LOS tests, stamp]."""
    n = vx.shape[0] - 2
    s = n
    t = n + 1
    fwork = np.empty((6, 256))
    iwork = np.empty((4, 256), dtype=np.int64)
    gx = vx[t]
    gy = vy[t]
    for _ in range(max_exp):
        if state[0] == 0:
            return EXHAUSTED
        u = _pop(heap, hpos, state, fk, g)
        if u == t:
            return FOUND
        if fk[u] > ubs:
            return UB_OPTIMAL
        closed[u] = 1
        state[1] += 1
        ux = vx[u]
        uy = vy[u]
        gu = g[u]
        hu = math.hypot(gx - ux, gy - uy)
        if gu + hu < g[t]:
            state[2] += 1
            if segment_free(ux, uy, gx, gy, xs, ys, bx, by, cov, tol):
                g[t] = gu + hu
                parent[t] = u
                fk[t] = g[t]
                heap_push(t, heap, hpos, state, fk, g)
        if u == s:
            for v in range(n):
                _relax(u, v, vx, vy, q0, xs, ys, bx, by, cov, tol, g, parent, closed, fk, heap, hpos, state, ubs)
            continue
        p = parent[u]
        ok, lo, hi = corner_allowed_arc(ux, uy, q0[u], vx[p], vy[p])
        if not ok:
            continue
        if lo >= FULL:
            lo -= FULL
            hi -= FULL
        rmax = (ubs - gu + hu) / 2.0 if math.isfinite(ubs) else math.inf
        state[3] += 1
        nc = sweep(u, ci[u], cj[u], ux, uy, lo, hi, rmax, xs, ys, cov, cid, tol, stamp, state[3], cand, stats, fwork, iwork)
        for c in range(nc):
            _relax(u, cand[c], vx, vy, q0, xs, ys, bx, by, cov, tol, g, parent, closed, fk, heap, hpos, state, ubs)
    return CONTINUE


# ------------------------------------------------------------ upper bound: a grid path

@njit(cache=True)
def _endpoint_rect(px, py, xs, ys, cov, bx, by, tol):
    """A free rectangle touching point p whose centre p sees, as j * (nx + 1) + i, or -1."""
    xl, xh, _ = locate(px, xs, tol)
    yl, yh, _ = locate(py, ys, tol)
    w = cov.shape[1]
    for j in (yl, yh):
        for i in (xl, xh):
            if _is_covered(j, i, cov):
                continue
            cx = 0.5 * (xs[i - 1] + xs[i])
            cy = 0.5 * (ys[j - 1] + ys[j])
            if segment_free(px, py, cx, cy, xs, ys, bx, by, cov, tol):
                return j * w + i
    return -1


@njit(cache=True)
def rect_path(start_rect, goal_rect, xs, ys, cov):
    """A* over free elementary rectangles between their centres, 8-connected.

    A diagonal step needs all four rectangles around the shared crossing free, so every
    step's segment lies in free rectangles, away from their outer edges: the polyline of
    centres is feasible by construction. Returns the rectangle ids, start first (empty
    if the goal rectangle is unreachable).
    """
    h, w = cov.shape
    m = h * w
    g = np.full(m, np.inf)
    fk = np.full(m, np.inf)
    parent = np.full(m, -1, dtype=np.int64)
    closed = np.zeros(m, dtype=np.uint8)
    heap = np.empty(m, dtype=np.int64)
    hpos = np.full(m, -1, dtype=np.int64)
    state = np.zeros(1, dtype=np.int64)
    cxs = np.empty(w)
    cys = np.empty(h)
    for i in range(1, w - 1):
        cxs[i] = 0.5 * (xs[i - 1] + xs[i])
    for j in range(1, h - 1):
        cys[j] = 0.5 * (ys[j - 1] + ys[j])
    tj = goal_rect // w
    ti = goal_rect % w
    g[start_rect] = 0.0
    fk[start_rect] = math.hypot(cxs[start_rect % w] - cxs[ti], cys[start_rect // w] - cys[tj])
    heap_push(start_rect, heap, hpos, state, fk, g)
    found = False
    while state[0] > 0:
        r = _pop(heap, hpos, state, fk, g)
        if r == goal_rect:
            found = True
            break
        closed[r] = 1
        j = r // w
        i = r % w
        for dj in range(-1, 2):
            for di in range(-1, 2):
                if dj == 0 and di == 0:
                    continue
                jj = j + dj
                ii = i + di
                if _is_covered(jj, ii, cov):
                    continue
                if dj != 0 and di != 0 and (_is_covered(j, ii, cov) or _is_covered(jj, i, cov)):
                    continue
                q = jj * w + ii
                if closed[q]:
                    continue
                gn = g[r] + math.hypot(cxs[ii] - cxs[i], cys[jj] - cys[j])
                if gn < g[q]:
                    g[q] = gn
                    parent[q] = r
                    fk[q] = gn + math.hypot(cxs[ii] - cxs[ti], cys[jj] - cys[tj])
                    heap_push(q, heap, hpos, state, fk, g)
    if not found:
        return np.empty(0, dtype=np.int64)
    n = 1
    r = goal_rect
    while r != start_rect:
        r = parent[r]
        n += 1
    out = np.empty(n, dtype=np.int64)
    r = goal_rect
    for k in range(n - 1, -1, -1):
        out[k] = r
        r = parent[r]
    return out


@njit(cache=True)
def pull_string(pts, xs, ys, bx, by, cov, tol):
    """Greedy shortcut of a feasible polyline: keep a vertex only where sight breaks."""
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    a = 0
    for k in range(2, n):
        if not segment_free(pts[a, 0], pts[a, 1], pts[k, 0], pts[k, 1], xs, ys, bx, by, cov, tol):
            a = k - 1
            keep[a] = True
    return pts[keep]


UB_MAX_RECTS = 4_200_000
"""Above this many elementary rectangles (a 2048 x 2048 grid) the bound is skipped (memory)."""


def upper_bound_path(arrays: GridArrays, start: NDArray[np.float64], goal: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """A feasible start-goal polyline (grid path over free rectangles, string-pulled), or None.

    Its length bounds the optimum from above; it is checked with :func:`segment_free`
    before it is returned, so a None means only "no bound", never a wrong one.
    """
    a = arrays
    if a.cov.size > UB_MAX_RECTS:
        return None
    sr = _endpoint_rect(start[0], start[1], a.xs, a.ys, a.cov, a.bx, a.by, a.tol)
    gr = _endpoint_rect(goal[0], goal[1], a.xs, a.ys, a.cov, a.bx, a.by, a.tol)
    if sr < 0 or gr < 0:
        return None
    rects = rect_path(sr, gr, a.xs, a.ys, a.cov)
    if len(rects) == 0:
        return None
    w = a.cov.shape[1]
    jj, ii = rects // w, rects % w
    centres = np.column_stack([(a.xs[ii - 1] + a.xs[ii]) / 2, (a.ys[jj - 1] + a.ys[jj]) / 2])
    pts = np.vstack([start[None, :], centres, goal[None, :]])
    path = pull_string(np.ascontiguousarray(pts), a.xs, a.ys, a.bx, a.by, a.cov, a.tol)
    ok = segments_free_many(np.ascontiguousarray(path[:-1]), np.ascontiguousarray(path[1:]), a.xs, a.ys, a.bx, a.by, a.cov, a.tol)
    return path if bool(ok.all()) else None
