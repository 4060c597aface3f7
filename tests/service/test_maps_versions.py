"""``PATCH /maps/{id}`` and ``GET /maps/{id}/versions``: maps that change (issue 24).

On a real ``gridplan serve`` (SQLite and PostgreSQL). Every version is held to what the
test computes on its own: the grid a change must give (rectangles by slicing, polygons by
a point-in-polygon test written here), whose whole upload must answer the same id; the
exact lengths on a version against an exact plan of that grid prepared from scratch in
this process; refusals that leave nothing stored.
"""

from __future__ import annotations

import math
from typing import Any

import httpx
import numpy as np
import pytest

from planners import PlanningError, Problem
from planners import plan as run_plan
from service.maps.packing import pack
from tests.support import assert_problem


def _upload(client: httpx.Client, grid: np.ndarray) -> dict:
    r = client.post("/maps", json={"grid": grid.astype(int).tolist()})
    assert r.status_code in (200, 201), r.text
    return r.json()


def _random_grid(seed: int, h: int = 30, w: int = 40, p: float = 0.15) -> np.ndarray:
    return np.random.default_rng(seed).random((h, w)) < p


def _on_segment(px: float, py: float, a: tuple[float, float], b: tuple[float, float]) -> bool:
    (ax, ay), (bx, by) = a, b
    cross = (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    if abs(cross) > 1e-9 * max(1.0, math.hypot(bx - ax, by - ay)):
        return False
    return min(ax, bx) - 1e-9 <= px <= max(ax, bx) + 1e-9 and min(ay, by) - 1e-9 <= py <= max(ay, by) + 1e-9


def _inside_closed(px: float, py: float, poly: list[tuple[float, float]]) -> bool:
    """Even-odd ray casting to +x, boundary included (the rule the API documents)."""
    n = len(poly)
    if any(_on_segment(px, py, poly[i], poly[(i + 1) % n]) for i in range(n)):
        return True
    inside = False
    for i in range(n):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % n]
        if (ay > py) != (by > py) and px < ax + (py - ay) * (bx - ax) / (by - ay):
            inside = not inside
    return inside


def _polygon_cells(poly: list[tuple[float, float]], h: int, w: int) -> np.ndarray:
    return np.array([[_inside_closed(x, y, poly) for x in range(w)] for y in range(h)], dtype=bool)


def test_a_version_is_the_map_uploaded_whole_and_the_old_one_keeps_planning(client: httpx.Client) -> None:
    grid = _random_grid(1)
    root = _upload(client, grid)
    tri = [(3.2, 4.1), (17.6, 9.4), (8.3, 21.7)]
    changes = [
        {"rect": [5, 2, 9, 6], "blocked": True},
        {"polygon": [list(p) for p in tri], "blocked": True},
        {"cells": [[0, 0], [39, 29], [6, 3]], "blocked": False},
        {"rect": [20, 10, 20, 25], "blocked": False},
    ]
    want = grid.copy()
    want[2:7, 5:10] = True
    want |= _polygon_cells(tri, 30, 40)
    for x, y in [(0, 0), (39, 29), (6, 3)]:
        want[y, x] = False
    want[10:26, 20] = False

    r = client.patch(f"/maps/{root['id']}", json={"units": "cells", "changes": changes})
    assert r.status_code == 201, r.text
    version = r.json()
    assert r.headers["location"] == f"/maps/{version['id']}"
    assert version["parent"] == root["id"] and version["change"]["changes"] == [
        {"rect": [5.0, 2.0, 9.0, 6.0], "blocked": True},
        {"polygon": [list(p) for p in tri], "blocked": True},
        {"cells": [[0.0, 0.0], [39.0, 29.0], [6.0, 3.0]], "blocked": False},
        {"rect": [20.0, 10.0, 20.0, 25.0], "blocked": False},
    ]
    assert version["change"]["effect"] == {
        "blocked": int((want & ~grid).sum()),
        "freed": int((grid & ~want).sum()),
    }
    assert version["blocked_cells"] == int(want.sum())
    stored = client.get(f"/maps/{version['id']}").json()
    assert np.array_equal(np.array(stored["grid"], dtype=bool), want)
    assert stored["parent"] == root["id"] and stored["change"] == version["change"]
    # the same grid uploaded whole: the same id, already stored
    r = client.post("/maps", json={"grid": want.astype(int).tolist()})
    assert r.status_code == 200 and r.json()["id"] == version["id"], r.text
    # the same change again: the same version, 200; the old version is still there and plans
    again = client.patch(f"/maps/{root['id']}", json={"changes": changes})
    assert again.status_code == 200 and again.json()["id"] == version["id"]
    assert client.get(f"/maps/{root['id']}").json()["parent"] is None
    free = np.argwhere(~grid & ~want)
    s, g = free[0][::-1].tolist(), free[-1][::-1].tolist()
    for mid in (root["id"], version["id"]):
        job = client.post("/plan", json={"map": {"id": mid}, "start": s, "goal": g, "algorithm": "astar"})
        assert job.status_code in (200, 422), job.text
        assert job.json().get("map_id", mid) == mid


def test_a_rectangle_and_the_polygon_of_its_centres_cover_the_same_cells(client: httpx.Client) -> None:
    root = _upload(client, np.zeros((12, 15), dtype=bool))
    a = client.patch(f"/maps/{root['id']}", json={"changes": [{"rect": [2, 3, 7, 9], "blocked": True}]}).json()
    b = client.patch(
        f"/maps/{root['id']}", json={"changes": [{"polygon": [[2, 3], [7, 3], [7, 9], [2, 9]], "blocked": True}]}
    )
    assert b.status_code == 200 and b.json()["id"] == a["id"], b.text
    assert a["blocked_cells"] == 6 * 7


def test_a_change_that_alters_nothing_answers_the_same_map(client: httpx.Client) -> None:
    grid = _random_grid(2)
    root = _upload(client, grid)
    free = np.argwhere(~grid)[:5][:, ::-1].tolist()
    r = client.patch(f"/maps/{root['id']}", json={"changes": [{"cells": free, "blocked": False}]})
    assert r.status_code == 200 and r.json()["id"] == root["id"] and r.json()["parent"] is None, r.text
    # blocking then freeing the same cells in one PATCH alters nothing either
    r = client.patch(
        f"/maps/{root['id']}",
        json={"changes": [{"cells": free, "blocked": True}, {"cells": free, "blocked": False}]},
    )
    assert r.status_code == 200 and r.json()["id"] == root["id"], r.text


def _ros_map(w: int, h: int, seed: int) -> tuple[dict, np.ndarray]:
    """An OccupancyGrid (rows from the origin up) with obstacles and unknown cells; its values."""
    rng = np.random.default_rng(seed)
    values = np.where(rng.random((h, w)) < 0.15, 100, 0)
    values[rng.random((h, w)) < 0.05] = -1
    info = {"width": w, "height": h, "resolution": 0.05, "origin": [-1.0, 2.0, 0.0]}
    return {"info": info, "data": values.ravel().tolist()}, values


def test_a_change_in_metres_keeps_the_frame_and_makes_its_cells_known(client: httpx.Client) -> None:
    msg, values = _ros_map(30, 20, 3)
    root = client.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": msg}).json()
    assert root["unknown_cells"] > 0 and root["resolution"] == 0.05
    # world = origin + ((x + 0.5) r, (y + 0.5) r): cells x 4..9, y 2..5 have centres in this box
    box = [-1.0 + 4 * 0.05, 2.0 + 2 * 0.05, -1.0 + 10 * 0.05 - 1e-3, 2.0 + 6 * 0.05 - 1e-3]
    point = [-1.0 + 20.5 * 0.05, 2.0 + 15.5 * 0.05]  # the centre of cell (20, 15)
    body = {"units": "metres", "changes": [{"rect": box, "blocked": True}, {"cells": [point], "blocked": False}]}
    r = client.patch(f"/maps/{root['id']}", json=body)
    assert r.status_code == 201, r.text
    version = r.json()
    assert (version["resolution"], version["origin"]) == (root["resolution"], root["origin"])
    want = values.copy()
    want[2:6, 4:10] = 100
    want[15, 20] = 0
    whole = client.post(
        "/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": {**msg, "data": want.ravel().tolist()}}
    )
    assert whole.status_code == 200 and whole.json()["id"] == version["id"], whole.text
    assert version["unknown_cells"] == int((want == -1).sum())


def test_refusals_have_codes_and_store_nothing(client: httpx.Client) -> None:
    grid = np.zeros((10, 12), dtype=bool)
    root = _upload(client, grid)
    url = f"/maps/{root['id']}"
    good = {"rect": [1, 1, 2, 2], "blocked": True}
    v_good = client.patch(url, json={"changes": [good]}).json()["id"]
    # every refused body starts with a valid change: had it been applied and stored, this map would exist
    first_only = grid.copy()
    first_only[1:3, 1:3] = True
    first_only[5:7, 5:7] = True
    would_be = pack(first_only).id
    good = {"rect": [5, 5, 6, 6], "blocked": True}
    url = f"/maps/{v_good}"
    cases = [
        ({"changes": [good, {"rect": [3, 3, 12, 4], "blocked": True}]}, 422, "change_out_of_bounds"),
        ({"changes": [good, {"cells": [[0, 0], [-1, 5]], "blocked": True}]}, 422, "change_out_of_bounds"),
        ({"changes": [good, {"polygon": [[0, 0], [5, 0], [5, 10.2]], "blocked": True}]}, 422, "change_out_of_bounds"),
        ({"changes": [good, {"polygon": [[0, 0], [5, 0]], "blocked": True}]}, 422, "invalid_polygon"),
        ({"changes": [good, {"polygon": [[0, 0], [5, 0], [9, 0]], "blocked": True}]}, 422, "empty_polygon"),
        ({"changes": [good, {"polygon": [[0.1, 0.1], [0.9, 0.1], [0.5, 0.8]], "blocked": True}]}, 422, "empty_polygon"),
        ({"changes": [good, {"rect": [4, 3, 2, 4], "blocked": True}]}, 422, "invalid_parameter"),
        ({"changes": [good, {"rect": [1.5, 3, 2, 4], "blocked": True}]}, 422, "invalid_parameter"),
        ({"units": "metres", "changes": [good]}, 422, "no_map_frame"),
        ({"changes": []}, 422, "invalid_parameter"),
        ({"changes": [{"rect": [1, 1, 2, 2]}]}, 422, "invalid_parameter"),
        ({"changes": [{"square": [1, 1, 2, 2], "blocked": True}]}, 422, "invalid_parameter"),
        ({"changes": [{"rect": [1, 1, 2, 2], "blocked": "yes"}]}, 422, "invalid_parameter"),
    ]
    for body, status, code in cases:
        assert_problem(client.patch(url, json=body), status, code)
    assert_problem(client.patch(f"/maps/{'0' * 64}", json={"changes": [good]}), 404, "not_found")
    assert_problem(client.get(f"/maps/{'0' * 64}/versions"), 404, "not_found")
    assert_problem(client.get(f"/maps/{would_be}"), 404, "not_found")
    lineage = client.get(f"/maps/{root['id']}/versions").json()
    assert [v["id"] for v in lineage["versions"]] == [root["id"], v_good]


def test_too_many_listed_cells(client: httpx.Client) -> None:
    root = _upload(client, np.zeros((10, 12), dtype=bool))
    polygons = [{"polygon": [[0, 0], [11, 0], [11, 9]] * 3300, "blocked": True}] * 11  # 108,900 vertices, ~800 kB
    assert_problem(client.patch(f"/maps/{root['id']}", json={"changes": polygons}), 422, "too_many_cells")


def test_idempotency_key(client: httpx.Client) -> None:
    root = _upload(client, _random_grid(4))
    url = f"/maps/{root['id']}"
    body = {"changes": [{"rect": [0, 0, 3, 3], "blocked": True}]}
    key = {"Idempotency-Key": f"versions-{root['id'][:12]}"}
    first = client.patch(url, json=body, headers=key)
    retry = client.patch(url, json=body, headers=key)
    assert first.status_code == 201 and retry.status_code == 200, (first.text, retry.text)
    assert retry.json()["id"] == first.json()["id"]
    other = {"changes": [{"rect": [0, 0, 4, 4], "blocked": True}]}
    assert_problem(client.patch(url, json=other, headers=key), 422, "idempotency_conflict")
    lineage = client.get(f"{url}/versions").json()
    assert [v["id"] for v in lineage["versions"]] == [root["id"], first.json()["id"]]
    # a change that alters nothing takes its key too
    noop = client.patch(f"/maps/{first.json()['id']}", json=body, headers={"Idempotency-Key": "noop-" + key["Idempotency-Key"]})
    assert noop.status_code == 200 and noop.json()["id"] == first.json()["id"], noop.text
    assert_problem(client.patch(url, json=other, headers={"Idempotency-Key": "noop-" + key["Idempotency-Key"]}), 422,
                   "idempotency_conflict")  # fmt: skip


def test_versions_give_ancestors_descendants_and_the_latest(client: httpx.Client) -> None:
    root = _upload(client, _random_grid(5))

    def patch(mid: str, x: int) -> str:
        r = client.patch(f"/maps/{mid}", json={"changes": [{"rect": [x, 0, x, 5], "blocked": True}]})
        assert r.status_code == 201, r.text
        return str(r.json()["id"])

    a = patch(root["id"], 1)
    b = patch(a, 3)
    c = patch(a, 5)  # a branch: a has two children
    d = patch(c, 7)
    got = client.get(f"/maps/{a}/versions").json()
    assert got["id"] == a and got["root"] == root["id"]
    assert [(v["id"], v["relation"], v["depth"], v["parent"]) for v in got["versions"]] == [
        (root["id"], "ancestor", 0, None),
        (a, "self", 1, root["id"]),
        (b, "descendant", 2, a),
        (c, "descendant", 2, a),
        (d, "descendant", 3, c),
    ]
    assert got["latest"] == d and got["heads"] == [d, b] and not got["truncated"]
    by_id = {v["id"]: v for v in got["versions"]}
    assert sorted(by_id[a]["children"]) == sorted([b, c]) and by_id[d]["children"] == []
    assert by_id[b]["change"] == {"units": "cells", "changes": 1, "kinds": ["rect"], "effect": by_id[b]["change"]["effect"]}
    assert by_id[root["id"]]["change"] is None
    # from the root everything is a descendant; from a tip, only its ancestors
    assert [v["relation"] for v in client.get(f"/maps/{root['id']}/versions").json()["versions"]] == [
        "self", "descendant", "descendant", "descendant", "descendant"]  # fmt: skip
    tip = client.get(f"/maps/{b}/versions").json()
    assert [v["id"] for v in tip["versions"]] == [root["id"], a, b] and tip["latest"] == b and tip["heads"] == [b]


def test_exact_lengths_on_a_version_are_those_of_the_grid_prepared_from_scratch(client: httpx.Client) -> None:
    grid = _random_grid(6, 60, 60, 0.2)
    root = _upload(client, grid)
    changes = [
        {"rect": [10, 10, 19, 12], "blocked": True},
        {"polygon": [[30.2, 5.5], [50.7, 20.1], [35.4, 40.9]], "blocked": True},
        {"rect": [0, 30, 59, 31], "blocked": False},
    ]
    r = client.patch(f"/maps/{root['id']}", json={"changes": changes})
    assert r.status_code == 201, r.text
    vid = r.json()["id"]
    want = np.array(client.get(f"/maps/{vid}").json()["grid"], dtype=bool)
    rng = np.random.default_rng(7)
    free = np.argwhere(~want)[:, ::-1]
    pairs = [free[rng.choice(len(free), 2, replace=False)].tolist() for _ in range(200)]
    for clearance in (0.0, 0.3):
        body = {"map": {"id": vid}, "algorithm": "exact", "clearance": clearance,
                "pairs": [{"start": s, "goal": g} for s, g in pairs]}  # fmt: skip
        job = client.post("/plans", json=body, params={"wait": 60}).json()
        assert job["status"] == "succeeded", job
        base = Problem.create(want, pairs[0][0], pairs[0][1], clearance)  # prepared here, from scratch
        compared = 0
        for (s, g), got in zip(pairs, job["results"], strict=True):
            try:
                res = run_plan(base.with_endpoints(s, g), "exact")
            except PlanningError:  # not connected: no path on the version either
                assert got["length"] is None, (s, g, got)
                continue
            assert res.length is not None and got["length"] == pytest.approx(res.length, abs=1e-9), (s, g)
            compared += 1
        assert compared >= 100


def test_the_first_plans_on_a_new_version_see_its_change(client: httpx.Client) -> None:
    """Right after a PATCH the API checks endpoints on the geometry it built while the version was
    stored, and the worker plans on the one it prepared: a start the change blocked is refused
    with its code (and found again with a tolerance), a free pair gets the exact length of that
    grid planned from scratch here, and the parent still plans from that start."""
    grid = np.zeros((20, 30), dtype=bool)
    grid[:17, 15] = True  # a wall with a gap at the bottom
    root = _upload(client, grid)
    plan = {"map": {"id": root["id"]}, "start": [2, 2], "goal": [27, 2], "algorithm": "exact"}
    assert client.post("/plan", json=plan).status_code == 200  # the root is prepared everywhere
    r = client.patch(f"/maps/{root['id']}", json={"changes": [{"rect": [1, 1, 5, 3], "blocked": True}]})
    assert r.status_code == 201, r.text
    vid = r.json()["id"]
    want = grid.copy()
    want[1:4, 1:6] = True

    assert_problem(client.post("/plan", json={**plan, "map": {"id": vid}}), 422, "start_blocked")
    job = client.post("/plan", json={**plan, "map": {"id": vid}, "start": [2, 6]}).json()
    assert job["status"] == "succeeded", job
    ref = run_plan(Problem.create(want, [2, 6], [27, 2]), "exact")
    assert job["result"]["length"] == pytest.approx(ref.length, abs=1e-9)
    moved = client.post("/plan", json={**plan, "map": {"id": vid}, "start_tolerance": 3}).json()
    assert moved["status"] == "succeeded", moved
    sx, sy = moved["result"]["start_used"]
    assert Problem.create(want, [sx, sy], [27, 2]).start == (sx, sy)  # a free point of the version (else this raises)
    assert math.dist((sx, sy), (2, 2)) <= 3 + 1e-9
    assert client.post("/plan", json=plan).json()["status"] == "succeeded"  # the parent keeps its start


def test_the_python_clients(client: httpx.Client) -> None:
    import asyncio

    from service.client import AsyncClient, BadRequest, Client

    grid = np.zeros((12, 16), dtype=bool)
    grid[1, 1] = grid[10, 10] = True
    root = _upload(client, grid)["id"]
    change = {"changes": [{"rect": [0, 0, 2, 2], "blocked": True}]}
    with Client(str(client.base_url)) as gp:
        v = gp.change_map(root, change, idempotency_key=f"client-{root[:16]}")
        assert v.parent == root and v.change is not None and v.change["effect"]["blocked"] == int((~grid[0:3, 0:3]).sum())
        assert gp.versions(root).latest == v.id
        got = gp.check(v.id, {"paths": [[[0, 0], [5, 5]]]})
        assert got.infeasible == 1 and got.results[0].first_infeasible is not None
        with pytest.raises(BadRequest) as err:
            gp.change_map(root, {"changes": [{"rect": [0, 0, 99, 2], "blocked": True}]})
        assert err.value.code == "change_out_of_bounds" and err.value.details["change"] == 0

    async def run() -> None:
        async with AsyncClient(str(client.base_url)) as agp:
            again = await agp.change_map(root, change)
            assert again.id == v.id
            assert [x.id for x in (await agp.versions(v.id)).versions] == [root, v.id]
            assert (await agp.check(root, {"paths": [[[0, 3], [5, 5]]]})).results[0].feasible is True

    asyncio.run(run())


def test_a_lone_worker_prepares_a_version_then_plans_on_it(make_server: Any) -> None:
    """With one worker, the PATCH hands it the version to prepare and the plans sent at once wait
    for it (none is lost to a kill timer, none waits forever), then run on the prepared version."""
    srv = make_server(GRIDPLAN_WORKERS="1").start()
    grid = _random_grid(10, 50, 50, 0.2)
    with srv.client() as c:
        root = _upload(c, grid)["id"]
        for k in range(3):
            r = c.patch(f"/maps/{root}", json={"changes": [{"rect": [k, 0, k, 49], "blocked": False}]})
            assert r.status_code == 201, r.text
            vid = r.json()["id"]
            want = np.array(c.get(f"/maps/{vid}").json()["grid"], dtype=bool)
            free = np.argwhere(~want)[:, ::-1].tolist()
            jobs = [c.post("/plan", json={"map": {"id": vid}, "start": free[0], "goal": free[-1 - i], "algorithm": "exact"},
                           params={"wait": 30}) for i in range(3)]  # fmt: skip
            for job in jobs:
                assert job.status_code in (200, 422), job.text
                assert job.json().get("code", "closed_environment") == "closed_environment", job.json()
                if job.status_code == 200:
                    assert job.json()["status"] == "succeeded" and job.json()["map_id"] == vid
            root = vid


def test_a_chain_of_versions_is_repaired_on_the_worker_that_holds_the_map(make_server: Any) -> None:
    """A map in use (planned on), then five PATCHes in a row: each version's mesh is repaired from
    its parent's on the worker that holds the parent (the worker's log says so, with the box of
    the cells that changed, computed here from the two grids), and 60 exact queries on each
    version have the lengths of the grid prepared from scratch here (1e-9)."""
    srv = make_server(GRIDPLAN_WORKERS="2", GRIDPLAN_LOG_LEVEL="info").start()
    grid = _random_grid(11, 80, 80, 0.2)
    rng = np.random.default_rng(5)
    with srv.client() as c:
        parent = _upload(c, grid)["id"]
        free = np.argwhere(~grid)[:, ::-1].tolist()
        first = c.post("/plan", params={"wait": 60}, json={"map": {"id": parent}, "start": free[0], "goal": free[-1],
                                                           "algorithm": "exact"})  # fmt: skip
        assert first.status_code in (200, 422) and first.json().get("code", "closed_environment") == "closed_environment"
        before = grid
        for k in range(5):
            x, y = (int(v) for v in rng.integers(0, 74, 2))
            r = c.patch(f"/maps/{parent}", json={"changes": [{"rect": [x, y, x + 5, y + 5], "blocked": k % 2 == 0}]})
            assert r.status_code == 201, r.text
            vid = r.json()["id"]
            want = np.array(c.get(f"/maps/{vid}").json()["grid"], dtype=bool)
            free = np.argwhere(~want)[:, ::-1]
            pairs = [free[rng.choice(len(free), 2, replace=False)].tolist() for _ in range(60)]
            body = {"map": {"id": vid}, "algorithm": "exact", "pairs": [{"start": s, "goal": g} for s, g in pairs]}
            job = c.post("/plans", json=body, params={"wait": 60}).json()
            assert job["status"] == "succeeded", job
            base = Problem.create(want, pairs[0][0], pairs[0][1])
            for (s, g), got in zip(pairs, job["results"], strict=True):
                try:
                    res = run_plan(base.with_endpoints(s, g), "exact")
                except PlanningError:
                    assert got["length"] is None, (s, g, got)
                    continue
                assert got["length"] == pytest.approx(res.length, abs=1e-9), (s, g)
            ys, xs = np.nonzero(before != want)
            box = [int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())]
            assert f"map {vid} prepared: mesh repaired from {parent} around cells {box}" in srv.log_path.read_text(), srv.log()
            parent, before = vid, want
