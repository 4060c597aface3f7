"""An independent MAPF checker and a brute-force optimum, written apart from planners.mapf.

Plain Python on nested lists, on purpose: nothing here shares code (or numpy idioms)
with :mod:`planners.mapf.validate`, so a bug there is not repeated here.

* :func:`check` lists every §5 violation of a timed solution;
* :func:`soc` is the sum of costs (each agent's last arrival at its goal);
* :func:`brute_force_soc` is the optimal sum of costs of a tiny instance by Dijkstra over
  joint states ``(cells of all agents, which agents have finished)``: an agent at its
  goal may *finish* (commit to staying) at no cost; each step costs the number of agents
  not finished, so an agent's total is the time it finished, i.e. its last arrival.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Sequence

Cell = tuple[int, int]


def _free(grid: Sequence[Sequence[bool]], c: Cell) -> bool:
    x, y = c
    return 0 <= y < len(grid) and 0 <= x < len(grid[0]) and not grid[y][x]


def check(grid: Sequence[Sequence[bool]], starts: Sequence[Cell], goals: Sequence[Cell], paths: Sequence[Sequence[Cell]]) -> list[str]:
    """Every violation (empty: valid). ``grid[y][x]`` truthy = blocked; paths are lists of (x, y)."""
    problems: list[str] = []
    if len(paths) != len(starts):
        return [f"{len(paths)} paths for {len(starts)} agents"]
    walks = [[(int(c[0]), int(c[1])) for c in p] for p in paths]
    if any(len(w) == 0 for w in walks):
        return ["an empty path"]
    horizon = max(len(w) for w in walks)
    for w in walks:
        w.extend([w[-1]] * (horizon - len(w)))
    for i, w in enumerate(walks):
        if w[0] != tuple(starts[i]):
            problems.append(f"agent {i} does not start at its start")
        if w[-1] != tuple(goals[i]):
            problems.append(f"agent {i} does not end at its goal")
        for t, c in enumerate(w):
            if not _free(grid, c):
                problems.append(f"agent {i} on a blocked or outside cell {c} at {t}")
        for t in range(horizon - 1):
            (x0, y0), (x1, y1) = w[t], w[t + 1]
            if abs(x0 - x1) + abs(y0 - y1) > 1:
                problems.append(f"agent {i} jumps at {t}")
    for t in range(horizon):
        seen: dict[Cell, int] = {}
        for i, w in enumerate(walks):
            if w[t] in seen:
                problems.append(f"agents {seen[w[t]]} and {i} collide at {w[t]} at {t}")
            seen[w[t]] = i
    for t in range(horizon - 1):
        for i in range(len(walks)):
            for j in range(i + 1, len(walks)):
                a, b = walks[i], walks[j]
                if a[t] != a[t + 1] and a[t] == b[t + 1] and a[t + 1] == b[t]:
                    problems.append(f"agents {i} and {j} swap at {t}")
    return problems


def soc(goals: Sequence[Cell], paths: Sequence[Sequence[Cell]]) -> int:
    """Sum over agents of the time of the last arrival at the goal."""
    total = 0
    for g, p in zip(goals, paths, strict=True):
        cells = [(int(c[0]), int(c[1])) for c in p]
        last = 0
        for t, c in enumerate(cells):
            if c != tuple(g):
                last = t + 1
        total += last
    return total


def brute_force_soc(
    grid: Sequence[Sequence[bool]], starts: Sequence[Cell], goals: Sequence[Cell], max_cost: int = 200
) -> int | None:
    """Optimal sum of costs by exhaustive joint search (None: no solution within ``max_cost``)."""
    n = len(starts)
    goals_t = [tuple(g) for g in goals]
    moves = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)]
    start = (tuple(tuple(s) for s in starts), (False,) * n)
    best: dict[tuple[tuple[Cell, ...], tuple[bool, ...]], int] = {start: 0}
    heap: list[tuple[int, int, tuple[tuple[Cell, ...], tuple[bool, ...]]]] = [(0, 0, start)]
    counter = itertools.count(1)
    while heap:
        cost, _, state = heapq.heappop(heap)
        if cost > best.get(state, 1 << 60) or cost > max_cost:
            continue
        cells, done = state
        if all(done):
            return cost
        # commit: an unfinished agent at its goal may finish, for free
        for i in range(n):
            if not done[i] and cells[i] == goals_t[i]:
                nxt = (cells, done[:i] + (True,) + done[i + 1 :])
                if cost < best.get(nxt, 1 << 60):
                    best[nxt] = cost
                    heapq.heappush(heap, (cost, next(counter), nxt))
        step = sum(1 for d in done if not d)
        options = [[(0, 0)] if done[i] else moves for i in range(n)]
        for combo in itertools.product(*options):
            new = tuple((cells[i][0] + combo[i][0], cells[i][1] + combo[i][1]) for i in range(n))
            if not all(_free(grid, c) for c in new) or len(set(new)) < n:
                continue
            if any(
                new[i] == cells[j] and new[j] == cells[i] and cells[i] != cells[j]
                for i in range(n)
                for j in range(i + 1, n)
            ):
                continue
            nxt = (new, done)
            if cost + step < best.get(nxt, 1 << 60):
                best[nxt] = cost + step
                heapq.heappush(heap, (cost + step, next(counter), nxt))
    return None
