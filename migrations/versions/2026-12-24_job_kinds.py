"""jobs.kind and jobs.inputs: one table for every kind of job

A job has a kind (``plan`` for every job before this revision). A plan's inputs keep their
columns (``algorithm``, ``variant``, ``params``, ``clearance``, ``start_*``, ``goal_*``);
another kind stores what has no column in ``inputs`` (JSON), so those columns become
nullable. A downgrade drops the jobs of other kinds, which the old schema cannot hold.

Revision ID: 0008_job_kinds
Revises: 0007_experiment_owner
Create Date: 2026-12-24
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008_job_kinds"
down_revision: str | None = "0007_experiment_owner"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

PLAN_COLUMNS = (
    ("algorithm", sa.String(length=32)),
    ("params", sa.JSON()),
    ("start_x", sa.Float()),
    ("start_y", sa.Float()),
    ("goal_x", sa.Float()),
    ("goal_y", sa.Float()),
    ("clearance", sa.Float()),
)


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("kind", sa.String(length=16), nullable=False, server_default="plan"))
        batch.add_column(sa.Column("inputs", sa.JSON(), nullable=True))
        for name, type_ in PLAN_COLUMNS:
            batch.alter_column(name, existing_type=type_, nullable=True)


def downgrade() -> None:
    op.execute("DELETE FROM jobs WHERE kind <> 'plan'")
    with op.batch_alter_table("jobs") as batch:
        for name, type_ in PLAN_COLUMNS:
            batch.alter_column(name, existing_type=type_, nullable=False)
        batch.drop_column("inputs")
        batch.drop_column("kind")
