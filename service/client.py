"""A Python client for gridplan, sync (:class:`Client`) and async (:class:`AsyncClient`), on httpx.

Requests and answers are the service's own pydantic schemas (:mod:`service.schemas`),
so a client and a server of one version cannot disagree about a field. Every refusal
is raised as a :class:`GridplanError` subclass carrying the problem+json ``code``::

    from service.client import Client

    with Client("http://127.0.0.1:8000") as gp:
        info = gp.upload_ros_map("maps/warehouse.yaml")
        job = gp.plan({"map": {"id": info.id}, "units": "metres", "start": [0, 0], "goal": [5, 2],
                       "clearance": 0.2, "goal_tolerance": 0.3, "algorithm": "thetastar"})
        job.result.world_path, job.result.length_m, job.result.nav_path  # poses too, with yaws

A vehicle (Hybrid-A*) is the same call with ``algorithm="hybrid"``, its ``kinematics``, its
``robot_radius`` or ``footprint``, and poses ``[x, y, yaw]``; typed::

    job = gp.plan(PlanRequest(map={"id": info.id}, algorithm="hybrid", start=(1, 2, 0.0), goal=(6, 4, 1.57),
                              kinematics=Kinematics(model="reeds_shepp", min_turning_radius=0.4),
                              robot_radius=0.15, units="metres"))
    job.result.poses, job.result.reverse

Large JSON bodies are sent gzip-compressed (``Content-Encoding: gzip``). The transport
is passed in (``transport=httpx.ASGITransport(app)`` or ``httpx.MockTransport``), so
tests can swap it instead of patching.
"""

from __future__ import annotations

import asyncio
import gzip
import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Self

import httpx
import yaml
from pydantic import BaseModel

from .api.layer_schemas import LayerInfo, LayerList, LayerRequest
from .api.schemas import Job, Kinematics, MapDetail, MapInfo, PlanRequest
from .api.version_schemas import CheckRequest, CheckResponse, MapChange, MapVersions, VersionedMapInfo
from .jobs.kinds.mapf import MapfJob, MapfRequest
from .jobs.kinds.matrix import MatrixJob, MatrixRequest
from .jobs.kinds.plans import PlansJob, PlansRequest
from .jobs.kinds.tour import TourJob, TourRequest

__all__ = [
    "AsyncClient",
    "BadRequest",
    "Client",
    "ClosedEnvironment",
    "GridplanError",
    "JobFailed",
    "Kinematics",
    "NotFound",
    "PlanRequest",
    "QueueFull",
    "TooLarge",
    "WaitTimeout",
]

TERMINAL = frozenset({"succeeded", "failed", "cancelled"})
GZIP_MIN_BYTES = 64 * 1024


class GridplanError(Exception):
    """A refusal by the service: ``status``, the stable ``code``, ``detail`` and the whole ``problem`` body."""

    def __init__(self, status: int, code: str, detail: str, problem: Mapping[str, Any] | None = None) -> None:
        super().__init__(f"{status} {code}: {detail}")
        self.status, self.code, self.detail = status, code, detail
        self.problem: dict[str, Any] = dict(problem or {})

    @property
    def details(self) -> dict[str, Any]:
        """The problem's ``details`` member (e.g. ``nearest_feasible_distance``, ``world_bounds``)."""
        return dict(self.problem.get("details") or {})


class BadRequest(GridplanError):
    """400/422: the input was refused (``invalid_map``, ``goal_blocked``, ``no_map_frame``, ...)."""


class ClosedEnvironment(BadRequest):
    """422 ``closed_environment``: no feasible path; ``job_id`` names the stored job."""

    @property
    def job_id(self) -> str | None:
        return self.problem.get("job_id")


class NotFound(GridplanError):
    """404: no such job, map or preset."""


class TooLarge(GridplanError):
    """413: ``map_too_large`` or ``body_too_large``."""


class QueueFull(GridplanError):
    """503 ``queue_full`` (retry after ``retry_after_s``) or ``not_ready``."""

    @property
    def retry_after_s(self) -> float | None:
        value = self.problem.get("retry_after_s")
        return None if value is None else float(value)


class JobFailed(GridplanError):
    """:meth:`Client.wait` on a job that ended ``failed`` or ``cancelled``; ``job`` holds it."""

    def __init__(self, job: Job) -> None:
        code = job.error.code if job.error else job.status
        super().__init__(200, code, job.error.message if job.error else job.status)
        self.job = job


class WaitTimeout(TimeoutError):
    """:meth:`Client.wait` gave up before the job finished."""


def _error(resp: httpx.Response) -> GridplanError:
    try:
        body = resp.json()
    except ValueError:
        body = {}
    if not isinstance(body, dict):
        body = {}
    code = str(body.get("code") or f"http_{resp.status_code}")
    detail = str(body.get("detail") or resp.reason_phrase)
    status = resp.status_code
    if code == "closed_environment":
        cls: type[GridplanError] = ClosedEnvironment
    elif status == 404:
        cls = NotFound
    elif status == 413:
        cls = TooLarge
    elif status == 503:
        cls = QueueFull
    elif 400 <= status < 500:
        cls = BadRequest
    else:
        cls = GridplanError
    return cls(status, code, detail, body)


def _checked(resp: httpx.Response) -> httpx.Response:
    if resp.status_code >= 400:
        raise _error(resp)
    return resp


def _body(request: BaseModel | Mapping[str, Any]) -> dict[str, Any]:
    """A typed request as JSON; a plain mapping goes as it is (the server validates it, and
    its refusal comes back as a typed error with its code)."""
    if isinstance(request, BaseModel):
        return request.model_dump(mode="json", exclude_defaults=True)
    return dict(request)


def _encoded(body: Any, gzip_min_bytes: int) -> tuple[bytes, dict[str, str]]:
    raw = json.dumps(body, separators=(",", ":")).encode()
    headers = {"Content-Type": "application/json"}
    if len(raw) >= gzip_min_bytes:
        raw = gzip.compress(raw, compresslevel=6)
        headers["Content-Encoding"] = "gzip"
    return raw, headers


def _ros_files(yaml_path: str | Path) -> dict[str, tuple[str, bytes]]:
    """The YAML and the image it names (relative to the YAML's folder), as multipart parts."""
    path = Path(yaml_path)
    text = path.read_bytes()
    meta = yaml.safe_load(text)
    image = meta.get("image") if isinstance(meta, dict) else None
    if not isinstance(image, str):
        raise ValueError(f"{path}: the YAML names no 'image'")  # noqa: TRY004 - bad file content, not a bad argument
    img = Path(image) if Path(image).is_absolute() else path.parent / image
    return {"yaml": (path.name, text), "image": (img.name, img.read_bytes())}


def _job_id(job: Job | str) -> str:
    return job.id if isinstance(job, Job) else job


def _job_call(request: BaseModel | Mapping[str, Any], wait: float | None, gzip_min_bytes: int) -> dict[str, Any]:
    """The keyword arguments of a job kind's POST (``/plan``, ``/plans``) for httpx: both clients send the same."""
    content, headers = _encoded(_body(request), gzip_min_bytes)
    return {"content": content, "headers": headers, "params": {} if wait is None else {"wait": wait}}


def _map_call(body: Mapping[str, Any], gzip_min_bytes: int) -> dict[str, Any]:
    """The keyword arguments of ``POST /maps`` for httpx."""
    content, headers = _encoded(dict(body), gzip_min_bytes)
    return {"content": content, "headers": headers}


def _patch_call(change: BaseModel | Mapping[str, Any], idempotency_key: str | None, gzip_min_bytes: int) -> dict[str, Any]:
    """The keyword arguments of ``PATCH /maps/{id}`` for httpx (with its ``Idempotency-Key``)."""
    content, headers = _encoded(_body(change), gzip_min_bytes)
    if idempotency_key is not None:
        headers["Idempotency-Key"] = idempotency_key
    return {"content": content, "headers": headers}


def _form(form: Mapping[str, Any]) -> dict[str, str]:
    """``POST /maps/upload`` form fields as text (booleans as ``true``/``false``)."""
    return {k: str(v).lower() if isinstance(v, bool) else str(v) for k, v in form.items()}


def _waited(found: Job, *, check: bool, deadline: float, timeout: float) -> bool:
    """Whether waiting for ``found`` is over: True when it is terminal (``check``: raise
    :class:`JobFailed` unless it succeeded); raises :class:`WaitTimeout` past ``deadline``."""
    if found.status in TERMINAL:
        if check and found.status != "succeeded":
            raise JobFailed(found)
        return True
    if time.monotonic() > deadline:
        raise WaitTimeout(f"job {found.id} still {found.status} after {timeout} s")
    return False


class Client:
    """Blocking client; use as a context manager (or call :meth:`close`)."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        timeout: float = 60.0,
        gzip_min_bytes: int = GZIP_MIN_BYTES,
        transport: httpx.BaseTransport | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        self._http = httpx.Client(base_url=base_url, timeout=timeout, transport=transport, headers=headers)
        self.gzip_min_bytes = gzip_min_bytes

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def plan(self, request: PlanRequest | Mapping[str, Any], *, wait: float | None = None) -> Job:
        """POST /plan and wait up to ``wait`` s (server default 10): the job, finished or not yet."""
        resp = _checked(self._http.post("/plan", **_job_call(request, wait, self.gzip_min_bytes)))
        return Job.model_validate(resp.json())

    def plans(self, request: PlansRequest | Mapping[str, Any], *, wait: float | None = None) -> PlansJob:
        """POST /plans (many pairs on one map) and wait up to ``wait`` s: the batch job."""
        resp = _checked(self._http.post("/plans", **_job_call(request, wait, self.gzip_min_bytes)))
        return PlansJob.model_validate(resp.json())

    def matrix(self, request: MatrixRequest | Mapping[str, Any], *, wait: float | None = None) -> MatrixJob:
        """POST /matrix (distances from sources to targets, or all-to-all) and wait up to ``wait`` s."""
        resp = _checked(self._http.post("/matrix", **_job_call(request, wait, self.gzip_min_bytes)))
        return MatrixJob.model_validate(resp.json())

    def tour(self, request: TourRequest | Mapping[str, Any], *, wait: float | None = None) -> TourJob:
        """POST /tour (a start through waypoints, in order or optimised) and wait up to ``wait`` s."""
        resp = _checked(self._http.post("/tour", **_job_call(request, wait, self.gzip_min_bytes)))
        return TourJob.model_validate(resp.json())

    def mapf(self, request: MapfRequest | Mapping[str, Any], *, wait: float | None = None) -> MapfJob:
        """POST /mapf (collision-free paths for many agents) and wait up to ``wait`` s."""
        resp = _checked(self._http.post("/mapf", **_job_call(request, wait, self.gzip_min_bytes)))
        return MapfJob.model_validate(resp.json())

    def submit(self, request: PlanRequest | Mapping[str, Any]) -> Job:
        """POST /plan?wait=0: the job as accepted (``queued``); follow it with :meth:`wait`."""
        return self.plan(request, wait=0)

    def job(self, job: Job | str) -> Job:
        return Job.model_validate(_checked(self._http.get(f"/jobs/{_job_id(job)}")).json())

    def wait(self, job: Job | str, *, timeout: float = 60.0, poll_s: float = 0.05, check: bool = True) -> Job:
        """Poll until the job is terminal; ``check`` raises :class:`JobFailed` unless it succeeded."""
        deadline = time.monotonic() + timeout
        while not _waited(found := self.job(job), check=check, deadline=deadline, timeout=timeout):
            time.sleep(poll_s)
        return found

    def cancel(self, job: Job | str) -> Job:
        """DELETE /jobs/{id}: the cancelled job (``job_finished`` if it had already ended)."""
        return Job.model_validate(_checked(self._http.delete(f"/jobs/{_job_id(job)}")).json())

    def upload_map(self, body: Mapping[str, Any]) -> MapInfo:
        """POST /maps with a ``grid`` or ``format`` body (gzip-compressed when large)."""
        return MapInfo.model_validate(_checked(self._http.post("/maps", **_map_call(body, self.gzip_min_bytes))).json())

    def upload_ros_map(self, yaml_path: str | Path, **form: Any) -> MapInfo:
        """A ROS map_server YAML and its image: POST /maps/upload; the map keeps its frame."""
        resp = self._http.post("/maps/upload", files=_ros_files(yaml_path), data=_form(form))
        return MapInfo.model_validate(_checked(resp).json())

    def map(self, map_id: str) -> MapDetail:
        return MapDetail.model_validate(_checked(self._http.get(f"/maps/{map_id}")).json())

    def change_map(
        self, map_id: str, change: MapChange | Mapping[str, Any], *, idempotency_key: str | None = None
    ) -> VersionedMapInfo:
        """PATCH /maps/{id}: the new version (``parent``, ``change``), or the map already stored with that grid."""
        resp = self._http.patch(f"/maps/{map_id}", **_patch_call(change, idempotency_key, self.gzip_min_bytes))
        return VersionedMapInfo.model_validate(_checked(resp).json())

    def versions(self, map_id: str) -> MapVersions:
        """GET /maps/{id}/versions: ancestors, descendants, ``latest`` and ``heads``."""
        return MapVersions.model_validate(_checked(self._http.get(f"/maps/{map_id}/versions")).json())

    def check(self, map_id: str, request: CheckRequest | Mapping[str, Any]) -> CheckResponse:
        """POST /maps/{id}/check: which paths (or stored jobs' paths) this map version makes infeasible."""
        resp = self._http.post(f"/maps/{map_id}/check", **_map_call(_body(request), self.gzip_min_bytes))
        return CheckResponse.model_validate(_checked(resp).json())

    def add_layer(
        self, map_id: str, layer: LayerRequest | Mapping[str, Any], *, idempotency_key: str | None = None
    ) -> LayerInfo:
        """POST /maps/{id}/layers: a keepout zone, speed zone or temporary obstacles; name its ``id``
        in a request's ``"map": {"id": map_id, "layers": [...]}``."""
        resp = self._http.post(f"/maps/{map_id}/layers", **_patch_call(layer, idempotency_key, self.gzip_min_bytes))
        return LayerInfo.model_validate(_checked(resp).json())

    def upload_layer_mask(self, map_id: str, yaml_path: str | Path, **form: Any) -> LayerInfo:
        """POST /maps/{id}/layers/upload: a Nav2 filter mask's map_server YAML and its image, e.g.
        ``kind="speed", base=100, multiplier=-1`` for a speed filter mask, or ``kind="keepout"``."""
        resp = self._http.post(f"/maps/{map_id}/layers/upload", files=_ros_files(yaml_path), data=_form(form))
        return LayerInfo.model_validate(_checked(resp).json())

    def layers(self, map_id: str) -> LayerList:
        """GET /maps/{id}/layers: your layers on the map and on the versions it was made from."""
        return LayerList.model_validate(_checked(self._http.get(f"/maps/{map_id}/layers")).json())

    def delete_layer(self, map_id: str, layer_id: str) -> None:
        """DELETE /maps/{id}/layers/{layer}: plans no longer apply it."""
        _checked(self._http.delete(f"/maps/{map_id}/layers/{layer_id}"))


class AsyncClient:
    """The same as :class:`Client`, for asyncio."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        timeout: float = 60.0,
        gzip_min_bytes: int = GZIP_MIN_BYTES,
        transport: httpx.AsyncBaseTransport | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        self._http = httpx.AsyncClient(base_url=base_url, timeout=timeout, transport=transport, headers=headers)
        self.gzip_min_bytes = gzip_min_bytes

    async def __aenter__(self) -> Self:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self._http.aclose()

    async def plan(self, request: PlanRequest | Mapping[str, Any], *, wait: float | None = None) -> Job:
        resp = _checked(await self._http.post("/plan", **_job_call(request, wait, self.gzip_min_bytes)))
        return Job.model_validate(resp.json())

    async def plans(self, request: PlansRequest | Mapping[str, Any], *, wait: float | None = None) -> PlansJob:
        resp = _checked(await self._http.post("/plans", **_job_call(request, wait, self.gzip_min_bytes)))
        return PlansJob.model_validate(resp.json())

    async def matrix(self, request: MatrixRequest | Mapping[str, Any], *, wait: float | None = None) -> MatrixJob:
        resp = _checked(await self._http.post("/matrix", **_job_call(request, wait, self.gzip_min_bytes)))
        return MatrixJob.model_validate(resp.json())

    async def tour(self, request: TourRequest | Mapping[str, Any], *, wait: float | None = None) -> TourJob:
        resp = _checked(await self._http.post("/tour", **_job_call(request, wait, self.gzip_min_bytes)))
        return TourJob.model_validate(resp.json())

    async def mapf(self, request: MapfRequest | Mapping[str, Any], *, wait: float | None = None) -> MapfJob:
        resp = _checked(await self._http.post("/mapf", **_job_call(request, wait, self.gzip_min_bytes)))
        return MapfJob.model_validate(resp.json())

    async def submit(self, request: PlanRequest | Mapping[str, Any]) -> Job:
        return await self.plan(request, wait=0)

    async def job(self, job: Job | str) -> Job:
        return Job.model_validate(_checked(await self._http.get(f"/jobs/{_job_id(job)}")).json())

    async def wait(self, job: Job | str, *, timeout: float = 60.0, poll_s: float = 0.05, check: bool = True) -> Job:
        deadline = time.monotonic() + timeout
        while not _waited(found := await self.job(job), check=check, deadline=deadline, timeout=timeout):
            await asyncio.sleep(poll_s)
        return found

    async def cancel(self, job: Job | str) -> Job:
        return Job.model_validate(_checked(await self._http.delete(f"/jobs/{_job_id(job)}")).json())

    async def upload_map(self, body: Mapping[str, Any]) -> MapInfo:
        resp = await self._http.post("/maps", **_map_call(body, self.gzip_min_bytes))
        return MapInfo.model_validate(_checked(resp).json())

    async def upload_ros_map(self, yaml_path: str | Path, **form: Any) -> MapInfo:
        files = await asyncio.to_thread(_ros_files, yaml_path)
        resp = await self._http.post("/maps/upload", files=files, data=_form(form))
        return MapInfo.model_validate(_checked(resp).json())

    async def map(self, map_id: str) -> MapDetail:
        return MapDetail.model_validate(_checked(await self._http.get(f"/maps/{map_id}")).json())

    async def change_map(
        self, map_id: str, change: MapChange | Mapping[str, Any], *, idempotency_key: str | None = None
    ) -> VersionedMapInfo:
        resp = await self._http.patch(f"/maps/{map_id}", **_patch_call(change, idempotency_key, self.gzip_min_bytes))
        return VersionedMapInfo.model_validate(_checked(resp).json())

    async def versions(self, map_id: str) -> MapVersions:
        return MapVersions.model_validate(_checked(await self._http.get(f"/maps/{map_id}/versions")).json())

    async def check(self, map_id: str, request: CheckRequest | Mapping[str, Any]) -> CheckResponse:
        resp = await self._http.post(f"/maps/{map_id}/check", **_map_call(_body(request), self.gzip_min_bytes))
        return CheckResponse.model_validate(_checked(resp).json())

    async def add_layer(
        self, map_id: str, layer: LayerRequest | Mapping[str, Any], *, idempotency_key: str | None = None
    ) -> LayerInfo:
        resp = await self._http.post(f"/maps/{map_id}/layers", **_patch_call(layer, idempotency_key, self.gzip_min_bytes))
        return LayerInfo.model_validate(_checked(resp).json())

    async def upload_layer_mask(self, map_id: str, yaml_path: str | Path, **form: Any) -> LayerInfo:
        files = await asyncio.to_thread(_ros_files, yaml_path)
        resp = await self._http.post(f"/maps/{map_id}/layers/upload", files=files, data=_form(form))
        return LayerInfo.model_validate(_checked(resp).json())

    async def layers(self, map_id: str) -> LayerList:
        return LayerList.model_validate(_checked(await self._http.get(f"/maps/{map_id}/layers")).json())

    async def delete_layer(self, map_id: str, layer_id: str) -> None:
        _checked(await self._http.delete(f"/maps/{map_id}/layers/{layer_id}"))
