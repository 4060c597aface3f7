"""Prepared meshes, cached per process: one per map content and clearance, LRU bounded in MB.

Keyed by :attr:`Geometry.content_key`, like :mod:`planners.anyangle.visgraph`'s cache, without
its resumable builds: a mesh builds in linear time, about as fast as one grid Dijkstra
(``docs/algorithms.md``, ``exact``), so a query can always afford to wait for it.
"""

from __future__ import annotations

import threading

from ...geometry import Geometry
from ...support.lru import LRU, info_mb
from .mesh import Mesh, build_mesh
from .repair import repair_mesh

__all__ = ["cache_info", "cached", "clear_cache", "prepare", "prepare_from", "set_cache_limit_mb"]

DEFAULT_CACHE_MB = 512.0

_lock = threading.Lock()
_cache: LRU[tuple[str, float], Mesh] = LRU(max_bytes=DEFAULT_CACHE_MB * 2**20)


def set_cache_limit_mb(mb: float) -> None:
    """Bound the cache (megabytes); 0 keeps nothing (every call builds)."""
    with _lock:
        _cache.set_limits(max_bytes=float(mb) * 2**20)


def clear_cache() -> None:
    with _lock:
        _cache.clear()


def cache_info() -> dict[str, float]:
    with _lock:
        return info_mb(_cache)


def cached(geo: Geometry) -> Mesh | None:
    """The cached mesh of ``geo``'s map and clearance, or None (nothing is built)."""
    with _lock:
        return _cache.get(geo.content_key)


def prepare(geo: Geometry) -> Mesh:
    """The mesh of ``geo``'s map and clearance, built on first use and cached.

    The geometry then answers connectivity from the mesh's polygons (:meth:`Geometry.share_regions`)."""
    return _prepared(geo, None)


def prepare_from(parent: Geometry, geo: Geometry, cells: tuple[int, int, int, int] | None = None) -> Mesh:
    """:func:`prepare` for a changed map: when ``parent``'s mesh (the map before the change, same
    size and clearance) is cached, ``geo``'s is repaired from it locally (:mod:`.repair`),
    else built. The answers are those of a full build either way. ``cells`` ``(x0, y0, x1, y1)``:
    a box holding every cell that differs from ``parent`` (see :func:`~.repair.repair_mesh`)."""
    return _prepared(geo, parent, cells)


def _prepared(geo: Geometry, parent: Geometry | None, cells: tuple[int, int, int, int] | None = None) -> Mesh:
    key = geo.content_key
    with _lock:
        mesh = _cache.get(key)
        old = None if mesh is not None or parent is None else _cache.get(parent.content_key)
    if mesh is None:
        mesh = build_mesh(geo) if old is None else repair_mesh(old, geo, cells)
        with _lock:
            _cache.put(key, mesh, mesh.nbytes)
    geo.share_regions(mesh.rect_poly, mesh.pcomp)
    return mesh
