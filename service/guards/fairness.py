"""Fair shares per API key: a token-bucket rate limit and a cap on queued jobs.

Both are checked before a request's body is validated or a map decoded, so a key over
its share costs the service almost nothing. The bucket lives in this process's memory
(one API process per database in local mode; with several API processes each enforces
the rate on its own share of requests); the cap counts the key's queued jobs in the
database (indexed by owner), so it holds across processes and restarts.
"""

from __future__ import annotations

import time
from typing import Any

from ..errors import QuotaExceeded, RateLimited
from .auth import Caller

__all__ = ["TokenBuckets", "quota", "rate_limit"]


class TokenBuckets:
    """One bucket per key: ``rate`` tokens a second, holding at most ``max(1, rate)``."""

    def __init__(self) -> None:
        self._buckets: dict[str, tuple[float, float]] = {}

    def take(self, name: str, rate: float, now: float | None = None) -> float:
        """Take one token: 0.0 if there was one, else the seconds until there is."""
        now = time.monotonic() if now is None else now
        burst = max(1.0, rate)
        tokens, at = self._buckets.get(name, (burst, now))
        tokens = min(burst, tokens + (now - at) * rate)
        if tokens >= 1.0:
            self._buckets[name] = (tokens - 1.0, now)
            return 0.0
        self._buckets[name] = (tokens, now)
        return (1.0 - tokens) / rate


def rate_limit(state: Any, caller: Caller) -> None:
    """429 ``rate_limited`` (with ``Retry-After``) when the key's bucket is empty."""
    if caller.name is not None and caller.rate is not None:
        buckets: TokenBuckets | None = getattr(state, "buckets", None)
        if buckets is None:
            buckets = state.buckets = TokenBuckets()
        wait_s = buckets.take(caller.name, caller.rate)
        if wait_s > 0:
            raise RateLimited(
                f"key {caller.name!r} may submit {caller.rate:g} requests a second",
                retry_after_s=state.settings.retry_after(wait_s),
            )


async def quota(state: Any, caller: Caller, jobs: int) -> None:
    """429 ``quota_exceeded`` when ``jobs`` more would pass the key's queued-jobs cap."""
    if caller.name is not None and caller.max_queued is not None:
        # the database first, then the pool: a job that starts or ends in between is
        # counted once too often, never once too few (see the dispatcher's late claims)
        queued = await state.jobs.count_queued_by(caller.name)
        queued = max(0, queued - state.dispatcher.unclaimed_running(caller.name))
        queued += state.dispatcher.unstored_queued(caller.name)  # handed over, their rows not written yet
        if queued + jobs > caller.max_queued:
            raise QuotaExceeded(
                f"key {caller.name!r} has {queued} jobs queued; its cap is {caller.max_queued}",
                retry_after_s=state.settings.retry_after(),
                queued=queued,
                max_queued=caller.max_queued,
            )
