"""The local pool's waiting line (service/queue/fair.py) against hand-written orders."""

from __future__ import annotations

from service.queue.fair import FairQueue


def drain(q: FairQueue[str]) -> list[str]:
    out = []
    while (got := q.pop()) is not None:
        out.append(got[0])
    return out


def test_interactive_first_then_keys_in_turn_fifo_within_a_key() -> None:
    q: FairQueue[str] = FairQueue()
    for i in range(4):
        q.push(f"a{i}", "x", owner="a", priority="batch")
    for i in range(2):
        q.push(f"b{i}", "x", owner="b", priority="batch")
    q.push("c0", "x", owner="c", priority="interactive")
    q.push("a-int", "x", owner="a", priority="interactive")
    assert len(q) == 8 and q.position("b0") == 3
    assert drain(q) == ["c0", "a-int", "a0", "b0", "a1", "b1", "a2", "a3"]
    assert len(q) == 0 and q.pop() is None


def test_remove_and_front() -> None:
    q: FairQueue[str] = FairQueue()
    for jid, owner in (("a0", "a"), ("b0", "b"), ("a1", "a"), ("b1", "b")):
        q.push(jid, "x", owner=owner, priority="interactive")
    assert q.remove("a0") == "x" and q.remove("a0") is None and "a0" not in q
    q.push("b9", "x", owner="b", priority="interactive", front=True)  # a job whose worker died: next
    assert drain(q) == ["b9", "a1", "b0", "b1"]


def test_unknown_priority_counts_as_interactive_and_none_is_an_owner() -> None:
    q: FairQueue[str] = FairQueue()
    q.push("x", "x", owner=None, priority="batch")
    q.push("y", "x", owner=None, priority="weird")
    assert drain(q) == ["y", "x"]


def test_pop_one_lane_and_count() -> None:
    q: FairQueue[str] = FairQueue()
    for jid, owner in (("a0", "a"), ("a1", "a"), ("b0", "b")):
        q.push(jid, "x", owner=owner, priority="batch")
    q.push("i0", "x", owner="a", priority="interactive")
    assert q.count("batch") == 3 and q.count("interactive") == 1
    assert [q.pop("batch")[0] for _ in range(3)] == ["a0", "b0", "a1"]  # type: ignore[index]
    assert q.pop("batch") is None and q.pop("interactive") == ("i0", "x")
