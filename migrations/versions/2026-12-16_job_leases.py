"""jobs.worker_id, lease_expires_at, dispatched_at: leases held in the database

A running job is held by one worker until ``lease_expires_at``; its worker renews the
lease, and a sweeper anywhere requeues a job whose lease ran out. ``dispatched_at`` is
NULL for a queued job no backend holds (e.g. accepted while the broker was down), so a
sweeper hands it over again.

Revision ID: 0003_leases
Revises: 0002
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003_leases"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("worker_id", sa.String(length=128), nullable=True))
        batch.add_column(sa.Column("lease_expires_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("dispatched_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("dispatched_at")
        batch.drop_column("lease_expires_at")
        batch.drop_column("worker_id")
