"""The API's experiment shapes (a module of their own: ``schemas.py`` holds the plan API)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Discriminator, Field, Tag

from ..api.schemas import AlgorithmName, Point, PresetMap, StoredMap, _Strict

__all__ = [
    "MAX_CONFIGURATIONS",
    "MAX_RUNS",
    "ConfigurationStats",
    "Experiment",
    "ExperimentConfiguration",
    "ExperimentRequest",
]

MAX_RUNS = 1000
MAX_CONFIGURATIONS = 16


def _ref_kind(v: Any) -> str | None:
    keys = v.keys() if isinstance(v, dict) else vars(v) if hasattr(v, "__dict__") else ()
    for kind in ("id", "preset"):
        if kind in keys:
            return kind
    return None


ExperimentMap = Annotated[
    Annotated[StoredMap, Tag("id")] | Annotated[PresetMap, Tag("preset")],
    Discriminator(
        _ref_kind,
        custom_error_type="invalid_map",
        custom_error_message="an experiment's map is a preset ({\"preset\": name}) or a stored map ({\"id\": id})",
    ),
]


class ExperimentConfiguration(_Strict):
    """One planner configuration, run with seeds 1..runs."""

    algorithm: AlgorithmName
    variant: Annotated[str, Field(max_length=32)] | None = None
    params: dict[str, Any] = Field(default_factory=dict)


class ExperimentRequest(_Strict):
    """The same problem planned ``runs`` times by each configuration (seeds 1..runs),
    plus one `exact` plan for the optimum."""

    map: ExperimentMap
    start: Point | None = Field(None, description="Start point; optional for a preset.")
    goal: Point | None = Field(None, description="Goal point; optional for a preset.")
    clearance: Annotated[float, Field(strict=True, ge=0, allow_inf_nan=False)] = 0.0
    configurations: Annotated[list[ExperimentConfiguration], Field(min_length=1, max_length=MAX_CONFIGURATIONS)]
    runs: Annotated[int, Field(strict=True, ge=1, le=MAX_RUNS)] = Field(description="Seeds per configuration (1..runs).")
    timeout_s: Annotated[float, Field(strict=True, gt=0, allow_inf_nan=False)] | None = Field(
        None, description="Planning deadline of every run (default: the server's)."
    )


class Quantiles(BaseModel):
    median: float | None
    p95: float | None


class LengthStats(Quantiles):
    min: float | None


class ConfigurationStats(BaseModel):
    algorithm: str
    variant: str | None
    params: dict[str, Any]
    runs: int
    succeeded: int
    length: LengthStats
    ratio_to_optimum: Quantiles
    planning_s: Quantiles


class Progress(BaseModel):
    done: int = Field(description="Jobs finished (succeeded, failed or cancelled).")
    total: int


class Optimum(BaseModel):
    job_id: str
    status: str
    length: float | None = Field(description="The exact optimum (null until known, or for a closed environment).")


class Experiment(BaseModel):
    id: str
    status: Literal["queued", "running", "done", "cancelled"]
    progress: Progress
    created_at: dt.datetime
    map_id: str
    preset: str | None
    start: tuple[float, float]
    goal: tuple[float, float]
    clearance: float
    runs: int
    timeout_s: float
    optimum: Optimum
    configurations: list[ConfigurationStats]
