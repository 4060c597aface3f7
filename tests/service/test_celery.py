"""The ``celery`` backend end to end: the API and two ``gridplan worker`` processes on
loopback, Redis as broker, PostgreSQL as database, run with the commands and settings of
``docker-compose.yml`` (the services become processes; hosts become 127.0.0.1).

Needs Redis at 127.0.0.1:6379 and PostgreSQL at 127.0.0.1:5432; skipped when they are
absent, except with ``GRIDPLAN_REQUIRE_SERVICES=1`` (CI), where that is a failure.
"""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from planners import plan
from planners.formats.presets import get_preset
from tests.conftest import ROOT, ServerProcess, drop_postgres_database, fresh_database_url, postgres_base_url
from tests.support import TERMINAL

REDIS = ("127.0.0.1", 6379)
REQUIRE = os.environ.get("GRIDPLAN_REQUIRE_SERVICES") == "1"
MAX_TIMEOUT_S = 6  # jobs stay short; recovery rests on leases at their defaults (GRIDPLAN_LEASE_S=15)

pytestmark = pytest.mark.timeout(240)


def compose() -> dict[str, Any]:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())  # type: ignore[no-any-return]


def _missing_redis() -> str | None:
    try:
        with socket.create_connection(REDIS, timeout=2) as s:
            s.sendall(b"PING\r\n")
            if not s.recv(16).startswith(b"+PONG"):
                return "Redis at 127.0.0.1:6379 does not answer PING"
    except OSError as exc:
        return f"Redis at 127.0.0.1:6379 is not reachable ({exc})"
    return None


def _redis_flushdb(db: int, port: int = REDIS[1]) -> None:
    with socket.create_connection((REDIS[0], port), timeout=2) as s:
        s.sendall(f"SELECT {db}\r\nFLUSHDB\r\n".encode())
        s.recv(64)


def _redis_free_db(port: int = REDIS[1]) -> int:
    """A random database number no client of this Redis has selected: a worker another
    test left behind (or another run on this Redis) would take this test's messages and
    try to run them against its own database, leaving this test's jobs queued."""
    with socket.create_connection((REDIS[0], port), timeout=2) as s:
        s.sendall(b"CLIENT LIST\r\n")
        data = b""
        while b"\r\n" not in data:
            data += s.recv(65536)
        head, data = data.split(b"\r\n", 1)
        size = int(head.lstrip(b"$"))  # a bulk string: its length, then the text and CRLF
        while len(data) < size + 2:
            data += s.recv(65536)
    used = {int(m) for m in re.findall(rb" db=(\d+) ", data)}
    free = [db for db in range(1, 16) if db not in used]
    random.shuffle(free)
    for db in free:  # claimed in database 0, so that stacks started at once (pytest -n) never share one
        if _redis_call(port, f"SET gridplan-test-db:{db} {os.getpid()} NX EX 1800").startswith(b"+OK"):
            return db
    return random.choice(free or list(range(1, 16)))


def _redis_call(port: int, command: str) -> bytes:
    """One command to database 0; its reply's first line."""
    with socket.create_connection((REDIS[0], port), timeout=2) as s:
        s.sendall(command.encode() + b"\r\n")
        data = b""
        while b"\r\n" not in data:
            chunk = s.recv(256)
            if not chunk:
                break
            data += chunk
    return data


def _redis_llen(db: int, port: int, key: str) -> int:
    with socket.create_connection((REDIS[0], port), timeout=2) as s:
        s.sendall(f"SELECT {db}\r\nLLEN {key}\r\n".encode())
        data = b""
        while data.count(b"\r\n") < 2:
            data += s.recv(64)
    return int(data.split(b"\r\n")[1].lstrip(b":"))


class Stack:
    """The compose services as processes: migrate once, one API, named workers."""

    def __init__(self, tmp: Path, redis_port: int = REDIS[1]) -> None:
        self.tmp = tmp
        self.services = compose()["services"]
        self.db_url = fresh_database_url(tmp, "postgresql")
        self.redis_port = redis_port
        self.redis_db = _redis_free_db(redis_port)
        _redis_flushdb(self.redis_db, redis_port)
        self.api: ServerProcess | None = None
        self.workers: dict[str, subprocess.Popen[bytes]] = {}

    def env(self, service: str, **extra: str) -> dict[str, str]:
        """The service's compose environment, pointed at this machine's PostgreSQL and Redis."""
        env = {k: str(v) for k, v in self.services[service].get("environment", {}).items()}
        env.update(
            GRIDPLAN_DATABASE_URL=self.db_url,
            GRIDPLAN_BROKER_URL=f"redis://127.0.0.1:{self.redis_port}/{self.redis_db}",
            GRIDPLAN_MAX_TIMEOUT_S=str(MAX_TIMEOUT_S),
            GRIDPLAN_DEFAULT_TIMEOUT_S=str(MAX_TIMEOUT_S),
            GRIDPLAN_LOG_LEVEL=os.environ.get("TEST_CELERY_LOG", "warning"),
            **extra,
        )
        return env

    def command(self, service: str) -> list[str]:
        cmd = self.services[service]["command"]
        assert cmd[0] == "gridplan"
        return [sys.executable, "-m", "service", *cmd[1:]]

    def migrate(self) -> None:
        subprocess.run(self.command("migrate"), cwd=ROOT, env={**os.environ, **self.env("migrate")}, check=True)

    def start_api(self, **extra: str) -> ServerProcess:
        # ServerProcess runs `gridplan serve --host 127.0.0.1 --port P` (compose: 0.0.0.0:8000)
        assert self.command("api")[3] == "serve"
        env = self.env("api", **extra)
        env.pop("GRIDPLAN_DATABASE_URL")
        self.api = ServerProcess(self.db_url, self.tmp / "api.log", **env).start()
        return self.api

    def start_worker(self, name: str, **extra: str) -> subprocess.Popen[bytes]:
        env = {**os.environ, **self.env("worker", **{"GRIDPLAN_WORKERS": "1", **extra})}
        with open(self.tmp / f"worker-{name}.log", "ab") as log:
            proc = subprocess.Popen(
                self.command("worker"),
                cwd=ROOT,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        self.workers[name] = proc
        return proc

    def kill_worker(self, name: str) -> None:
        """SIGKILL the whole worker: its parent and its pool processes (one process group)."""
        proc = self.workers.pop(name)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)

    def logs(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}" for p in self.tmp.glob("*.log"))

    def keep_both_busy(self, client: Any, body: dict[str, Any], first_seed: int, jobs: int) -> list[str]:
        """Post ``jobs`` plans, then keep two queued until both workers run one at once.

        A worker restarted by an earlier test may still be starting (warming its
        planners on a loaded machine): the other one must not drain a fixed batch
        meanwhile, or the two would never overlap. Gives up after 180 s."""
        ids: list[str] = []

        def post() -> None:
            job = client.post("/plan", params={"wait": 0}, json={**body, "seed": first_seed + len(ids)})
            ids.append(job.json()["id"])

        for _ in range(jobs):
            post()
        deadline = time.monotonic() + 180
        while True:
            running = [j for j in client.get("/jobs", params={"status": "running"}).json()["items"] if j["id"] in ids]
            if len(running) >= 2:
                return ids
            assert time.monotonic() < deadline, f"two jobs never ran at once\n{self.logs()}"
            queued = [j for j in client.get("/jobs", params={"status": "queued"}).json()["items"] if j["id"] in ids]
            if len(queued) < 2:
                post()
            time.sleep(0.05)

    def wait_all(self, client: Any, ids: list[str], timeout: float) -> dict[str, dict[str, Any]]:
        """:func:`wait_all`, with the stack's logs in the failure."""
        try:
            return wait_all(client, ids, timeout)
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n{self.logs()}") from None

    def close(self) -> None:
        for name in list(self.workers):
            proc = self.workers.pop(name)
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(10)
        if self.api is not None:
            self.api.stop()
        try:
            _redis_flushdb(self.redis_db, self.redis_port)
            _redis_call(self.redis_port, f"DEL gridplan-test-db:{self.redis_db}")
        except OSError:
            pass
        drop_postgres_database(self.db_url)


def _require_services() -> None:
    missing = _missing_redis()
    if missing:
        if REQUIRE:
            pytest.fail(f"GRIDPLAN_REQUIRE_SERVICES=1 but {missing}")
        pytest.skip(f"{missing}: the Celery tests need Redis and PostgreSQL")
    postgres_base_url()  # skips (or, with GRIDPLAN_REQUIRE_SERVICES=1, fails) without PostgreSQL


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    _require_services()
    s = Stack(tmp_path_factory.mktemp("celery"))
    try:
        s.migrate()
        s.start_api()
        s.start_worker("a")
        s.start_worker("b")
        yield s
    finally:
        s.close()


def wait_all(client: Any, ids: list[str], timeout: float) -> dict[str, dict[str, Any]]:
    """Poll the job list until every id is terminal."""
    deadline = time.monotonic() + timeout
    done: dict[str, dict[str, Any]] = {}
    while True:
        for jid in ids:
            if jid not in done:
                job = client.get(f"/jobs/{jid}").json()
                if job["status"] in TERMINAL:
                    done[jid] = job
        if len(done) == len(ids):
            return done
        if time.monotonic() > deadline:
            pending = {j: client.get(f"/jobs/{j}").json()["status"] for j in ids if j not in done}
            raise AssertionError(f"{len(pending)} job(s) not terminal after {timeout} s: {pending}")
        time.sleep(0.2)


# Algorithm, variant, params: each reaches its answer well inside the timeout, so the
# result depends only on the seed (and can be compared with an in-process run).
MIX: list[tuple[str, str | None, dict[str, Any]]] = [
    ("astar", None, {}),
    ("thetastar", None, {}),
    ("exact", None, {}),
    ("mpso", "enhanced", {}),
    ("mpso", "enhanced", {"particles": 10}),
    ("mga", "enhanced", {"iterations": 20}),
    ("mga", "paper", {"iterations": 20}),
]


def test_mixed_jobs_succeed_and_equal_local_results(stack: Stack) -> None:
    assert stack.api is not None
    problem = get_preset("paper-env1")
    jobs = []
    with stack.api.client() as c:
        for i in range(10 * len(MIX)):  # ten of each, as one queue
            algorithm, variant, params = MIX[i % len(MIX)]
            body = {
                "map": {"preset": "paper-env1"},
                "algorithm": algorithm,
                "variant": variant,
                "params": params,
                "seed": 1000 + i,
                "timeout_s": MAX_TIMEOUT_S,
            }
            r = c.post("/plan", params={"wait": 0}, json=body)
            assert r.status_code == 202, r.text
            jobs.append((r.json()["id"], algorithm, variant, params, 1000 + i))
        done = stack.wait_all(c, [j[0] for j in jobs], timeout=150)
        assert c.get("/jobs", params={"limit": 1}).json()["total"] == len(jobs)
    for job_id, algorithm, variant, params, seed in jobs:
        job = done[job_id]
        assert job["status"] == "succeeded", (job, algorithm, variant, seed)
        assert job["attempts"] == 1, job
        assert job["timings"]["planning_s"] is not None and job["timings"]["started_at"] is not None
        local = plan(problem, algorithm, variant=variant, params=params, seed=seed)
        assert local.status.has_path
        np.testing.assert_allclose(
            np.asarray(job["result"]["path"]),
            np.asarray(local.path),
            atol=1e-9,
            err_msg=f"{algorithm}/{variant} seed {seed}: worker {job['result']['planner_status']} in "
            f"{job['timings']['planning_s']:.2f} s, in-process {local.status.value} in {local.elapsed_s:.2f} s",
        )
        assert job["result"]["length"] == pytest.approx(local.length, abs=1e-9)


def test_a_plans_batch_runs_on_a_celery_worker(stack: Stack) -> None:
    """The second job kind needs nothing of the backend: a worker runs it from its row."""
    assert stack.api is not None
    problem = get_preset("paper-env1")
    pairs = [([1.0, 1.0], [22.0, 30.0]), ([2.0, 5.0], [20.0, 3.0]), ([10.0, 10.0], [1.0, 28.0])]
    body = {"map": {"preset": "paper-env1"}, "pairs": [{"start": a, "goal": b} for a, b in pairs]}
    with stack.api.client() as c:
        job = c.post("/plans", params={"wait": 0}, json=body).json()
        done = stack.wait_all(c, [job["id"]], timeout=60)[job["id"]]
    assert done["kind"] == "plans" and done["status"] == "succeeded", done
    for (a, b), res in zip(pairs, done["results"], strict=True):
        alone = plan(problem.with_endpoints(a, b), "exact")
        assert res["length"] == pytest.approx(alone.length, abs=1e-9) and res["proven_optimal"]


def test_a_costmap_layer_reaches_a_celery_worker_from_the_database(stack: Stack) -> None:
    """A worker reads a costmap layer's values by its id (the job's row names it): the cost is the
    8-connected optimum of those values, as on the local pool."""
    from tests.planners.cost_reference import dijkstra_8

    assert stack.api is not None
    h, w = 12, 20
    occupancy = np.zeros((h, w), dtype=int)
    occupancy[0:9, 8:11] = 80
    info = {"width": w, "height": h, "resolution": 0.1, "origin": [0.0, 0.0, 0.0]}
    with stack.api.client() as c:
        map_id = c.post("/maps", json={"format": "ros_occupancy_grid",
                                       "occupancy_grid": {"info": info, "data": [0] * (h * w)}}).json()["id"]  # fmt: skip
        mask = {"format": "ros_occupancy_grid", "occupancy_grid": {"info": info, "data": occupancy.ravel().tolist()}}
        layer = c.post(f"/maps/{map_id}/layers", json={"kind": "costmap", "mask": mask}).json()
        body = {"map": {"id": map_id, "layers": [layer["id"]]}, "start": [1, 2], "goal": [18, 2], "algorithm": "astar"}
        jobs = [c.post("/plan", params={"wait": 0}, json=body).json()["id"] for _ in range(2)]
        done = stack.wait_all(c, jobs, timeout=60)
    factors = 1.0 + 2.0 * np.rint(occupancy * 2.52) / 252.0
    want = dijkstra_8(np.zeros((h, w), dtype=bool), factors, (1, 2), (18, 2))
    for job in done.values():
        assert job["status"] == "succeeded", job
        assert job["result"]["cost"] == pytest.approx(want, rel=1e-9)


def test_a_celery_worker_repairs_a_versions_mesh_from_the_parent_it_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A Celery worker gets no hint when a map is PATCHed: on a version's first job it repairs the mesh
    from the parent's when it holds the parent (its log says so); the exact lengths on each version
    are those of the version's grid prepared from scratch here (1e-9)."""
    from planners import PlanningError, Problem

    _require_services()
    monkeypatch.setenv("TEST_CELERY_LOG", "info")
    s = Stack(tmp_path)
    try:
        s.migrate()
        s.start_api()
        s.start_worker("solo")
        assert s.api is not None
        grid = np.random.default_rng(11).random((60, 60)) < 0.2
        rng = np.random.default_rng(5)
        with s.api.client() as c:
            parent = c.post("/maps", json={"grid": grid.astype(int).tolist()}).json()["id"]
            free = np.argwhere(~grid)[:, ::-1].tolist()
            first = c.post("/plan", params={"wait": 0},
                           json={"map": {"id": parent}, "start": free[0], "goal": free[-1], "algorithm": "exact"}).json()  # fmt: skip
            s.wait_all(c, [first["id"]], timeout=60)
            for k in range(3):
                x, y = (int(v) for v in rng.integers(0, 54, 2))
                r = c.patch(f"/maps/{parent}", json={"changes": [{"rect": [x, y, x + 5, y + 5], "blocked": k % 2 == 0}]})
                assert r.status_code == 201, r.text
                vid = r.json()["id"]
                want = np.array(c.get(f"/maps/{vid}").json()["grid"], dtype=bool)
                cells = np.argwhere(~want)[:, ::-1]
                pairs = [cells[rng.choice(len(cells), 2, replace=False)].tolist() for _ in range(30)]
                body = {"map": {"id": vid}, "algorithm": "exact", "pairs": [{"start": a, "goal": b} for a, b in pairs]}
                job = c.post("/plans", params={"wait": 0}, json=body).json()
                done = s.wait_all(c, [job["id"]], timeout=60)[job["id"]]
                assert done["status"] == "succeeded", done
                base = Problem.create(want, pairs[0][0], pairs[0][1])
                for (a, b), got in zip(pairs, done["results"], strict=True):
                    try:
                        alone = plan(base.with_endpoints(a, b), "exact")
                    except PlanningError:
                        assert got["length"] is None, (a, b, got)
                        continue
                    assert got["length"] == pytest.approx(alone.length, abs=1e-9), (a, b)
                log = (tmp_path / "worker-solo.log").read_text(errors="replace")
                assert f"map {vid} prepared: mesh repaired from {parent}" in log, s.logs()
                parent = vid
    finally:
        s.close()


def test_cancel_reaches_running_and_queued_jobs(stack: Stack) -> None:
    """DELETE writes the cancel to the database: a running job on a worker stops (its
    search sees the row through ``Termination.cancel``), a queued job never starts."""
    assert stack.api is not None
    long = {
        "map": {"preset": "paper-env1"},
        "algorithm": "mga",
        "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
        "timeout_s": MAX_TIMEOUT_S,
    }
    with stack.api.client() as c:
        ids = [c.post("/plan", params={"wait": 0}, json={**long, "seed": 50 + i}).json()["id"] for i in range(3)]
        deadline = time.monotonic() + 60
        while True:  # both workers busy, the third job waits in the queue
            running = {j["id"] for j in c.get("/jobs", params={"status": "running"}).json()["items"]}
            if len(running & set(ids)) >= 2:
                break
            assert time.monotonic() < deadline, f"two jobs never ran at once\n{stack.logs()}"
            time.sleep(0.05)
        queued = next(j for j in ids if j not in running)
        victim = next(j for j in ids if j in running)
        for jid in (victim, queued):
            r = c.delete(f"/jobs/{jid}")
            assert r.status_code in (200, 202), r.text
        done = wait_all(c, ids, timeout=60)
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and f"job {victim} ended cancelled" not in stack.logs():
            time.sleep(0.2)
        done = {j: c.get(f"/jobs/{j}").json() for j in ids}
    assert done[victim]["status"] == "cancelled" and done[victim]["error"]["code"] == "cancelled"
    assert done[queued]["status"] == "cancelled" and done[queued]["attempts"] == 0, done[queued]
    # the worker's search stopped on the cancel (not at its deadline), and its late
    # result did not overwrite the cancelled row
    assert f"job {victim} ended cancelled" in stack.logs(), stack.logs()


def test_sigkill_whole_worker_reruns_its_jobs_within_a_minute(stack: Stack) -> None:
    """Both workers busy; SIGKILL worker a (parent and pool): its lease runs out, a sweeper
    requeues and re-sends its job, which finishes on worker b, all within 60 s at the
    default lease (the broker's visibility timeout stays at 300 s and plays no part);
    nothing is lost or run to two results."""
    assert stack.api is not None
    body = {
        "map": {"preset": "paper-env1"},
        "algorithm": "mga",
        "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
        "timeout_s": 3,  # each job runs ~3 s, then returns its best path (succeeded)
        "seed": 7,
    }
    with stack.api.client() as c:
        before = c.get("/jobs", params={"limit": 1}).json()["total"]
        ids = stack.keep_both_busy(c, body, first_seed=7, jobs=6)
        stack.kill_worker("a")
        t_kill = time.monotonic()
        done = stack.wait_all(c, ids, timeout=90)
        elapsed = time.monotonic() - t_kill
        assert c.get("/jobs", params={"limit": 1}).json()["total"] == before + len(ids)
    statuses = {j["status"] for j in done.values()}
    assert statuses == {"succeeded"}, done
    # the job worker a held was claimed a second time (by b), and only one result stands
    assert max(j["attempts"] for j in done.values()) == 2, [j["attempts"] for j in done.values()]
    assert all(j["attempts"] <= 2 for j in done.values())
    assert elapsed < 60, elapsed  # the lease, not the broker's 300 s visibility timeout
    print(f"celery worker SIGKILL: all {len(ids)} jobs done {elapsed:.1f} s after the kill")
    stack.start_worker("a")  # back to two workers for any later test


def test_sigterm_lets_a_workers_running_job_finish_and_leaves_the_rest(stack: Stack) -> None:
    """``docker stop`` of a worker (SIGTERM to its main process): it takes no new job,
    lets the one it runs end (stored once, attempt 1, not run again elsewhere) and
    exits; the jobs still queued run on the other worker."""
    assert stack.api is not None
    body = {
        "map": {"preset": "paper-env1"},
        "algorithm": "mga",
        "params": {"iterations": 1000, "population": 2000, "max_population": 20000},
        "timeout_s": 3,
    }
    with stack.api.client() as c:
        ids = stack.keep_both_busy(c, body, first_seed=40, jobs=5)
        proc = stack.workers.pop("a")
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        try:
            proc.wait(MAX_TIMEOUT_S + 20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
            raise AssertionError(f"worker a did not stop on SIGTERM\n{stack.logs()}") from None
        stopped_s = time.monotonic() - t0
        done = wait_all(c, ids, timeout=90)
    assert {j["status"] for j in done.values()} == {"succeeded"}, done
    # the two running at the SIGTERM finished where they ran: nobody ran a job twice
    assert all(j["attempts"] == 1 for j in done.values()), [j["attempts"] for j in done.values()]
    assert stopped_s < MAX_TIMEOUT_S + 15, stopped_s
    print(f"celery worker SIGTERM: stopped in {stopped_s:.1f} s, its job finished, {len(ids)} jobs done once each")
    stack.start_worker("a")


class OwnRedis:
    """A private ``redis-server`` (append-only file, as in docker-compose.yml) that a
    test may stop and start again without disturbing anyone else's Redis."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = int(s.getsockname()[1])
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> None:
        redis_cmd = compose()["services"]["redis"]["command"]
        self.proc = subprocess.Popen(
            [
                shutil.which("redis-server") or "redis-server",
                *redis_cmd[1:],
                "--port",
                str(self.port),
                "--bind",
                "127.0.0.1",
                "--dir",
                str(self.dir),
                "--save",
                "",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        deadline = time.monotonic() + 20
        while True:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1) as s:
                    s.sendall(b"PING\r\n")
                    if s.recv(16).startswith(b"+PONG"):
                        return
            except OSError:
                pass
            assert time.monotonic() < deadline, "redis-server did not start"
            time.sleep(0.1)

    def stop(self) -> None:
        """A clean shutdown (SIGTERM): Redis flushes its append-only file and exits."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(20)


def test_redis_and_api_restart_with_jobs_queued_lose_none(tmp_path: Path) -> None:
    """Jobs queued with no worker running (4 in the broker, the rest held by the API for
    fair shares); Redis restarts, then the API is SIGKILLed (its held jobs are only rows
    now) and started again; a worker started afterwards runs every job, each to one result."""
    _require_services()
    if shutil.which("redis-server") is None:
        if REQUIRE:
            pytest.fail("GRIDPLAN_REQUIRE_SERVICES=1 but redis-server is not installed")
        pytest.skip("redis-server is not installed (needed to restart a private Redis)")
    redis = OwnRedis(tmp_path)
    redis.start()
    s = Stack(tmp_path, redis_port=redis.port)
    body = {"map": {"preset": "paper-env1"}, "algorithm": "thetastar"}
    try:
        s.migrate()
        api = s.start_api(GRIDPLAN_CELERY_IN_FLIGHT="4")
        with api.client() as c:
            ids = [c.post("/plan", params={"wait": 0}, json={**body, "seed": i}).json()["id"] for i in range(10)]
            assert c.get("/readyz").json()["pool"]["held"] == 6
        deadline = time.monotonic() + 10  # 202 means stored; the message follows from the API's sender thread
        while _redis_llen(s.redis_db, redis.port, "gridplan") < 4 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _redis_llen(s.redis_db, redis.port, "gridplan") == 4
        redis.stop()
        redis.start()
        assert _redis_llen(s.redis_db, redis.port, "gridplan") == 4  # the restart kept them
        time.sleep(2.5)  # the API notices the broker is back (its health check)
        with api.client() as c:
            for i in range(10, 20):
                r = c.post("/plan", params={"wait": 0}, json={**body, "seed": i})
                assert r.status_code == 202, r.text
                ids.append(r.json()["id"])
        api.kill()
        api.start()  # start-up recovery enqueues the queued jobs again
        s.start_worker("a")
        with api.client() as c:
            done = s.wait_all(c, ids, timeout=90)
            assert c.get("/jobs", params={"limit": 1}).json()["total"] == 20
        assert {j["status"] for j in done.values()} == {"succeeded"}
        assert all(j["attempts"] == 1 for j in done.values()), [j["attempts"] for j in done.values()]
    finally:
        s.close()
        redis.stop()


class TcpProxy:
    """A TCP forwarder the test can cut (``down``: refuse and drop every connection) and
    restore (``up``), standing in for a broker outage without touching the shared Redis."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = int(s.getsockname()[1])
        self._listener: socket.socket | None = None
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()

    def up(self) -> None:
        lst = socket.socket()
        lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        lst.bind(("127.0.0.1", self.port))
        lst.listen(64)
        self._listener = lst
        threading.Thread(target=self._accept, args=(lst,), daemon=True).start()

    def down(self) -> None:
        lst, self._listener = self._listener, None
        if lst is not None:
            lst.close()
        with self._lock:
            conns, self._conns = self._conns, []
        for c in conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            c.close()

    def _accept(self, lst: socket.socket) -> None:
        while True:
            try:
                client, _ = lst.accept()
            except OSError:
                return
            try:
                server = socket.create_connection(self.upstream, timeout=5)
                server.settimeout(None)
            except OSError:
                client.close()
                continue
            with self._lock:
                self._conns += [client, server]
            for a, b in ((client, server), (server, client)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass
        for s in (src, dst):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass


def test_job_accepted_during_a_broker_outage_runs_once_the_broker_is_back(tmp_path: Path) -> None:
    """API and worker reach Redis through a proxy; the proxy goes down; a job accepted
    meanwhile is answered 202 at once and runs after the proxy is back, with no restart."""
    _require_services()
    proxy = TcpProxy(REDIS)
    proxy.up()
    s = Stack(tmp_path, redis_port=proxy.port)
    body = {"map": {"preset": "paper-env1"}, "algorithm": "thetastar", "timeout_s": MAX_TIMEOUT_S}
    try:
        s.migrate()
        api = s.start_api()
        s.start_worker("a")
        with api.client() as c:
            first = c.post("/plan", params={"wait": 60}, json={**body, "seed": 1})
            assert first.status_code == 200 and first.json()["status"] == "succeeded", f"{first.text}\n{s.logs()}"
            proxy.down()
            t0 = time.monotonic()
            during = [c.post("/plan", params={"wait": 0}, json={**body, "seed": 2 + i}) for i in range(3)]
            post_s = (time.monotonic() - t0) / len(during)
            assert all(r.status_code == 202 for r in during), [r.text for r in during]
            ids = [r.json()["id"] for r in during]
            time.sleep(8)  # the outage lasts; nothing can run
            assert {c.get(f"/jobs/{j}").json()["status"] for j in ids} == {"queued"}
            assert c.get("/healthz").status_code == 200
            proxy.up()
            t_back = time.monotonic()
            done = s.wait_all(c, ids, timeout=90)
            recovered_s = time.monotonic() - t_back
        assert {j["status"] for j in done.values()} == {"succeeded"}, done
        assert all(j["attempts"] == 1 for j in done.values()), [j["attempts"] for j in done.values()]
        assert post_s < 1.0, post_s  # generous: the event loop does not wait on the broker
        print(f"broker outage: POST {post_s * 1000:.0f} ms each during it; all done {recovered_s:.1f} s after it ended")
    finally:
        s.close()
        proxy.down()


def test_a_hybrid_plan_runs_on_a_celery_worker(stack: Stack) -> None:
    """Hybrid-A* is a plan like the others: a worker runs it from its row (the vehicle in the inputs JSON)."""
    from tests.planners.vehicles_reference import reference_problems

    assert stack.api is not None
    grid = np.zeros((40, 60), dtype=int)
    grid[0:26, 18:21] = 1
    start, goal = [5.0, 5.0, 0.0], [55.0, 35.0, 0.0]
    body = {"map": {"grid": grid.tolist()}, "start": start, "goal": goal, "algorithm": "hybrid", "timeout_s": MAX_TIMEOUT_S,
            "kinematics": {"model": "reeds_shepp", "min_turning_radius": 3}, "robot_radius": 1.5}
    with stack.api.client() as c:
        job = c.post("/plan", params={"wait": 0}, json=body).json()
        done = stack.wait_all(c, [job["id"]], timeout=60)[job["id"]]
    assert done["status"] == "succeeded" and done["algorithm"] == "hybrid", done
    res = done["result"]
    assert reference_problems(grid.astype(bool), res["poses"], res["reverse"], model="reeds_shepp", radius=3.0,
                              start=start, goal=goal, robot_radius=1.5) == []


def test_a_matrix_a_tour_and_a_mapf_job_run_on_a_celery_worker(stack: Stack) -> None:
    """The other kinds need nothing of the backend either: each runs from its row on a worker."""
    assert stack.api is not None
    problem = get_preset("paper-env1")
    pts = [[1.0, 1.0], [22.0, 30.0], [20.0, 3.0]]
    bodies = {
        "/matrix": {"map": {"preset": "paper-env1"}, "points": pts},
        "/tour": {"map": {"preset": "paper-env1"}, "start": pts[0], "waypoints": pts[1:], "order": "optimize"},
        "/mapf": {"map": {"preset": "paper-env1"}, "agents": [{"start": [1, 1], "goal": [10, 10]}, {"start": [10, 10], "goal": [1, 1]}]},
    }
    with stack.api.client() as c:
        ids = {path: c.post(path, params={"wait": 0}, json=body).json()["id"] for path, body in bodies.items()}
        done = stack.wait_all(c, list(ids.values()), timeout=60)
    matrix, tour, mapf = (done[ids[p]] for p in bodies)
    assert all(j["status"] == "succeeded" for j in (matrix, tour, mapf)), (matrix, tour, mapf)
    alone = plan(problem.with_endpoints(pts[0], pts[1]), "exact")
    assert matrix["result"]["distances"][0][1] == pytest.approx(alone.length, abs=1e-9)
    assert sorted(tour["result"]["order"]) == [0, 1] and tour["result"]["proven_optimal"]
    assert mapf["result"]["paths"][0][0] == [1, 1] and mapf["result"]["paths"][0][-1] == [10, 10]
