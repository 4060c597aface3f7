"""Idempotent retries (Stripe semantics): ``Idempotency-Key`` on job-creating POSTs.

The first request with a key stores ``(caller, key) -> (hash of the request, job id)`` in
the transaction that stores its job; a retry with the same key and body gets that job
back, the same key with another body is 422 ``idempotency_conflict``. Keys are scoped to
the API key that sent them and kept ``TTL`` (24 h). Concurrent duplicates race on the
table's primary key: the insert is ON CONFLICT DO NOTHING, so exactly one of them
stores a job and the others read its id, in every backend.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import re
import time
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, delete, insert, select
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert

from ..errors import IdempotencyConflict, InvalidIdempotencyKey
from ..storage.models import IdempotencyRow, table_of, utcnow

__all__ = [
    "TTL",
    "IdemKey",
    "PurgeClock",
    "claim",
    "from_header",
    "lookup",
    "purge",
    "request_hash",
]

TABLE = table_of(IdempotencyRow)
TTL = dt.timedelta(hours=24)
MAX_KEY_CHARS = 255
KEY_PATTERN = rf"^[\x21-\x7e](?:[\x20-\x7e]{{0,{MAX_KEY_CHARS - 2}}}[\x21-\x7e])?$"
"""1-255 visible ASCII characters (inner spaces allowed): what the header's schema declares
and what :func:`from_header` accepts, the same rule (a UUID fits; so does any sane key)."""
_KEY_RE = re.compile(KEY_PATTERN)


@dataclass(frozen=True, slots=True)
class IdemKey:
    """One request's idempotency key, its caller (``""``: no API key) and request hash."""

    owner: str
    key: str
    request_hash: str


def request_hash(route: str, payload: Any) -> str:
    """SHA-256 of the route and its canonical JSON payload (key order does not matter)."""
    text = json.dumps([route, payload], sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def from_header(value: str | None, owner: str | None, route: str, payload: Any) -> IdemKey | None:
    if value is None:
        return None
    if not _KEY_RE.match(value):
        raise InvalidIdempotencyKey(
            f"Idempotency-Key must be 1-{MAX_KEY_CHARS} visible ASCII characters",
            details={"parameter": "Idempotency-Key"},
        )
    return IdemKey(owner or "", value, request_hash(route, payload))


def _insert_ignore(conn: Connection, values: dict[str, Any]) -> bool:
    name = conn.dialect.name
    if name == "postgresql":  # psycopg may report rowcount -1: ask for the inserted row instead
        pg = pg_insert(TABLE).values(**values).on_conflict_do_nothing(index_elements=["owner", "key"])
        return conn.execute(pg.returning(TABLE.c.key)).first() is not None
    if name == "sqlite":
        lite = sqlite_insert(TABLE).values(**values).on_conflict_do_nothing(index_elements=["owner", "key"])
        return bool(conn.execute(lite).rowcount)
    conn.execute(insert(TABLE).values(**values))  # pragma: no cover - the two supported backends
    return True


def claim(conn: Connection, idem: IdemKey, ref: str, now: dt.datetime) -> str | None:
    """Take the key for ``ref`` (a new job id) in this transaction: None if taken now (go
    on), else the ``ref`` stored by the first request (a retry); 422 if its body differs."""
    where = (TABLE.c.owner == idem.owner, TABLE.c.key == idem.key)
    conn.execute(delete(TABLE).where(*where, TABLE.c.created_at < now - TTL))
    values = {"owner": idem.owner, "key": idem.key, "request_hash": idem.request_hash, "ref": ref, "created_at": now}
    if _insert_ignore(conn, values):
        return None
    row = conn.execute(select(TABLE.c.request_hash, TABLE.c.ref).where(*where)).first()
    if row is None:  # pragma: no cover - expired and deleted between the two statements
        return None
    return _earlier(row, idem)


def _earlier(row: Any, idem: IdemKey) -> str:
    """The earlier request's ``ref`` if it had this body, else 422 ``idempotency_conflict``."""
    if row[0] != idem.request_hash:
        raise IdempotencyConflict(
            "this Idempotency-Key was used with another request body; use a new key for a new request"
        )
    return str(row[1])


def lookup(conn: Connection, idem: IdemKey, now: dt.datetime) -> str | None:
    """The ``ref`` of an unexpired earlier request with this key (422 if its body
    differs), else None. A read only: a cheap early answer for retries (``/scen`` skips
    its quota for them); :func:`claim` in the storing transaction still decides races."""
    where = (TABLE.c.owner == idem.owner, TABLE.c.key == idem.key, TABLE.c.created_at >= now - TTL)
    row = conn.execute(select(TABLE.c.request_hash, TABLE.c.ref).where(*where)).first()
    return None if row is None else _earlier(row, idem)


def purge(conn: Connection, now: dt.datetime | None = None) -> int:
    """Drop keys older than ``TTL`` (the sweepers' housekeeping; a late retry of an
    expired key is a new request either way, :func:`claim` deletes it first)."""
    cutoff = (now or utcnow()) - TTL
    return int(conn.execute(delete(TABLE).where(TABLE.c.created_at < cutoff)).rowcount or 0)


class PurgeClock:
    """Whether a sweep should also purge: at most once every ``interval_s`` (the first
    sweep does). Every API process and worker purges on its own clock; purges are plain
    DELETEs of expired rows, so running them concurrently is harmless."""

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._next = 0.0

    def due(self, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        if now < self._next:
            return False
        self._next = now + self.interval_s
        return True
