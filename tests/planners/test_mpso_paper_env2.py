"""Why the paper's MPSO* cannot solve our paper-env2 under any faithful reading (issue 12, item 5).

Every reading of §4 we consider keeps three things the text states: gbest is the best
position found so far (it never gets worse), the fitness of eq. 6 falls as the distance to
the target grows (``d`` the distance still to cover, ``t = d / v`` with a constant ``v``,
any ``wd, wt > 0``), and the path is the gbest points joined by collision-free segments.
Then the gbest points come strictly closer to the target, one visible from the next.
This test computes, on a half-cell lattice (it holds cell centres, so any rounding of
moves to cells is covered), from which points such a *descending* chain can still reach
the target ("live" points), and checks where §4.2's first move (random positions within
the map, each move stopped at its first obstacle) leaves gbest. The relocation rule, the
velocity clamp, the weights and the rounding only change which points particles visit, and
no visit can revive a dead gbest: on paper-env2 the first gbest is dead in nearly every
draw, on paper-env1 it is live in most (where the paper variant does solve).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from planners.formats.presets import get_preset
from planners.metaheuristics.fields import as_fast


@cache
def _live_set(name: str, step: float = 0.5):
    """Lattice points, their distances to the target, and whether a descending visible chain reaches it."""
    p = get_preset(name)
    geo = as_fast(p.geometry)
    goal = np.array(p.goal, float)
    h, w = np.array(p.grid).shape
    pts = np.array([(x, y) for y in np.arange(-0.5, h, step) for x in np.arange(-0.5, w, step)] + [tuple(goal)])
    pts = pts[geo.segments_free(pts, pts)]
    d = np.hypot(*(pts - goal).T)
    live = np.zeros(len(pts), bool)
    order = np.argsort(d, kind="stable")
    live[order[0]] = True  # the target itself
    for k in order[1:]:
        closer = np.flatnonzero(live & (d < d[k]))
        sees = geo.segments_free(np.repeat(pts[k][None], closer.size, 0), pts[closer])
        live[k] = bool(closer.size) and bool(sees.any())
    return p, geo, pts, d, live


def _first_gbest_is_live(p, geo, pts, d, live, particles: int, rng: np.random.Generator) -> bool:
    """§4.2: all particles leave the start with a random velocity within the map; each move stops at its
    first obstacle; the closest particle to the target becomes gbest. Can a descending chain go on from it?"""
    start, goal = np.array(p.start, float), np.array(p.goal, float)
    h, w = np.array(p.grid).shape
    v = rng.uniform(np.array([-0.5, -0.5]) - start, np.array([w - 0.5, h - 0.5]) - start, size=(particles, 2))
    ts = np.linspace(0.0, 1.0, 401)[:, None]
    ends = []
    for vi in v:
        ray = start + ts * vi
        ok = geo.segments_free(np.repeat(start[None], len(ray), 0), ray)
        ends.append(ray[-1] if ok.all() else ray[max(int(np.argmin(ok)) - 1, 0)])
    ends = np.array(ends)
    dist = np.hypot(*(ends - goal).T)
    best = ends[int(np.argmin(dist))]
    closer = np.flatnonzero(live & (d < dist.min()))
    return bool(closer.size) and bool(geo.segments_free(np.repeat(best[None], closer.size, 0), pts[closer]).any())


def _live_share(name: str, particles: int, draws: int = 100) -> float:
    p, geo, pts, d, live = _live_set(name)
    rng = np.random.default_rng(12)
    return float(np.mean([_first_gbest_is_live(p, geo, pts, d, live, particles, rng) for _ in range(draws)]))


def test_descending_chains_exist_on_both_maps_from_the_start():
    """The test is not vacuous: from the start itself a descending chain reaches the target on both maps."""
    for name in ("paper-env1", "paper-env2"):
        p, geo, pts, d, live = _live_set(name)
        start, goal = np.array(p.start, float), np.array(p.goal, float)
        closer = np.flatnonzero(live & (d < np.hypot(*(start - goal))))
        assert geo.segments_free(np.repeat(start[None], closer.size, 0), pts[closer]).any(), name


@pytest.mark.parametrize("particles", [2, 5, 10])
def test_paper_first_move_leaves_a_dead_gbest_on_env2_but_not_on_env1(particles):
    env2 = _live_share("paper-env2", particles)
    env1 = _live_share("paper-env1", particles)
    assert env2 <= 0.05, env2  # measured: 0.8 % (2 particles), 0 % (5, 10) of 400 draws
    assert env1 >= 0.8, env1  # measured: 97 %, 94 %, 91 %
