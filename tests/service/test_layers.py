"""The layers stay apart: a pool worker imports neither the web framework nor the database
layer, and the job kinds are what the worker runs (a kind is one module and one line)."""

from __future__ import annotations

import subprocess
import sys

from service.jobs.kinds import KINDS
from service.queue import BACKENDS

WEB_OR_DATABASE = ("fastapi", "starlette", "uvicorn", "sqlalchemy", "alembic", "celery", "httpx")


def _imported_by(module: str) -> set[str]:
    code = f"import sys, {module}; print(' '.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    return {m.split(".")[0] for m in out}


def test_a_pool_worker_imports_no_web_framework_and_no_database_layer() -> None:
    loaded = _imported_by("service.runner.process")
    assert not loaded & set(WEB_OR_DATABASE), sorted(loaded & set(WEB_OR_DATABASE))


def test_every_kind_and_backend_is_registered_once_by_name() -> None:
    assert all(name == kind.name for name, kind in KINDS.items())
    assert {"plan"} <= set(KINDS)
    assert set(BACKENDS) == {"local", "celery", "memory"}


def test_the_job_layer_imports_no_web_framework() -> None:
    """Jobs, kinds and queue backends are the service's core: the HTTP layer calls them, not the reverse."""
    web = {"fastapi", "starlette", "uvicorn"}
    loaded = _imported_by("service.jobs.admission, service.jobs.kinds, service.queue.local, service.queue.memory")
    assert not loaded & web, sorted(loaded & web)
