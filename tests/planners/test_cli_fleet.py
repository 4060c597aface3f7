"""``python -m planners matrix`` and ``tour``: the fleet questions from the command line."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys

import numpy as np
import pytest

from planners.formats.presets import get_preset
from planners.matrix import distance_matrix


def run(command: str, *args: str) -> tuple[int, str]:
    proc = subprocess.run([sys.executable, "-m", "planners", command, *args], capture_output=True, text=True, timeout=300, check=False)
    return proc.returncode, proc.stdout


def test_matrix_as_json_and_csv() -> None:
    pts = [[1.0, 1.0], [22.0, 30.0], [20.0, 3.0]]
    code, out = run("matrix", "paper-env1", *[a for p in pts for a in ("--point", f"{p[0]},{p[1]}")])
    assert code == 0, out
    got = json.loads(out)
    want = distance_matrix(get_preset("paper-env1").geometry, pts).lengths
    assert got["units"] == "cells" and np.allclose(np.array(got["distances"], dtype=float), want, atol=1e-12)
    code, out = run("matrix", "paper-env1", "--source", "1,1", "--target", "20,3", "--target", "22,30", "--csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert code == 0 and [float(r["distance"]) for r in rows] == pytest.approx([want[0, 2], want[0, 1]], abs=1e-12)


def test_tour_optimised_and_bad_input() -> None:
    code, out = run("tour", "paper-env1", "--start", "1,1", "--waypoint", "22,30", "--waypoint", "20,3", "--waypoint", "1,28",
                    "--optimize", "--roundtrip")  # fmt: skip
    tour = json.loads(out)
    assert code == 0 and tour["proven_optimal"] and sorted(tour["order"]) == [0, 1, 2] and tour["legs"][-1]["to"] == "start"
    assert tour["length"] == pytest.approx(sum(leg["length"] for leg in tour["legs"]), abs=1e-9)
    code, out = run("tour", "paper-env1", "--start", "1,1")
    assert code == 2 and json.loads(out)["error"]["code"] == "invalid_parameter"
