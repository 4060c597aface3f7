"""Which sections exist: the planner sections, then the service and Celery ones when written.

A contributor adds a section by writing a module here with a ``SECTIONS`` list of
:class:`~bench.record.SectionSpec` (for the service issue: ``bench/service.py``; for the
scale-out issue: ``bench/celery.py``) and naming it in :data:`PROVIDERS`. A provider that
does not import yet shows up in the report as a visible "not available" note.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from .record import SectionSpec

__all__ = ["PROVIDERS", "Provider", "load"]


@dataclass(frozen=True)
class Provider:
    module: str
    title: str
    """What the report says is missing when the module is absent."""


PROVIDERS: tuple[Provider, ...] = (
    Provider("bench.planners", "Planner benchmarks (issue 2)"),
    Provider("bench.service", "Service benchmark: POST /plan throughput and latency (issue 3)"),
    Provider("bench.celery", "Scale-out benchmark: Celery workers vs the local pool (issue 5)"),
    Provider("bench.recovery", "Recovery after faults (issue 9)"),
    Provider("bench.rosmaps", "ROS maps and 4096² maps through the service (issue 8)"),
    Provider("bench.auth", "API keys and fair shares (issue 10)"),
    Provider("bench.metaheuristics", "Enhanced MPSO* / MGA* against prepared exact (issue 11)"),
    Provider("bench.coldstart", "Fresh start of `gridplan serve` (issue 11)"),
    Provider("bench.hostile", "Hostile clients and the request guards (hardening)"),
    Provider("bench.fleet", "Fleet: batches, matrices and tours in one request (issue 22)"),
    Provider("bench.fleethot", "Fleet hot path: plans by map id on a warehouse (issue 22)"),
    Provider("bench.mapf", "Many robots: multi-agent path finding (issue 25)"),
    Provider("bench.vehicles", "Vehicles: Hybrid-A* with a turning radius and a footprint (issue 26)"),
    Provider("bench.robots", "Robots: Nav2 costs (issue 23)"),
    Provider("bench.changes", "Maps that change: versions by PATCH (issue 24)"),
    Provider("bench.disc", "Robots: round robots (issue 23 item 1)"),
    Provider("bench.layers", "Map layers: keepout zones and obstacles (issue 24 item 2)"),
)


def load() -> tuple[list[SectionSpec], dict[str, str]]:
    """All sections in report order, and ``{provider title: why it is missing}``."""
    sections: list[SectionSpec] = []
    missing: dict[str, str] = {}
    for prov in PROVIDERS:
        try:
            mod = importlib.import_module(prov.module)
        except ModuleNotFoundError as exc:
            if exc.name == prov.module:
                missing[prov.title] = f"`{prov.module.replace('.', '/')}.py` is not written yet"
                continue
            missing[prov.title] = f"`{prov.module}` does not import: {exc}"
            continue
        except Exception as exc:  # noqa: BLE001
            missing[prov.title] = f"`{prov.module}` does not import: {type(exc).__name__}: {exc}"
            continue
        sections.extend(getattr(mod, "SECTIONS", []))
    return sections, missing
