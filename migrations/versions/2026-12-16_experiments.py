"""experiments, and jobs.experiment_id: runs over configurations and seeds

An experiment stores its definition; its jobs point back to it, so its progress and
statistics are always computed from the stored jobs (and survive a restart).

Revision ID: 0005_experiments
Revises: 0004_frames
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005_experiments"
down_revision: str | None = "0004_frames"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "experiments",
        sa.Column("id", sa.String(length=36), nullable=False),
        sa.Column("definition", sa.JSON(), nullable=False),
        sa.Column("map_id", sa.String(length=64), nullable=False),
        sa.Column("total_jobs", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("cancelled_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(["map_id"], ["maps.id"], name="fk_experiments_map_id_maps"),
        sa.PrimaryKeyConstraint("id", name="pk_experiments"),
    )
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("experiment_id", sa.String(length=36), nullable=True))
        batch.create_foreign_key("fk_jobs_experiment_id_experiments", "experiments", ["experiment_id"], ["id"])
        batch.create_index("ix_jobs_experiment_id", ["experiment_id"])


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_index("ix_jobs_experiment_id")
        batch.drop_constraint("fk_jobs_experiment_id_experiments", type_="foreignkey")
        batch.drop_column("experiment_id")
    op.drop_table("experiments")
