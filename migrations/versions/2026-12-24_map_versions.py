"""maps.parent_id and maps.change: a map made by PATCH /maps/{id} names its parent and the change

A version is a map like any other (stored under the hash of its content), so its lineage
is two nullable columns on ``maps``: the id it was made from and the change as sent. Maps
stored before this revision (and every upload) are roots: both NULL. The parent is set
once, when the row is first written, so the lineage is a forest (a parent always exists
before its child: no cycle can form). ``parent_id`` is indexed (a map's children are one
lookup) but carries no foreign key: on SQLite adding one rebuilds the table, copying every
grid, and the writer only ever names a parent it has just read. A downgrade drops the columns and keeps every map.

Revision ID: 0009_map_versions
Revises: 0008_job_kinds
Create Date: 2026-12-24
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009_map_versions"
down_revision: str | None = "0008_job_kinds"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("maps") as batch:
        batch.add_column(sa.Column("parent_id", sa.String(length=64), nullable=True))
        batch.add_column(sa.Column("change", sa.JSON(), nullable=True))
    op.create_index("ix_maps_parent_id", "maps", ["parent_id"])


def downgrade() -> None:
    op.drop_index("ix_maps_parent_id", table_name="maps")
    # plain ALTER TABLE ... DROP COLUMN (SQLite 3.35+): a batch rebuild would drop the
    # maps table, which jobs and experiments reference
    op.drop_column("maps", "change")
    op.drop_column("maps", "parent_id")
