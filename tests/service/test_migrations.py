"""The Alembic chain: an empty database goes up to head and back down, and head matches the models."""

from __future__ import annotations

from pathlib import Path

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
