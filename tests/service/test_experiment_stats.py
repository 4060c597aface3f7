"""The statistics of service/experiments/stats.py against values computed by hand."""

from __future__ import annotations

import pytest

from service.experiments.stats import Run, summarise


def test_hand_computed_figures() -> None:
    # lengths 10, 12, 14, 20 (solved); one failure; planning times 1, 2, 3, 4, 5 s
    runs = [
        Run("succeeded", 12.0, 2.0),
        Run("succeeded", 10.0, 1.0),
        Run("failed", None, 5.0),
        Run("succeeded", 20.0, 4.0),
        Run("succeeded", 14.0, 3.0),
    ]
    s = summarise(runs, optimum=10.0)
    assert s["runs"] == 5 and s["succeeded"] == 4
    assert s["length"]["min"] == 10.0
    # median of 10, 12, 14, 20 = (12 + 14) / 2
    assert s["length"]["median"] == pytest.approx(13.0)
    # p95, linear: position 0.95 * (4 - 1) = 2.85 -> 14 + 0.85 * (20 - 14) = 19.1
    assert s["length"]["p95"] == pytest.approx(19.1)
    assert s["ratio_to_optimum"]["median"] == pytest.approx(1.3)
    assert s["ratio_to_optimum"]["p95"] == pytest.approx(1.91)
    # times 1..5: median 3; p95 at 0.95 * 4 = 3.8 -> 4 + 0.8 * 1 = 4.8
    assert s["planning_s"]["median"] == pytest.approx(3.0)
    assert s["planning_s"]["p95"] == pytest.approx(4.8)


def test_no_data_is_none() -> None:
    s = summarise([Run("failed", None, None), Run("queued", None, None)], optimum=None)
    assert s["runs"] == 2 and s["succeeded"] == 0
    assert s["length"] == {"min": None, "median": None, "p95": None}
    assert s["ratio_to_optimum"] == {"median": None, "p95": None}
    assert s["planning_s"] == {"median": None, "p95": None}


def test_unknown_optimum_gives_no_ratio() -> None:
    s = summarise([Run("succeeded", 7.0, 0.5)], optimum=None)
    assert s["length"] == {"min": 7.0, "median": 7.0, "p95": 7.0}
    assert s["ratio_to_optimum"] == {"median": None, "p95": None}
