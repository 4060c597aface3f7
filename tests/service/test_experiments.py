"""Experiments through real HTTP on a real server: create, poll, statistics checked
against an independent computation from GET /jobs, exports, cancel, restart, bad input."""

from __future__ import annotations

import csv
import io
import json
import math
import statistics
import time
from typing import Any

import httpx
import pytest

from tests.support import LONG_JOB, TERMINAL, assert_problem, job_count

SMALL: dict[str, Any] = {
    "map": {"preset": "paper-env1"},
    "configurations": [
        {"algorithm": "astar"},
        {"algorithm": "mga", "variant": "enhanced", "params": {"iterations": 5, "population": 10}},
        {"algorithm": "mpso", "params": {"iterations": 20, "particles": 5}},
    ],
    "runs": 3,
    "timeout_s": 60,
}

@pytest.fixture
def client(app_client: httpx.Client) -> httpx.Client:
    """This module's tests run in process (``tests/support.py``), on SQLite and PostgreSQL, except where a process is the point."""
    return app_client


def wait_experiment(client: httpx.Client, exp_id: str, timeout: float = 300.0, until: str = "done") -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        body = client.get(f"/experiments/{exp_id}").json()
        if body["status"] == until:
            return body  # type: ignore[no-any-return]
        if time.monotonic() > deadline:
            raise AssertionError(f"experiment {exp_id} still {body['status']} ({body['progress']}) after {timeout} s")
        time.sleep(0.2)


def q(values: list[float], p: int) -> float | None:
    """Percentile p (linear interpolation), computed with the standard library."""
    if not values:
        return None
    if len(values) == 1:
        return values[0]
    return statistics.quantiles(values, n=100, method="inclusive")[p - 1]


def csv_rows(client: httpx.Client, exp_id: str) -> list[dict[str, str]]:
    r = client.get(f"/experiments/{exp_id}.csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    return list(csv.DictReader(io.StringIO(r.text)))


def close(a: float | None, b: float | None) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and math.isclose(a, b, rel_tol=1e-9))


def _params(client: httpx.Client) -> dict[str, Any]:
    """The small configurations with parameter names this installation accepts."""
    algos = {a["name"]: a for a in client.get("/algorithms").json()}
    body = json.loads(json.dumps(SMALL))
    for c in body["configurations"]:
        names = set(algos[c["algorithm"]]["params"].get("properties", {}))
        c["params"] = {k: v for k, v in c.get("params", {}).items() if k in names}
    return body


def test_experiment_runs_to_done_with_statistics_from_its_jobs(client: httpx.Client) -> None:
    body = _params(client)
    r = client.post("/experiments", json=body)
    assert r.status_code == 202, r.text
    exp = r.json()
    assert r.headers["location"].endswith(f"/experiments/{exp['id']}")
    assert exp["status"] in ("queued", "running", "done")  # ten small jobs on two workers may all end before the answer
    assert exp["progress"]["total"] == 3 * 3 + 1
    done = wait_experiment(client, exp["id"])
    assert done["progress"] == {"done": 10, "total": 10}

    rows = csv_rows(client, exp["id"])
    assert len(rows) == 10
    jobs = {row["job_id"]: client.get(f"/jobs/{row['job_id']}").json() for row in rows}
    assert all(j["status"] in TERMINAL for j in jobs.values())
    optimum_job = jobs[done["optimum"]["job_id"]]
    assert optimum_job["algorithm"] == "exact" and optimum_job["status"] == "succeeded"
    optimum = optimum_job["result"]["length"]
    preset = client.get("/presets/paper-env1").json()
    assert math.isclose(optimum, preset["exact_length"], rel_tol=1e-9)
    assert close(done["optimum"]["length"], optimum)

    for i, conf in enumerate(done["configurations"]):
        mine = [j for j in jobs.values() if j["id"] != optimum_job["id"] and j["algorithm"] == body["configurations"][i]["algorithm"]]
        assert sorted(j["seed"] for j in mine) == [1, 2, 3]
        solved = [j for j in mine if j["status"] == "succeeded"]
        lengths = sorted(j["result"]["length"] for j in solved)
        times = [j["timings"]["planning_s"] for j in mine if j["timings"]["planning_s"] is not None]
        ratios = [x / optimum for x in lengths]
        assert conf["runs"] == 3
        assert conf["succeeded"] == len(solved)
        assert close(conf["length"]["min"], lengths[0] if lengths else None)
        assert close(conf["length"]["median"], statistics.median(lengths) if lengths else None)
        assert close(conf["length"]["p95"], q(lengths, 95))
        assert close(conf["ratio_to_optimum"]["median"], statistics.median(ratios) if ratios else None)
        assert close(conf["ratio_to_optimum"]["p95"], q(ratios, 95))
        assert close(conf["planning_s"]["median"], statistics.median(times) if times else None)
        assert close(conf["planning_s"]["p95"], q(times, 95))
        for x in lengths:  # no planner beats the exact optimum
            assert x >= optimum - 1e-6
    # A* is deterministic: all three seeds give one length
    astar = done["configurations"][0]
    assert astar["succeeded"] == 3 and astar["length"]["min"] == astar["length"]["p95"]

    # a finished experiment cannot be cancelled
    assert_problem(client.delete(f"/experiments/{exp['id']}"), 409, "experiment_finished")


def parse_ompl_log(text: str) -> dict[str, Any]:
    """A reader written to ompl_benchmark_statistics.py's rules (readBenchmarkLog):
    optional "<lib> version <v>", "Experiment <name>", optional "<n> experiment
    properties", "Running on", "Starting at", a <<<| |>>> setup block, an optional
    cpuinfo block, seed, time limit, memory limit, optional runs per planner, total time,
    optional enums, "<n> planners", then per planner: name, common properties, run
    properties, runs (values ending in "; "), optional progress, and ".".""" 
    lines = text.split("\n")
    assert lines[-1] == "", "the log ends with a newline"
    it = iter(lines[:-1])
    out: dict[str, Any] = {"planners": {}}

    def nxt() -> str:
        return next(it)

    line = nxt()
    if line.split()[1:2] == ["version"]:
        out["version"] = line
        line = nxt()
    assert line.split()[0] == "Experiment", line
    out["name"] = line.split()[-1]
    line = nxt()
    if line.split()[-2:] == ["experiment", "properties"]:
        for _ in range(int(line.split()[0])):
            name_type, _value = nxt().split("=")
            assert name_type.split()[1] in ("REAL", "INTEGER", "BOOLEAN", "STRING")
        line = nxt()
    assert line.split()[0] == "Running", line
    assert nxt().split()[0] == "Starting"
    assert nxt() == "<<<|"
    setup = []
    while (line := nxt()) != "|>>>":
        setup.append(line)
    out["setup"] = setup
    line = nxt()
    if line == "<<<|":  # optional cpuinfo
        while nxt() != "|>>>":
            pass
        line = nxt()
    assert line.split()[-2:] == ["random", "seed"], line
    out["time_limit"] = float((line := nxt()).split()[0])
    assert line.split()[-3:] == ["seconds", "per", "run"], line
    line = nxt()
    assert line.split()[-3:] == ["MB", "per", "run"], line
    float(line.split()[0])
    line = nxt()
    if line.split()[-3:] == ["runs", "per", "planner"]:
        out["runs_per_planner"] = int(line.split()[0])
        line = nxt()
    assert line.split()[-1] == "seconds" or "collect" in line, line
    float(line.split()[0])
    line = nxt()
    if line.split()[-2:-1] == ["enum"]:
        for _ in range(int(line.split()[0])):
            nxt()
        line = nxt()
    assert line.split()[-1] == "planners", line
    for _ in range(int(line.split()[0])):
        name = nxt()
        assert name and " " not in name
        ncommon = nxt()
        assert ncommon.endswith("common properties")
        common = [nxt() for _ in range(int(ncommon.split()[0]))]
        nprops = nxt()
        assert nprops.endswith("properties for each run")
        props = []
        for _ in range(int(nprops.split()[0])):
            field = nxt().split()
            assert field[-1] in ("REAL", "INTEGER", "BOOLEAN")
            props.append(("_".join(field[:-1]), field[-1]))
        nruns = nxt()
        assert nruns.split()[-1] == "runs"
        runs = []
        for _ in range(int(nruns.split()[0])):
            raw = nxt()
            assert raw.endswith("; ")
            values = [None if x in ("", "nan", "inf") else float(x) for x in raw.split("; ")[:-1]]
            assert len(values) == len(props)
            runs.append(dict(zip([p for p, _ in props], values, strict=True)))
        assert nxt() == "."
        out["planners"][name] = {"common": common, "properties": props, "runs": runs}
    assert next(it, None) is None, "nothing after the last planner"
    return out


def test_exports_csv_and_ompl_log(client: httpx.Client) -> None:
    body = _params(client)
    body["configurations"] = body["configurations"][:2]
    body["runs"] = 2
    exp = client.post("/experiments", json=body).json()
    done = wait_experiment(client, exp["id"])
    rows = csv_rows(client, exp["id"])
    assert [r["configuration"] for r in rows] == ["-1", "0", "0", "1", "1"]
    assert [r["seed"] for r in rows[1:]] == ["1", "2", "1", "2"]
    for r in rows:
        job = client.get(f"/jobs/{r['job_id']}").json()
        assert r["status"] == job["status"] and int(r["seed"]) == job["seed"]
        if job["status"] == "succeeded":
            assert float(r["length"]) == job["result"]["length"]

    r = client.get(f"/experiments/{exp['id']}/ompl.log")
    assert r.status_code == 200
    log = parse_ompl_log(r.text)
    assert log["name"] == f"gridplan-{exp['id']}"
    assert log["runs_per_planner"] == 2 and log["time_limit"] == 60.0
    assert len(log["planners"]) == 2
    for (name, planner), conf in zip(log["planners"].items(), done["configurations"], strict=True):
        assert conf["algorithm"] in name
        names = [p for p, _ in planner["properties"]]
        assert {"time", "solved", "length"} <= set(names)
        assert len(planner["runs"]) == 2
        solved = [x for x in planner["runs"] if x["solved"] == 1.0]
        assert len(solved) == conf["succeeded"]
        if solved:
            assert min(x["length"] for x in solved) == pytest.approx(conf["length"]["min"])


@pytest.mark.parametrize(
    ("change", "status", "code"),
    [
        ({"runs": 0}, 422, "invalid_parameter"),
        ({"runs": 1001}, 422, "invalid_parameter"),
        ({"configurations": []}, 422, "invalid_parameter"),
        ({"configurations": [{"algorithm": "nope"}]}, 422, "invalid_parameter"),
        ({"configurations": [{"algorithm": "mga", "variant": "nope"}]}, 422, "invalid_parameter"),
        ({"configurations": [{"algorithm": "mga", "params": {"population": -4}}]}, 422, "invalid_parameter"),
        ({"configurations": [{"algorithm": "astar"}, {"algorithm": "astar"}]}, 422, "invalid_parameter"),
        ({"map": {"preset": "nope"}}, 422, "invalid_parameter"),
        ({"map": {"id": "0" * 64}}, 404, "not_found"),
        ({"map": {"grid": [[0, 0], [0, 0]]}}, 422, "invalid_map"),
        ({"start": [-5, 3]}, 422, "start_out_of_bounds"),
        ({"timeout_s": 100000}, 422, "invalid_parameter"),
        ({"clearance": -1}, 422, "invalid_parameter"),
    ],
)
def test_bad_input_stores_nothing(client: httpx.Client, change: dict[str, Any], status: int, code: str) -> None:
    body = {"map": {"preset": "paper-env1"}, "configurations": [{"algorithm": "astar"}], "runs": 2, **change}
    before = job_count(client)
    r = client.post("/experiments", json=body)
    assert r.status_code == status, r.text
    assert r.json()["code"] == code, r.json()
    assert job_count(client) == before


def test_unknown_experiment_is_404(client: httpx.Client) -> None:
    for path in ("/experiments/nope", "/experiments/nope.csv", "/experiments/nope/ompl.log"):
        assert_problem(client.get(path), 404, "not_found")
    assert_problem(client.delete("/experiments/nope"), 404, "not_found")


def _long_experiment(runs: int) -> dict[str, Any]:
    return {
        "map": LONG_JOB["map"],
        "configurations": [{"algorithm": "mga", "params": LONG_JOB["params"]}],
        "runs": runs,
        "timeout_s": 90,
    }


def test_cancel_stops_running_and_queued_runs(make_app_server: Any) -> None:
    srv = make_app_server(workers=1)
    with srv.client() as c:
        exp = c.post("/experiments", json=_long_experiment(3)).json()
        deadline = time.monotonic() + 60
        while not any(w["job_id"] for w in c.get("/readyz").json()["pool"]["workers"]):
            assert time.monotonic() < deadline, "no run started"
            time.sleep(0.1)
        r = c.delete(f"/experiments/{exp['id']}")
        assert r.status_code == 200, r.text
        assert r.json()["status"] == "cancelled"
        rows = csv_rows(c, exp["id"])
        jobs = [c.get(f"/jobs/{row['job_id']}").json() for row in rows]
        runs = [j for j in jobs if j["algorithm"] == "mga"]
        assert len(runs) == 3 and all(j["status"] == "cancelled" for j in runs), [j["status"] for j in runs]
        # the worker is free again (the running planner was stopped)
        deadline = time.monotonic() + 30
        while any(w["job_id"] for w in c.get("/readyz").json()["pool"]["workers"]):
            assert time.monotonic() < deadline, "a cancelled run kept its worker"
            time.sleep(0.1)
        body = c.get(f"/experiments/{exp['id']}").json()
        assert body["status"] == "cancelled" and body["progress"]["done"] == body["progress"]["total"]
        assert_problem(c.delete(f"/experiments/{exp['id']}"), 409, "experiment_finished")


def test_experiment_survives_a_server_kill(make_server: Any) -> None:
    srv = make_server(GRIDPLAN_WORKERS="1").start()
    # each run ends on its deadline with its best path (a success): as long on any host
    body = {**_long_experiment(6), "timeout_s": 0.5}
    with srv.client() as c:
        exp = c.post("/experiments", json=body).json()
        deadline = time.monotonic() + 120
        while (p := c.get(f"/experiments/{exp['id']}").json()["progress"])["done"] < 2:
            assert time.monotonic() < deadline, p
            time.sleep(0.1)
        assert p["done"] < p["total"], "the experiment finished before the kill; make its runs longer"
    srv.kill()
    again = make_server(srv.database_url, GRIDPLAN_WORKERS="1").start()
    with again.client() as c:
        done = wait_experiment(c, exp["id"], timeout=240)
        assert done["progress"] == {"done": 7, "total": 7}
        conf = done["configurations"][0]
        assert conf["runs"] == 6
        rows = csv_rows(c, exp["id"])
        statuses = [c.get(f"/jobs/{r['job_id']}").json()["status"] for r in rows]
        assert all(s in TERMINAL for s in statuses)
        assert conf["succeeded"] == sum(1 for r, s in zip(rows, statuses) if r["configuration"] == "0" and s == "succeeded")
        assert conf["succeeded"] == 6


def test_an_experiment_too_large_is_refused(client: httpx.Client) -> None:
    body = {"map": {"preset": "paper-env1"}, "configurations": [{"algorithm": "astar"}] * 11, "runs": 1000}
    before = job_count(client)
    problem = assert_problem(client.post("/experiments", json=body), 422, "invalid_parameter")
    assert "GRIDPLAN_MAX_EXPERIMENT_JOBS" in problem["detail"]
    assert job_count(client) == before


def test_a_full_queue_refuses_new_experiments(make_app_server: Any) -> None:
    srv = make_app_server(workers=1, queue_limit=2)
    with srv.client() as c:
        first = c.post("/experiments", json=_long_experiment(3))
        assert first.status_code == 202, first.text  # admitted while the queue had room
        r = c.post("/experiments", json={"map": {"preset": "paper-env1"}, "configurations": [{"algorithm": "astar"}], "runs": 1})
        assert_problem(r, 503, "queue_full")
        assert "retry-after" in r.headers
        assert c.delete(f"/experiments/{first.json()['id']}").status_code == 200
