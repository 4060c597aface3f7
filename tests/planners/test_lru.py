"""The one LRU (planners/support/lru.py): bounds in entries and bytes, both policies, against a plain model."""

from __future__ import annotations

import doctest
import random

import pytest

from planners.support import lru
from planners.support.lru import LRU, UNCHANGED, info_mb


def test_get_marks_an_entry_used_and_peek_and_contains_do_not():
    cache: LRU[str, int] = LRU(max_entries=2)
    cache.put("a", 1)
    cache.put("b", 2)
    assert cache.get("a") == 1  # a is now the most recent: b goes first
    assert cache.put("c", 3) == [("b", 2)]
    assert cache.peek("a") == 1 and "a" in cache  # neither marks a used: a goes next
    assert cache.put("d", 4) == [("a", 1)]
    assert list(cache) == ["c", "d"]


def test_bytes_bound_evicts_oldest_first_and_reports_what_went():
    cache: LRU[str, str] = LRU(max_bytes=100)
    assert cache.put("a", "A", 40) == []
    assert cache.put("b", "B", 40) == []
    assert cache.total_bytes == 80
    assert cache.put("c", "C", 50) == [("a", "A")]
    assert cache.total_bytes == 90
    assert cache.put("d", "D", 100) == [("b", "B"), ("c", "C")]
    assert list(cache) == ["d"] and cache.total_bytes == 100


def test_both_bounds_at_once():
    cache: LRU[int, None] = LRU(max_entries=3, max_bytes=10)
    for k in range(3):
        cache.put(k, None, 1)
    assert cache.put(3, None, 1) == [(0, None)]  # the entry bound
    assert cache.put(4, None, 9) == [(1, None), (2, None)]  # the byte bound
    assert list(cache) == [3, 4] and cache.total_bytes == 10


def test_an_entry_alone_over_budget_is_dropped_unless_the_newest_is_kept():
    drop: LRU[str, str] = LRU(max_bytes=10)
    drop.put("small", "s", 4)
    assert drop.put("big", "B", 11) == [("small", "s"), ("big", "B")]
    assert len(drop) == 0 and drop.total_bytes == 0

    keep: LRU[str, str] = LRU(max_bytes=10, keep_newest=True)
    keep.put("small", "s", 4)
    assert keep.put("big", "B", 11) == [("small", "s")]  # a job needs its own map
    assert list(keep) == ["big"] and keep.total_bytes == 11
    assert keep.put("next", "n", 1) == [("big", "B")]


@pytest.mark.parametrize("bound", [{"max_entries": 0}, {"max_bytes": 0}])
def test_a_bound_of_zero_keeps_nothing(bound):
    cache: LRU[str, str] = LRU(**bound)
    assert cache.put("a", "A", 1) == [("a", "A")]
    assert "a" not in cache and cache.get("a") is None and len(cache) == 0


def test_a_bound_of_zero_still_keeps_the_newest_when_asked():
    cache: LRU[str, str] = LRU(max_entries=0, keep_newest=True)
    cache.put("a", "A")
    assert cache.put("b", "B") == [("a", "A")]
    assert list(cache) == ["b"]


def test_put_again_replaces_the_value_and_its_bytes_and_marks_it_used():
    cache: LRU[str, str] = LRU(max_bytes=10)
    cache.put("a", "A", 3)
    cache.put("b", "B", 3)
    assert cache.put("a", "A2", 5) == []
    assert cache.total_bytes == 8 and cache.peek("a") == "A2"
    assert cache.put("c", "C", 4) == [("b", "B")]  # a was put last, so b was the oldest


def test_pop_clear_and_defaults():
    cache: LRU[str, int] = LRU()
    cache.put("a", 1, 5)
    cache.put("b", 2, 7)
    assert cache.pop("a") == 1 and cache.total_bytes == 7
    assert cache.pop("a") is None and cache.pop("a", -1) == -1
    assert cache.get("zz", 0) == 0 and cache.peek("zz", 0) == 0
    cache.clear()
    assert len(cache) == 0 and cache.total_bytes == 0 and list(cache) == []


def test_changing_the_limits_evicts_at_once_and_leaves_the_other_bound_alone():
    cache: LRU[int, int] = LRU(max_entries=10, max_bytes=100)
    for k in range(5):
        cache.put(k, k, 10)
    assert cache.set_limits(max_bytes=25) == [(0, 0), (1, 1), (2, 2)]
    assert cache.max_entries == 10 and cache.max_bytes == 25
    assert cache.set_limits(max_entries=1) == [(3, 3)]
    assert cache.set_limits(max_entries=None, max_bytes=None) == []
    for k in range(5, 20):
        cache.put(k, k, 10)
    assert len(cache) == 16 and cache.set_limits(max_bytes=UNCHANGED) == []


@pytest.mark.parametrize("bad", [{"max_entries": -1}, {"max_bytes": -0.5}, {"max_bytes": float("nan")}])
def test_bad_bounds_are_refused(bad):
    with pytest.raises(ValueError):
        LRU(**bad)
    with pytest.raises(ValueError):
        LRU().set_limits(**bad)


def test_negative_bytes_are_refused():
    with pytest.raises(ValueError):
        LRU().put("a", 1, -1)


def test_info_mb_is_what_the_planners_caches_report():
    cache: LRU[str, None] = LRU(max_bytes=2 * 2**20)
    cache.put("a", None, 2**19)
    assert info_mb(cache) == {"entries": 1, "mb": 0.5, "limit_mb": 2.0}


def test_the_docstring_example_holds():
    assert doctest.testmod(lru).failed == 0


class _Model:
    """A plain list of ``[key, value, nbytes]``, oldest first, written from the documented rules alone."""

    def __init__(self, max_entries, max_bytes, keep_newest):
        self.rows: list[list] = []
        self.max_entries, self.max_bytes, self.keep_newest = max_entries, max_bytes, keep_newest

    def _find(self, key):
        return next((i for i, r in enumerate(self.rows) if r[0] == key), None)

    def get(self, key):
        i = self._find(key)
        if i is None:
            return None
        self.rows.append(self.rows.pop(i))
        return self.rows[-1][1]

    def put(self, key, value, nbytes):
        i = self._find(key)
        if i is not None:
            self.rows.pop(i)
        self.rows.append([key, value, nbytes])
        return self.evict()

    def pop(self, key):
        i = self._find(key)
        return None if i is None else self.rows.pop(i)[1]

    def evict(self):
        out = []

        def over():
            entries = self.max_entries is not None and len(self.rows) > self.max_entries
            size = self.max_bytes is not None and sum(r[2] for r in self.rows) > self.max_bytes
            return entries or size

        while over() and len(self.rows) > (1 if self.keep_newest else 0):
            key, value, _ = self.rows.pop(0)
            out.append((key, value))
        return out


@pytest.mark.parametrize("seed", range(40))
def test_random_operations_agree_with_a_plain_model(seed):
    rng = random.Random(seed)
    max_entries = rng.choice([None, 0, 1, 3, 6])
    max_bytes = rng.choice([None, 0, 5, 20, 60])
    keep_newest = rng.random() < 0.5
    cache: LRU[int, int] = LRU(max_entries, max_bytes, keep_newest=keep_newest)
    model = _Model(max_entries, max_bytes, keep_newest)
    for step in range(300):
        op = rng.random()
        key = rng.randrange(8)
        if op < 0.45:
            nbytes = rng.randrange(0, 25)
            assert cache.put(key, step, nbytes) == model.put(key, step, nbytes)
        elif op < 0.75:
            assert cache.get(key) == model.get(key)
        elif op < 0.85:
            assert cache.pop(key) == model.pop(key)
        else:
            model.max_entries = rng.choice([None, 0, 2, 5])
            model.max_bytes = rng.choice([None, 0, 10, 40])
            assert cache.set_limits(max_entries=model.max_entries, max_bytes=model.max_bytes) == model.evict()
        assert list(cache) == [r[0] for r in model.rows]
        assert cache.total_bytes == sum(r[2] for r in model.rows)
