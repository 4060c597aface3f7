"""Schemathesis with every check and every phase against a live server: the OpenAPI document is the service.

``schemathesis run --checks all`` (examples, coverage, fuzzing and stateful phases) against
the server's own ``/openapi.json``, on a server that requires an API key (one exists): the
cases send the key, and schemathesis' own probes without it or with a wrong one must get
401. Bounded: ``MAX_EXAMPLES`` cases per operation and a fixed seed, on a server whose
planning timeout and wait are short, so the whole run takes about 40 s here and fails past
``TIME_LIMIT_S``. One worker: with two, hypothesis parses lambda sources from two threads
at once and CPython 3.11's ``ast.parse`` fails ("AST constructor recursion depth
mismatch"), an error of the tool, not of the service. The only tuning is
``schemathesis.toml`` beside this file (422 is an answer to valid data; it says why).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
import schemathesis

from service.app import create_app

MAX_EXAMPLES = 20
SEED = 1
TIME_LIMIT_S = 180  # a guard against a hang, not a speed test: the run takes ~50 s on a quiet machine
CONFIG = Path(__file__).with_name("schemathesis.toml")

LIMITS: dict[str, str] = tomllib.loads(CONFIG.with_name("schemathesis-server.toml").read_text())["env"]
"""The server's short limits (shared with the benchmark's schemathesis run)."""

# The operations, known at collection time from the app factory (no server needed).
OPERATIONS = sorted((method.upper(), path) for path, ops in create_app().openapi()["paths"].items() for method in ops)


@pytest.fixture(scope="module")
def live(make_module_server: Any, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, str]:
    """A server that requires an API key (one exists), and the key."""
    from tests.conftest import fresh_database_url

    from .test_auth import gridplan

    url = fresh_database_url(tmp_path_factory.mktemp("schemathesis"))
    key = gridplan(url, "keys", "create", "schemathesis").stdout.strip()
    srv = make_module_server(database_url=url, **LIMITS).start()
    return srv.base_url, key


def test_live_schema_has_every_operation(live: tuple[str, str]) -> None:
    base_url, _ = live
    schema = schemathesis.openapi.from_url(f"{base_url}/openapi.json")
    assert sorted((r.ok().method.upper(), r.ok().path) for r in schema.get_all_operations()) == OPERATIONS


def _schemathesis() -> str:
    found = shutil.which("schemathesis", path=str(Path(sys.executable).parent)) or shutil.which("schemathesis")
    assert found, "schemathesis (the dev extra) is not installed"
    return found


def test_schemathesis_with_all_checks_finds_nothing(live: tuple[str, str], tmp_path: Path) -> None:
    base_url, key = live
    cmd = [
        _schemathesis(), "--config-file", str(CONFIG), "--no-color",
        "run", f"{base_url}/openapi.json",
        "--checks", "all",
        "--phases", "examples,coverage,fuzzing,stateful",
        "--header", f"Authorization: Bearer {key}",
        "--max-examples", str(MAX_EXAMPLES),
        "--seed", str(SEED),
        "--workers", "1",
        "--request-timeout", "30",
        "--suppress-health-check", "all",
        "--generation-database", "none",
    ]  # fmt: skip
    try:
        run = subprocess.run(
            cmd, check=False, cwd=tmp_path, capture_output=True, text=True, timeout=TIME_LIMIT_S,
            env={**os.environ, "NO_COLOR": "1"},
        )  # fmt: skip
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"schemathesis ran past {TIME_LIMIT_S} s:\n{(exc.stdout or b'')[-5000:]!r}")
    out = run.stdout + run.stderr
    summary = out[out.rfind("SUMMARY") :] if "SUMMARY" in out else out[-3000:]
    assert run.returncode == 0, out[-20000:]  # non-zero on any failure or error
    assert f"Tested: {len(OPERATIONS)}" in summary, summary
    for phase in ("Examples", "Coverage", "Fuzzing", "Stateful"):  # each phase ran and passed
        assert f"✅ {phase}" in summary, summary
