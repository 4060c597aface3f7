"""Pseudo-angles and the taut-bend tests at a convex corner.

A shortest path bends only at convex corners, and only tautly: it wraps the corner's
covered quadrant. :func:`corner_allowed_arc` gives the directions in which a taut path
may leave a corner it reached from a given point, :func:`corner_tangent` whether it can
bend there at all. Both prune the exact planner's search and the prepared graph; angles
are the diamond pseudo-angles of :func:`pseudo_angle` (a quarter turn is 1).
"""

from __future__ import annotations

from numba import njit

__all__ = ["ANG_EPS", "FULL", "corner_allowed_arc", "corner_tangent", "direction", "pseudo_angle", "wrap_arc"]

FULL = 4.0
"""A full turn in pseudo-angle units (see :func:`pseudo_angle`); a quarter turn is 1."""
ANG_EPS = 1e-7
"""Slack (pseudo-angle units, about radians) on the taut-path tests: they only prune, so err on keeping."""


@njit(cache=True)
def pseudo_angle(dx, dy):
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
def direction(a):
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
    0 <= lo < 4 and lo <= hi, hi possibly above 4 (:func:`wrap_arc`); the arc is widened
    by ANG_EPS. ``p == u`` gives the whole circle.
    """
    if px == ux and py == uy:
        return True, 0.0, FULL
    a = pseudo_angle(px - ux, py - uy) - q0
    if a < 0.0:
        a += FULL
    if 1.0 - ANG_EPS <= a <= 2.0 + ANG_EPS:
        lo, hi = wrap_arc(q0 + a + 2.0 - ANG_EPS, q0 + FULL)
        return True, lo, hi
    if a >= 3.0 - ANG_EPS or a <= ANG_EPS:
        if a <= 2.0:
            a += FULL
        lo, hi = wrap_arc(q0 + 1.0, q0 + a - 2.0 + ANG_EPS)
        return True, lo, hi
    return False, 0.0, 0.0


@njit(cache=True)
def wrap_arc(lo, hi):
    """The arc ``[lo, hi]`` turned by whole turns so that ``lo < 4`` (it never starts below 0 here)."""
    if lo >= FULL:
        return lo - FULL, hi - FULL
    return lo, hi


@njit(cache=True)
def corner_tangent(vx, vy, q0, ux, uy):
    """True if a path arriving at convex corner v from u can bend there tautly at all.

    That is the ``ok`` of :func:`corner_allowed_arc` (u must lie in one of the two
    quadrants at v adjacent to its covered quadrant, off the extensions of its edges).
    """
    a = pseudo_angle(ux - vx, uy - vy) - q0
    if a < 0.0:
        a += FULL
    return (1.0 - ANG_EPS <= a <= 2.0 + ANG_EPS) or a >= 3.0 - ANG_EPS or a <= ANG_EPS
