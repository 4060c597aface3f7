"""SQL of map versions: store a version with its parent in one transaction, read a lineage.

A version is a row of ``maps`` whose ``parent_id`` names the map it was made from. The
lineage of a map is read with two recursive CTEs (up to the root, down through every
descendant), the same SQL on SQLite and PostgreSQL, without the grids' bytes.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, Integer, literal_column, select

from ..guards.idempotency import IdemKey, claim
from ..jobs import repository as repo
from ..maps.packing import PackedMap
from .models import MapRow, table_of

__all__ = ["MAX_LINEAGE", "Stored", "VersionRow", "lineage", "store_version", "version_of"]

MAPS = table_of(MapRow)
MAX_LINEAGE = 10_000
"""Versions one lineage read returns at most (ancestors first, then the oldest descendants)."""


@dataclass(frozen=True)
class VersionRow:
    id: str
    parent_id: str | None
    created_at: dt.datetime
    blocked_cells: int
    change: dict[str, Any] | None
    depth: int
    """Steps from the asked map: negative for ancestors, 0 for itself, positive for descendants."""


@dataclass(frozen=True)
class Stored:
    """What storing a version found: whether this call created the row, and the row's own lineage."""

    map_id: str
    created: bool
    created_at: dt.datetime
    parent_id: str | None
    change: dict[str, Any] | None


def version_of(conn: Connection, map_id: str) -> tuple[dt.datetime, str | None, dict[str, Any] | None] | None:
    """A stored map's ``(created_at, parent_id, change)``, or None if no such map."""
    row = conn.execute(select(MAPS.c.created_at, MAPS.c.parent_id, MAPS.c.change).where(MAPS.c.id == map_id)).first()
    return None if row is None else (row[0], row[1], row[2])


def store_version(
    conn: Connection,
    pm: PackedMap,
    parent_id: str,
    change: dict[str, Any],
    idem: IdemKey | None,
    now: dt.datetime,
) -> Stored:
    """Claim the idempotency key (if any) and insert the version unless its id is stored, in
    the caller's transaction: a refusal (``idempotency_conflict``) writes nothing.

    A retry with the same key has the same body, hence the same id (the id is a function of
    the parent's content and the change), so it finds the row the first request stored."""
    if idem is not None:
        claim(conn, idem, pm.id, now)
    created = repo.insert_map_ignore(conn, pm, parent_id=parent_id, change=change)
    row = conn.execute(select(MAPS.c.created_at, MAPS.c.parent_id, MAPS.c.change).where(MAPS.c.id == pm.id)).one()
    return Stored(pm.id, created, row[0], row[1], row[2])


_COLUMNS = (MAPS.c.id, MAPS.c.parent_id, MAPS.c.created_at, MAPS.c.blocked_cells, MAPS.c.change)


def lineage(conn: Connection, map_id: str, limit: int = MAX_LINEAGE) -> tuple[list[VersionRow], bool] | None:
    """The map's ancestors (root first), itself and its descendants (by creation), and whether
    the list was cut at ``limit``; None if no such map."""
    up = (
        select(MAPS.c.id, MAPS.c.parent_id, literal_column("0", Integer).label("depth"))
        .where(MAPS.c.id == map_id)
        .cte("up", recursive=True)
    )
    up = up.union_all(
        select(MAPS.c.id, MAPS.c.parent_id, (up.c.depth - 1).label("depth")).where(
            MAPS.c.id == up.c.parent_id, up.c.depth > -limit
        )
    )
    ups = (
        conn.execute(select(*_COLUMNS, up.c.depth).join(up, up.c.id == MAPS.c.id).order_by(up.c.depth)).mappings().all()
    )
    if not ups:
        return None
    down = (
        select(MAPS.c.id, literal_column("1", Integer).label("depth"))
        .where(MAPS.c.parent_id == map_id)
        .cte("down", recursive=True)
    )
    down = down.union_all(
        select(MAPS.c.id, (down.c.depth + 1).label("depth")).where(MAPS.c.parent_id == down.c.id, down.c.depth < limit)
    )
    room = max(0, limit - len(ups))
    downs = (
        conn.execute(
            select(*_COLUMNS, down.c.depth)
            .join(down, down.c.id == MAPS.c.id)
            .order_by(MAPS.c.created_at, MAPS.c.id)
            .limit(room + 1)
        )
        .mappings()
        .all()
    )
    truncated = len(downs) > room
    rows = [_row(r) for r in ups] + [_row(r) for r in downs[:room]]
    return rows, truncated


def _row(r: Any) -> VersionRow:
    return VersionRow(r["id"], r["parent_id"], r["created_at"], int(r["blocked_cells"]), r["change"], int(r["depth"]))
