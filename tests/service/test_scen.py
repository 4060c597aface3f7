"""A MovingAI .scen file as one batch over HTTP: astar's lengths equal the file's optima."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from tests.support import assert_problem


@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL."""
    return app_client


MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"
pytestmark = pytest.mark.skipif(not (MOVINGAI / "arena.map").is_file(), reason="shared MovingAI data not present")


def _files(map_text: str | bytes, scen_text: str | bytes) -> dict[str, tuple[str, str | bytes]]:
    return {"map": ("arena.map", map_text), "scen": ("arena.map.scen", scen_text)}


def test_scen_batch_matches_the_files_optima(client: httpx.Client) -> None:
    map_text = (MOVINGAI / "arena.map").read_text()
    scen_text = (MOVINGAI / "arena.map.scen").read_text()
    r = client.post(
        "/scen", files=_files(map_text, scen_text), data={"algorithm": "astar", "max_lines": "40", "wait": "50"}
    )
    assert r.status_code == 200, r.text
    report = r.json()
    assert len(report["lines"]) == 40 and report["finished"] == 40
    # the optima straight from the file's 9th column, independent of the service's parser
    rows = [ln.split("\t") for ln in scen_text.splitlines()[1:41]]
    for line, row in zip(report["lines"], rows, strict=True):
        assert line["optimal_length"] == float(row[8])
        assert line["start"] == [float(row[4]), float(row[5])] and line["goal"] == [float(row[6]), float(row[7])]
        assert abs(line["length"] - float(row[8])) < 5e-4, line
        assert line["matches"] is True
    assert report["matched"] == 40
    job = client.get(f"/jobs/{report['lines'][3]['job_id']}").json()
    assert job["status"] == "succeeded" and job["map_id"] == report["map_id"]


def test_scen_batch_bad_inputs(client: httpx.Client) -> None:
    map_text = (MOVINGAI / "arena.map").read_text()
    other_scen = (MOVINGAI / "random-32-32-20-random-1.scen").read_text()
    assert_problem(client.post("/scen", files=_files(map_text, other_scen)), 422, "invalid_map")  # wrong size
    assert_problem(client.post("/scen", files=_files("type octile\nheight 2\n", "version 1\n")), 422, "invalid_map")
    assert_problem(client.post("/scen", files=_files(map_text, "version 1\nnot a line\n")), 422, "invalid_map")
    assert_problem(client.post("/scen", files=_files(b"\xff\xfe", b"\xff")), 422, "invalid_map")
    r = client.post("/scen", files=_files(map_text, "version 1\n"), data={"algorithm": "nope"})
    assert r.status_code == 422
