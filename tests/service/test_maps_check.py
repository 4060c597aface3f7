"""``POST /maps/{id}/check``: which paths a map version makes infeasible, and where (issue 24).

On a real ``gridplan serve`` (SQLite and PostgreSQL). The answers are held to an oracle
written here from scratch: for each segment, the parameter interval where it lies strictly
inside each dilated blocked square (Liang-Barsky clipping against the open square) and
where it leaves the shrunk map bounds; the first such parameter is where the path first
stops being feasible. For random paths (general position: no segment runs exactly along
an edge or through a corner) that is exactly DESIGN §1; paths whose overlaps are too thin
to call (under 1e-6) are left out. The cases general position excludes (a shared edge, a
pinch point, touching a corner) are hand-computed.
"""

from __future__ import annotations

import math

import httpx
import numpy as np
import pytest

from tests.support import assert_problem

THIN = 1e-6
"""Overlaps (in cells of path length) thinner than this are not called either way."""


def _clip(p: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray, strict: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per box ``[lo, hi]`` (rows of ``(n, 2)``), the parameter interval of ``p + t (q - p)`` inside it
    (open box if ``strict``), clipped to [0, 1]; empty where lower >= upper."""
    t0 = np.zeros(len(lo))
    t1 = np.ones(len(lo))
    for a in (0, 1):
        d = q[a] - p[a]
        if d == 0:
            inside = (lo[:, a] < p[a]) & (p[a] < hi[:, a]) if strict else (lo[:, a] <= p[a]) & (p[a] <= hi[:, a])
            t1 = np.where(inside, t1, -1.0)
            continue
        ta, tb = (lo[:, a] - p[a]) / d, (hi[:, a] - p[a]) / d
        t0 = np.maximum(t0, np.minimum(ta, tb))
        t1 = np.minimum(t1, np.maximum(ta, tb))
    return t0, t1


def _depth_inside(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """How deep the point ``p`` lies inside each box (negative: outside)."""
    return np.minimum(p - lo, hi - p).min(axis=1)


def oracle(grid: np.ndarray, path: list[list[float]], d: float) -> tuple[str, int | None, float | None]:
    """``("feasible" | "infeasible" | "thin", segment, t)``: where the path first enters an obstacle
    or leaves the bounds, by clipping every segment against every dilated blocked square."""
    h, w = grid.shape
    pts = np.asarray(path, dtype=float)
    cells = np.argwhere(grid)[:, ::-1].astype(float)
    lo, hi = cells - 0.5 - d, cells + 0.5 + d
    box = np.array([[-0.5 + d, -0.5 + d]]), np.array([[w - 0.5 - d, h - 0.5 - d]])
    thin = False
    inside = _depth_inside(pts[0], lo, hi).max() if len(cells) else -1.0
    outside = -_depth_inside(pts[0], *box)[0]
    if inside > THIN or outside > THIN:
        return "infeasible", 0, 0.0
    thin |= inside > 0 or outside > 0
    for k in range(len(pts) - 1):
        p, q = pts[k], pts[k + 1]
        length = float(np.hypot(*(q - p)))
        first = math.inf
        if len(cells) and length > 0:
            t0, t1 = _clip(p, q, lo, hi, strict=True)
            depth = (t1 - t0) * length
            hit = depth > THIN
            thin |= bool(np.any((depth > 0) & ~hit))
            if hit.any():
                first = float(t0[hit].min())
        if length > 0:
            _, b1 = _clip(p, q, *box, strict=False)
            if b1[0] < 1.0:  # leaves the bounds (p is inside them: it ended the feasible part before)
                if (1.0 - b1[0]) * length > THIN:
                    first = min(first, float(b1[0]))
                else:
                    thin = True
        if first < math.inf:
            return "infeasible", k, first
    return ("thin" if thin else "feasible"), None, None


def _upload(client: httpx.Client, grid: np.ndarray) -> str:
    r = client.post("/maps", json={"grid": grid.astype(int).tolist()})
    assert r.status_code in (200, 201), r.text
    return str(r.json()["id"])


def _check(client: httpx.Client, map_id: str, **body: object) -> dict:
    r = client.post(f"/maps/{map_id}/check", json=body)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def _agrees(grid: np.ndarray, path: list[list[float]], d: float, got: dict) -> bool | None:
    """Whether the service's answer is the oracle's (None: too thin to call)."""
    verdict, seg, t = oracle(grid, path, d)
    if verdict == "thin":
        return None
    if verdict == "feasible":
        return got["feasible"] is True and got["first_infeasible"] is None
    f = got["first_infeasible"]
    if got["feasible"] is not False or f["segment"] != seg:
        return False
    pts = np.asarray(path, dtype=float)
    p, q = (pts[seg], pts[seg + 1]) if len(pts) > 1 else (pts[0], pts[0])
    want = p + t * (q - p)
    if np.hypot(*(np.asarray(f["point_cells"]) - want)) > 1e-6:
        return False
    if f["reason"] == "out_of_bounds":
        return f["cell"] is None
    x, y = f["cell"]
    after = p + min(1.0, t + 1e-5 / max(np.hypot(*(q - p)), 1e-9)) * (q - p)  # just past the entry
    return bool(grid[y, x]) and max(abs(after[0] - x), abs(after[1] - y)) < 0.5 + d + 1e-9


@pytest.mark.parametrize("d", [0.0, 0.25, 0.5])
def test_random_paths_agree_with_an_independent_oracle(client: httpx.Client, d: float) -> None:
    rng = np.random.default_rng(int(d * 100) + 1)
    grid = rng.random((24, 30)) < 0.08
    map_id = _upload(client, grid)
    paths = []
    for _ in range(300):
        n = int(rng.integers(1, 6))
        span = rng.uniform(1, 12)
        start = rng.uniform([-0.4, -0.4], [29.4, 23.4])
        pts = start + np.cumsum(rng.normal(0, span / 2, (n, 2)), axis=0) * (np.arange(n)[:, None] > 0)
        paths.append(np.clip(pts, -0.45, [29.45, 23.45]).tolist() if rng.random() < 0.7 else pts.tolist())
    got = _check(client, map_id, paths=paths, clearance=d)
    assert len(got["results"]) == len(paths)
    verdicts = [_agrees(grid, p, d, r) for p, r in zip(paths, got["results"], strict=True)]
    called = [v for v in verdicts if v is not None]
    wrong = [i for i, v in enumerate(verdicts) if v is False]
    assert not wrong, [(paths[i], got["results"][i], oracle(grid, paths[i], d)) for i in wrong[:3]]
    assert len(called) >= 290
    feasible = sum(1 for r in got["results"] if r["feasible"])
    assert 20 <= feasible <= len(paths) - 20, feasible  # both kinds are exercised
    assert (got["feasible"], got["infeasible"]) == (feasible, len(paths) - feasible)
    assert {r["first_infeasible"]["reason"] for r in got["results"] if not r["feasible"]} >= {"blocked", "out_of_bounds"}


def test_edges_pinches_and_corners(client: httpx.Client) -> None:
    grid = np.zeros((6, 6), dtype=bool)
    grid[2, 2] = grid[2, 3] = True  # two side by side: their shared edge x = 2.5, y 1.5..2.5
    grid[4, 0] = grid[5, 1] = True  # diagonal: a pinch at (0.5, 4.5)
    map_id = _upload(client, grid)
    paths = [
        [[2.5, 0.0], [2.5, 4.0]],  # along the shared edge: infeasible where it meets the squares, y = 1.5
        [[0.0, 5.0], [1.0, 4.0]],  # through the pinch corner (0.5, 4.5)
        [[1.0, 0.5], [1.5, 1.5], [5.0, 1.5]],  # touches the squares' lower edge and corner: feasible
        [[0.0, 0.0], [4.5, 0.0], [4.5, 1.5]],  # touches the corner (3.5, 1.5)? no: x = 4.5, feasible
        [[2.0, 2.0]],  # a single point inside a blocked cell
        [[5.0, 5.0], [5.0, 6.0]],  # leaves the map at y = 5.5
    ]
    res = _check(client, map_id, paths=paths)["results"]
    assert [r["feasible"] for r in res] == [False, False, True, True, False, False]
    assert res[0]["first_infeasible"] == {"segment": 0, "point": [2.5, 1.5], "point_cells": [2.5, 1.5],
                                          "cell": res[0]["first_infeasible"]["cell"], "layer": None, "reason": "blocked"}  # fmt: skip
    assert res[0]["first_infeasible"]["cell"] in ([2, 2], [3, 2])
    assert res[1]["first_infeasible"]["reason"] == "pinch"
    assert res[1]["first_infeasible"]["point"] == pytest.approx([0.5, 4.5], abs=1e-9)
    assert res[1]["first_infeasible"]["cell"] in ([0, 4], [1, 5])
    assert res[4]["first_infeasible"] == {"segment": 0, "point": [2.0, 2.0], "point_cells": [2.0, 2.0], "cell": [2, 2],
                                          "layer": None, "reason": "blocked"}  # fmt: skip
    assert res[5]["first_infeasible"]["reason"] == "out_of_bounds" and res[5]["first_infeasible"]["cell"] is None
    assert res[5]["first_infeasible"]["point"] == pytest.approx([5.0, 5.5], abs=1e-9)
    # with clearance the squares grow: the third path now runs inside the margin
    res = _check(client, map_id, paths=[paths[2]], clearance=0.2)["results"]
    assert res[0]["feasible"] is False and res[0]["first_infeasible"]["segment"] == 0
    # the squares are now [1.3, 3.7] x [1.3, 2.7]: x = 1 + t/2, y = 0.5 + t enters at t = 0.8
    assert res[0]["first_infeasible"]["point"] == pytest.approx([1.4, 1.3], abs=1e-6)


def test_a_change_breaks_the_jobs_that_cross_it(client: httpx.Client) -> None:
    rng = np.random.default_rng(9)
    grid = rng.random((30, 40)) < 0.1
    root = _upload(client, grid)
    free = np.argwhere(~grid)[:, ::-1]
    jobs, paths = [], []
    for _ in range(12):
        s, g = free[rng.choice(len(free), 2, replace=False)].tolist()
        job = client.post("/plan", json={"map": {"id": root}, "start": s, "goal": g, "algorithm": "exact", "clearance": 0.1})
        if job.status_code == 200:
            jobs.append(job.json()["id"])
            paths.append(job.json()["result"]["path"])
    assert len(jobs) >= 8
    batch = client.post("/plans", json={"map": {"id": root}, "algorithm": "exact",
                                         "pairs": [{"start": p[0], "goal": p[-1]} for p in paths[:3]]})  # fmt: skip
    assert batch.status_code == 200, batch.text
    r = client.patch(f"/maps/{root}", json={"changes": [{"rect": [10, 0, 12, 29], "blocked": True}]})
    assert r.status_code in (200, 201), r.text
    version = r.json()["id"]
    new = np.array(client.get(f"/maps/{version}").json()["grid"], dtype=bool)
    on_root = _check(client, root, jobs=jobs)
    assert on_root["infeasible"] == 0 and on_root["feasible"] == len(jobs)
    got = _check(client, version, jobs=[*jobs, batch.json()["id"]])
    assert [r["job"] for r in got["results"]] == [*jobs, *[batch.json()["id"]] * 3]
    assert [r["path_index"] for r in got["results"][-3:]] == [0, 1, 2]
    assert all(r["clearance"] == pytest.approx(0.1) for r in got["results"][: len(jobs)])
    assert got["infeasible"] >= 1
    for path, res in zip(paths, got["results"], strict=False):
        assert _agrees(new, path, 0.1, res) is not False, (path, res, oracle(new, path, 0.1))
        if not res["feasible"]:  # the wall is what breaks them
            assert 10 <= res["first_infeasible"]["cell"][0] <= 12


def test_check_refusals(client: httpx.Client) -> None:
    map_id = _upload(client, np.zeros((5, 5), dtype=bool))
    url = f"/maps/{map_id}/check"
    assert_problem(client.post(url, json={}), 422, "invalid_request")
    assert_problem(client.post(url, json={"paths": [[[0, 0]]], "jobs": ["x"]}), 422, "invalid_request")
    assert_problem(client.post(url, json={"jobs": ["x"], "clearance": 1}), 422, "invalid_request")
    assert_problem(client.post(url, json={"jobs": ["no-such-job"]}), 404, "not_found")
    assert_problem(client.post(url, json={"paths": [[[0, 0]]], "units": "metres"}), 422, "no_map_frame")
    assert_problem(client.post(url, json={"paths": [[[0, 0]]], "clearance": 3}), 422, "invalid_parameter")
    assert_problem(client.post(url, json={"paths": [[]]}), 422, "invalid_parameter")
    assert_problem(client.post(f"/maps/{'0' * 64}/check", json={"paths": [[[0, 0]]]}), 404, "not_found")


def test_paths_in_metres_on_a_map_with_a_frame(client: httpx.Client) -> None:
    values = np.zeros((10, 12), dtype=int)
    values[4, 6] = 100
    msg = {"info": {"width": 12, "height": 10, "resolution": 0.5, "origin": [2.0, -1.0, 0.0]}, "data": values.ravel().tolist()}
    map_id = client.post("/maps", json={"format": "ros_occupancy_grid", "occupancy_grid": msg}).json()["id"]

    def world(x: float, y: float) -> list[float]:
        return [2.0 + (x + 0.5) * 0.5, -1.0 + (y + 0.5) * 0.5]

    got = _check(client, map_id, units="metres", clearance=0.1, paths=[[world(0, 4), world(11, 4)], [world(0, 0), world(11, 0)]])
    first, second = got["results"]
    assert second["feasible"] is True and first["feasible"] is False
    f = first["first_infeasible"]
    # cell (6, 4) dilated by 0.1 m = 0.2 cells: entered at x = 5.3 cells
    assert f["point_cells"] == pytest.approx([5.3, 4.0], abs=1e-6)
    assert f["point"] == pytest.approx(world(5.3, 4.0), abs=1e-6)
    assert f["cell"] == [6, 4] and first["clearance"] == pytest.approx(0.1)
