"""The authenticator's key cache on a real SQLite database: one read per key per TTL,
revocation within the TTL, and a flood of random keys cannot evict the live ones."""

from __future__ import annotations

import asyncio
import secrets
import time
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import event

from service.errors import Unauthorized
from service.guards import auth
from service.guards.auth import Authenticator
from service.guards.keys import create_key, revoke_key
from service.settings import Settings
from service.storage import migrate
from service.storage.engine import make_engine
from service.storage.writer import Store


@pytest.fixture
def keyed(tmp_path: Path) -> Any:
    url = f"sqlite:///{tmp_path / 'auth.db'}"
    migrate.upgrade(url)
    engine = make_engine(url)
    with engine.begin() as conn:
        key = create_key(conn, "alice")
    reads: list[str] = []

    @event.listens_for(engine, "before_cursor_execute")
    def _count(conn: Any, cursor: Any, statement: str, *a: Any) -> None:
        if "FROM api_keys" in statement:
            reads.append(statement)

    yield Authenticator(Settings(database_url=url, auth="required"), Store(engine)), key, engine, reads
    engine.dispose()


def test_one_read_per_key_per_ttl_and_revocation_within_it(keyed: Any) -> None:
    authn, key, engine, reads = keyed

    async def run() -> None:
        assert (await authn.caller(f"Bearer {key}")).name == "alice"
        assert len(reads) == 1
        for _ in range(50):
            await authn.caller(f"Bearer {key}")
        assert len(reads) == 1  # cached
        with engine.begin() as conn:
            assert revoke_key(conn, "alice")
        revoked_at = time.monotonic()
        while True:
            try:
                await authn.caller(f"Bearer {key}")
            except Unauthorized:
                break
            await asyncio.sleep(0.02)
        assert time.monotonic() - revoked_at <= auth.TTL_S + 0.5

    asyncio.run(run())


def test_a_flood_of_random_keys_does_not_evict_a_live_key(keyed: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    authn, key, _, reads = keyed
    monkeypatch.setattr(auth, "MAX_CACHED", 8)

    async def run() -> None:
        await authn.caller(f"Bearer {key}")
        for _ in range(3 * auth.MAX_CACHED):
            with pytest.raises(Unauthorized):
                await authn.caller(f"Bearer gp_{secrets.token_urlsafe(32)}")
        before = len(reads)
        assert (await authn.caller(f"Bearer {key}")).name == "alice"
        assert len(reads) == before  # still cached: the misses filled only their own cache
        assert len(authn._misses) <= auth.MAX_CACHED

    asyncio.run(run())
