"""Prometheus metrics of one API process (``GET /metrics``, ``prometheus-client``).

Counts by status and algorithm are read from the database at scrape time (the database
is the source of truth, shared by every API and worker); timings and events are this
process's own: queue and planning time of the jobs it saw finish, lease expiries and
retries its sweeper and pool handled, and the latency of its group commits.
"""

from __future__ import annotations

from collections.abc import Iterable

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

from .jobs.records import JobRecord

__all__ = ["CONTENT_TYPE_LATEST", "Metrics"]

_TIME_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300)


class Metrics:
    """Every metric, on a registry of its own (one per app, so tests can build many)."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.jobs = Gauge("gridplan_jobs", "Jobs in the database by status and algorithm.", ["status", "algorithm"], registry=r)
        self.queue_depth = Gauge(
            "gridplan_queue_depth", "Jobs waiting for a worker, by priority (the local pool's own queue; with Celery, queued jobs in the database).", ["priority"], registry=r
        )
        self.queue_s = Histogram(
            "gridplan_job_queue_seconds", "From accepted to started, finished jobs.", ["algorithm"], buckets=_TIME_BUCKETS, registry=r
        )
        self.planning_s = Histogram(
            "gridplan_job_planning_seconds", "Planner time of finished jobs.", ["algorithm"], buckets=_TIME_BUCKETS, registry=r
        )
        self.finished = Counter("gridplan_jobs_finished", "Jobs seen finishing here.", ["status"], registry=r)
        self.lease_expiries = Counter("gridplan_lease_expiries", "Expired leases requeued or given up by this sweeper.", registry=r)
        self.retries = Counter("gridplan_job_retries", "Jobs run again after their worker was lost.", registry=r)
        self.given_up = Counter("gridplan_jobs_given_up", "Jobs failed after GRIDPLAN_MAX_ATTEMPTS runs.", registry=r)
        self.db_write_s = Histogram(
            "gridplan_db_write_seconds", "Duration of one group commit.", buckets=_TIME_BUCKETS, registry=r
        )
        self.db_batch = Histogram(
            "gridplan_db_commit_batch_size", "Operations per group commit.", buckets=(1, 2, 4, 8, 16, 32, 64, 128, 256), registry=r
        )
        self.storage_errors = Counter("gridplan_db_write_errors", "Writes refused by the database (locked, read-only, …).", registry=r)

    def on_commit(self, n: int, seconds: float) -> None:
        self.db_write_s.observe(seconds)
        self.db_batch.observe(n)

    def job_finished(self, rec: JobRecord) -> None:
        self.finished.labels(rec.status).inc()
        if rec.started_at is not None:
            self.queue_s.labels(rec.algorithm).observe(max(0.0, (rec.started_at - rec.created_at).total_seconds()))
        if rec.planning_s is not None:
            self.planning_s.labels(rec.algorithm).observe(rec.planning_s)

    def set_job_counts(self, counts: Iterable[tuple[str, str, int]]) -> None:
        self.jobs.clear()
        for status, algorithm, n in counts:
            self.jobs.labels(status, algorithm).set(n)

    def render(self) -> bytes:
        return generate_latest(self.registry)
