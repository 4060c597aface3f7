"""A stored map for routes that change or extend it (versions, layers): memory first, else the database."""

from __future__ import annotations

from fastapi.concurrency import run_in_threadpool

from ...errors import NotFound
from ...maps.packing import PackedMap
from ..deps import StateDep

__all__ = ["stored_map"]


async def stored_map(map_id: str, state: StateDep) -> PackedMap:
    """A map that is in the database (a version's parent must be): memory first, else a read."""
    catalog = state.catalog
    if catalog.is_persisted(map_id):
        packed = await run_in_threadpool(catalog.find, map_id)
        if packed is not None:
            return packed
    found = await run_in_threadpool(state.store.get_map, map_id)
    if found is None:
        raise NotFound(f"no map with id {map_id!r}")
    catalog.remember(found[0])
    catalog.mark_persisted(map_id)
    return found[0]
