"""What the app holds while it runs: settings, store, job service, catalog, queue (one object)."""

from __future__ import annotations

from dataclasses import dataclass

from .jobs import JobService
from .maps.catalog import Catalog
from .metrics import Metrics
from .queue import JobQueue
from .settings import Settings
from .storage.writer import Store

__all__ = ["AppState"]


@dataclass
class AppState:
    settings: Settings
    store: Store
    jobs: JobService
    catalog: Catalog
    queue: JobQueue
    metrics: Metrics
