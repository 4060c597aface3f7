"""docker-compose.yml and the Dockerfile stay in step with the code and with the tests.

No Docker engine runs here, so tests/service/test_celery.py runs the compose services'
commands as processes; this file checks that those commands and settings are the ones
the CLI and the settings accept, and that the stack has the shape the README promises.
"""

from __future__ import annotations

from typing import Any

import pytest
import yaml
from sqlalchemy.engine import make_url

from service.cli import build_parser
from service.settings import Settings
from tests.conftest import ROOT

SERVICES = {"postgres", "redis", "migrate", "api", "worker"}
GRIDPLAN = ("migrate", "api", "worker")


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())  # type: ignore[no-any-return]


def env_of(compose: dict[str, Any], name: str) -> dict[str, str]:
    return {k: str(v) for k, v in compose["services"][name]["environment"].items()}


def test_services_and_health_checks(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) == SERVICES
    for name in ("postgres", "redis", "api", "worker"):
        assert services[name]["healthcheck"]["test"], name
    assert services["migrate"]["restart"] == "no"
    for name in ("api", "worker"):
        deps = services[name]["depends_on"]
        assert deps["migrate"]["condition"] == "service_completed_successfully"
        assert deps["redis"]["condition"] == "service_healthy"
    assert services["migrate"]["depends_on"]["postgres"]["condition"] == "service_healthy"
    # --scale worker=N: no fixed name, no published port
    assert "container_name" not in services["worker"] and "ports" not in services["worker"]
    assert "--appendonly" in services["redis"]["command"]  # queued ids survive a Redis restart


def test_commands_are_cli_commands(compose: dict[str, Any]) -> None:
    parser = build_parser()
    expected = {"migrate": ("db", "upgrade"), "api": ("serve",), "worker": ("worker",)}
    for name in GRIDPLAN:
        cmd = compose["services"][name]["command"]
        assert cmd[0] == "gridplan"
        args = parser.parse_args(cmd[1:])
        assert tuple(cmd[1 : 1 + len(expected[name])]) == expected[name]
        assert callable(args.func)
    api = parser.parse_args(compose["services"]["api"]["command"][1:])
    assert (api.host, api.port) == ("0.0.0.0", 8000)
    assert compose["services"]["api"]["ports"] == ["8000:8000"]


def test_settings_are_valid_and_shared(compose: dict[str, Any], monkeypatch: pytest.MonkeyPatch) -> None:
    envs = {name: env_of(compose, name) for name in GRIDPLAN}
    for key in ("GRIDPLAN_DATABASE_URL", "GRIDPLAN_BROKER_URL", "GRIDPLAN_QUEUE", "GRIDPLAN_VISIBILITY_TIMEOUT_S"):
        assert len({env[key] for env in envs.values()}) == 1, key  # API and workers must agree
    for name, env in envs.items():
        for k, v in env.items():
            monkeypatch.setenv(k, v)
        s = Settings()
        assert s.queue == "celery", name
        url = make_url(s.database_url)
        assert (url.drivername, url.host) == ("postgresql+psycopg", "postgres")
        assert s.broker_url.startswith("redis://redis:")
        # a job must finish before its message is redelivered to another worker
        assert s.visibility_timeout_s > s.max_timeout_s + s.kill_grace_s
        assert s.visibility_timeout_s <= 600  # minutes, not Redis' default hour
    pg = compose["services"]["postgres"]["environment"]
    url = make_url(envs["api"]["GRIDPLAN_DATABASE_URL"])
    assert (url.username, url.password, url.database) == (
        pg["POSTGRES_USER"],
        pg["POSTGRES_PASSWORD"],
        pg["POSTGRES_DB"],
    )


def test_dockerfile_builds_what_compose_runs(compose: dict[str, Any]) -> None:
    text = (ROOT / "Dockerfile").read_text()
    assert "celery[redis]" in text and "psycopg[binary]" in text
    assert "pip install -e ." in text  # service/storage/migrate.py finds migrations/ beside the package
    for path in ("planners", "service", "migrations", "alembic.ini"):
        assert path in text
    assert compose["services"]["migrate"]["build"] == "."
    image = compose["services"]["migrate"]["image"]
    assert all(compose["services"][n]["image"] == image for n in GRIDPLAN)
