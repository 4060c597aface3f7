"""Service settings, read from ``GRIDPLAN_*`` environment variables (pydantic-settings).

Every knob has an embedded default so that ``gridplan serve`` works on a fresh machine;
unsafe combinations are refused at start-up rather than discovered under load.
"""

from __future__ import annotations

import math
import os
import socket
from functools import lru_cache
from typing import Literal

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["BYTES_PER_CELL", "OTHER_FIELDS_BYTES", "Settings", "get_settings", "legal_body_bytes"]

BYTES_PER_CELL = 9
"""The most JSON text one cell of a legal map takes as encoders write it: ``[false], `` (a grid
one column wide, booleans, ``json.dumps`` separators). OccupancyGrid ``100, `` is 5, MovingAI 3."""
OTHER_FIELDS_BYTES = 1024 * 1024
"""What a request's fields other than its map may take (a plan's are a few hundred bytes)."""


def legal_body_bytes(max_cells: int) -> int:
    """The largest legal JSON body for a map of ``max_cells`` cells, other fields included."""
    return max_cells * BYTES_PER_CELL + OTHER_FIELDS_BYTES


def _default_workers() -> int:
    return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """All service settings; the environment variable is ``GRIDPLAN_`` + the upper-case name."""

    model_config = SettingsConfigDict(env_prefix="GRIDPLAN_", extra="ignore")

    database_url: str = Field("sqlite:///./var/gridplan.db", description="SQLAlchemy URL of the job database.")
    sqlite_synchronous: Literal["OFF", "NORMAL", "FULL"] = Field(
        "FULL",
        description="SQLite `synchronous` pragma (WAL mode): FULL fsyncs every (group) commit, so an answered job survives power loss; NORMAL only process crashes.",
    )
    queue: Literal["local", "celery", "memory"] = Field(
        "local",
        description=(
            "Job queue backend: `local` (a process pool inside the server), `celery` (`gridplan worker` processes "
            "through `GRIDPLAN_BROKER_URL`) or `memory` (threads inside the server: tests and tiny deployments)."
        ),
    )
    broker_url: str = Field(
        "redis://127.0.0.1:6379/0",
        description="Celery broker URL (queue `celery`): the API and every `gridplan worker` must use the same one.",
    )
    visibility_timeout_s: float = Field(
        300.0,
        gt=0,
        description="Queue `celery`: a job whose worker vanished is redelivered after this many seconds (keep it above GRIDPLAN_MAX_TIMEOUT_S).",
    )
    celery_in_flight: int | None = Field(
        None,
        ge=1,
        description=(
            "Queue `celery`: jobs of each priority this API process keeps sent to the broker and not finished "
            "(default: twice GRIDPLAN_WORKERS); the rest wait in the API in fair order (keys in turn), "
            "so one key's thousand jobs delay another key's next one by at most about this many."
        ),
    )
    cancel_poll_s: float = Field(
        0.5,
        gt=0,
        description="Queue `celery`: how often a running job checks the database for its cancel.",
    )
    workers: int = Field(
        default_factory=_default_workers,
        ge=1,
        le=256,
        description="Worker processes of the local pool (queue `celery`: the default concurrency of `gridplan worker`).",
    )
    queue_limit: int = Field(
        1000,
        ge=1,
        description="Jobs waiting for a worker before POST /plan answers 503 queue_full.",
    )
    retry_after_s: int = Field(
        1,
        ge=1,
        description=(
            "Retry-After seconds sent with every 429 and 503 (longer when the limit is known to free up later, "
            "e.g. a key's token bucket)."
        ),
    )
    max_cells: int = Field(4096 * 4096, ge=4, description="Largest map accepted, in cells (W x H).")
    max_body_bytes: int = Field(
        32 * 1024 * 1024, ge=1024, description="Largest request body accepted, in bytes (as sent, compressed or not)."
    )
    # Large maps (issue 8): compressed bodies and the per-worker map cache.
    max_inflated_bytes: int | None = Field(
        None,
        ge=1024,
        description=(
            "Largest request body after inflating `Content-Encoding: gzip`, in bytes (past it: 413). "
            "Default: the largest legal body for GRIDPLAN_MAX_CELLS (9 bytes a cell plus 1 MiB). Set it higher "
            "only for clients that pretty-print big maps: bodies are read as they arrive, so a larger limit "
            "costs CPU time per body, not memory."
        ),
    )
    map_cache_mb: float = Field(
        1024.0,
        gt=0,
        description="Memory each worker process may spend on cached maps and their geometry, in megabytes.",
    )
    max_experiment_jobs: int = Field(
        10_000, ge=2, description="Most jobs one experiment may hold (configurations x runs + 1 exact plan)."
    )
    default_timeout_s: float = Field(10.0, gt=0, description="Planning timeout when a request gives none.")
    max_timeout_s: float = Field(120.0, gt=0, description="Largest planning timeout a request may ask for.")
    default_wait_s: float = Field(10.0, ge=0, description="How long POST /plan waits for the job by default.")
    max_wait_s: float = Field(60.0, ge=0, description="Largest `?wait=` accepted.")
    kill_grace_s: float = Field(
        5.0,
        gt=0,
        description="A worker still busy this long after its job's deadline or cancel is killed.",
    )
    max_attempts: int = Field(
        3,
        ge=1,
        description="Runs of one job (restarts included) before it fails as `interrupted`.",
    )
    # -- job durability: leases, sweeper, storage bounds (issue 9) --
    lease_s: float = Field(
        15.0,
        gt=0,
        description="A running job's lease: its worker renews it every third of this; a job whose lease ran out is run again elsewhere.",
    )
    sweep_s: float | None = Field(
        None,
        gt=0,
        description="How often the API and every worker sweep for expired leases and unhanded jobs (default: a third of GRIDPLAN_LEASE_S).",
    )
    dispatch_timeout_s: float | None = Field(
        None,
        gt=0,
        description=(
            "Queue `celery`: a job sent to the broker that no worker claims within this many seconds (a message lost "
            "with a worker that had prefetched it) is sent again by any sweeper (default: GRIDPLAN_LEASE_S)."
        ),
    )
    idempotency_purge_s: float = Field(
        600.0,
        gt=0,
        description="How often the sweepers drop Idempotency-Key records older than 24 h (at most; each sweep checks).",
    )
    db_write_timeout_s: float = Field(
        3.0,
        gt=0,
        description="A job write not started within this (database locked or failing) answers 503 storage_unavailable.",
    )
    db_busy_timeout_s: float = Field(
        2.0,
        gt=0,
        description="How long one SQLite transaction waits for another process's lock before failing.",
    )
    stop_grace_s: float = Field(
        10.0,
        gt=0,
        description="On SIGTERM: how long in-flight requests and running jobs get to finish; what is left runs again elsewhere (leases).",
    )
    map_cache_size: int = Field(64, ge=1, description="Maps (and their geometry) each process keeps in memory.")
    pool_context: Literal["forkserver", "spawn"] = Field(
        "forkserver", description="multiprocessing start method of the pool."
    )
    warmup: bool = Field(
        True,
        description="Workers plan a tiny problem with every algorithm before taking jobs.",
    )
    host: str = Field("127.0.0.1", description="Bind address of `gridplan serve`.")
    port: int = Field(8000, ge=1, le=65535, description="Bind port of `gridplan serve`.")
    log_level: Literal["critical", "error", "warning", "info", "debug"] = Field("info", description="Log level.")
    access_log: bool = Field(False, description="Log every request (costs CPU at high request rates).")
    log_format: Literal["json", "text"] = Field(
        "json", description="`json`: one object per line with the request id (echoed in `X-Request-ID`); `text`: plain lines."
    )

    # Hostile input and browsers (issue 10): stalled bodies, pictures, cross-origin requests.
    body_timeout_s: float = Field(
        30.0,
        gt=0,
        description=(
            "A request body must arrive within this many seconds plus one second per GRIDPLAN_MIN_DATA_RATE "
            "bytes received (time the service spends between reads is not counted); past it: 408 request_timeout."
        ),
    )
    min_data_rate: int = Field(
        500,
        ge=1,
        description=(
            "Bytes a second that extend the header and body timeouts (mod_reqtimeout's MinRate): a slow honest "
            "upload keeps its connection, a trickle of a byte every few seconds does not."
        ),
    )
    header_timeout_s: float = Field(
        20.0,
        gt=0,
        description=(
            "A request's headers must arrive within this many seconds of its first byte (of the connection, "
            "for the first request), extended by GRIDPLAN_MIN_DATA_RATE up to GRIDPLAN_HEADER_TIMEOUT_MAX_S; past it: 408."
        ),
    )
    header_timeout_max_s: float = Field(
        40.0, gt=0, description="The header timeout is never extended past this many seconds."
    )
    keep_alive_s: float = Field(
        5.0, gt=0, description="An idle keep-alive connection is closed after this many seconds without a request."
    )
    max_connections: int = Field(
        10_000,
        ge=1,
        description=(
            "Open connections the server keeps (lowered to what the open-file limit allows; a held connection "
            "costs about 10 kB). Past it, a new connection evicts a stalled one (waiting for its headers, or "
            "sending its body slower than GRIDPLAN_MIN_DATA_RATE) or an idle keep-alive one; if none can go, "
            "it may only ask /healthz or /readyz (a headroom of a tenth more), anything else is "
            "503 too_many_connections."
        ),
    )
    allowed_hosts: str | None = Field(
        None,
        description=(
            "Comma-separated host names the service answers to in the `Host` header (`*`: any; `*.example.com`: "
            "its subdomains); IP addresses and `localhost` are always accepted. Default: the bind address when "
            "it is a name, and the machine's host name when binding every interface (0.0.0.0, ::)."
        ),
    )
    picture_cache_mb: float = Field(
        64.0, ge=0, description="Rendered job pictures kept in memory, in megabytes (0: no cache)."
    )
    render_threads: int = Field(2, ge=1, le=64, description="Pictures rendered at the same time (the rest wait).")
    cors_origins: str = Field(
        "",
        description=(
            "Comma-separated origins (`https://app.example`) allowed to call the API from a browser "
            "(CORS) and to send state-changing requests; empty: CORS off, same-origin only."
        ),
    )

    # API keys and fair shares (issue 10).
    auth_failure_burst: int = Field(
        20,
        ge=1,
        description="Failed authentications a client address may make at once before 429 rate_limited (a token bucket).",
    )
    auth_failure_rate: float = Field(
        1.0,
        gt=0,
        description="Failed authentications a second a client address may keep making once its burst is spent.",
    )
    key_max_requests: int = Field(
        256,
        ge=1,
        description=(
            "Requests one API key may have in progress at once (waiting plans and uploads included); past it, "
            "429 rate_limited: a key holder cannot take every connection with slow requests."
        ),
    )
    auth: Literal["auto", "required", "off"] = Field(
        "auto",
        description=(
            "API keys (`Authorization: Bearer KEY`, made with `gridplan keys create`): `required`, `off`, or "
            "`auto` (required once any key exists or when the server binds a non-loopback address)."
        ),
    )

    @model_validator(mode="after")
    def _consistent(self) -> Settings:
        if self.default_timeout_s > self.max_timeout_s:
            raise ValueError("GRIDPLAN_DEFAULT_TIMEOUT_S must not exceed GRIDPLAN_MAX_TIMEOUT_S")
        if self.default_wait_s > self.max_wait_s:
            raise ValueError("GRIDPLAN_DEFAULT_WAIT_S must not exceed GRIDPLAN_MAX_WAIT_S")
        if self.header_timeout_s > self.header_timeout_max_s:
            raise ValueError("GRIDPLAN_HEADER_TIMEOUT_S must not exceed GRIDPLAN_HEADER_TIMEOUT_MAX_S")
        return self

    def retry_after(self, wait_s: float = 0.0) -> int:
        """The ``Retry-After`` seconds of a 429 or 503: the setting, or longer when the limit frees later."""
        return max(self.retry_after_s, math.ceil(wait_s))

    @property
    def allowed_host_list(self) -> list[str]:
        """Host names (lower case) accepted in ``Host`` besides IP addresses and ``localhost``."""
        if self.allowed_hosts is not None:
            return [h.strip().lower().rstrip(".") for h in self.allowed_hosts.split(",") if h.strip()]
        bind = self.host.strip("[]").lower()
        if bind in ("", "0.0.0.0", "::"):
            return [socket.gethostname().lower()]
        return [bind]

    @property
    def cors_origin_list(self) -> list[str]:
        """``cors_origins`` split at commas, without blanks or a trailing slash."""
        return [o.strip().rstrip("/") for o in self.cors_origins.split(",") if o.strip()]

    @property
    def inflated_limit(self) -> int:
        """``max_inflated_bytes``, or by default what the cell limit allows (:func:`legal_body_bytes`)."""
        return self.max_inflated_bytes if self.max_inflated_bytes is not None else legal_body_bytes(self.max_cells)

    @property
    def sweep_interval_s(self) -> float:
        return self.sweep_s if self.sweep_s is not None else self.lease_s / 3

    @property
    def dispatch_timeout(self) -> float:
        return self.dispatch_timeout_s if self.dispatch_timeout_s is not None else self.lease_s

    @property
    def celery_in_flight_limit(self) -> int:
        return self.celery_in_flight if self.celery_in_flight is not None else 2 * self.workers

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (read once from the environment)."""
    return Settings()
