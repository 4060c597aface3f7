"""planners/ is a pure library: importing every module of it loads no web, database or queue package."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

FORBIDDEN = (
    "fastapi",
    "starlette",
    "uvicorn",
    "pydantic",
    "sqlalchemy",
    "alembic",
    "celery",
    "kombu",
    "redis",
    "psycopg",
    "httpx",
    "service",
)

# Run in a fresh interpreter: this test process has imported the service's test fixtures already.
_SCRIPT = """
import importlib, json, pkgutil, sys
import planners
names = [m.name for m in pkgutil.walk_packages(planners.__path__, "planners.") if m.name != "planners.__main__"]
for name in names + sys.argv[1:]:
    importlib.import_module(name)
print(json.dumps({"modules": names, "loaded": sorted(sys.modules)}))
"""


def _import_everything(*extra: str) -> tuple[list[str], list[str]]:
    """(planners modules imported, forbidden top-level packages found in ``sys.modules``)."""
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, *extra], cwd=ROOT, capture_output=True, text=True, timeout=600, check=True
    )
    report = json.loads(out.stdout.strip().splitlines()[-1])
    found = sorted({m.split(".")[0] for m in report["loaded"]} & set(FORBIDDEN))
    return report["modules"], found


def test_importing_every_planners_module_loads_no_web_database_or_queue_package():
    modules, found = _import_everything()
    assert "planners.anyangle.polyanya.search" in modules and len(modules) > 40  # the whole tree was walked
    assert found == []


def test_the_check_sees_a_forbidden_import():
    _, found = _import_everything("httpx")  # a service dependency, installed with the package
    assert "httpx" in found
