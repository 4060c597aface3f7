"""map_layers.levels and map_layers.speeds: speed layers from a Nav2 speed filter mask

A speed mask gives each cell its own limit (Nav2's ``base + multiplier·value``). The layer
keeps its distinct limits in ``speeds`` (fractions of full speed, level 1 first) and, in
``levels``, each cell's level (zlib-compressed bytes, row-major, the map's size; 0: no
limit). Zone layers leave both null. A downgrade drops the columns and with them the
masks' limits: such a layer would then read as a speed zone without a limit, so the
downgrade deletes speed layers that have levels.

Revision ID: 0011_speed_masks
Revises: 0010_map_layers
Create Date: 2026-12-24
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011_speed_masks"
down_revision: str | None = "0010_map_layers"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("map_layers") as batch:
        batch.add_column(sa.Column("levels", sa.LargeBinary(), nullable=True))
        batch.add_column(sa.Column("speeds", sa.JSON(), nullable=True))


def downgrade() -> None:
    op.execute("DELETE FROM map_layers WHERE levels IS NOT NULL")
    with op.batch_alter_table("map_layers") as batch:
        batch.drop_column("speeds")
        batch.drop_column("levels")
