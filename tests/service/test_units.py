"""In-process unit tests of the service's small parts (no server)."""

from __future__ import annotations

import asyncio
import hashlib
import inspect
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from sqlalchemy import func, select

import planners
from planners import errors as perr
from service.api.problems import validation_code
from service.errors import planning_status
from service.jobs.records import new_job_record
from service.jobs.service import JobService
from service.jobs.spec import JobSpec
from service.maps.packing import pack, unpack
from service.runner.problems import MapLRU
from service.settings import Settings
from service.storage import migrate
from service.storage.engine import make_engine
from service.storage.models import JobRow, utcnow
from service.storage.writer import Store


def test_every_planning_error_maps_to_its_own_4xx_code() -> None:
    classes = [
        c
        for _, c in inspect.getmembers(perr, inspect.isclass)
        if issubclass(c, perr.PlanningError) and c is not perr.PlanningError
    ]
    assert len(classes) >= 8
    for cls in classes:
        status = planning_status(cls("x"))
        assert status == (413 if cls.code == "map_too_large" else 422), cls
        assert cls.code != "planning_error"


@pytest.mark.parametrize(
    ("loc", "kind", "expected"),
    [
        (("body",), "json_invalid", (400, "malformed_json")),
        (("body",), "model_attributes_type", (422, "invalid_request")),
        (("body", "map", "grid", "grid", 0, 1), "bool_type", (422, "invalid_map")),
        (("body", "map"), "missing", (422, "invalid_map")),
        (
            ("body", "map", "preset", "preset"),
            "literal_error",
            (422, "invalid_parameter"),
        ),
        (("body", "grid", 0), "list_type", (422, "invalid_map")),
        (("body", "start", 0), "float_type", (422, "invalid_parameter")),
        (("body", "start", 2), "finite_number", (422, "invalid_yaw")),
        (("body", "pairs", 3, "goal", 2), "float_type", (422, "invalid_yaw")),
        (("body", "start"), "too_long", (422, "invalid_parameter")),
        (("body", "kinematics", "model"), "literal_error", (422, "unknown_model")),
        (("body", "kinematics", "model"), "missing", (422, "invalid_parameter")),
        (("body", "kinematics", "min_turning_radius"), "greater_than", (422, "invalid_radius")),
        (("body", "robot_radius"), "greater_than", (422, "invalid_radius")),
        (("body", "footprint", 1), "too_short", (422, "invalid_footprint")),
        (("query", "wait"), "greater_than_equal", (422, "invalid_parameter")),
    ],
)
def test_validation_error_codes(loc: tuple[object, ...], kind: str, expected: tuple[int, str]) -> None:
    assert validation_code([{"loc": loc, "type": kind, "msg": "m"}]) == expected


def test_map_encoding_is_canonical() -> None:
    grid = np.array([[0, 1, 0], [1, 1, 0]], dtype=bool)
    pm = pack(grid)
    assert (pm.width, pm.height, pm.blocked_cells) == (3, 2, 3)
    assert np.array_equal(unpack(pm.width, pm.height, pm.cells), grid)
    # the id hashes shape and cells: an independent recomputation agrees
    bits = bytes([0b01011000])  # row-major bits 0,1,0,1,1,0 padded with zeros
    assert pm.id == hashlib.sha256(b"gridplan-map-v1:2:3:" + bits).hexdigest()
    # same cells, other shape: another id
    assert pack(grid.reshape(3, 2)).id != pm.id


def test_map_lru_evicts_oldest_and_reports_misses() -> None:
    lru = MapLRU(2)
    assert lru.touch("a") == (True, [])
    assert lru.touch("b") == (True, [])
    assert lru.touch("a") == (False, [])  # a is now the newest
    assert lru.touch("c") == (True, ["b"])
    assert lru.touch("b") == (True, ["a"])


def test_map_cache_is_bounded_in_megabytes() -> None:
    # 1 MB budget, grids get GRID_SHARE = 1/8 of it: 131072 bytes; a 100x100 map costs
    # 10000 + 1250 bytes (bool grid + packed bits), so 11 fit and the 12th evicts the oldest.
    lru = MapLRU(1000, budget_mb=1.0)
    for i in range(11):
        assert lru.touch(f"m{i}", 100 * 100) == (True, [])
    assert lru.total_bytes == 11 * 11250
    assert lru.touch("m11", 100 * 100) == (True, ["m0"])
    # a map over the whole budget evicts everything else but stays (its job needs it)
    missing, evicted = lru.touch("huge", 4096 * 4096)
    assert missing and len(evicted) == 11 and "huge" in lru and len(lru) == 1


def test_settings_refuse_inconsistent_limits(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GRIDPLAN_DEFAULT_TIMEOUT_S", "100")
    monkeypatch.setenv("GRIDPLAN_MAX_TIMEOUT_S", "10")
    with pytest.raises(ValidationError):
        Settings()
    monkeypatch.setenv("GRIDPLAN_MAX_TIMEOUT_S", "200")
    monkeypatch.setenv("GRIDPLAN_WORKERS", "3")
    s = Settings()
    assert s.workers == 3 and s.default_timeout_s == 100 and s.database_url.startswith("sqlite")


def _spec(map_id: str) -> JobSpec:
    inputs = {"start": (1.0, 2.0), "goal": (3.0, 4.0), "clearance": 0.5, "algorithm": "mpso", "variant": "paper",
              "params": {"particles": 5}}
    return JobSpec(planners.new_seed().__str__() + "-job", "plan", map_id, 9, 2.0, inputs)


def test_spec_round_trips_through_its_record() -> None:
    spec = _spec("m")
    rec = new_job_record(spec, None, utcnow())
    assert rec.spec == spec and rec.inputs is None  # a plan's inputs all have columns
    assert JobSpec.from_dict(spec.to_dict()) == spec
    other = JobSpec("x", "matrix", "m", 0, 1.0, {"algorithm": "exact", "points": [[0, 0], [1, 1]]})
    stored = new_job_record(other, None, utcnow())
    assert (stored.algorithm, stored.inputs, stored.start_x) == ("exact", {"points": [[0, 0], [1, 1]]}, None)
    assert stored.spec.inputs == {"algorithm": "exact", "variant": None, "params": {}, "points": [[0, 0], [1, 1]]}


def test_writer_group_commits_and_isolates_a_failing_operation(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'w.db'}"
    migrate.upgrade(url)
    engine = make_engine(url)
    pm = pack(np.zeros((2, 2), dtype=bool))
    batches: list[int] = []

    async def main() -> list[object]:
        store = Store(engine)
        store.writer.on_commit = lambda n, _s: batches.append(n)
        store.writer.start(asyncio.get_running_loop())
        jobs = JobService(Settings(), store)
        await store.insert_map(pm)
        specs = [_spec(pm.id) for _ in range(20)]
        futs = [jobs.accept([new_job_record(s, None, utcnow())]) for s in specs]
        futs.insert(5, jobs.accept([new_job_record(specs[0], None, utcnow())]))  # duplicate id: fails alone
        results = await asyncio.gather(*futs, return_exceptions=True)
        store.writer.stop()
        return results

    results = asyncio.run(main())
    assert sum(isinstance(r, Exception) for r in results) == 1
    with engine.connect() as conn:
        assert conn.execute(select(func.count()).select_from(JobRow)).scalar_one() == 20
    engine.dispose()


def test_a_map_stored_before_frames_keeps_working(tmp_path: Path) -> None:
    """A 0002 row (no frame columns) reads back after the frame migration with no frame, same id."""
    from sqlalchemy import text

    url = f"sqlite:///{tmp_path / 'old.db'}"
    migrate.upgrade(url, "0002")
    grid = np.array([[0, 1], [0, 0]], dtype=bool)
    pm = pack(grid)
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text("INSERT INTO maps (id, width, height, blocked_cells, cells, created_at) VALUES (:i, 2, 2, 1, :c, :t)"),
            {"i": pm.id, "c": pm.cells, "t": "2026-12-15 10:00:00"},
        )
    engine.dispose()
    migrate.upgrade(url)
    engine = make_engine(url)
    found = Store(engine).get_map(pm.id)
    engine.dispose()
    assert found is not None
    packed, _ = found
    assert packed.frame is None and packed.unknown is None and packed.id == pm.id
    assert np.array_equal(unpack(packed.width, packed.height, packed.cells), grid)


def test_map_id_hashes_the_frame_and_unknown_cells() -> None:
    from service.maps.packing import Frame

    grid = np.array([[0, 1, 0]], dtype=bool)
    bare = pack(grid)
    framed = pack(grid, frame=Frame.of(0.05, (1.0, 2.0, 0.0)))
    moved = pack(grid, frame=Frame.of(0.05, (1.0, 2.5, 0.0)))
    finer = pack(grid, frame=Frame.of(0.025, (1.0, 2.0, 0.0)))
    unknown = pack(grid, frame=Frame.of(0.05, (1.0, 2.0, 0.0)), unknown=np.array([[0, 0, 1]], dtype=bool))
    assert len({bare.id, framed.id, moved.id, finer.id, unknown.id}) == 5
    # the same frame from a quaternion (yaw 2 pi - tiny) and a YAML (yaw 0) is one map
    assert pack(grid, frame=Frame.of(0.05, (1.0, 2.0, 2 * np.pi - 1e-15))).id == framed.id
    assert pack(grid, frame=Frame.of(0.05, (1.0, 2.0, -0.0))).id == framed.id
    # no unknown cell at all is the same as no unknown mask
    assert pack(grid, frame=Frame.of(0.05, (1.0, 2.0, 0.0)), unknown=np.zeros((1, 3), dtype=bool)).id == framed.id
