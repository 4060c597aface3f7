"""The numba cache folder is named by the kernels' sources (planners/support/jitcache.py)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numba
import pytest

import planners
from planners.support import jitcache

PACKAGE = Path(planners.__file__).parent


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A copy of the package's modules to edit."""
    out = tmp_path / "pkg"
    out.mkdir()
    for path in PACKAGE.rglob("*.py"):
        dest = out / path.relative_to(PACKAGE)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, dest)
    return out


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def test_hash_changes_with_any_kernel_module_and_with_geometry(tree: Path) -> None:
    seen = {jitcache.source_hash(tree)}
    for name in (
        "geometry/kernels.py",
        "support/heap.py",
        "grid/gridgraph.py",
        "anyangle/visibility/sweep.py",
        "metaheuristics/fields.py",
        "metaheuristics/mpso.py",
        "geometry/model.py",
    ):
        _append(tree / name, "\n# edited\n")
        seen.add(jitcache.source_hash(tree))
    assert len(seen) == 8  # every edit gave a new folder name


def test_hash_ignores_modules_without_kernels(tree: Path) -> None:
    before = jitcache.source_hash(tree)
    for name in ("api.py", "errors.py", "problem.py"):
        _append(tree / name, "\n# edited\n")
    (tree / "brand_new.py").write_text('"""mentions numba only in prose."""\n')
    assert jitcache.source_hash(tree) == before


def test_a_module_that_starts_importing_numba_counts(tree: Path) -> None:
    before = jitcache.source_hash(tree)
    _append(tree / "metaheuristics/smoothing.py", "\nimport numba\n")
    assert jitcache.source_hash(tree) != before


def test_user_setting_wins(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))
    assert jitcache.configure() == str(tmp_path / "mine")
    assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "mine")
    assert not (tmp_path / "mine").exists()  # left to numba


def _configure_fresh(monkeypatch: pytest.MonkeyPatch) -> str | None:
    """configure() as on a first import; numba (imported already) is asked to re-read its settings."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    calls: list[int] = []
    monkeypatch.setattr(numba.core.config, "reload_config", lambda: calls.append(1))  # leave this process's numba alone
    folder = jitcache.configure()
    assert calls == ([1] if folder else [])
    return folder


def test_folder_is_per_hash_under_the_user_cache(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    folder = _configure_fresh(monkeypatch)
    assert folder == str(tmp_path / "cache" / "gridplan" / "numba" / jitcache.source_hash())
    assert Path(folder).is_dir()
    assert os.environ["NUMBA_CACHE_DIR"] == folder


def test_falls_back_to_a_temporary_folder(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # mkdir below a file fails
    monkeypatch.setattr(jitcache.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    folder = _configure_fresh(monkeypatch)
    assert folder is not None and folder.startswith(str(tmp_path / "tmp"))
    assert Path(folder).name == jitcache.source_hash()
