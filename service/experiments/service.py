"""Experiments: one problem planned by several configurations over seeds 1..runs.

An experiment is its definition (one ``experiments`` row) and its jobs (rows of
``jobs`` with ``experiment_id``), all written in one transaction. Nothing else holds
state: status, progress and statistics are computed from the stored jobs on every read,
so an experiment survives a restart exactly as its jobs do (the job service recovers
them). Runs are batch work for the job service; cancelling cancels the jobs. The API key
that starts an experiment owns it and its jobs (``owner``; NULL with authentication off):
the routes hide it from other keys as they hide jobs.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import socket
import uuid
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Connection, insert, select, update

from planners import InvalidParameter

from ..api.schemas import PlanRequest
from ..jobs import JobRecord, new_job_record
from ..jobs.intake import Intake, take_in
from ..storage.models import TERMINAL, ExperimentRow, JobRow, JobStatus, utcnow
from .schemas import ExperimentRequest
from .stats import Run, summarise

__all__ = [
    "ExperimentData",
    "cancel",
    "create",
    "load",
    "ompl_log",
    "runs_csv",
    "summary",
    "validate",
]

EXPERIMENTS = ExperimentRow.__table__
JOBS = JobRow.__table__
OPTIMUM_SEED = 0
"""The exact planner is deterministic; its seed is recorded only."""


def config_key(algorithm: str, variant: str | None, params: dict[str, Any]) -> str:
    """How a job is matched to its configuration (the effective parameters, canonical)."""
    return json.dumps([algorithm, variant, params], sort_keys=True)


@dataclass(frozen=True)
class Planned:
    """A validated experiment, not stored yet: its definition and its job records."""

    id: str
    definition: dict[str, Any]
    intake: Intake
    records: list[JobRecord]


def _plan_request(req: ExperimentRequest, algorithm: str, variant: str | None, params: dict[str, Any]) -> PlanRequest:
    return PlanRequest.model_validate(
        {
            "map": req.map.model_dump(),
            "start": None if req.start is None else list(req.start),
            "goal": None if req.goal is None else list(req.goal),
            "clearance": req.clearance,
            "algorithm": algorithm,
            "variant": variant,
            "params": params,
            "seed": 1,
            "timeout_s": req.timeout_s,
        },
        strict=False,
    )


def validate(req: ExperimentRequest, settings: Any, catalog: Any) -> Planned:
    """Every check :func:`~service.intake.take_in` makes, per configuration, before
    anything is stored (a blocking call: run it on a thread)."""
    exp_id = str(uuid.uuid4())
    total = len(req.configurations) * req.runs + 1
    if total > settings.max_experiment_jobs:
        raise InvalidParameter(
            f"the experiment would hold {total} jobs (configurations x runs + 1); at most "
            f"{settings.max_experiment_jobs} (GRIDPLAN_MAX_EXPERIMENT_JOBS)",
            details={"parameter": "runs"},
        )
    intakes = []
    seen: dict[str, int] = {}
    for i, c in enumerate(req.configurations):
        try:
            intake = take_in(_plan_request(req, c.algorithm, c.variant, c.params), settings, catalog)
        except InvalidParameter as exc:
            raise type(exc)(f"configurations[{i}]: {exc}", details={**(exc.details or {}), "configuration": i}) from None
        key = config_key(intake.spec.algorithm, intake.spec.variant, intake.spec.params)
        if key in seen:
            raise InvalidParameter(
                f"configurations[{i}] repeats configurations[{seen[key]}]",
                details={"parameter": "configurations", "configuration": i},
            )
        seen[key] = i
        intakes.append(intake)
    timeout = intakes[0].spec.timeout_s
    exact = take_in(_plan_request(req, "exact", None, {}), settings, catalog)
    # one plan, the reference of every ratio: it gets the longest deadline allowed
    exact_spec = dataclasses.replace(exact.spec, seed=OPTIMUM_SEED, timeout_s=float(settings.max_timeout_s))
    now = utcnow()
    # batch work: the record itself carries the priority, so the queue backends schedule on it too
    records = [new_job_record(exact_spec, exact.preset, now, priority="batch")]
    for intake in intakes:
        for seed in range(1, req.runs + 1):
            spec = dataclasses.replace(intake.spec, job_id=str(uuid.uuid4()), seed=seed)
            records.append(new_job_record(spec, intake.preset, now, priority="batch"))
    first = intakes[0].spec
    definition = {
        "map": req.map.model_dump(),
        "preset": intakes[0].preset,
        "start": list(first.start),
        "goal": list(first.goal),
        "clearance": first.clearance,
        "runs": req.runs,
        "timeout_s": timeout,
        "configurations": [
            {"algorithm": x.spec.algorithm, "variant": x.spec.variant, "params": x.spec.params} for x in intakes
        ],
        "optimum_job_id": exact_spec.job_id,
    }
    return Planned(exp_id, definition, intakes[0], records)


async def create(state: Any, planned: Planned, owner: str | None = None) -> None:
    """Store the experiment and all its jobs in one transaction (batch priority, owned
    by ``owner``), then hand the jobs to the queue. Admitted only while the queue is not full (else
    ``queue_full``); its own runs may then take the queue past the limit (an experiment
    is bounded by ``max_experiment_jobs``)."""
    packed = planned.intake.packed
    jobs = state.jobs
    now = utcnow()

    def op(conn: Connection) -> list[JobRecord]:
        from ..jobs import repository as repo

        repo.insert_map_ignore(conn, packed)
        conn.execute(
            insert(EXPERIMENTS).values(
                id=planned.id,
                definition=planned.definition,
                map_id=packed.id,
                total_jobs=len(planned.records),
                created_at=now,
                cancelled_at=None,
                owner=owner,
            )
        )
        stored = [jobs.rules.accept(conn, rec, None, owner=owner, priority=rec.priority) for rec in planned.records]
        conn.execute(update(JOBS).where(JOBS.c.id.in_([r.id for r in planned.records])).values(experiment_id=planned.id))
        return stored  # with their owner: the queue's fair shares go by it

    with state.queue.reserve():
        stored = await state.store.writer.submit(op, deadline_s=state.settings.db_write_timeout_s)
    state.catalog.mark_persisted(packed.id)
    for rec in stored:
        state.queue.submit(rec, packed)


@dataclass(frozen=True)
class JobLine:
    id: str
    status: str
    algorithm: str
    variant: str | None
    params: dict[str, Any]
    seed: int
    length: float | None
    planning_s: float | None
    error_code: str | None
    started: bool


@dataclass(frozen=True)
class ExperimentData:
    id: str
    definition: dict[str, Any]
    map_id: str
    total_jobs: int
    created_at: Any
    cancelled_at: Any
    jobs: list[JobLine]
    owner: str | None = None

    @property
    def optimum(self) -> JobLine | None:
        oid = self.definition["optimum_job_id"]
        return next((j for j in self.jobs if j.id == oid), None)

    @property
    def optimum_length(self) -> float | None:
        o = self.optimum
        return o.length if o is not None and o.status == JobStatus.SUCCEEDED else None

    def by_configuration(self) -> list[list[JobLine]]:
        """The runs of each configuration, in seed order (the optimum's job excluded)."""
        index = {
            config_key(c["algorithm"], c["variant"], c["params"]): i
            for i, c in enumerate(self.definition["configurations"])
        }
        out: list[list[JobLine]] = [[] for _ in index]
        oid = self.definition["optimum_job_id"]
        for j in self.jobs:
            i = index.get(config_key(j.algorithm, j.variant, j.params))
            if j.id != oid and i is not None:
                out[i].append(j)
        for runs in out:
            runs.sort(key=lambda j: j.seed)
        return out


def _load(conn: Connection, exp_id: str) -> ExperimentData | None:
    row = conn.execute(select(EXPERIMENTS).where(EXPERIMENTS.c.id == exp_id)).mappings().first()
    if row is None:
        return None
    cols = (
        JOBS.c.id,
        JOBS.c.status,
        JOBS.c.algorithm,
        JOBS.c.variant,
        JOBS.c.params,
        JOBS.c.seed,
        JOBS.c.result,
        JOBS.c.planning_s,
        JOBS.c.error_code,
        JOBS.c.started_at,
    )
    lines = []
    for r in conn.execute(select(*cols).where(JOBS.c.experiment_id == exp_id)).mappings():
        res = r["result"] or {}
        lines.append(
            JobLine(
                id=r["id"],
                status=r["status"],
                algorithm=r["algorithm"],
                variant=r["variant"],
                params=r["params"] or {},
                seed=int(r["seed"]),
                length=res.get("length") if r["status"] == JobStatus.SUCCEEDED else None,
                planning_s=r["planning_s"],
                error_code=r["error_code"],
                started=r["started_at"] is not None or r["status"] != JobStatus.QUEUED,
            )
        )
    return ExperimentData(
        id=row["id"],
        definition=row["definition"],
        map_id=row["map_id"],
        total_jobs=row["total_jobs"],
        created_at=row["created_at"],
        cancelled_at=row["cancelled_at"],
        jobs=lines,
        owner=row["owner"],
    )


def load(store: Any, exp_id: str) -> ExperimentData | None:
    """The experiment and its jobs' outcomes (blocking: call on a thread)."""
    return store.read(_load, exp_id)  # type: ignore[no-any-return]


def status_of(data: ExperimentData) -> tuple[str, int]:
    """(queued | running | done | cancelled, jobs finished)."""
    done = sum(1 for j in data.jobs if j.status in TERMINAL)
    if data.cancelled_at is not None:
        return "cancelled", done
    if done >= data.total_jobs:
        return "done", done
    if any(j.started for j in data.jobs):
        return "running", done
    return "queued", done


def summary(data: ExperimentData) -> dict[str, Any]:
    """The GET /experiments/{id} body."""
    d = data.definition
    status, done = status_of(data)
    opt = data.optimum
    optimum = data.optimum_length
    configs = []
    for c, runs in zip(d["configurations"], data.by_configuration(), strict=True):
        stats = summarise([Run(j.status, j.length, j.planning_s) for j in runs], optimum)
        configs.append({**c, **stats})
    return {
        "id": data.id,
        "status": status,
        "progress": {"done": done, "total": data.total_jobs},
        "created_at": data.created_at,
        "map_id": data.map_id,
        "preset": d["preset"],
        "start": d["start"],
        "goal": d["goal"],
        "clearance": d["clearance"],
        "runs": d["runs"],
        "timeout_s": d["timeout_s"],
        "optimum": {
            "job_id": d["optimum_job_id"],
            "status": opt.status if opt is not None else JobStatus.QUEUED,
            "length": optimum,
        },
        "configurations": configs,
    }


async def cancel(state: Any, data: ExperimentData) -> bool:
    """Cancel the experiment's active jobs (running ones are stopped by the queue),
    then mark it cancelled. False if it was marked already."""
    now = utcnow()

    def op(conn: Connection) -> bool:
        res = conn.execute(
            update(EXPERIMENTS)
            .where(EXPERIMENTS.c.id == data.id, EXPERIMENTS.c.cancelled_at.is_(None))
            .values(cancelled_at=now)
        )
        return res.rowcount == 1

    # the jobs first: a crash half-way leaves an experiment still running, which a
    # second DELETE finishes (marked first, it would say cancelled while runs went on)
    for j in data.jobs:
        if j.status not in TERMINAL:
            await state.queue.cancel(j.id)
    changed = await state.store.writer.submit(op, deadline_s=state.settings.db_write_timeout_s)
    return bool(changed)


# -- exports ---------------------------------------------------------------------------

CSV_COLUMNS = (
    "experiment_id",
    "configuration",
    "algorithm",
    "variant",
    "params",
    "seed",
    "job_id",
    "status",
    "length",
    "ratio_to_optimum",
    "planning_s",
    "error_code",
)


def _num(x: float | None) -> str:
    return "" if x is None else repr(float(x))


def runs_csv(data: ExperimentData) -> str:
    """One row per run (the optimum's exact plan is configuration -1)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    optimum = data.optimum_length
    rows: list[tuple[int, JobLine]] = []
    if data.optimum is not None:
        rows.append((-1, data.optimum))
    for i, runs in enumerate(data.by_configuration()):
        rows.extend((i, j) for j in runs)
    for i, j in rows:
        ratio = j.length / optimum if (j.length is not None and optimum) else None
        w.writerow(
            (
                data.id,
                i,
                j.algorithm,
                j.variant or "",
                json.dumps(j.params, sort_keys=True),
                j.seed,
                j.id,
                j.status,
                _num(j.length),
                _num(ratio),
                _num(j.planning_s),
                j.error_code or "",
            )
        )
    return buf.getvalue()


OMPL_PROPERTIES = (
    ("time", "REAL"),
    ("solved", "BOOLEAN"),
    ("length", "REAL"),
    ("ratio to optimum", "REAL"),
    ("seed", "INTEGER"),
)


def planner_names(definition: dict[str, Any]) -> list[str]:
    """One OMPL "planner" per configuration: algorithm, variant and its index (names
    without spaces: ompl_benchmark_statistics.py makes table names of them)."""
    out = []
    for i, c in enumerate(definition["configurations"]):
        out.append("_".join(x for x in ("gridplan", c["algorithm"], c["variant"] or "", str(i + 1)) if x))
    return out


def ompl_log(data: ExperimentData, version: str) -> str:
    """The experiment as an OMPL benchmark log (the format of OMPL's ``Benchmark``
    class, which ``ompl_benchmark_statistics.py`` turns into a Planner Arena database)."""
    d = data.definition
    optimum = data.optimum_length
    groups = data.by_configuration()
    total = sum(j.planning_s or 0.0 for runs in groups for j in runs)
    where = d["preset"] or f"map {data.map_id}"
    lines = [
        f"gridplan version {version}",
        f"Experiment gridplan-{data.id}",
        "0 experiment properties",
        f"Running on {socket.gethostname() or 'localhost'}",
        f"Starting at {data.created_at.strftime('%Y-%m-%d %H:%M:%S')}",
        "<<<|",
        f"Problem: {where}, start {tuple(d['start'])}, goal {tuple(d['goal'])}, clearance {d['clearance']}",
        f"Optimum (exact planner): {'none' if optimum is None else repr(optimum)}",
        "Seeds: 1.." + str(d["runs"]) + " per planner",
        "|>>>",
        "<<<|",
        "|>>>",
        "1 is the random seed",
        f"{float(d['timeout_s'])} seconds per run",
        "0 MB per run",
        f"{d['runs']} runs per planner",
        f"{total!r} seconds spent to collect the data",
        "0 enum type",
        f"{len(groups)} planners",
    ]
    for name, c, runs in zip(planner_names(d), d["configurations"], groups, strict=True):
        lines.append(name)
        common = [f"variant = {c['variant'] or 'none'}"] + [f"{k} = {v}" for k, v in sorted(c["params"].items())]
        lines.append(f"{len(common)} common properties")
        lines.extend(common)
        lines.append(f"{len(OMPL_PROPERTIES)} properties for each run")
        lines.extend(f"{n} {t}" for n, t in OMPL_PROPERTIES)
        finished = [j for j in runs if j.status in TERMINAL and j.status != JobStatus.CANCELLED]
        lines.append(f"{len(finished)} runs")
        for j in finished:
            ratio = j.length / optimum if (j.length is not None and optimum) else None
            values = (_num(j.planning_s), "1" if j.length is not None else "0", _num(j.length), _num(ratio), str(j.seed))
            lines.append("".join(f"{v}; " for v in values))
        lines.append(".")
    return "\n".join(lines) + "\n"
