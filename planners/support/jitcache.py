"""Where numba keeps the compiled kernels: one folder per version of their sources.

Numba's disk cache (``@njit(cache=True)``) checks only the timestamp of the file that
defines a function. A kernel compiled together with a callee from another file (every
planner calls :mod:`planners.geometry.kernels`) would keep running a stale copy of that callee
after the other file changes. :func:`configure` points ``NUMBA_CACHE_DIR`` at a folder
named by a hash of every planners module that compiles kernels (those importing numba,
in every subpackage) and of ``geometry/model.py`` (its ``TOL`` is compiled in as a constant): any change to them
starts a fresh cache, nothing stale is ever loaded, and kernels may call across files.
The folder lives outside the package, so read-only installs cache too.

A ``NUMBA_CACHE_DIR`` set by the user wins. Old folders are never read again and can be
deleted at any time.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import tempfile
from pathlib import Path

__all__ = ["configure", "source_hash"]

_IMPORTS_NUMBA = re.compile(rb"^\s*(?:import numba|from numba)\b", re.MULTILINE)
_ALWAYS = ("geometry/model.py",)


def source_hash(package_dir: Path | None = None) -> str:
    """Hash of the sources the compiled kernels are built from (16 hex digits)."""
    here = Path(__file__).parents[1] if package_dir is None else package_dir  # the planners package
    digest = hashlib.sha256()
    for path in sorted(here.rglob("*.py")):  # every subpackage
        name = path.relative_to(here).as_posix()
        src = path.read_bytes()
        if name in _ALWAYS or _IMPORTS_NUMBA.search(src):
            digest.update(name.encode() + b"\0" + src + b"\0")
    return digest.hexdigest()[:16]


def _candidates(tag: str) -> list[Path]:
    """The user's cache folder first, then a per-user temporary folder."""
    out = []
    try:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        out.append(base / "gridplan" / "numba" / tag)
    except RuntimeError:  # no home directory
        pass
    user = os.getuid() if hasattr(os, "getuid") else "user"  # elsewhere the temp dir is per user already
    out.append(Path(tempfile.gettempdir()) / f"gridplan-numba-{user}" / tag)
    return out


def configure() -> str | None:
    """Set ``NUMBA_CACHE_DIR`` unless the user has; returns the folder in use (None: numba's default)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    tag = source_hash()
    for folder in _candidates(tag):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if not os.access(folder, os.W_OK | os.X_OK):
            continue
        os.environ["NUMBA_CACHE_DIR"] = str(folder)
        numba = sys.modules.get("numba")
        if numba is not None:  # imported before planners: make it read the variable again
            numba.core.config.reload_config()
        return str(folder)
    return None
