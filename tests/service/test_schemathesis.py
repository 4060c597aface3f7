"""Property-based run against the live /openapi.json: no 5xx, every response as documented.

Bounded: at most ``MAX_EXAMPLES`` cases per operation (a few hundred in all, positive
and negative), on a server whose planning timeout and wait are short, so random jobs
finish quickly. (Schemathesis' own pytest plugin does not run on pytest 9 yet, so the
cases are drawn with Hypothesis directly, one test per operation.)
"""

from __future__ import annotations

from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import positive_data_acceptance

from service.app import create_app

MAX_EXAMPLES = 30

LIMITS = {
    "GRIDPLAN_MAX_CELLS": "400",
    "GRIDPLAN_DEFAULT_TIMEOUT_S": "0.5",
    "GRIDPLAN_MAX_TIMEOUT_S": "1",
    "GRIDPLAN_DEFAULT_WAIT_S": "1",
    "GRIDPLAN_MAX_WAIT_S": "2",
    "GRIDPLAN_QUEUE_LIMIT": "50",
    "GRIDPLAN_MAX_EXPERIMENT_JOBS": "20",
}

# The operations, known at collection time from the app factory (no server needed).
OPERATIONS = sorted((method.upper(), path) for path, ops in create_app().openapi()["paths"].items() for method in ops)


@pytest.fixture(scope="module")
def live(make_module_server: Any, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Any]:
    """A server that requires an API key (one exists), and its schema; cases send the key,
    and schemathesis' own probe with a wrong key must get 401."""
    from tests.conftest import fresh_database_url

    from .test_auth import gridplan

    url = fresh_database_url(tmp_path_factory.mktemp("schemathesis"))
    global KEY
    KEY = gridplan(url, "keys", "create", "schemathesis").stdout.strip()
    srv = make_module_server(database_url=url, **LIMITS).start()
    return srv.base_url, schemathesis.openapi.from_url(f"{srv.base_url}/openapi.json")


KEY = ""


def test_live_schema_has_every_operation(live: tuple[str, Any]) -> None:
    _, schema = live
    assert sorted((r.ok().method.upper(), r.ok().path) for r in schema.get_all_operations()) == OPERATIONS


@pytest.mark.parametrize(("method", "path"), OPERATIONS, ids=[f"{m} {p}" for m, p in OPERATIONS])
def test_operation_conforms_to_its_schema(live: tuple[str, Any], method: str, path: str) -> None:
    base_url, schema = live
    operation = schema[path][method]

    @given(case=operation.as_strategy())
    @settings(
        max_examples=MAX_EXAMPLES,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    def run(case: Any) -> None:
        # Schema-valid is not always acceptable here (a start outside the grid, an
        # unknown parameter name): such requests get a documented 4xx, which the
        # other checks still validate. Every check but "positive data accepted" runs.
        case.call_and_validate(
            base_url=base_url,
            timeout=30,
            headers={"Authorization": f"Bearer {KEY}"},
            excluded_checks=[positive_data_acceptance],
        )

    run()
