"""PIBT (Okumura et al., AIJ 2022) as LaCAM's configuration generator: one step for all agents.

Agents pick, in priority order, the neighbour (or their own cell) nearest their goal.
An agent that wants a cell held by an agent not yet planned passes its priority on:
that agent must move first, recursively, and if it cannot, the asker tries its next
candidate. An agent is never offered the cell of an agent moving into its own (the
swap check), so a step never produces a vertex or a swap conflict.

**Swap** (Okumura, IJCAI 2023): plain PIBT livelocks when two agents meet head-on in a
corridor, each pushing the other back. Before moving, an agent checks whether the agent
in its way would have to be pushed back through a corridor to a branching cell (swap
*required*) and whether pulling it the other way reaches one (swap *possible*); if so it
takes its candidates in reverse order and pulls that agent into its own cell. The same
test is made for an agent behind it ("clear" case). Without it random-32-32-20 at 400
agents stalls with ~40 agents short of their goals.

LaCAM hands the step a list of constraints ``(agent, vertex)`` fixed in advance (its
low-level search nodes); those agents are placed first and PIBT plans around them. A
step that cannot honour them, or leaves a top-level agent stuck in a conflict, fails.
:func:`pibt_best` runs a few randomised steps and keeps the one of least ``loss + h``.

Ties between candidates at one distance are broken at random (a 64-bit LCG in the
kernel's state, so runs are reproducible from the seed).
"""

from __future__ import annotations

from numba import njit

from ..support.arrays import BORROWS

__all__ = ["config_cost", "pibt_best", "pibt_step"]

_kernel = njit(cache=True, nogil=True, **BORROWS)

_MASK31 = 0x7FFFFFFF


@_kernel
def _rand(rng):
    """A uniform float in [0, 1) from the LCG state ``rng[0]`` (int64 wraps, as intended)."""
    x = rng[0] * 6364136223846793005 + 1442695040888963407
    rng[0] = x
    return ((x >> 33) & _MASK31) / 2147483648.0


@_kernel
def _degree(nbr, v):
    d = 0
    for k in range(4):
        if nbr[v, k] >= 0:
            d += 1
    return d


@_kernel
def _exits(nbr, goal, occ_now, v, back):
    """Exits of ``v`` other than ``back`` and other than dead ends holding an agent at rest on its goal:
    (their number, one of them)."""
    n = 0
    last = -1
    for k in range(4):
        u = nbr[v, k]
        if u < 0 or u == back:
            continue
        a = occ_now[u]
        if a >= 0 and goal[a] == u and _degree(nbr, u) == 1:
            continue
        n += 1
        last = u
    return n, last


@_kernel
def _swap_required(nbr, dist, goal, occ_now, pusher, puller, v_pusher, v_puller):
    """Would ``pusher`` have to drive ``puller`` back along a corridor with no cell to step aside into,
    while both want to pass each other?"""
    vp, vl = v_pusher, v_puller
    while dist[pusher, vl] < dist[pusher, vp]:
        n, nxt = _exits(nbr, goal, occ_now, vl, vp)
        if n >= 2:
            return False  # the puller can step aside at vl
        if n == 0:
            break
        vp, vl = vl, nxt
    return dist[puller, vp] < dist[puller, vl] and (dist[pusher, vp] == 0 or dist[pusher, vl] < dist[pusher, vp])


@_kernel
def _swap_possible(nbr, goal, occ_now, v_pusher, v_puller):
    """Does walking from ``v_puller`` away from ``v_pusher`` reach a branching cell (room to swap)?"""
    vp, vl = v_pusher, v_puller
    for _ in range(nbr.shape[0]):
        if vl == v_pusher:
            return False  # around a loop
        n, nxt = _exits(nbr, goal, occ_now, vl, vp)
        if n >= 2:
            return True
        if n == 0:
            return False
        vp, vl = vl, nxt
    return False


@_kernel
def _swap_partner(i, nbr, dist, goal, q_from, q_to, occ_now, best):
    """The agent ``i`` should pull into its cell this step (-1: none); ``best`` is its preferred cell."""
    v = q_from[i]
    j = occ_now[best]
    if (
        j >= 0
        and j != i
        and q_to[j] < 0
        and _swap_required(nbr, dist, goal, occ_now, i, j, v, q_from[j])
        and _swap_possible(nbr, goal, occ_now, q_from[j], v)
    ):
        return j
    if best != v:  # "clear": an agent behind i that i would otherwise have to push back later
        for k in range(4):
            u = nbr[v, k]
            if u < 0:
                continue
            a = occ_now[u]
            if (
                a >= 0
                and best != q_from[a]
                and _swap_required(nbr, dist, goal, occ_now, a, i, v, best)
                and _swap_possible(nbr, goal, occ_now, best, v)
            ):
                return a
    return -1


@_kernel
def _plan_agent(i, nbr, dist, goal, q_from, q_to, occ_now, occ_next, rng, cand, keys, swap):
    """PIBT's recursive step for agent ``i``; True once it holds a next cell its pusher accepts."""
    v = q_from[i]
    m = 0
    for k in range(5):
        c = v if k == 4 else nbr[v, k]
        if c < 0:
            continue
        key = float(dist[i, c]) + _rand(rng)
        j = m  # insertion sort: at most five candidates
        while j > 0 and keys[i, j - 1] > key:
            keys[i, j] = keys[i, j - 1]
            cand[i, j] = cand[i, j - 1]
            j -= 1
        keys[i, j] = key
        cand[i, j] = c
        m += 1
    partner = -1
    if swap:
        partner = _swap_partner(i, nbr, dist, goal, q_from, q_to, occ_now, cand[i, 0])
        if partner >= 0:  # move away from the preferred cell, pulling the partner along
            for k in range(m // 2):
                c = cand[i, k]
                cand[i, k] = cand[i, m - 1 - k]
                cand[i, m - 1 - k] = c
    for k in range(m):
        u = cand[i, k]
        if occ_next[u] >= 0:
            continue  # vertex conflict
        ak = occ_now[u]
        if ak >= 0 and q_to[ak] == v:
            continue  # ak moves into our cell: taking its cell would be a swap
        occ_next[u] = i
        q_to[i] = u
        pushed = ak >= 0 and ak != i and q_to[ak] < 0
        if pushed and not _plan_agent(ak, nbr, dist, goal, q_from, q_to, occ_now, occ_next, rng, cand, keys, swap):
            continue  # ak stays in u (it took occ_next[u] back): try our next candidate
        if k == 0 and partner >= 0 and q_to[partner] < 0 and occ_next[v] < 0:
            occ_next[v] = partner
            q_to[partner] = v
        return True
    occ_next[v] = i
    q_to[i] = v
    return False


@_kernel
def pibt_step(nbr, dist, goal, q_from, order, con_agent, con_vert, q_to, occ_now, occ_next, rng, cand, keys, swap):
    """One PIBT step from ``q_from`` into ``q_to`` under the constraints; True if ``q_to`` is conflict-free.

    ``occ_now`` and ``occ_next`` are ``(V,)`` int32 scratch arrays filled with -1; they are
    left that way. ``cand`` (n, 5) int32 and ``keys`` (n, 5) float64 are scratch too.
    """
    n = q_from.shape[0]
    for i in range(n):
        occ_now[q_from[i]] = i
        q_to[i] = -1
    ok = True
    for k in range(con_agent.shape[0]):
        i = con_agent[k]
        u = con_vert[k]
        if occ_next[u] >= 0:
            ok = False
            break
        j = occ_now[u]
        if j >= 0 and j != i and q_to[j] == q_from[i]:
            ok = False
            break
        q_to[i] = u
        occ_next[u] = i
    if ok:
        for k in range(n):
            i = order[k]
            if q_to[i] < 0 and not _plan_agent(i, nbr, dist, goal, q_from, q_to, occ_now, occ_next, rng, cand, keys, swap):
                ok = False
                break
    for i in range(n):
        occ_now[q_from[i]] = -1
        if q_to[i] >= 0:
            occ_next[q_to[i]] = -1
    return ok


@_kernel
def config_cost(dist, goal, q_from, q_to):
    """``(loss, h)``: agents not resting at their goal across ``q_from -> q_to``, and ``q_to``'s
    sum of distances to the goals."""
    loss = 0
    h = 0
    for i in range(q_to.shape[0]):
        if q_from[i] != goal[i] or q_to[i] != goal[i]:
            loss += 1
        h += dist[i, q_to[i]]
    return loss, h


@_kernel
def pibt_best(nbr, dist, goal, q_from, order, con_agent, con_vert, q_to, scratch, occ_now, occ_next, rng, cand, keys, swap, tries):
    """:func:`pibt_step` ``tries`` times (different random ties); ``q_to`` gets the successful one of
    least ``loss + h``. Returns ``(ok, loss, h)`` of the kept one."""
    best = -1
    best_loss = 0
    best_h = 0
    for _ in range(tries):
        if pibt_step(nbr, dist, goal, q_from, order, con_agent, con_vert, scratch, occ_now, occ_next, rng, cand, keys, swap):
            loss, h = config_cost(dist, goal, q_from, scratch)
            if best < 0 or loss + h < best:
                best = loss + h
                best_loss = loss
                best_h = h
                for i in range(scratch.shape[0]):
                    q_to[i] = scratch[i]
    return best >= 0, best_loss, best_h
