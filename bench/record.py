"""What a benchmark section produces, and how it is saved while it runs.

A section writes text, tables and target verdicts into a :class:`Recorder`, which saves
the whole section as JSON after every change: if the section is killed at its hard cap,
the rows it measured so far still reach the report.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Budget", "Config", "Meter", "Recorder", "SectionSpec", "Table", "TargetSpec"]


@dataclass(frozen=True)
class Config:
    """Run-wide settings handed to every section."""

    quick: bool = False
    """Few seeds and lines, for development (the whole run in about two minutes)."""


@dataclass(frozen=True)
class TargetSpec:
    """One target of an issue, quoted in the report's Targets section."""

    id: str
    text: str


@dataclass(frozen=True)
class SectionSpec:
    """A benchmark section: a name for ``--only``, a title, and the function that runs it.

    ``budget_s`` is the soft budget (full, quick) the section is told to keep; the
    orchestrator kills it at ``cap_factor`` times that. ``targets`` are the targets the
    section decides, in the order the report lists them.
    """

    name: str
    title: str
    run: Callable[[Config, Recorder], None]
    budget_s: tuple[float, float]
    targets: tuple[TargetSpec, ...] = ()
    cap_factor: float = 1.6

    def budget(self, quick: bool) -> float:
        return self.budget_s[1] if quick else self.budget_s[0]

    def hard_cap(self, quick: bool) -> float:
        return self.budget(quick) * self.cap_factor + 20.0


class Budget:
    """A soft time budget: sections ask ``expired()`` between runs and skip the rest."""

    def __init__(self, seconds: float) -> None:
        self.seconds = float(seconds)
        self.t0 = time.perf_counter()

    def left(self) -> float:
        return self.seconds - (time.perf_counter() - self.t0)

    def expired(self) -> bool:
        return self.left() <= 0

    def sub(self, seconds: float) -> Budget:
        """A budget of ``seconds`` that also ends when this one does."""
        return Budget(max(0.0, min(seconds, self.left())))


class Meter:
    """A budget of *compute* seconds: the time actually spent by one planner, added up."""

    def __init__(self, seconds: float) -> None:
        self.seconds = float(seconds)
        self.spent = 0.0

    def add(self, seconds: float) -> None:
        self.spent += seconds

    def expired(self) -> bool:
        return self.spent >= self.seconds


@dataclass
class Table:
    """A markdown table; rows are lists of already formatted cells."""

    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    _owner: Recorder | None = field(default=None, repr=False)

    def add(self, *cells: Any) -> None:
        row = ["" if c is None else str(c) for c in cells]
        if len(row) != len(self.columns):
            raise ValueError(f"table {self.title!r}: {len(row)} cells for {len(self.columns)} columns")
        self.rows.append(row)
        self._save()

    def note(self, text: str) -> None:
        self.notes.append(text)
        self._save()

    def _save(self) -> None:
        if self._owner is not None:
            self._owner.save()

    def to_json(self) -> dict[str, Any]:
        return {"kind": "table", "title": self.title, "columns": self.columns, "rows": self.rows, "notes": self.notes}


class Recorder:
    """Collects one section's output and saves it to ``path`` as JSON after every change."""

    def __init__(self, spec: SectionSpec, cfg: Config, path: Path | None) -> None:
        self.spec = spec
        self.cfg = cfg
        self.path = path
        self.t0 = time.perf_counter()
        self.budget = Budget(spec.budget(cfg.quick))
        self.data: dict[str, Any] = {
            "name": spec.name,
            "title": spec.title,
            "quick": cfg.quick,
            "measured_at": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
            "load_start": round(os.getloadavg()[0], 2),
            "load_end": None,
            "status": "running",
            "elapsed_s": 0.0,
            "budget_s": spec.budget(cfg.quick),
            "blocks": [],
            "targets": {},
            "error": None,
        }
        self._blocks: list[Table | dict[str, Any]] = []
        self.save()

    def text(self, markdown: str) -> None:
        """A paragraph of markdown between tables."""
        self._blocks.append({"kind": "text", "text": markdown})
        self.save()

    def table(self, title: str, columns: list[str]) -> Table:
        t = Table(title, list(columns), _owner=self)
        self._blocks.append(t)
        self.save()
        return t

    def target(self, target_id: str, measured: str, met: bool | None, partial: str | None = None) -> None:
        """The verdict on one target: ``met`` is computed by the caller, never typed in.

        ``met=None`` means not measured (``measured`` says why); ``partial`` says the
        verdict rests on a reduced run (quick mode, a budget cut).
        """
        self.data["targets"][target_id] = {"measured": measured, "met": met, "partial": partial}
        self.save()

    def target_within(
        self, target_id: str, what: str, rows: list[tuple[str, float]], limit: float,
        fmt: Callable[[float], str], partial: str | None = None,
    ) -> None:
        """A target met when every measured ``(name, value)`` row is at most ``limit``; the rows are quoted."""
        if not rows:
            self.target(target_id, f"{what}: not measured in this run", None)
            return
        listed = "; ".join(f"{name} {fmt(value)}" for name, value in rows)
        self.target(target_id, f"{what}: {listed} (target ≤ {fmt(limit)} on each)", all(v <= limit for _, v in rows), partial)

    def finish(self, status: str, error: str | None = None) -> None:
        self.data["load_end"] = round(os.getloadavg()[0], 2)
        self.data["status"] = status
        self.data["error"] = error
        self.save()

    def save(self) -> None:
        self.data["elapsed_s"] = round(time.perf_counter() - self.t0, 2)
        self.data["blocks"] = [b.to_json() if isinstance(b, Table) else b for b in self._blocks]
        if self.path is None:
            return
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data))
        os.replace(tmp, self.path)
