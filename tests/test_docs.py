"""The docs name only what exists: every repository path the README and docs/design.md
mention in backticks is a file or folder of this checkout."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOP = ("service/", "planners/", "tests/", "bench/", "docs/", "migrations/", "scripts/")
PATH = re.compile(r"`((?:service|planners|tests|bench|docs|migrations|scripts)/[A-Za-z0-9_./-]*)`")


@pytest.mark.parametrize("doc", ["README.md", "docs/design.md"])
def test_every_path_a_doc_names_exists(doc: str) -> None:
    text = (ROOT / doc).read_text()
    named = sorted({m.group(1).rstrip(".") for m in PATH.finditer(text)})
    assert named, f"{doc} names no paths: the pattern is wrong"
    missing = [p for p in named if not (ROOT / p).exists()]
    assert not missing, f"{doc} names paths that do not exist: {missing}"
