"""Experiments: create, read (status, progress, statistics), cancel, export.

Isolated like jobs: an experiment belongs to the API key that started it; another
(non-admin) key gets 404 for it, exactly as for an id that does not exist. An admin key,
or anyone when authentication is off, sees every experiment."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request, Response
from fastapi.concurrency import run_in_threadpool

from ...errors import ExperimentFinished, NotFound
from ...experiments import exports
from ...experiments import service as ex
from ...experiments.schemas import Experiment, ExperimentRequest
from ...guards.auth import Caller
from ...guards.fairness import quota
from .. import convertors  # noqa: F401 - registers the path convertors
from ..bodyroute import SubmitJsonRoute
from ..deps import CallerDep, StateDep
from ..openapi import problem_responses
from ..responses import json_response

router = APIRouter(prefix="/experiments", tags=["experiments"], route_class=SubmitJsonRoute)  # rate first, bodies read off the loop

ExperimentId = Annotated[str, Path(max_length=64, description="The experiment's id (from POST /experiments).")]


async def _load(state: StateDep, exp_id: str, caller: Caller) -> ex.ExperimentData:
    """The experiment if ``caller`` may see it; 404 alike for another key's and a missing one."""
    data = await run_in_threadpool(ex.load, state.store, exp_id)
    if data is None or not caller.may_see(data.owner):
        raise NotFound(f"no experiment with id {exp_id!r}")
    return data


@router.post(
    "",
    response_model=Experiment,
    status_code=202,
    summary="Start an experiment",
    description=(
        "Plans the same problem with each configuration over seeds 1..`runs`, plus one `exact` plan "
        "for the optimum, as batch work. Everything is validated first (bad input stores nothing); "
        "answers **202** with the experiment and a `Location` to poll."
    ),
    responses=problem_responses(400, 404, 413, 422, 429, 503),
)
async def post_experiment(body: ExperimentRequest, request: Request, state: StateDep, caller: CallerDep) -> Response:
    planned = await run_in_threadpool(ex.validate, body, state.intake)
    await quota(state, caller, len(planned.records))
    await ex.create(state.admission, planned, caller.name)
    data = await _load(state, planned.id, caller)
    location = f"{request.scope.get('root_path', '')}/experiments/{planned.id}"
    return json_response(Experiment.model_validate(ex.summary(data)), 202, {"Location": location})


@router.get(
    "/{exp_id}.csv",
    summary="An experiment's runs as CSV",
    description="One row per run (the optimum's exact plan is configuration -1); empty cells where there is no value.",
    responses={200: {"content": {"text/csv": {}}}, **problem_responses(404)},
)
async def experiment_csv(exp_id: ExperimentId, state: StateDep, caller: CallerDep) -> Response:
    data = await _load(state, exp_id, caller)
    return Response(exports.runs_csv(data), media_type="text/csv; charset=utf-8")


@router.get(
    "/{exp_id:dotless}/ompl.log",
    summary="An experiment as an OMPL benchmark log",
    description=(
        "The log format of OMPL's Benchmark class: `ompl_benchmark_statistics.py` turns it into the "
        "database Planner Arena loads. One planner per configuration; finished runs only."
    ),
    responses={200: {"content": {"text/plain": {}}}, **problem_responses(404)},
)
async def experiment_ompl_log(exp_id: ExperimentId, request: Request, state: StateDep, caller: CallerDep) -> Response:
    data = await _load(state, exp_id, caller)
    return Response(exports.ompl_log(data, request.app.version), media_type="text/plain; charset=utf-8")


@router.get(
    "/{exp_id:dotless}",
    response_model=Experiment,
    summary="Get an experiment",
    description="Status, progress and per-configuration statistics, computed from its stored jobs.",
    responses=problem_responses(404, 422),
)
async def get_experiment(exp_id: ExperimentId, state: StateDep, caller: CallerDep) -> Response:
    data = await _load(state, exp_id, caller)
    return json_response(Experiment.model_validate(ex.summary(data)))


@router.delete(
    "/{exp_id:dotless}",
    response_model=Experiment,
    summary="Cancel an experiment",
    description="Queued runs are cancelled, running ones stopped. An experiment already done or cancelled answers 409 `experiment_finished`.",
    responses=problem_responses(404, 409, 422),
)
async def cancel_experiment(exp_id: ExperimentId, state: StateDep, caller: CallerDep) -> Response:
    data = await _load(state, exp_id, caller)  # the owner never changes: checking first leaves no race
    if ex.status_of(data)[0] in ("done", "cancelled"):
        raise ExperimentFinished(f"experiment {exp_id} is already {ex.status_of(data)[0]}")
    await ex.cancel(state.dispatcher, data)
    data = await _load(state, exp_id, caller)
    return json_response(Experiment.model_validate(ex.summary(data)))
