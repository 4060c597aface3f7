"""API keys in the database: create, list, revoke, look up (only a hash is kept).

A key is ``gp_`` + 43 URL-safe characters (256 random bits). Because it is that random,
one SHA-256 is enough to store it safely, and a request's key is found by an indexed
equality on its hash (no per-key salt or slow hash to try against every row).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import re
import secrets
from dataclasses import dataclass

from sqlalchemy import Connection, RowMapping, insert, select, update

from ..storage.models import ApiKeyRow, utcnow

__all__ = ["KeyInfo", "KeyNameTaken", "any_keys", "create_key", "hash_key", "list_keys", "lookup", "revoke_key"]

KEYS = ApiKeyRow.__table__
PREFIX = "gp_"
NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class KeyNameTaken(ValueError):
    """A key of that name exists already (revoked names stay taken: old jobs carry them)."""


@dataclass(frozen=True, slots=True)
class KeyInfo:
    """What the service knows about a key (never its text)."""

    name: str
    admin: bool = False
    rate: float | None = None
    max_queued: int | None = None
    created_at: dt.datetime | None = None
    revoked_at: dt.datetime | None = None


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8", "surrogatepass")).hexdigest()


def create_key(
    conn: Connection, name: str, *, admin: bool = False, rate: float | None = None, max_queued: int | None = None
) -> str:
    """Store a new key's hash; returns the key text (shown once, never stored)."""
    if not NAME_RE.match(name):
        raise ValueError("a key name is 1-64 letters, digits, '_', '.', '-' (starting with a letter or digit)")
    if rate is not None and rate <= 0:
        raise ValueError("--rate must be positive")
    if max_queued is not None and max_queued < 1:
        raise ValueError("--max-queued must be at least 1")
    if conn.execute(select(KEYS.c.name).where(KEYS.c.name == name)).first() is not None:
        raise KeyNameTaken(f"a key named {name!r} exists already")
    key = PREFIX + secrets.token_urlsafe(32)
    conn.execute(
        insert(KEYS).values(
            name=name, key_hash=hash_key(key), admin=admin, rate=rate, max_queued=max_queued, created_at=utcnow()
        )
    )
    return key


def revoke_key(conn: Connection, name: str) -> bool:
    """Revoke a live key; False if there is none of that name."""
    res = conn.execute(update(KEYS).where(KEYS.c.name == name, KEYS.c.revoked_at.is_(None)).values(revoked_at=utcnow()))
    return bool(res.rowcount)


def list_keys(conn: Connection) -> list[KeyInfo]:
    rows = conn.execute(select(KEYS).order_by(KEYS.c.created_at, KEYS.c.name)).mappings().all()
    return [_info(r) for r in rows]




def lookup(conn: Connection, key_hash: str) -> KeyInfo | None:
    """The live key with this hash, or None (unknown or revoked)."""
    row = (
        conn.execute(select(KEYS).where(KEYS.c.key_hash == key_hash, KEYS.c.revoked_at.is_(None))).mappings().first()
    )
    return None if row is None else _info(row)


def any_keys(conn: Connection) -> bool:
    """Does any live key exist (``GRIDPLAN_AUTH=auto`` then requires one)?"""
    return conn.execute(select(KEYS.c.name).where(KEYS.c.revoked_at.is_(None)).limit(1)).first() is not None


def _info(r: RowMapping) -> KeyInfo:
    return KeyInfo(
        name=r["name"],
        admin=bool(r["admin"]),
        rate=r["rate"],
        max_queued=r["max_queued"],
        created_at=r["created_at"],
        revoked_at=r["revoked_at"],
    )
