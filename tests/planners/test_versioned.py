"""VersionedGrid against plain copies: every version reads as the array it was made as, in any order."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.support.versioned import VersionedGrid

SHAPE = (9, 11)

boxes = st.tuples(st.integers(0, SHAPE[0] - 1), st.integers(1, 4), st.integers(0, SHAPE[1] - 1), st.integers(1, 4)).map(
    lambda t: (t[0], min(t[0] + t[1], SHAPE[0]), t[2], min(t[2] + t[3], SHAPE[1]))
)
steps = st.lists(
    st.tuples(st.integers(0, 10**6), st.lists(boxes, min_size=1, max_size=3), st.integers(0, 10**6), st.integers(-5, 5)),
    min_size=1,
    max_size=25,
)


@settings(max_examples=150, deadline=None)
@given(steps)
def test_a_tree_of_versions_each_reads_as_its_own_copy(plan: list[tuple[int, list[tuple[int, int, int, int]], int, int]]) -> None:
    base = np.arange(SHAPE[0] * SHAPE[1], dtype=np.int32).reshape(SHAPE)
    versions, copies = [VersionedGrid(base.copy())], [base.copy()]
    for parent_pick, written, read_pick, value in plan:
        k = parent_pick % len(versions)
        expected = copies[k].copy()
        with versions[k].edit(written) as (child, buf):
            assert np.array_equal(buf, copies[k])  # the buffer holds the parent while it is edited
            for n, (j0, j1, i0, i1) in enumerate(written):
                buf[j0:j1, i0:i1] = value + n
                expected[j0:j1, i0:i1] = value + n
        versions.append(child)
        copies.append(expected)
        r = read_pick % len(versions)  # read some version (moves the shared buffer to it), then check one cell of another
        assert np.array_equal(versions[r].array(), copies[r])
        j, i = read_pick % SHAPE[0], read_pick % SHAPE[1]
        assert versions[k][j, i] == copies[k][j, i]
    for version, copy in zip(versions[::-1], copies[::-1], strict=True):
        assert np.array_equal(np.asarray(version), copy)


def test_a_failed_edit_leaves_the_parent_as_it_was() -> None:
    grid = VersionedGrid(np.zeros((4, 4), dtype=np.int32))
    with pytest.raises(RuntimeError), grid.edit([(0, 2, 0, 2)]) as (_, buf):
        buf[0:2, 0:2] = 7
        raise RuntimeError("repair failed")
    assert not grid.array().any()


def test_only_the_first_version_accounts_the_shared_buffer() -> None:
    grid = VersionedGrid(np.zeros((100, 100), dtype=np.int32))
    with grid.edit([(0, 2, 0, 3)]) as (child, buf):
        buf[0:2, 0:3] = 1
    assert (grid.nbytes, child.nbytes) == (100 * 100 * 4, 2 * 3 * 4)  # the buffer; the boxes the child differs in
    assert child[0, 0] == 1 and grid[0, 0] == 0  # the root moves back to the parent: the sizes stay
    assert (grid.nbytes, child.nbytes) == (100 * 100 * 4, 2 * 3 * 4)


def test_threads_reading_two_versions_never_see_the_other() -> None:
    grid = VersionedGrid(np.zeros((50, 50), dtype=np.int32))
    with grid.edit([(0, 50, 0, 50)]) as (child, buf):
        buf[:] = 1
    wrong: list[int] = []

    def read(version: VersionedGrid, want: int) -> None:
        for n in range(2000):
            if version[n % 50, (7 * n) % 50] != want:
                wrong.append(n)

    threads = [threading.Thread(target=read, args=(v, w)) for v, w in ((grid, 0), (child, 1)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert wrong == []
