"""The exact segment walk (``planners.geometry.kernels``) against a frozen copy of its first version.

``kernels._walk`` and the kernels built on it step their searches from hints, compute an
axis's parameter only when it advances and skip re-reading the rectangles of a check
point classified like the last free one. None of that may change an answer: below is
the walk as it was before (``ref_*``, copied verbatim from ``planners/geometry/kernels.py`` at
aecb290, only renamed), and the kernels must return the same booleans and the very same
floats (``a``, ``b`` of the walk, the relocated points) on random segments made to hit
the degenerate cases: ends on lines, at ``line ± tol`` and one ulp either side of it,
axis-parallel runs along lines, segments through line crossings, zero length, NaN and
inf ends, ends outside the map; on grids at clearances that give non-uniform lines.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numpy.typing import NDArray

from planners.geometry import TOL, Geometry, kernels

BACKOFF = 0.9  # kernels.BACKOFF when the copy was taken
assert kernels.BACKOFF == BACKOFF

# --------------------------------------------------------- the frozen reference (aecb290)


@njit(cache=True, nogil=True)
def ref_bisect_left(a: NDArray[np.float64], v: float) -> int:
    """``np.searchsorted(a, v, side="left")`` for one value."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < v:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def ref_bisect_right(a: NDArray[np.float64], v: float) -> int:
    """``np.searchsorted(a, v, side="right")`` for one value (NaN goes last, as in numpy)."""
    lo = 0
    hi = a.shape[0]
    while lo < hi:
        mid = (lo + hi) >> 1
        if v < a[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(cache=True, nogil=True)
def ref_locate(c: float, lines: NDArray[np.float64], tol: float) -> tuple[int, int, bool]:
    """Elementary interval(s) holding coordinate ``c``: ``(low, high, on a line)``.

    Interval ``k`` lies between ``lines[k-1]`` and ``lines[k]``; a coordinate within
    ``tol`` of line ``k`` touches intervals ``k`` and ``k + 1``.
    """
    n = lines.shape[0]
    k = ref_bisect_left(lines, c)
    kl = min(max(k - 1, 0), n - 1)
    kr = min(max(k, 0), n - 1)
    dl = abs(c - lines[kl])
    dr = abs(c - lines[kr])
    near = kl if dl <= dr else kr
    if min(dl, dr) <= tol:
        return near, near + 1, True
    return k, k, False


@njit(cache=True, nogil=True)
def ref_snap(c: float, lines: NDArray[np.float64], tol: float) -> float:
    """``c`` moved onto the nearest line if it lies within ``tol`` of it."""
    k = ref_bisect_left(lines, c)
    for i in (k - 1, k):
        if 0 <= i < lines.shape[0] and abs(c - lines[i]) <= tol:
            return lines[i]
    return c


# ------------------------------------------------------------------------ points


@njit(cache=True, nogil=True)
def ref_point_free(x: float, y: float, xs, ys, cov, tol: float) -> bool:  # type: ignore[no-untyped-def]
    """The point rule of the geometry module docstring (NaN and inf are never free)."""
    if not (np.isfinite(x) and np.isfinite(y)):
        return False
    xl, xh, on_x = ref_locate(x, xs, tol)
    yl, yh, on_y = ref_locate(y, ys, tol)
    a = cov[yl, xl] != 0
    b = cov[yl, xh] != 0
    c = cov[yh, xl] != 0
    e = cov[yh, xh] != 0
    if a and b and c and e:
        return False
    # a pinch point: only two diagonally opposite rectangles covered
    return not (on_x and on_y and ((a and e and not b and not c) or (b and c and not a and not e)))


@njit(cache=True, nogil=True)
def ref_points_free_many(pts, xs, ys, cov, tol):  # type: ignore[no-untyped-def]
    """:func:`ref_point_free` for each row of ``pts`` ``(N, 2)``."""
    out = np.empty(pts.shape[0], dtype=np.bool_)
    for i in range(pts.shape[0]):
        out[i] = ref_point_free(pts[i, 0], pts[i, 1], xs, ys, cov, tol)
    return out


# ---------------------------------------------------------------------- segments


@njit(cache=True, nogil=True)
def ref_band_run(a: float, b: float, edges) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """First index and number of the band edges strictly between ``a`` and ``b`` (none if equal)."""
    if a == b:
        return 0, 0
    i0 = ref_bisect_right(edges, min(a, b))
    return i0, max(ref_bisect_left(edges, max(a, b)) - i0, 0)


@njit(nogil=True, inline="always")  # inlined: as a call it costs ~5 % on short segments
def ref_walk(px, py, qx, qy, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
    """Visit the check points of ``p -> q`` after ``t = 0`` in order, up to the first blocked one.

    ``p`` must be free (so ``t = 0``, the same point, is). Returns ``(clear, a, b)``:
    ``clear`` when every check point through ``t = 1`` is free; ``a < b`` the last two
    distinct parameters reached, so the open stretch between them is free (classification
    is constant there); ``a = -1`` when no parameter above 0 was reached.
    """
    dx = qx - px
    dy = qy - py
    ix0, nx = ref_band_run(px, qx, bx)
    iy0, ny = ref_band_run(py, qy, by)
    i = 0
    j = 0
    a = -1.0
    b = 0.0
    tx = 0.0
    ty = 0.0
    while True:
        if i < nx:
            tx = ((bx[ix0 + i] if dx > 0 else bx[ix0 + nx - 1 - i]) - px) / dx
        if j < ny:
            ty = ((by[iy0 + j] if dy > 0 else by[iy0 + ny - 1 - j]) - py) / dy
        last = i >= nx and j >= ny
        if last:
            t = 1.0
        elif j >= ny or (i < nx and tx <= ty):
            t = tx
            i += 1
        else:
            t = ty
            j += 1
        tm = (b + t) / 2
        if not ref_point_free(px + tm * dx, py + tm * dy, xs, ys, cov, tol):
            return False, a, b
        if t > b:
            a = b
            b = t
        if not ref_point_free(px + t * dx, py + t * dy, xs, ys, cov, tol):
            return False, a, b
        if last:
            return True, a, b


@njit(cache=True, nogil=True)
def ref_segment_free(px, py, qx, qy, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
    """True iff the segment ``p -> q`` is feasible as a whole (see the module docstring)."""
    if not (ref_point_free(px, py, xs, ys, cov, tol) and ref_point_free(qx, qy, xs, ys, cov, tol)):
        return False
    return ref_walk(px, py, qx, qy, xs, ys, bx, by, cov, tol)[0]


@njit(cache=True, nogil=True)
def ref_segments_free_many(p, q, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
    """:func:`ref_segment_free` for each pair of rows of ``p``, ``q`` ``(N, 2)``."""
    out = np.empty(p.shape[0], dtype=np.bool_)
    for k in range(p.shape[0]):
        out[k] = ref_segment_free(p[k, 0], p[k, 1], q[k, 0], q[k, 1], xs, ys, bx, by, cov, tol)
    return out


# ------------------------------------------------------------ feasible prefixes


@njit(cache=True, nogil=True)
def ref_feasible_prefix(px, py, qx, qy, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
    """Where the move ``p -> q`` from a free ``p`` must stop to stay feasible: ``(x, y, cut)``.

    ``q`` itself (``cut`` False) when the move is feasible. Otherwise a point inside the
    last free stretch of check parameters before the first blocked check point, at
    :data:`BACKOFF` of it (or its middle), so ``p -> result`` is feasible; a stop within
    ``tol`` of a grid line is put exactly on it when that stays feasible, so "touching"
    holds for any tolerance. ``p`` itself if no stretch qualifies.
    """
    clear, a, b = ref_walk(px, py, qx, qy, xs, ys, bx, by, cov, tol)
    if clear and ref_point_free(qx, qy, xs, ys, cov, tol):
        return qx, qy, False
    if a >= 0.0:
        for frac in (BACKOFF, 0.5):
            t = a + frac * (b - a)
            rx = px + t * (qx - px)
            ry = py + t * (qy - py)
            if ref_point_free(rx, ry, xs, ys, cov, tol):
                sx = ref_snap(rx, xs, tol)
                sy = ref_snap(ry, ys, tol)
                if (sx != rx or sy != ry) and ref_segment_free(px, py, sx, sy, xs, ys, bx, by, cov, tol):
                    return sx, sy, True
                return rx, ry, True
    return px, py, True


@njit(cache=True, nogil=True)
def ref_relocate(px, py, qx, qy, slide, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
    """MPSO*'s move ``p -> q`` relocated outside the obstacle (paper section 4.5).

    A blocked ``p`` stays where it is. A cut move stops at :func:`ref_feasible_prefix`; with
    ``slide`` it then goes on by the rest of the move along x only or along y only
    (whichever goes farther), itself cut at the next contact: it slides along the face it
    met, so the result is reachable by two feasible segments.
    """
    if not ref_point_free(px, py, xs, ys, cov, tol):
        return px, py
    rx, ry, cut = ref_feasible_prefix(px, py, qx, qy, xs, ys, bx, by, cov, tol)
    if cut and slide:
        ax, ay, _ = ref_feasible_prefix(rx, ry, qx, ry, xs, ys, bx, by, cov, tol)
        cx, cy, _ = ref_feasible_prefix(rx, ry, rx, qy, xs, ys, bx, by, cov, tol)
        if abs(ax - rx) >= abs(cy - ry):
            return ax, ay
        return cx, cy
    return rx, ry


@njit(cache=True, nogil=True)
def ref_relocate_many(p, q, slide, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
    """:func:`ref_relocate` for each pair of rows of ``p``, ``q`` ``(N, 2)``."""
    out = np.empty_like(p)
    for k in range(p.shape[0]):
        out[k, 0], out[k, 1] = ref_relocate(p[k, 0], p[k, 1], q[k, 0], q[k, 1], slide, xs, ys, bx, by, cov, tol)
    return out


def _per_segment(scalar):  # type: ignore[no-untyped-def]
    """An njit loop calling ``scalar(px, py, qx, qy, xs, ys, bx, by, cov, tol)`` (three
    results) for each pair of rows of ``p``, ``q`` ``(N, 2)``: ``(N, 3)`` floats."""

    @njit(nogil=True)  # not cached: one closure per scalar, compiled on first use
    def many(p, q, xs, ys, bx, by, cov, tol):  # type: ignore[no-untyped-def]
        out = np.empty((p.shape[0], 3))
        for k in range(p.shape[0]):
            out[k, 0], out[k, 1], out[k, 2] = scalar(p[k, 0], p[k, 1], q[k, 0], q[k, 1], xs, ys, bx, by, cov, tol)
        return out

    return many


def _per_coordinate(scalar):  # type: ignore[no-untyped-def]
    """An njit loop calling ``scalar(c, lines, tol)`` (low, high, on a line) for each of ``c``."""

    @njit(nogil=True)  # not cached: one closure per scalar, compiled on first use
    def many(c, lines, tol):  # type: ignore[no-untyped-def]
        out = np.empty((c.shape[0], 3), dtype=np.int64)
        for k in range(c.shape[0]):
            out[k, 0], out[k, 1], out[k, 2] = scalar(c[k], lines, tol)
        return out

    return many


ref_walk_many = _per_segment(ref_walk)
ref_prefix_many = _per_segment(ref_feasible_prefix)
ref_locate_many = _per_coordinate(ref_locate)

# ------------------------------------------------------------- the kernels under test

new_walk_many = _per_segment(kernels._walk)
new_prefix_many = _per_segment(kernels.feasible_prefix)
new_locate_many = _per_coordinate(kernels.locate)


# -------------------------------------------------------------------------- inputs


def _grid(kind: str, clearance: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    if kind == "random":
        return rng.random((23, 29)) < (0.3 if clearance < 1 else 0.03)
    if kind == "sparse":
        return rng.random((31, 26)) < (0.08 if clearance < 1 else 0.01)
    if kind == "checker":  # pinch points everywhere
        yy, xx = np.mgrid[0:20, 0:22]
        return ((yy + xx) % 2 == 0) & (rng.random((20, 22)) < (0.7 if clearance < 0.5 else 0.02))
    return np.zeros((12, 17), dtype=bool)  # "empty": the bounds only


def _coords(lines: NDArray[np.float64], n: int, lo: float, hi: float, rng: np.random.Generator) -> NDArray[np.float64]:
    """Coordinates on one axis: uniform, cell centres, on lines, at line +- tol and one ulp beside it."""
    k = rng.integers(len(lines), size=n)
    line = lines[k]
    edge = np.where(rng.random(n) < 0.5, line - TOL, line + TOL)  # as Geometry.bands computes them
    ulp = np.nextafter(edge, np.where(rng.random(n) < 0.5, -np.inf, np.inf))
    near = line + rng.choice([-1.5, -0.5, 0.5, 1.5, -0.999, 0.999], size=n) * TOL
    choices = [
        rng.uniform(lo, hi, n),
        np.round(rng.uniform(lo, hi, n)),
        line,
        edge,
        ulp,
        near,
        np.nextafter(line, np.where(rng.random(n) < 0.5, -np.inf, np.inf)),
    ]
    pick = rng.integers(len(choices), size=n)
    return np.choose(pick, choices)


def _segments(geo: Geometry, n: int, rng: np.random.Generator) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    h, w = geo.grid.shape
    xs, ys = geo.xs, geo.ys
    p = np.column_stack([_coords(xs, n, -2.0, w + 1.0, rng), _coords(ys, n, -2.0, h + 1.0, rng)])
    q = np.column_stack([_coords(xs, n, -2.0, w + 1.0, rng), _coords(ys, n, -2.0, h + 1.0, rng)])
    kind = rng.integers(8, size=n)
    # short moves (the common case in the planners), some of them exact dyadic steps
    short = kind == 1
    q[short] = p[short] + rng.normal(0.0, 1.5, (short.sum(), 2))
    dyadic = kind == 2
    q[dyadic] = p[dyadic] + rng.integers(-8, 9, (dyadic.sum(), 2)) / 4.0
    # axis-parallel, often exactly along a line
    for axis in (0, 1):
        par = kind == 3 + axis
        q[par, axis] = p[par, axis]
    # through a line crossing: p = c - v, q = c + v with an exact midpoint at c
    thr = kind == 5
    m = int(thr.sum())
    c = np.column_stack([xs[rng.integers(len(xs), size=m)], ys[rng.integers(len(ys), size=m)]])
    v = rng.integers(-6, 7, (m, 2)) / rng.choice([1.0, 2.0, 4.0], (m, 1))
    p[thr], q[thr] = c - v, c + v
    # zero length
    zero = kind == 6
    q[zero] = p[zero]
    # a few non-finite and far-out ends
    bad = rng.random(n) < 0.01
    q[bad, rng.integers(2, size=int(bad.sum()))] = rng.choice([np.nan, np.inf, -np.inf, 1e300, -1e9], int(bad.sum()))
    bad = rng.random(n) < 0.005
    p[bad, rng.integers(2, size=int(bad.sum()))] = rng.choice([np.nan, np.inf, -np.inf, 1e300], int(bad.sum()))
    return np.ascontiguousarray(p), np.ascontiguousarray(q)


def _same_floats(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    """Bit for bit (so -0.0 differs from 0.0), NaN equal to NaN."""
    both_nan = np.isnan(a) & np.isnan(b)
    return bool(np.array_equal(np.where(both_nan, 0.0, a).view(np.int64), np.where(both_nan, 0.0, b).view(np.int64)))


# --------------------------------------------------------------------------- tests

CASES = [(kind, d) for kind in ("random", "sparse", "checker", "empty") for d in (0.0, 0.3, 2.5, 0.5, 0.25, 6e-8)]


@pytest.mark.parametrize(("kind", "clearance"), CASES)
def test_walk_matches_frozen_reference(kind: str, clearance: float) -> None:
    rng = np.random.default_rng([sum(map(ord, kind)), int(clearance * 1e8)])
    geo = Geometry(_grid(kind, clearance, rng), clearance)
    bx, by = geo.bands
    args = (geo.xs, geo.ys, bx, by, geo.covered, TOL)
    p, q = _segments(geo, 6000, rng)
    free = kernels.segments_free_many(p, q, *args)
    assert np.array_equal(free, ref_segments_free_many(p, q, *args))
    assert np.array_equal(kernels.segments_free_many(q, p, *args), ref_segments_free_many(q, p, *args))
    assert _same_floats(new_walk_many(p, q, *args), ref_walk_many(p, q, *args))  # p free or not
    assert _same_floats(new_prefix_many(p, q, *args), ref_prefix_many(p, q, *args))
    for slide in (False, True):
        assert _same_floats(kernels.relocate_many(p, q, slide, *args), ref_relocate_many(p, q, slide, *args))
    pts = np.concatenate([p, q])
    assert np.array_equal(
        kernels.points_free_many(pts, geo.xs, geo.ys, geo.covered, TOL),
        ref_points_free_many(pts, geo.xs, geo.ys, geo.covered, TOL),
    )
    for axis, lines in ((0, geo.xs), (1, geo.ys)):
        c = np.ascontiguousarray(pts[:, axis])
        c = c[np.isfinite(c)]
        assert np.array_equal(new_locate_many(c, lines, TOL), ref_locate_many(c, lines, TOL))
    # the cases were reached: free and blocked segments
    assert free.mean() > 0.02
    assert free.mean() < 0.9 or kind == "empty"


def test_free_long_segments_match() -> None:
    """Long free segments, where the hints and the skipped reads matter most."""
    rng = np.random.default_rng(7)
    grid = rng.random((64, 64)) < 0.04
    for clearance in (0.0, 0.3):
        geo = Geometry(grid, clearance)
        bx, by = geo.bands
        args = (geo.xs, geo.ys, bx, by, geo.covered, TOL)
        p = rng.uniform(-1, 64, (20000, 2))
        q = rng.uniform(-1, 64, (20000, 2))
        free = ref_segments_free_many(p, q, *args)
        assert free.sum() > 500
        assert np.array_equal(kernels.segments_free_many(p, q, *args), free)
        assert _same_floats(new_walk_many(p, q, *args), ref_walk_many(p, q, *args))
        assert _same_floats(kernels.relocate_many(p, q, True, *args), ref_relocate_many(p, q, True, *args))


@pytest.mark.parametrize("clearance", [0.0, 0.3])
def test_step_left_is_bisect_left(clearance: float) -> None:
    """The hinted search gives bisect_left's index from any hint."""
    rng = np.random.default_rng(3)
    lines = Geometry(rng.random((9, 9)) < 0.3, clearance).xs
    step = njit(lambda a, v, k: kernels._step_left(a, v, k))
    for v in np.concatenate([rng.uniform(-2, 10, 200), lines, lines - TOL, np.nextafter(lines, np.inf)]):
        want = kernels.bisect_left(lines, v)
        for k in range(len(lines) + 1):
            assert step(lines, v, k) == want
