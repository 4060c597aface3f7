"""SQLAlchemy 2 tables: maps stored by content hash, and jobs (the source of truth).

Tables only: the API's pydantic schemas live in ``schemas.py`` and never double as rows.
"""

from __future__ import annotations

import datetime as dt
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column
from sqlalchemy.types import TypeDecorator

__all__ = [
    "ApiKeyRow",
    "Base",
    "ExperimentRow",
    "IdempotencyRow",
    "JobRow",
    "LayerRow",
    "MapRow",
    "UTCDateTime",
    "table_of",
    "utcnow",
]

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """Aware UTC datetimes on every backend (SQLite keeps no zone: stored naive, read back as UTC)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given to a UTC column")
        value = value.astimezone(dt.UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: dt.datetime | None, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=dt.UTC) if value.tzinfo is None else value.astimezone(dt.UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map: ClassVar[dict[Any, Any]] = {
        dict[str, Any]: JSON,
        dt.datetime: UTCDateTime,
    }


def table_of(model: type[Base]) -> Table:
    """A model's table, typed as one (SQLAlchemy types ``__table__`` as any FROM clause)."""
    table = model.__table__
    assert isinstance(table, Table)
    return table


class MapRow(Base):
    """An occupancy grid, stored once under the SHA-256 of its canonical encoding."""

    __tablename__ = "maps"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    blocked_cells: Mapped[int] = mapped_column(Integer)
    cells: Mapped[bytes] = mapped_column(LargeBinary)
    """Row-major ``numpy.packbits`` of the bool grid (see ``maps.py``)."""
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    # The world frame and origin of the map (issue 8); all null for maps without a frame.
    resolution: Mapped[float | None] = mapped_column(Float)
    origin_x: Mapped[float | None] = mapped_column(Float)
    origin_y: Mapped[float | None] = mapped_column(Float)
    origin_yaw: Mapped[float | None] = mapped_column(Float)
    unknown_cells: Mapped[bytes | None] = mapped_column(LargeBinary)
    """``numpy.packbits`` of the cells the source did not know, or null."""
    source: Mapped[str | None] = mapped_column(String(32))
    # Versions (issue 24): the map a PATCH made this one from, and the change as sent; null for roots.
    parent_id: Mapped[str | None] = mapped_column(String(64), index=True)
    """The map this version was made from (set once, when the row is first written; no foreign key:
    see the migration)."""
    change: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    """``{"units", "changes", "effect"}``: the PATCH body as sent and how many cells it blocked and freed."""


class LayerRow(Base):
    """A layer over one stored map (issue 24): a keepout zone, a speed zone or temporary obstacles.

    The cells it covers are packed like a map's (``numpy.packbits``, row-major, the map's size),
    so a plan applies it without rasterising again. A speed zone keeps its limit (``value``: a
    fraction of full speed) or its Nav2 cost; obstacles may expire. Owned by the key that posted it.
    """

    __tablename__ = "map_layers"

    id: Mapped[str] = mapped_column(String(40), primary_key=True)
    map_id: Mapped[str] = mapped_column(String(64), ForeignKey("maps.id"), index=True)
    owner: Mapped[str | None] = mapped_column(String(64))
    kind: Mapped[str] = mapped_column(String(16))
    name: Mapped[str | None] = mapped_column(String(128))
    cells: Mapped[bytes] = mapped_column(LargeBinary)
    covered: Mapped[int] = mapped_column(Integer)
    """How many cells the layer covers."""
    speed: Mapped[float | None] = mapped_column(Float)
    """A speed zone's limit as a fraction of full speed (0 < speed <= 1), or null."""
    cost: Mapped[float | None] = mapped_column(Float)
    """A speed zone's Nav2 cost (0..252) when it was given as a cost, or null."""
    levels: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    """A speed mask's level per cell (zlib-compressed bytes, row-major; 0: no limit), or null."""
    speeds: Mapped[list[float] | None] = mapped_column(JSON, nullable=True)
    """A speed mask's limit per level (level 1 first) as fractions of full speed, or null."""
    definition: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The body as sent (without a mask's data), for GET and for the record."""
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    expires_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)


class JobRow(Base):
    """One planning request, from ``queued`` to a terminal state."""

    __tablename__ = "jobs"
    __table_args__ = (
        Index("ix_jobs_status_created_at", "status", "created_at"),
        Index("ix_jobs_created_at", "created_at"),
        Index("ix_jobs_owner_created_at", "owner", "created_at"),
    )

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    status: Mapped[str] = mapped_column(String(16))
    kind: Mapped[str] = mapped_column(String(16), server_default="plan")
    """What the job computes (``plan``, …; see :mod:`service.jobs.kinds`)."""
    algorithm: Mapped[str | None] = mapped_column(String(32))
    variant: Mapped[str | None] = mapped_column(String(32))
    seed: Mapped[int] = mapped_column(BigInteger)
    params: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    map_id: Mapped[str] = mapped_column(String(64), ForeignKey("maps.id"), index=True)
    preset: Mapped[str | None] = mapped_column(String(64))
    start_x: Mapped[float | None] = mapped_column(Float)
    start_y: Mapped[float | None] = mapped_column(Float)
    goal_x: Mapped[float | None] = mapped_column(Float)
    goal_y: Mapped[float | None] = mapped_column(Float)
    clearance: Mapped[float | None] = mapped_column(Float)
    inputs: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    """The kind's inputs without a column of their own (NULL for a plan)."""
    timeout_s: Mapped[float] = mapped_column(Float)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error_code: Mapped[str | None] = mapped_column(String(64))
    error_message: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    started_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    planning_s: Mapped[float | None] = mapped_column(Float)
    frame: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)  # ROS maps: resolution, origin, axes
    worker_id: Mapped[str | None] = mapped_column(String(128))
    """Who holds the active job (the API process that keeps it queued, or the worker running it); NULL: nobody."""
    lease_expires_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    """The holder's lease: renewed while it lives; past it, a sweeper takes the job over."""
    dispatched_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    """When the queued job's message went to a broker; NULL: not sent (held in memory, or by nobody)."""
    request: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)  # units, endpoints and tolerances as asked
    experiment_id: Mapped[str | None] = mapped_column(String(36), ForeignKey("experiments.id"), index=True)
    """The experiment this job is one run of (NULL for a plain POST /plan job)."""
    owner: Mapped[str | None] = mapped_column(String(64))
    """The API key name that submitted the job (NULL: submitted with authentication off)."""
    priority: Mapped[str] = mapped_column(String(16), server_default="interactive")
    """`interactive` (taken first) or `batch` (POST /scen, experiments)."""


class ExperimentRow(Base):
    """A batch of runs over configurations and seeds; its state is its jobs' states."""

    __tablename__ = "experiments"

    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    definition: Mapped[dict[str, Any]] = mapped_column(JSON)
    """The validated request (map reference, points, clearance, configurations, runs, timeout)."""
    map_id: Mapped[str] = mapped_column(String(64), ForeignKey("maps.id"))
    total_jobs: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    cancelled_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)
    owner: Mapped[str | None] = mapped_column(String(64))
    """The API key name that started it (NULL: authentication off); isolated like jobs."""


class ApiKeyRow(Base):
    """An API key: only the SHA-256 of its text is kept (``gridplan keys create``)."""

    __tablename__ = "api_keys"

    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    key_hash: Mapped[str] = mapped_column(String(64), unique=True)
    admin: Mapped[bool] = mapped_column(Boolean)
    rate: Mapped[float | None] = mapped_column(Float)
    """Requests per second that create jobs (token bucket); NULL: unlimited."""
    max_queued: Mapped[int | None] = mapped_column(Integer)
    """Jobs this key may have waiting at once; NULL: only the global queue limit."""
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
    revoked_at: Mapped[dt.datetime | None] = mapped_column(UTCDateTime)


class IdempotencyRow(Base):
    """An ``Idempotency-Key`` seen in the last 24 h: the request it came with and its job."""

    __tablename__ = "idempotency_keys"
    __table_args__ = (Index("ix_idempotency_keys_created_at", "created_at"),)

    owner: Mapped[str] = mapped_column(String(64), primary_key=True)
    """The API key name that sent it ("" with authentication off): keys are per caller."""
    key: Mapped[str] = mapped_column(String(255), primary_key=True)
    request_hash: Mapped[str] = mapped_column(String(64))
    ref: Mapped[str] = mapped_column(String(64))
    """What the first request made (a job id)."""
    created_at: Mapped[dt.datetime] = mapped_column(UTCDateTime)
