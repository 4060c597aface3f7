"""Job queue backends, chosen by ``GRIDPLAN_QUEUE``: ``local`` (a process pool in the
API process) or ``celery`` (``gridplan worker`` processes on any machine, via a broker)."""

from __future__ import annotations

from collections.abc import Callable

from ..jobs import JobService
from ..maps.packing import PackedMap
from ..settings import Settings
from .base import JobQueue, Reservation

__all__ = ["JobQueue", "Reservation", "create_queue"]


def create_queue(settings: Settings, jobs: JobService, find_map: Callable[[str], PackedMap | None]) -> JobQueue:
    """The backend named by ``settings.queue``."""
    if settings.queue == "local":
        from .local import LocalQueue

        return LocalQueue(settings, jobs, find_map)
    if settings.queue == "celery":
        from .celery import CeleryQueue

        return CeleryQueue(settings, jobs, find_map)
    raise RuntimeError(f"GRIDPLAN_QUEUE={settings.queue!r} is not available in this version; use 'local'")
