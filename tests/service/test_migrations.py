"""The Alembic chain: an empty database goes up to head and back down, and head matches the models."""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import create_engine, inspect

from service.storage import migrate
from service.storage.models import Base
from tests.support import APP_TABLES, table_names

ROOT = Path(__file__).resolve().parents[2]


def test_upgrade_to_head_then_downgrade_to_base(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'sub' / 'm.db'}"  # the directory is created on demand
    migrate.upgrade(url)
    assert table_names(url) == APP_TABLES
    engine = create_engine(url)
    with engine.connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"compare_type": True})
        assert ctx.get_current_revision() == ScriptDirectory.from_config(migrate.alembic_config(url)).get_current_head()
        assert compare_metadata(ctx, Base.metadata) == []  # the models and the migrations agree
    engine.dispose()
    migrate.downgrade(url, "base")
    assert table_names(url) == set()
    migrate.upgrade(url)  # and up again
    assert table_names(url) == APP_TABLES


def test_every_revision_steps_down_and_up(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'steps.db'}"
    script = ScriptDirectory.from_config(migrate.alembic_config(url))
    revisions = [r.revision for r in script.walk_revisions("base", "head")][::-1]
    assert revisions, "no migrations"
    for rev in revisions:
        migrate.upgrade(url, rev)
    for _ in revisions:
        migrate.downgrade(url, "-1")
    assert table_names(url) == set()


def test_migration_files_are_named_by_date_and_slug() -> None:
    names = [p.name for p in (ROOT / "migrations" / "versions").glob("*.py")]
    assert names and all(n[:4].isdigit() and n[4] == "-" and n[7] == "-" and n[10] == "_" for n in names), names


def test_experiments_stored_before_owners_upgrade_with_no_owner(tmp_path: Path) -> None:
    """A database at 0006 (experiments without owners) upgrades in place: its rows stay,
    with a NULL owner (admins only, as for jobs stored before keys); down again drops it."""
    from sqlalchemy import text

    url = f"sqlite:///{tmp_path / 'prev.db'}"
    migrate.upgrade(url, "0006_api_keys")
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO maps (id, width, height, blocked_cells, cells, created_at) "
                "VALUES ('m1', 1, 1, 0, x'00', '2026-12-16 00:00:00')"
            )
        )
        conn.execute(
            text(
                "INSERT INTO experiments (id, definition, map_id, total_jobs, created_at) "
                "VALUES ('e1', '{}', 'm1', 3, '2026-12-16 00:00:00')"
            )
        )
    engine.dispose()
    migrate.upgrade(url)
    engine = create_engine(url)
    assert "owner" in {c["name"] for c in inspect(engine).get_columns("experiments")}
    with engine.connect() as conn:
        assert conn.execute(text("SELECT id, total_jobs, owner FROM experiments")).all() == [("e1", 3, None)]
    engine.dispose()
    migrate.downgrade(url, "0006_api_keys")
    engine = create_engine(url)
    assert "owner" not in {c["name"] for c in inspect(engine).get_columns("experiments")}
    with engine.connect() as conn:
        assert conn.execute(text("SELECT id FROM experiments")).all() == [("e1",)]
    engine.dispose()


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_map_versions_upgrade_in_place_and_step_down_keeping_maps(tmp_path: Path, backend: str) -> None:
    """0009 on a database with maps and jobs (which reference them): the maps stay roots (no
    parent, no change), head matches the models, a version row fits, and down again keeps
    every map (SQLite: no table rebuild, which the jobs' foreign keys would forbid)."""
    from sqlalchemy import text

    from tests.conftest import drop_postgres_database, fresh_database_url

    url = fresh_database_url(tmp_path / "db", backend)
    try:
        migrate.upgrade(url, "0008_job_kinds")
        engine = create_engine(url)
        with engine.begin() as conn:
            conn.execute(text("INSERT INTO maps (id, width, height, blocked_cells, cells, created_at) "
                              "VALUES ('m1', 1, 1, 0, :c, '2026-12-24 00:00:00')"), {"c": b"\x00"})  # fmt: skip
            conn.execute(text("INSERT INTO jobs (id, status, kind, seed, map_id, timeout_s, attempts, created_at, priority) "
                              "VALUES ('j1', 'queued', 'plan', 1, 'm1', 1.0, 0, '2026-12-24 00:00:00', 'batch')"))  # fmt: skip
        engine.dispose()
        migrate.upgrade(url)
        engine = create_engine(url)
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(ctx, Base.metadata) == []
        with engine.begin() as conn:
            assert conn.execute(text("SELECT id, parent_id, change FROM maps")).all() == [("m1", None, None)]
            conn.execute(text("INSERT INTO maps (id, width, height, blocked_cells, cells, created_at, parent_id, change) "
                              "VALUES ('m2', 1, 1, 1, :c, '2026-12-24 00:00:01', 'm1', :ch)"),
                         {"c": b"\x80", "ch": '{"units": "cells", "changes": []}'})  # fmt: skip
            assert conn.execute(text("SELECT id FROM maps WHERE parent_id = 'm1'")).scalars().all() == ["m2"]
        assert "ix_maps_parent_id" in {ix["name"] for ix in inspect(engine).get_indexes("maps")}
        engine.dispose()
        migrate.downgrade(url, "0008_job_kinds")
        engine = create_engine(url)
        assert not {"parent_id", "change"} & {c["name"] for c in inspect(engine).get_columns("maps")}
        with engine.connect() as conn:
            assert sorted(conn.execute(text("SELECT id FROM maps")).scalars().all()) == ["m1", "m2"]
            assert conn.execute(text("SELECT map_id FROM jobs")).scalars().all() == ["m1"]
        engine.dispose()
    finally:
        if backend == "postgresql":
            drop_postgres_database(url)
