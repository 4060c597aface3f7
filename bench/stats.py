"""Robust summaries and number formatting for the report (medians, p95, ratios)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = ["fmt_mb", "fmt_num", "fmt_pct", "fmt_s", "fmt_x", "median", "p95"]


def _clean(values: Iterable[float | None]) -> np.ndarray:
    arr = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    return arr


def median(values: Iterable[float | None]) -> float | None:
    """Median of the finite values, None if there are none."""
    arr = _clean(values)
    return float(np.median(arr)) if arr.size else None


def p95(values: Iterable[float | None]) -> float | None:
    """95th percentile (linear interpolation) of the finite values, None if there are none."""
    arr = _clean(values)
    return float(np.percentile(arr, 95)) if arr.size else None


def fmt_s(seconds: float | None, digits: int = 3) -> str:
    """A duration with a unit, to ``digits`` significant digits."""
    if seconds is None or not math.isfinite(seconds):
        return "—"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.0f} µs"
    if seconds < 1.0:
        return f"{seconds * 1e3:.{digits}g} ms"
    return f"{seconds:.{digits}g} s"


def fmt_x(ratio: float | None, digits: int = 3) -> str:
    """A ratio such as ``1.004×``."""
    if ratio is None or not math.isfinite(ratio):
        return "—"
    if ratio >= 100:
        return f"{ratio:.0f}×"
    return f"{ratio:.{digits}g}×" if ratio >= 10 else f"{ratio:.{digits + 1}g}×"


def fmt_num(value: float | None, digits: int = 4) -> str:
    if value is None or not math.isfinite(value):
        return "—"
    return f"{value:.{digits}f}"


def fmt_pct(k: int, n: int) -> str:
    """``k/n (pct)``; a dash when nothing ran."""
    if n == 0:
        return "—"
    return f"{k}/{n} ({100.0 * k / n:.0f}%)"


def fmt_mb(nbytes: float | None) -> str:
    if nbytes is None:
        return "—"
    return f"{nbytes / 2**20:.0f} MB"
