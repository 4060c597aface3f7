"""The authenticator on a real SQLite database: the live keys are read at most once per TTL
whatever keys requests present (random ones of either shape included), revocation is
honoured within the TTL, and keys made before the checksum keep working."""

from __future__ import annotations

import asyncio
import secrets
import time
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import event, insert

from service.errors import Unauthorized
from service.guards import auth
from service.guards.auth import Authenticator
from service.guards.keys import KEYS, create_key, hash_key, new_key, plausible, revoke_key
from service.settings import Settings
from service.storage import migrate
from service.storage.engine import make_engine
from service.storage.models import utcnow
from service.storage.writer import Store


def old_style_key(conn: Any, name: str) -> str:
    """A key made the way ``gridplan keys create`` made them before the checksum."""
    key = "gp_" + secrets.token_urlsafe(32)
    conn.execute(insert(KEYS).values(name=name, key_hash=hash_key(key), admin=False, created_at=utcnow()))
    return key


@pytest.fixture
def keyed(tmp_path: Path) -> Any:
    url = f"sqlite:///{tmp_path / 'auth.db'}"
    migrate.upgrade(url)
    engine = make_engine(url)
    with engine.begin() as conn:
        key = create_key(conn, "alice")
        old = old_style_key(conn, "olga")
    reads: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def _count(conn: Any, cursor: Any, statement: str, *a: Any) -> None:
        if "FROM api_keys" in statement:
            reads.append(statement)

    yield Authenticator(Settings(database_url=url, auth="required"), Store(engine)), key, old, engine, reads
    engine.dispose()


def test_new_keys_carry_a_checksum_that_refuses_typos() -> None:
    key = new_key()
    assert key.startswith("gpk_") and len(key) == 50 and plausible(key)
    for i in range(4, len(key)):  # every one-character typo past the prefix
        typo = key[:i] + ("a" if key[i] != "a" else "b") + key[i + 1 :]
        assert not plausible(typo), typo
    made_up = ["gpk_" + "".join(secrets.choice("abcdefXYZ0123") for _ in range(46)) for _ in range(20_000)]
    assert sum(map(plausible, made_up)) == 0  # 1 in 2**32 would pass
    assert plausible("gp_" + secrets.token_urlsafe(32))  # the old shape has no checksum to fail
    assert not plausible("gp_short") and not plausible("gpk_" + key[4:-1])


def test_reads_once_per_ttl_whatever_keys_come(keyed: Any) -> None:
    authn, key, old, _, reads = keyed

    async def run() -> float:
        t0 = time.monotonic()
        assert (await authn.caller(f"Bearer {key}")).name == "alice"
        assert (await authn.caller(f"Bearer {old}")).name == "olga"  # made before the checksum: still valid
        for _ in range(200):
            for bad in (new_key(), "gp_" + secrets.token_urlsafe(32), "gpk_" + secrets.token_hex(23)):
                with pytest.raises(Unauthorized):
                    await authn.caller(f"Bearer {bad}")
            await authn.caller(f"Bearer {key}")
        return time.monotonic() - t0

    elapsed = asyncio.run(run())
    assert len(reads) <= 1 + int(elapsed / auth.TTL_S), (len(reads), elapsed)


def test_concurrent_requests_share_one_read(keyed: Any) -> None:
    authn, key, _, _, reads = keyed

    async def run() -> None:
        callers = await asyncio.gather(*(authn.caller(f"Bearer {key}") for _ in range(100)))
        assert {c.name for c in callers} == {"alice"}

    asyncio.run(run())
    assert len(reads) == 1


def test_revocation_and_new_keys_within_the_ttl(keyed: Any) -> None:
    authn, key, _, engine, _ = keyed

    async def until(ok: bool, header: str) -> float:
        t0 = time.monotonic()
        while True:
            try:
                await authn.caller(header)
                if ok:
                    return time.monotonic() - t0
            except Unauthorized:
                if not ok:
                    return time.monotonic() - t0
            await asyncio.sleep(0.02)

    async def run() -> None:
        assert (await authn.caller(f"Bearer {key}")).name == "alice"
        with engine.begin() as conn:
            assert revoke_key(conn, "alice")
            fresh = create_key(conn, "bert")
        assert await until(False, f"Bearer {key}") <= auth.TTL_S + 0.5
        assert await until(True, f"Bearer {fresh}") <= auth.TTL_S + 0.5

    asyncio.run(run())
