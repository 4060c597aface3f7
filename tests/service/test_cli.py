"""The ``gridplan`` command line (run as ``python -m service``, what the console script calls)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.support import APP_TABLES, table_names

ROOT = Path(__file__).resolve().parents[2]


def gridplan(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_cli_db_commands(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"

    assert gridplan("db", "--url", url, "upgrade").returncode == 0
    assert table_names(url) == APP_TABLES
    current = gridplan("db", "--url", url, "current")
    assert current.returncode == 0 and "(head)" in current.stdout
    assert gridplan("db", "--url", url, "downgrade", "base").returncode == 0
    assert table_names(url) == set()


def test_cli_plan_delegates_to_the_planners_cli() -> None:
    out = gridplan("plan", "paper-env1", "--algorithm", "astar", "--no-path")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["status"] == "solved" and result["feasible"]


def test_cli_help_lists_the_commands() -> None:
    out = gridplan("--help")
    assert out.returncode == 0 and all(c in out.stdout for c in ("serve", "db", "plan"))
