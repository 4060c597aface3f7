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

__all__ = ["cache_info", "clear_cache", "prepare", "set_cache_limit_mb"]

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


def prepare(geo: Geometry) -> Mesh:
    """The mesh of ``geo``'s map and clearance, built on first use and cached."""
    key = geo.content_key
    with _lock:
        hit = _cache.get(key)
        if hit is not None:
            return hit
    mesh = build_mesh(geo)
    with _lock:
        _cache.put(key, mesh, mesh.nbytes)
    return mesh
