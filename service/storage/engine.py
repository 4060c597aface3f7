"""Database engine: SQLite in WAL mode by default, any SQLAlchemy URL by setting."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url

__all__ = ["ensure_sqlite_dir", "make_engine"]


log = logging.getLogger("gridplan.db")

def ensure_sqlite_dir(url: str) -> None:
    """Create the directory of a file-backed SQLite database (``./var`` by default)."""
    u = make_url(url)
    if (
        u.get_backend_name() == "sqlite"
        and u.database
        and u.database != ":memory:"
        and not u.database.startswith("file:")
    ):
        Path(u.database).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)


def make_engine(
    url: str, *, sqlite_synchronous: str = "FULL", busy_timeout_s: float = 30.0, **kwargs: Any
) -> Engine:
    """An engine for ``url``, durable by default: a commit is on disk when it returns.

    SQLite: WAL (readers run beside the one writer), ``synchronous=FULL`` (the WAL is
    fsync'd at every commit; the writer's group commit shares that fsync among many
    jobs), a bounded busy timeout and foreign keys. PostgreSQL: ``synchronous_commit``
    forced on, whatever the server's default.
    """
    u = make_url(url)
    if u.get_backend_name() != "sqlite":
        engine = create_engine(url, pool_pre_ping=True, **kwargs)
        if u.get_backend_name() == "postgresql":

            @event.listens_for(engine, "connect")
            def _durable(dbapi_conn: Any, _record: Any) -> None:
                autocommit = getattr(dbapi_conn, "autocommit", None)
                cur = dbapi_conn.cursor()
                cur.execute("SET synchronous_commit TO on")
                cur.close()
                if autocommit is False:
                    dbapi_conn.commit()

        return engine
    ensure_sqlite_dir(url)
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": busy_timeout_s}, **kwargs)
    busy_ms = int(busy_timeout_s * 1000)

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_conn: Any, _record: Any) -> None:
        cur = dbapi_conn.cursor()
        try:
            cur.execute("PRAGMA journal_mode=WAL")
        except Exception as exc:  # noqa: BLE001 - a read-only file: reads go on, writes answer 503
            log.warning("SQLite WAL mode not set (%r): the file may be read-only", exc)
        cur.execute(f"PRAGMA synchronous={sqlite_synchronous}")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute(f"PRAGMA busy_timeout={busy_ms}")
        cur.close()

    return engine
