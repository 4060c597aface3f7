"""API keys in the database: create, list, revoke, read the live ones (only a hash is kept).

A key is ``gpk_`` + 40 random base62 characters (238 bits) + 6 base62 characters of the
CRC32 of those 40, as GitHub's tokens are: a mistyped or made-up key fails the checksum and
is refused without hashing or looking anything up, and secret scanners can recognise a key
by its shape. Keys made before (``gp_`` + 43 URL-safe characters, 256 bits) keep working.
Because a key is that random, one SHA-256 is enough to store it safely (no per-key salt or
slow hash to try against every row).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import re
import secrets
import zlib
from dataclasses import dataclass

from sqlalchemy import Connection, RowMapping, insert, select, update

from ..storage.models import ApiKeyRow, table_of, utcnow

__all__ = [
    "KeyInfo",
    "KeyNameTaken",
    "any_keys",
    "create_key",
    "hash_key",
    "list_keys",
    "live_keys",
    "lookup",
    "new_key",
    "plausible",
    "revoke_key",
]

KEYS = table_of(ApiKeyRow)
PREFIX = "gpk_"
RANDOM_CHARS = 40
CHECK_CHARS = 6
BASE62 = "0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
_NEW_RE = re.compile(rf"^{PREFIX}[0-9A-Za-z]{{{RANDOM_CHARS + CHECK_CHARS}}}$")
_OLD_RE = re.compile(r"^gp_[A-Za-z0-9_-]{43}$")
"""The shape of the keys made before the checksum (``gp_`` + ``secrets.token_urlsafe(32)``)."""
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


def _base62(n: int, width: int) -> str:
    out = []
    for _ in range(width):
        n, r = divmod(n, 62)
        out.append(BASE62[r])
    return "".join(reversed(out))


def _checksum(random_part: str) -> str:
    return _base62(zlib.crc32(random_part.encode("ascii")), CHECK_CHARS)


def new_key() -> str:
    """A fresh key: prefix, 40 random base62 characters, their CRC32 in 6 base62 characters."""
    random_part = "".join(secrets.choice(BASE62) for _ in range(RANDOM_CHARS))
    return PREFIX + random_part + _checksum(random_part)


def plausible(key: str) -> bool:
    """Could this be a key we made: a new key with a right checksum, or an old key's shape?

    False for all but one in 2**32 random strings of the new shape, at the cost of a CRC32
    of 40 bytes; old-shape keys carry no checksum and are told apart by the live-key set.
    """
    if _NEW_RE.match(key):
        body = key[len(PREFIX) :]
        return _checksum(body[:RANDOM_CHARS]) == body[RANDOM_CHARS:]
    return _OLD_RE.match(key) is not None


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
    key = new_key()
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


def live_keys(conn: Connection) -> dict[str, KeyInfo]:
    """Every live key by hash: what the authenticator holds in memory (one read a second)."""
    rows = conn.execute(select(KEYS).where(KEYS.c.revoked_at.is_(None))).mappings().all()
    return {r["key_hash"]: _info(r) for r in rows}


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
