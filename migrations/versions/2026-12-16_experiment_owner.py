"""experiments.owner: the API key name that started an experiment (NULL: authentication off)

Experiments are isolated like jobs: another key's experiment is 404, an admin key sees
all. Experiments stored before this revision keep a NULL owner (only admins, or anyone
with authentication off, see them), as their jobs do.

Revision ID: 0007_experiment_owner
Revises: 0006_api_keys
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007_experiment_owner"
down_revision: str | None = "0006_api_keys"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("experiments") as batch:
        batch.add_column(sa.Column("owner", sa.String(length=64), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("experiments") as batch:
        batch.drop_column("owner")
