"""Rendered pictures, kept by key and bounded in bytes, each rendered once, a few at a time.

A picture of a 1000² map takes most of a second of CPU and tens of megabytes to draw, and
a page that shows one is often opened by many clients at once. So: a finished render is
kept (least recently used out first, at most ``max_bytes`` in all); concurrent requests
for a picture being drawn wait for that one render instead of starting their own; and
renders run in a small thread pool of their own (``threads`` wide), off the event loop
and without taking the threads the other routes use. The render function is the
caller's: this module knows nothing of what a picture is.
"""

from __future__ import annotations

import asyncio
import hashlib
from collections.abc import Callable, Hashable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from planners.support.lru import LRU

__all__ = ["Picture", "PictureCache", "etag_matches"]


@dataclass(frozen=True)
class Picture:
    data: bytes
    etag: str
    """A strong entity tag: a hash of ``data``, quoted as RFC 9110 wants it."""

    @classmethod
    def of(cls, data: bytes) -> Picture:
        return cls(data, '"' + hashlib.sha256(data).hexdigest()[:32] + '"')


class PictureCache:
    def __init__(self, max_bytes: int, threads: int) -> None:
        self.max_bytes = max_bytes
        self.renders = 0
        """Renders started since start-up (a cache hit or a shared render starts none)."""
        self._entries: LRU[Hashable, Picture] = LRU(max_bytes=max_bytes)
        self._pending: dict[Hashable, asyncio.Task[Picture]] = {}
        self._pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="gridplan-render")

    @property
    def held_bytes(self) -> int:
        """Bytes of the pictures kept now."""
        return self._entries.total_bytes

    async def get(self, key: Hashable, render: Callable[[], bytes | str]) -> tuple[Picture, bool]:
        """The picture under ``key`` and whether it came without a render of this request's own.

        ``render`` runs in the render pool only when the picture is neither kept nor being
        drawn; its errors reach every request that waited for it, and nothing is kept then.
        """
        kept = self._entries.get(key)
        if kept is not None:
            return kept, True
        task = self._pending.get(key)
        shared = task is not None
        if task is None:
            task = asyncio.ensure_future(self._render(key, render))
            self._pending[key] = task
            task.add_done_callback(lambda t: self._settle(key, t))
        # shield: a request that goes away does not cancel a render others may be waiting for
        return await asyncio.shield(task), shared

    async def _render(self, key: Hashable, render: Callable[[], bytes | str]) -> Picture:
        def draw() -> Picture:  # encoding and hashing too stay off the event loop
            out = render()
            return Picture.of(out.encode("utf-8") if isinstance(out, str) else out)

        self.renders += 1
        picture = await asyncio.get_running_loop().run_in_executor(self._pool, draw)
        if len(picture.data) <= self.max_bytes:  # one too big for the cache evicts nothing
            self._entries.put(key, picture, len(picture.data))
        return picture

    def _settle(self, key: Hashable, task: asyncio.Task[Picture]) -> None:
        self._pending.pop(key, None)
        if not task.cancelled():
            task.exception()  # retrieved here too, so an error nobody awaited is not logged as lost


def etag_matches(if_none_match: str | None, etag: str) -> bool:
    """RFC 9110 ``If-None-Match``: ``*`` or a list of tags, compared weakly (``W/`` ignored)."""
    if not if_none_match:
        return False
    tags = [t.strip() for t in if_none_match.split(",")]
    return "*" in tags or etag in (t.removeprefix("W/") for t in tags)
