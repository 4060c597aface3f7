"""Shortest Dubins and Reeds–Shepp curves between two poses, and their sampling into poses.

A curve is up to five *segments*, each a type (:data:`LEFT`, :data:`STRAIGHT`,
:data:`RIGHT`) and a signed length in units of the turning radius ``R`` (negative:
driven in reverse). Turning left increases the yaw (``yaw = atan2(dy, dx)`` in grid
axes), so a left arc of angle ``a`` from heading ``h`` moves the robot by
``R (sin(h + a) - sin h, cos h - cos(h + a))``.

* **Dubins** (L. E. Dubins 1957; the closed forms of Shkel & Lumelsky 2001): forward
  only, the shortest of the six words LSL, RSR, LSR, RSL, RLR, LRL.
* **Reeds–Shepp** (J. A. Reeds, L. A. Shepp 1990): forward and reverse, the shortest of
  the families CSC, CCC, CCCC, CCSC and CCSCC, each under the paper's *timeflip*
  (reverse every segment) and *reflect* (swap left and right) symmetries and, for the
  asymmetric ones, read *backwards* (the same path run from the goal): 48 candidate
  words, the enumeration OMPL's ``ReedsSheppStateSpace`` also uses. Written here from
  the paper's formulas 8.1–8.11 (with the two corrected typos).

Everything is compiled (``@njit``) so that the Hybrid-A* kernel calls the curve lengths
(its obstacle-free heuristic) and the curves themselves (its analytic expansion); the
Python helpers :func:`dubins`, :func:`reeds_shepp` and :func:`sample` wrap them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = [
    "LEFT",
    "RIGHT",
    "STRAIGHT",
    "Curve",
    "curve",
    "dubins",
    "reeds_shepp",
    "safe_step",
    "sample",
]

LEFT = 0
STRAIGHT = 1
RIGHT = 2

DUBINS = 0
REEDS_SHEPP = 1

_PI = math.pi
_TWO_PI = 2.0 * math.pi
_HALF_PI = 0.5 * math.pi
_EPS = 1e-10
_INF = math.inf


@njit(cache=True, nogil=True)
def wrap(a):
    """``a`` wrapped into ``(-pi, pi]``."""
    v = a - _TWO_PI * math.floor((a + _PI) / _TWO_PI)
    if v <= -_PI:
        v += _TWO_PI
    elif v > _PI:
        v -= _TWO_PI
    return v


@njit(cache=True, nogil=True)
def _mod2pi(a):
    """``a`` wrapped into ``[0, 2 pi)`` (within 1e-10 of 2 pi counts as 0)."""
    v = a - _TWO_PI * math.floor(a / _TWO_PI)
    if v < 0.0:
        v += _TWO_PI
    if v >= _TWO_PI - 1e-10:  # a rounding error below 0 is no full turn
        v = 0.0
    return v


@njit(cache=True, nogil=True)
def _local(x0, y0, th0, x1, y1, th1, radius):
    """The goal in the start's frame, in units of the radius: ``(x, y, phi)``."""
    dx = x1 - x0
    dy = y1 - y0
    c = math.cos(th0)
    s = math.sin(th0)
    return (c * dx + s * dy) / radius, (-s * dx + c * dy) / radius, wrap(th1 - th0)


# ----------------------------------------------------------------------------- Dubins


@njit(cache=True, nogil=True)
def _dubins_word(k, d, a, b):
    """Word ``k`` (LSL, RSR, LSR, RSL, RLR, LRL) for normalised distance ``d`` and the
    start / goal headings ``a``, ``b`` relative to the line between them; returns
    ``(ok, t, p, q)`` (segment lengths in radii)."""
    sa = math.sin(a)
    sb = math.sin(b)
    ca = math.cos(a)
    cb = math.cos(b)
    cab = math.cos(a - b)
    if k == 0:  # LSL
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
        if p2 < -_EPS:
            return False, 0.0, 0.0, 0.0
        p = math.sqrt(max(p2, 0.0))
        if p < 1e-7:  # one circle: the straight's direction is undefined, the turn is b - a
            return True, 0.0, p, _mod2pi(b - a)
        th = math.atan2(cb - ca, d + sa - sb)
        return True, _mod2pi(th - a), p, _mod2pi(b - th)
    if k == 1:  # RSR
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
        if p2 < -_EPS:
            return False, 0.0, 0.0, 0.0
        p = math.sqrt(max(p2, 0.0))
        if p < 1e-7:
            return True, 0.0, p, _mod2pi(a - b)
        th = math.atan2(ca - cb, d - sa + sb)
        return True, _mod2pi(a - th), p, _mod2pi(th - b)
    if k == 2:  # LSR
        p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
        if p2 < -_EPS:
            return False, 0.0, 0.0, 0.0
        p = math.sqrt(max(p2, 0.0))
        th = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        return True, _mod2pi(th - a), p, _mod2pi(th - b)
    if k == 3:  # RSL
        p2 = -2.0 + d * d + 2.0 * cab - 2.0 * d * (sa + sb)
        if p2 < -_EPS:
            return False, 0.0, 0.0, 0.0
        p = math.sqrt(max(p2, 0.0))
        th = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        return True, _mod2pi(a - th), p, _mod2pi(b - th)
    if k == 4:  # RLR
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        if abs(c) > 1.0:
            return False, 0.0, 0.0, 0.0
        p = _mod2pi(_TWO_PI - math.acos(c))
        t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + 0.5 * p)
        return True, t, p, _mod2pi(a - b - t + p)
    # LRL
    c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sb - sa)) / 8.0
    if abs(c) > 1.0:
        return False, 0.0, 0.0, 0.0
    p = _mod2pi(_TWO_PI - math.acos(c))
    t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + 0.5 * p)
    return True, t, p, _mod2pi(b - a - t + p)


_DUBINS_TYPES = np.array(
    [[LEFT, STRAIGHT, LEFT], [RIGHT, STRAIGHT, RIGHT], [LEFT, STRAIGHT, RIGHT], [RIGHT, STRAIGHT, LEFT], [RIGHT, LEFT, RIGHT], [LEFT, RIGHT, LEFT]],
    dtype=np.int64,
)


@njit(cache=True, nogil=True)
def dubins_kernel(x0, y0, th0, x1, y1, th1, radius, types, lens):
    """Shortest Dubins curve; writes 3 segments into ``types``/``lens`` (radii); returns
    its length in cells (inf if none, which cannot happen for ``radius > 0``)."""
    dx = x1 - x0
    dy = y1 - y0
    d = math.sqrt(dx * dx + dy * dy) / radius
    phi = math.atan2(dy, dx) if d > 0.0 else 0.0
    a = _mod2pi(th0 - phi)
    b = _mod2pi(th1 - phi)
    best = _INF
    for k in range(6):
        ok, t, p, q = _dubins_word(k, d, a, b)
        if ok:
            total = t + p + q
            if total < best:
                best = total
                for i in range(3):
                    types[i] = _DUBINS_TYPES[k, i]
                lens[0] = t
                lens[1] = p
                lens[2] = q
    for i in range(3, lens.shape[0]):
        lens[i] = 0.0
        types[i] = STRAIGHT
    return best * radius


@njit(cache=True, nogil=True)
def dubins_length(x0, y0, th0, x1, y1, th1, radius):
    """Length of the shortest Dubins curve (cells)."""
    dx = x1 - x0
    dy = y1 - y0
    d = math.sqrt(dx * dx + dy * dy) / radius
    phi = math.atan2(dy, dx) if d > 0.0 else 0.0
    a = _mod2pi(th0 - phi)
    b = _mod2pi(th1 - phi)
    best = _INF
    for k in range(6):
        ok, t, p, q = _dubins_word(k, d, a, b)
        if ok and t + p + q < best:
            best = t + p + q
    return best * radius


# ----------------------------------------------------------------------- Reeds–Shepp
# Base families in the paper's notation (+ forward, - reverse, u a turn of pi/2 in CCSC);
# each returns (ok, t, u, v) for a goal (x, y, phi) in the start's frame, radius 1.


@njit(cache=True, nogil=True)
def _polar(x, y):
    return math.sqrt(x * x + y * y), math.atan2(y, x)


@njit(cache=True, nogil=True)
def _tau_omega(u, v, xi, eta, phi):
    delta = wrap(u - v)
    a = math.sin(u) - math.sin(delta)
    b = math.cos(u) - math.cos(delta) - 1.0
    t1 = math.atan2(eta * a - xi * b, xi * a + eta * b)
    t2 = 2.0 * (math.cos(delta) - math.cos(v) - math.cos(u)) + 3.0
    tau = wrap(t1 + _PI) if t2 < 0.0 else wrap(t1)
    return tau, wrap(tau - u + v - phi)


@njit(cache=True, nogil=True)
def _family(k, x, y, phi):
    """Base family ``k``: 0 L+S+L+, 1 L+S+R+, 2 L+R-L, 3 L+R+L-R-, 4 L+R-L-R+,
    5 L+R-S-L-, 6 L+R-S-R-, 7 L+R-S-L-R+ (8.1, 8.2, 8.3, 8.7, 8.8, 8.9, 8.10, 8.11)."""
    z = 1e-9
    sp = math.sin(phi)
    cp = math.cos(phi)
    if k == 0:
        u, t = _polar(x - sp, y - 1.0 + cp)
        if t >= -z:
            v = wrap(phi - t)
            if v >= -z:
                return True, t, u, v
        return False, 0.0, 0.0, 0.0
    if k == 1:
        u1, t1 = _polar(x + sp, y - 1.0 - cp)
        u1 = u1 * u1
        if u1 >= 4.0:
            u = math.sqrt(u1 - 4.0)
            t = wrap(t1 + math.atan2(2.0, u))
            v = wrap(t - phi)
            if t >= -z and v >= -z:
                return True, t, u, v
        return False, 0.0, 0.0, 0.0
    if k == 2:
        u1, th = _polar(x - sp, y - 1.0 + cp)
        if u1 <= 4.0:
            u = -2.0 * math.asin(0.25 * u1)
            t = wrap(th + 0.5 * u + _PI)
            v = wrap(phi - t + u)
            if t >= -z and u <= z:
                return True, t, u, v
        return False, 0.0, 0.0, 0.0
    if k == 3:
        xi = x + sp
        eta = y - 1.0 - cp
        rho = 0.25 * (2.0 + math.sqrt(xi * xi + eta * eta))
        if rho <= 1.0:
            u = math.acos(rho)
            t, v = _tau_omega(u, -u, xi, eta, phi)
            if t >= -z and v <= z:
                return True, t, u, v
        return False, 0.0, 0.0, 0.0
    if k == 4:
        xi = x + sp
        eta = y - 1.0 - cp
        rho = (20.0 - xi * xi - eta * eta) / 16.0
        if 0.0 <= rho <= 1.0:
            u = -math.acos(rho)
            if u >= -_HALF_PI:
                t, v = _tau_omega(u, u, xi, eta, phi)
                if t >= -z and v >= -z:
                    return True, t, u, v
        return False, 0.0, 0.0, 0.0
    if k == 5:
        rho, th = _polar(x - sp, y - 1.0 + cp)
        if rho >= 2.0:
            r = math.sqrt(rho * rho - 4.0)
            u = 2.0 - r
            t = wrap(th + math.atan2(r, -2.0))
            v = wrap(phi - _HALF_PI - t)
            if t >= -z and u <= z and v <= z:
                return True, t, u, v
        return False, 0.0, 0.0, 0.0
    if k == 6:
        rho, th = _polar(-(y - 1.0 - cp), x + sp)
        if rho >= 2.0:
            t = th
            u = 2.0 - rho
            v = wrap(t + _HALF_PI - phi)
            if t >= -z and u <= z and v <= z:
                return True, t, u, v
        return False, 0.0, 0.0, 0.0
    # k == 7
    xi = x + sp
    eta = y - 1.0 - cp
    rho, th = _polar(xi, eta)
    if rho >= 2.0:
        u = 4.0 - math.sqrt(rho * rho - 4.0)
        if u <= z:
            t = wrap(math.atan2((4.0 - u) * xi - 2.0 * eta, -2.0 * xi + (u - 4.0) * eta))
            v = wrap(t - phi)
            if t >= -z and v >= -z:
                return True, t, u, v
    return False, 0.0, 0.0, 0.0


# Each family's word (types, L/R before reflection) and where t, u, v go: a segment's
# length is ``_SLOT[k, i]``: 0 t, 1 u, 2 v, 3 -u, 4 -pi/2 (a fixed quarter turn).
_FAM_TYPES = np.array(
    [
        [LEFT, STRAIGHT, LEFT, -1, -1],
        [LEFT, STRAIGHT, RIGHT, -1, -1],
        [LEFT, RIGHT, LEFT, -1, -1],
        [LEFT, RIGHT, LEFT, RIGHT, -1],
        [LEFT, RIGHT, LEFT, RIGHT, -1],
        [LEFT, RIGHT, STRAIGHT, LEFT, -1],
        [LEFT, RIGHT, STRAIGHT, RIGHT, -1],
        [LEFT, RIGHT, STRAIGHT, LEFT, RIGHT],
    ],
    dtype=np.int64,
)
_SLOT = np.array(
    [
        [0, 1, 2, -1, -1],
        [0, 1, 2, -1, -1],
        [0, 1, 2, -1, -1],
        [0, 1, 3, 2, -1],
        [0, 1, 1, 2, -1],
        [0, 4, 1, 2, -1],
        [0, 4, 1, 2, -1],
        [0, 4, 1, 4, 2],
    ],
    dtype=np.int64,
)
_NSEG = np.array([3, 3, 3, 4, 4, 4, 4, 5], dtype=np.int64)
_BACKWARDS = np.array([False, False, True, False, False, True, True, False])


@njit(cache=True, nogil=True)
def _slot_value(s, t, u, v):
    if s == 0:
        return t
    if s == 1:
        return u
    if s == 2:
        return v
    if s == 3:
        return -u
    return -_HALF_PI


@njit(cache=True, nogil=True)
def _rs_search(x, y, phi, types, lens, write):
    """Shortest Reeds–Shepp curve for a goal ``(x, y, phi)`` in the start's frame at
    radius 1; writes it into ``types``/``lens`` when ``write``; returns its length."""
    best = _INF
    cp = math.cos(phi)
    sp = math.sin(phi)
    xb = x * cp + y * sp
    yb = x * sp - y * cp
    for k in range(8):
        nseg = _NSEG[k]
        for back in range(2):
            if back == 1 and not _BACKWARDS[k]:
                continue
            bx = xb if back == 1 else x
            by = yb if back == 1 else y
            for sym in range(4):
                flip = sym == 1 or sym == 3  # timeflip: (-x, y, -phi), all lengths negated
                refl = sym == 2 or sym == 3  # reflect: (x, -y, -phi), L and R swapped
                qx = -bx if flip else bx
                qy = -by if refl else by
                qphi = -phi if flip != refl else phi
                ok, t, u, v = _family(k, qx, qy, qphi)
                if not ok:
                    continue
                total = 0.0
                for i in range(nseg):
                    total += abs(_slot_value(_SLOT[k, i], t, u, v))
                if total >= best:
                    continue
                best = total
                if write:
                    for i in range(nseg):
                        j = nseg - 1 - i if back == 1 else i  # backwards: the word read in reverse
                        ty = _FAM_TYPES[k, j]
                        if refl and ty != STRAIGHT:
                            ty = RIGHT if ty == LEFT else LEFT
                        val = _slot_value(_SLOT[k, j], t, u, v)
                        types[i] = ty
                        lens[i] = -val if flip else val
                    for i in range(nseg, 5):
                        types[i] = STRAIGHT
                        lens[i] = 0.0
    return best


@njit(cache=True, nogil=True)
def reeds_shepp_kernel(x0, y0, th0, x1, y1, th1, radius, types, lens):
    """Shortest Reeds–Shepp curve; writes 5 segments (unused ones of length 0) into
    ``types``/``lens`` (radii, negative in reverse); returns its length in cells."""
    x, y, phi = _local(x0, y0, th0, x1, y1, th1, radius)
    return _rs_search(x, y, phi, types, lens, True) * radius


@njit(cache=True, nogil=True)
def reeds_shepp_length(x0, y0, th0, x1, y1, th1, radius):
    """Length of the shortest Reeds–Shepp curve (cells)."""
    x, y, phi = _local(x0, y0, th0, x1, y1, th1, radius)
    dummy_t = np.empty(0, dtype=np.int64)
    dummy_l = np.empty(0)
    return _rs_search(x, y, phi, dummy_t, dummy_l, False) * radius


@njit(cache=True, nogil=True)
def curve_kernel(model, x0, y0, th0, x1, y1, th1, radius, types, lens):
    if model == DUBINS:
        return dubins_kernel(x0, y0, th0, x1, y1, th1, radius, types, lens)
    return reeds_shepp_kernel(x0, y0, th0, x1, y1, th1, radius, types, lens)


@njit(cache=True, nogil=True)
def curve_length(model, x0, y0, th0, x1, y1, th1, radius):
    if model == DUBINS:
        return dubins_length(x0, y0, th0, x1, y1, th1, radius)
    return reeds_shepp_length(x0, y0, th0, x1, y1, th1, radius)


# -------------------------------------------------------------------------- sampling


@njit(cache=True, nogil=True)
def advance(x, y, th, ty, s, radius):
    """The pose after driving ``s`` cells (negative: reverse) along a segment of type ``ty``."""
    if ty == STRAIGHT:
        return x + s * math.cos(th), y + s * math.sin(th), th
    a = s / radius
    if ty == LEFT:
        return x + radius * (math.sin(th + a) - math.sin(th)), y + radius * (math.cos(th) - math.cos(th + a)), th + a
    return x + radius * (math.sin(th) - math.sin(th - a)), y + radius * (math.cos(th - a) - math.cos(th)), th - a


@njit(cache=True, nogil=True)
def sample_count(lens, radius, step):
    """How many poses :func:`sample_kernel` writes (the start included)."""
    n = 1
    for i in range(lens.shape[0]):
        d = abs(lens[i]) * radius
        if d > 1e-12:
            n += max(1, math.ceil(d / step - 1e-9))
    return n


@njit(cache=True, nogil=True)
def sample_kernel(x0, y0, th0, types, lens, radius, step, poses, rev):
    """Write the curve's poses at a step of at most ``step`` cells into ``poses``
    (``(n, 3)``) and ``rev`` (True where the motion *into* that pose is in reverse; pose 0
    takes the first segment's direction); each segment is divided into equal steps and
    its end pose is computed from its start exactly, so the last pose is the curve's end.
    Returns the count written."""
    poses[0, 0] = x0
    poses[0, 1] = y0
    poses[0, 2] = th0
    n = 1
    first = True
    x = x0
    y = y0
    th = th0
    for i in range(lens.shape[0]):
        d = lens[i] * radius
        if abs(d) <= 1e-12:
            continue
        back = d < 0.0
        if first:
            rev[0] = back
            first = False
        k = max(1, math.ceil(abs(d) / step - 1e-9))
        for j in range(1, k + 1):
            px, py, pth = advance(x, y, th, types[i], d * j / k, radius)
            poses[n, 0] = px
            poses[n, 1] = py
            poses[n, 2] = pth
            rev[n] = back
            n += 1
        x, y, th = advance(x, y, th, types[i], d, radius)
    if first:
        rev[0] = False
    return n


def safe_step(radius: float, max_step: float = 0.5) -> float:
    """A sampling step along arcs of ``radius`` at which the chord-based curvature test of
    DESIGN §1d holds: an arc of angle ``a`` has chord ``2 R sin(a/2)``, shorter than its
    length ``R a`` by about ``R a^3 / 24``, so the heading change ``a`` exceeds
    ``chord / R`` by about ``a^3 / 24``; keeping that under half the 1e-6 tolerance
    needs ``a <= (12e-6)^(1/3)`` = 0.0229 rad, i.e. a step of ``0.0229 R`` (and at most
    ``max_step`` cells)."""
    return float(min(max_step, 0.0225 * radius))


# --------------------------------------------------------------------- Python helpers


@dataclass(frozen=True)
class Curve:
    """A curve from ``start``: segment ``types`` and signed ``lengths`` (cells; negative
    in reverse); ``length`` is the sum of their absolute values."""

    start: tuple[float, float, float]
    radius: float
    types: tuple[int, ...]
    lengths: tuple[float, ...]

    @property
    def length(self) -> float:
        return float(sum(abs(v) for v in self.lengths))

    @property
    def word(self) -> str:
        out = []
        for t, v in zip(self.types, self.lengths):
            if abs(v) > 1e-12:
                out.append("LSR"[t] + ("-" if v < 0 else "+"))
        return "".join(out)


def curve(model: str, q0: tuple[float, float, float], q1: tuple[float, float, float], radius: float) -> Curve:
    """The shortest curve of ``model`` ("dubins" or "reeds_shepp") from pose ``q0`` to ``q1``."""
    if not radius > 0:
        raise ValueError(f"radius must be > 0, got {radius}")
    types = np.zeros(5, dtype=np.int64)
    lens = np.zeros(5)
    code = DUBINS if model == "dubins" else REEDS_SHEPP
    x0, y0, t0 = (float(v) for v in q0)
    x1, y1, t1 = (float(v) for v in q1)
    curve_kernel(code, x0, y0, t0, x1, y1, t1, float(radius), types, lens)
    return Curve((x0, y0, t0), float(radius), tuple(int(t) for t in types), tuple(float(v) * radius for v in lens))


def dubins(q0: tuple[float, float, float], q1: tuple[float, float, float], radius: float) -> Curve:
    """The shortest forward-only curve from ``q0`` to ``q1`` at turning radius ``radius``."""
    return curve("dubins", q0, q1, radius)


def reeds_shepp(q0: tuple[float, float, float], q1: tuple[float, float, float], radius: float) -> Curve:
    """The shortest forward-and-reverse curve from ``q0`` to ``q1`` at turning radius ``radius``."""
    return curve("reeds_shepp", q0, q1, radius)


def sample(c: Curve, step: float | None = None) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """The curve's poses ``(n, 3)`` at a step of at most ``step`` cells (default
    :func:`safe_step`) and their reverse flags ``(n,)``."""
    st = safe_step(c.radius) if step is None else float(step)
    lens = np.array(c.lengths) / c.radius
    types = np.array(c.types, dtype=np.int64)
    n = int(sample_count(lens, c.radius, st))
    poses = np.empty((n, 3))
    rev = np.zeros(n, dtype=np.bool_)
    m = sample_kernel(c.start[0], c.start[1], c.start[2], types, lens, c.radius, st, poses, rev)
    return poses[:m], rev[:m]
