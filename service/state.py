"""What the app holds while it runs (one object, ``app.state.gridplan``)."""

from __future__ import annotations

from dataclasses import dataclass

from .jobs.admission import Admission
from .jobs.dispatch import Dispatcher
from .jobs.intake import Context
from .jobs.service import JobService
from .maps.catalog import Catalog
from .metrics import Metrics
from .settings import Settings
from .storage.writer import Store

__all__ = ["AppState"]


@dataclass
class AppState:
    settings: Settings
    store: Store
    jobs: JobService
    catalog: Catalog
    dispatcher: Dispatcher
    admission: Admission
    metrics: Metrics
    intake: Context
    """What a kind's validation reads (settings and maps)."""
