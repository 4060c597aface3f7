"""Job queue backends, chosen by ``GRIDPLAN_QUEUE`` (the seam is :mod:`.base`).

``local``: a process pool inside the API process; ``celery``: ``gridplan worker``
processes on any machine, through a broker; ``memory``: threads inside the API process
(tests, and small deployments that want no child processes). A backend is registered by
its line in :data:`BACKENDS`.
"""

from __future__ import annotations

import importlib

from ..settings import Settings
from .base import Events, Handover, QueueBackend, QueueStatus

__all__ = ["BACKENDS", "Events", "Handover", "QueueBackend", "QueueStatus", "create_backend"]

BACKENDS: dict[str, str] = {
    "local": "service.queue.local:LocalQueue",
    "celery": "service.queue.celery:CeleryQueue",
    "memory": "service.queue.memory:MemoryQueue",
}
"""Backend name to ``module:class`` (imported only when chosen: Celery is an optional extra)."""


def create_backend(settings: Settings) -> QueueBackend:
    """The backend named by ``settings.queue``."""
    try:
        module, _, cls = BACKENDS[settings.queue].partition(":")
    except KeyError:
        raise RuntimeError(f"GRIDPLAN_QUEUE={settings.queue!r} is not a backend of this version") from None
    backend: QueueBackend = getattr(importlib.import_module(module), cls)(settings)
    return backend
