"""service.picturecache on its own: the byte bound, shared renders, errors, ETag matching."""

from __future__ import annotations

import asyncio
import hashlib
import threading

import pytest

from service.pictures.cache import PictureCache, etag_matches


def test_kept_pictures_stay_within_the_byte_bound() -> None:
    async def main() -> None:
        cache = PictureCache(max_bytes=250, threads=1)
        for k in range(5):
            pic, hit = await cache.get(k, lambda k=k: bytes([k]) * 100)
            assert not hit and pic.data == bytes([k]) * 100
        assert cache.held_bytes == 200  # the two most recent of five 100-byte pictures
        assert (await cache.get(4, lambda: b"never drawn"))[1]
        assert (await cache.get(3, lambda: b"never drawn"))[1]
        pic, hit = await cache.get(0, lambda: b"drawn again")  # evicted: rendered anew
        assert not hit and pic.data == b"drawn again"
        big, _ = await cache.get("big", lambda: "x" * 1000)  # larger than the bound: served, not kept
        assert big.data == b"x" * 1000 and cache.held_bytes <= 250
        assert not (await cache.get("big", lambda: "y"))[1]
        assert cache.renders == 8  # five, 0 again, "big" twice

    asyncio.run(main())


def test_concurrent_requests_share_one_render() -> None:
    gate = threading.Event()

    def slow() -> bytes:
        gate.wait(10)
        return b"picture"

    async def main() -> None:
        cache = PictureCache(max_bytes=1000, threads=2)
        waiters = [asyncio.ensure_future(cache.get("k", slow)) for _ in range(10)]
        await asyncio.sleep(0.05)
        gate.set()
        results = await asyncio.gather(*waiters)
        assert cache.renders == 1
        assert sorted(hit for _, hit in results) == [False] + [True] * 9
        tag = '"' + hashlib.sha256(b"picture").hexdigest()[:32] + '"'
        assert {pic.etag for pic, _ in results} == {tag}

    asyncio.run(main())


def test_a_failed_render_reaches_every_waiter_and_is_not_kept() -> None:
    def broken() -> bytes:
        raise LookupError("gone")

    async def main() -> None:
        cache = PictureCache(max_bytes=1000, threads=1)
        outcomes = await asyncio.gather(*(cache.get("k", broken) for _ in range(3)), return_exceptions=True)
        assert all(isinstance(o, LookupError) for o in outcomes)
        pic, hit = await cache.get("k", lambda: b"ok")
        assert not hit and pic.data == b"ok"

    asyncio.run(main())


@pytest.mark.parametrize(
    ("header", "expected"),
    [(None, False), ("", False), ('"a"', True), ('W/"a"', True), ('"b", "a"', True), ("*", True), ('"b"', False)],
)
def test_etag_matches(header: str | None, expected: bool) -> None:
    assert etag_matches(header, '"a"') is expected
