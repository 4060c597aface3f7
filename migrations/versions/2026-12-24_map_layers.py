"""map_layers: keepout zones, speed zones and temporary obstacles over a stored map

A layer names the map it was posted on, the key that posted it, its kind and the cells it
covers (packed bits, the map's size). A plan applies the layers it names; the map's own row
is never touched, so a layer can be removed (or expire) without a new version. A downgrade
drops the table; jobs keep the layer ids they used in their request.

Revision ID: 0010_map_layers
Revises: 0009_map_versions
Create Date: 2026-12-24
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010_map_layers"
down_revision: str | None = "0009_map_versions"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "map_layers",
        sa.Column("id", sa.String(length=40), nullable=False),
        sa.Column("map_id", sa.String(length=64), nullable=False),
        sa.Column("owner", sa.String(length=64), nullable=True),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("name", sa.String(length=128), nullable=True),
        sa.Column("cells", sa.LargeBinary(), nullable=False),
        sa.Column("covered", sa.Integer(), nullable=False),
        sa.Column("speed", sa.Float(), nullable=True),
        sa.Column("cost", sa.Float(), nullable=True),
        sa.Column("definition", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("expires_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(["map_id"], ["maps.id"], name="fk_map_layers_map_id_maps"),
        sa.PrimaryKeyConstraint("id", name="pk_map_layers"),
    )
    op.create_index("ix_map_layers_map_id", "map_layers", ["map_id"])


def downgrade() -> None:
    op.drop_index("ix_map_layers_map_id", table_name="map_layers")
    op.drop_table("map_layers")
