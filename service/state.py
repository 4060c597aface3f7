"""What the app holds while it runs: settings, store, job service, catalog, queue (one object)."""

from __future__ import annotations

from dataclasses import dataclass

from .catalog import Catalog
from .jobs import JobService
from .metrics import Metrics
from .queue import JobQueue
from .settings import Settings
from .store import Store

__all__ = ["AppState"]


@dataclass
class AppState:
    settings: Settings
    store: Store
    jobs: JobService
    catalog: Catalog
    queue: JobQueue
    metrics: Metrics
