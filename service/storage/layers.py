"""SQL of map layers, and the API side's reader of them (:class:`LayerBook`).

A layer row is immutable once written (a DELETE removes it), so the API keeps decoded
layers by id and reads only the small columns to learn which still exist; a map's
ancestors (the versions it was made from, whose layers apply to it) never change either.
"""

from __future__ import annotations

import datetime as dt
import threading
from collections.abc import Callable, Sequence
from typing import Any

from sqlalchemy import Connection, delete, insert, select

from planners.support.lru import LRU

from ..guards.idempotency import IdemKey, claim
from ..maps.layers import Layer
from .models import LayerRow, MapRow, table_of

__all__ = [
    "MAX_ANCESTORS",
    "LayerBook",
    "ancestors",
    "costmap_blob",
    "delete_layer",
    "layers_by_id",
    "layers_of_maps",
    "store_layer",
]

LAYERS = table_of(LayerRow)
MAPS = table_of(MapRow)
MAX_ANCESTORS = 256
"""Versions up a lineage whose layers apply to a map (a longer lineage: the nearest ones)."""
_SMALL = [c for c in LAYERS.c if c.name not in ("cells", "levels")]
Blobs = tuple[bytes, bytes | None]
"""A layer's large columns: its packed cells and a speed mask's compressed levels."""


def store_layer(conn: Connection, row: dict[str, Any], idem: IdemKey | None) -> str:
    """Insert the layer (``row``: a ``map_layers`` row) unless the idempotency key already
    names one: the id stored (the earlier one for a retry)."""
    if idem is not None:
        earlier = claim(conn, idem, row["id"], row["created_at"])
        if earlier is not None:
            return earlier
    conn.execute(insert(LAYERS).values(**row))
    return str(row["id"])


def costmap_blob(conn: Connection, layer_id: str) -> bytes | None:
    """A costmap layer's stored values (None: no such layer)."""
    found = conn.execute(select(LAYERS.c.levels).where(LAYERS.c.id == layer_id)).scalar()
    return None if found is None else bytes(found)


def delete_layer(conn: Connection, layer_id: str) -> bool:
    return bool(conn.execute(delete(LAYERS).where(LAYERS.c.id == layer_id)).rowcount)


def layers_by_id(conn: Connection, ids: Sequence[str], cached: Callable[[str], Blobs | None]) -> list[Layer]:
    """The layers with these ids that exist (cells read only for those not in ``cached``)."""
    rows = conn.execute(select(*_SMALL).where(LAYERS.c.id.in_(list(ids)))).mappings().all()
    return _with_cells(conn, rows, cached)


def layers_of_maps(conn: Connection, map_ids: Sequence[str], cached: Callable[[str], Blobs | None]) -> list[Layer]:
    """Every layer posted on these maps, newest first."""
    q = select(*_SMALL).where(LAYERS.c.map_id.in_(list(map_ids))).order_by(LAYERS.c.created_at.desc(), LAYERS.c.id)
    return _with_cells(conn, conn.execute(q).mappings().all(), cached)


def _with_cells(conn: Connection, rows: Sequence[Any], cached: Callable[[str], Blobs | None]) -> list[Layer]:
    blobs = {r["id"]: cached(r["id"]) for r in rows}
    missing = [i for i, c in blobs.items() if c is None]
    if missing:
        q = select(LAYERS.c.id, LAYERS.c.cells, LAYERS.c.levels).where(LAYERS.c.id.in_(missing))
        for lid, data, levels in conn.execute(q):
            blobs[lid] = (bytes(data), None if levels is None else bytes(levels))
    return [_layer(r, b) for r in rows if (b := blobs.get(r["id"])) is not None]


def _layer(r: Any, blobs: Blobs) -> Layer:
    speeds = r["speeds"]
    return Layer(
        id=r["id"], map_id=r["map_id"], owner=r["owner"], kind=r["kind"], name=r["name"], cells=blobs[0],
        covered=r["covered"], speed=r["speed"], cost=r["cost"], definition=r["definition"],
        created_at=r["created_at"], expires_at=r["expires_at"], levels=blobs[1],
        speeds=None if speeds is None else tuple(float(v) for v in speeds),
    )


def ancestors(conn: Connection, map_id: str, limit: int = MAX_ANCESTORS) -> list[str]:
    """``map_id`` and the versions it was made from, nearest first (parents are set once)."""
    out = [map_id]
    while len(out) < limit:
        parent = conn.execute(select(MAPS.c.parent_id).where(MAPS.c.id == out[-1])).scalar()
        if parent is None or parent in out:
            break
        out.append(parent)
    return out


class LayerBook:
    """What the API reads of layers while validating a request (thread-safe)."""

    def __init__(self, read: Callable[..., Any]) -> None:
        self._read = read
        self._cells: LRU[str, Blobs] = LRU(256)
        self._decoded: LRU[str, Layer] = LRU(256)
        self._ancestors: LRU[str, list[str]] = LRU(1024)
        self._lock = threading.Lock()

    def _cached_cells(self, layer_id: str) -> Blobs | None:
        with self._lock:
            return self._cells.get(layer_id)

    def _keep(self, layers: list[Layer]) -> list[Layer]:
        """The same :class:`Layer` object per id while cached, so its decoded mask is kept too."""
        out = []
        with self._lock:
            for lyr in layers:
                known = self._decoded.get(lyr.id)
                if known is None or known != lyr:
                    self._decoded.put(lyr.id, lyr)
                    self._cells.put(lyr.id, (lyr.cells, lyr.levels))
                    known = lyr
                out.append(known)
        return out

    def ancestors(self, map_id: str) -> list[str]:
        with self._lock:
            found = self._ancestors.get(map_id)
        if found is None:
            found = self._read(ancestors, map_id)
            with self._lock:
                self._ancestors.put(map_id, found)
        return found

    def by_id(self, ids: Sequence[str]) -> list[Layer]:
        return self._keep(self._read(layers_by_id, ids, self._cached_cells))

    def of_map(self, map_id: str) -> list[Layer]:
        """Layers of the map and of the versions it was made from, newest first."""
        return self._keep(self._read(layers_of_maps, self.ancestors(map_id), self._cached_cells))

    def costmap_blob(self, layer_id: str) -> bytes | None:
        """A costmap layer's stored values, for the pool's workers (None: deleted)."""
        found = self.by_id([layer_id])
        return found[0].levels if found else None

    def forget(self, layer_id: str) -> None:
        with self._lock:
            self._decoded.pop(layer_id, None)
            self._cells.pop(layer_id, None)


def expires(now: dt.datetime, in_s: float | None, at: dt.datetime | None) -> dt.datetime | None:
    """A layer's expiry from the request's ``expires_in_s`` or ``expires_at``."""
    if in_s is not None:
        return now + dt.timedelta(seconds=float(in_s))
    if at is not None:
        return at if at.tzinfo is not None else at.replace(tzinfo=dt.UTC)
    return None
