"""Tour orders (``planners.tour``) against the brute force over every order."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planners.tour import farthest_insertion, held_karp, order_tour, polish, tour_length


def _nodes(order: list[int], end: int | None) -> list[int]:
    return [0, *[k + 1 for k in order], *([] if end is None else [end])]


@pytest.mark.parametrize("seed", range(12))
def test_held_karp_is_the_brute_force_optimum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 8))
    pts = rng.random((n + 2, 2)) * 10
    d = np.hypot(*(pts[:, None] - pts[None]).T)
    for end in (None, 0, n + 1):
        best = min(tour_length(d, _nodes(list(p), end)) for p in itertools.permutations(range(n)))
        got = order_tour(d, n, end, optimize=True)
        assert got.proven_optimal and got.length == pytest.approx(best, abs=1e-9)
        assert tour_length(d, _nodes(held_karp(d, n, end), end)) == pytest.approx(best, abs=1e-9)


@pytest.mark.parametrize("end", [None, 0, 41])
def test_beyond_twelve_never_longer_than_farthest_insertion_or_the_given_order(end: int | None) -> None:
    rng = np.random.default_rng(7)
    pts = rng.random((42, 2)) * 100
    d = np.hypot(*(pts[:, None] - pts[None]).T)
    got = order_tour(d, 40, end, optimize=True, deadline_s=0.5)
    assert sorted(got.order) == list(range(40)) and not got.proven_optimal
    assert got.length == pytest.approx(tour_length(d, _nodes(got.order, end)), abs=1e-9)
    assert got.length <= tour_length(d, _nodes(farthest_insertion(d, 40, end), end)) + 1e-9
    assert got.length <= tour_length(d, _nodes(list(range(40)), end)) + 1e-9
    again = polish(d, got.order, end)
    assert tour_length(d, _nodes(again, end)) <= got.length + 1e-9
