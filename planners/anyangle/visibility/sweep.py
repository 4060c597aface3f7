"""The visibility sweep: the convex corners that may be visible from a corner in an arc.

:func:`sweep` lists the convex corners that *may* be visible from a convex corner ``u``
inside an arc of directions. It visits the rectangles in rings of growing index
distance around ``u`` (along any ray from ``u`` the ring index never decreases) and
keeps the still-open directions as sorted closed intervals of pseudo-angles
(:func:`planners.anyangle.visibility.angles.pseudo_angle`). A ring's corners are tested against
the directions left open by the rings inside it; then the ring's covered rectangles
close the directions they block. A run of covered rectangles consecutive in the ring
blocks the open angular span of its union (their shared edges are inside the union),
each rectangle first shrunk by ``ERODE = 2 TOL``: a ray through the shrunk part meets a
point that ``segments_free`` classifies as blocked, so nothing truly visible is
dropped. The rays along the two grid lines through ``u`` touch no rectangle's
interior; they are closed where a pinch point lies on them. The list is a superset of
the visible corners; each candidate is confirmed with
:func:`planners.geometry.kernels.segment_free`. Cost grows with the visible area, not with the map.
"""

from __future__ import annotations

import math

from numba import njit

from ...geometry import TOL
from ...geometry.kernels import bisect_left
from ...support.arrays import grow
from .angles import FULL, direction, pseudo_angle
from .arrays import is_covered

__all__ = ["ERODE", "THICK", "sweep"]

ERODE = 2.0 * TOL
"""Each covered rectangle is shrunk by this much before it may block directions."""
THICK = 8.0 * TOL
"""Thinner rectangles never block directions (conservative: fewer blocked rays)."""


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
    return pseudo_angle(dx, dy)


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
    a = is_covered(jc, ic, cov)
    b = is_covered(jc, ic + 1, cov)
    c = is_covered(jc + 1, ic, cov)
    e = is_covered(jc + 1, ic + 1, cov)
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
def _close_run(j0, i0, j1, i1, first, last, iu, ju, ux, uy, xs, ys, erode, rlo, rhi, rfirst, rlast, nruns):
    """Record the directions blocked by the run of covered rectangles first..last."""
    lo0, hi0 = _rect_extent(_line(i0 - 1, xs) + erode, _line(i0, xs) - erode, _line(j0 - 1, ys) + erode, _line(j0, ys) - erode, ux, uy, j0 >= ju + 1)
    lo1, hi1 = _rect_extent(_line(i1 - 1, xs) + erode, _line(i1, xs) - erode, _line(j1 - 1, ys) + erode, _line(j1, ys) - erode, ux, uy, j1 >= ju + 1)
    rlo = grow(rlo, nruns + 1)
    rhi = grow(rhi, nruns + 1)
    rfirst = grow(rfirst, nruns + 1)
    rlast = grow(rlast, nruns + 1)
    rlo[nruns] = min(lo0, lo1)  # extents are monotone along the ring
    rhi[nruns] = max(hi0, hi1)
    rfirst[nruns] = first
    rlast[nruns] = last
    return rlo, rhi, rfirst, rlast, nruns + 1


@njit(cache=True)
def sweep(u, iu, ju, ux, uy, arc_lo, arc_hi, rmax, xs, ys, cov, cid, tol, stamp, sv, cand, stats, fwork, iwork):
    """Corners possibly visible from corner ``u`` in directions ``[arc_lo, arc_hi]``.

    Pseudo-angles (:func:`pseudo_angle`): ``arc_hi - arc_lo <= 4``, ``0 <= arc_lo < 4``.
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
        plo = grow(plo, nint + 2)
        phi = grow(phi, nint + 2)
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
                    ca, sa = direction(a)
                    first = min(_ray_pos(k, a, ca, sa, k - 1, iu, ju, ux, uy, xs, ys), _ray_pos(k, a, ca, sa, k, iu, ju, ux, uy, xs, ys)) - 1
                if b == FULL:
                    last = npos - 1
                else:
                    cb, sb = direction(b)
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
                    th = pseudo_angle(xs[ic] - ux, ys[jc] - uy)
                    if _in_intervals(th, ilo, ihi, nint) or (th == 0.0 and _in_intervals(FULL, ilo, ihi, nint)):
                        cand[ncand] = v
                        ncand += 1
                # Covered and thick enough: part of a run that closes directions.
                if is_covered(j, i, cov) and x1 - x0 >= thick and y1 - y0 >= thick:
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
                    rlo = grow(rlo, nruns + 2)
                    rhi = grow(rhi, nruns + 2)
                    rfirst = grow(rfirst, nruns + 2)
                    rlast = grow(rlast, nruns + 2)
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
                tlo = grow(tlo, nint + 1)
                thi = grow(thi, nint + 1)
                nint = _remove(ilo, ihi, nint, a, b, tlo, thi)
                ilo, tlo = tlo, ilo
                ihi, thi = thi, ihi
        k += 1
    return ncand
