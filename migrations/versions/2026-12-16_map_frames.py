"""maps keep their frame and unknown cells; jobs keep the request's units and tolerances

Revision ID: 0004_frames
Revises: 0003_leases
Create Date: 2026-12-16

Every new column is nullable: maps and jobs stored before keep working (no frame,
every cell known, the request in cells).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004_frames"
down_revision: str | None = "0003_leases"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

MAP_COLUMNS = ("resolution", "origin_x", "origin_y", "origin_yaw", "unknown_cells", "source")


def upgrade() -> None:
    with op.batch_alter_table("maps") as batch:
        for name in ("resolution", "origin_x", "origin_y", "origin_yaw"):
            batch.add_column(sa.Column(name, sa.Float(), nullable=True))
        batch.add_column(sa.Column("unknown_cells", sa.LargeBinary(), nullable=True))
        batch.add_column(sa.Column("source", sa.String(length=32), nullable=True))
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("request", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("request")
    with op.batch_alter_table("maps") as batch:
        for name in reversed(MAP_COLUMNS):
            batch.drop_column(name)
