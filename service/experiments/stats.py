"""Statistics of an experiment's runs, the way the paper reports its algorithms.

Pure (numpy only): a list of runs in, numbers out, so the figures are easy to check by
hand. Percentiles are numpy's default (linear interpolation between order statistics,
the same as ``statistics.quantiles(method="inclusive")``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Run", "summarise"]


@dataclass(frozen=True)
class Run:
    """One finished or unfinished run: its job status, path length and planning time."""

    status: str
    length: float | None
    planning_s: float | None


def _q(values: Sequence[float], q: float) -> float | None:
    return None if not values else float(np.percentile(np.asarray(values, dtype=float), q))


def summarise(runs: Sequence[Run], optimum: float | None) -> dict[str, Any]:
    """``runs``, ``succeeded``, ``length`` (min, median, p95) over solved runs,
    ``ratio_to_optimum`` (median, p95: length / optimum) and ``planning_s`` (median,
    p95) over every run that reported a planning time. None where there is no data."""
    lengths = [r.length for r in runs if r.status == "succeeded" and r.length is not None]
    times = [r.planning_s for r in runs if r.planning_s is not None]
    ratios = [x / optimum for x in lengths] if optimum else []
    return {
        "runs": len(runs),
        "succeeded": len(lengths),
        "length": {
            "min": None if not lengths else float(min(lengths)),
            "median": _q(lengths, 50),
            "p95": _q(lengths, 95),
        },
        "ratio_to_optimum": {"median": _q(ratios, 50), "p95": _q(ratios, 95)},
        "planning_s": {"median": _q(times, 50), "p95": _q(times, 95)},
    }
