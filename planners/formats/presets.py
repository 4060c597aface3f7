"""The paper's environments (../shared/DESIGN.md §3), shipped as data in ``planners/formats/data/``.

The paper's maps survive only as numbers; ``scripts/make_presets.py`` rebuilds seeded
reconstructions with the same sizes, obstacle counts, start and goal, chosen so that
the exact optimum lies where the paper's best lengths say the original's did. The
JSON files are the source of truth; the script documents how they were made.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

from ..errors import InvalidParameter
from ..problem import Problem

__all__ = ["PRESET_NAMES", "Preset", "UnknownPreset", "get_preset", "preset_info"]

PRESET_NAMES: tuple[str, ...] = ("paper-env1", "paper-env2", "paper-env1-closed", "paper-env2-closed")


class UnknownPreset(InvalidParameter):
    """A preset name that does not exist (code ``invalid_parameter``)."""


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    grid: list[list[int]]
    start: tuple[float, float]
    goal: tuple[float, float]
    exact_length: float | None
    """The exact optimum at clearance 0 (None for the closed presets)."""
    seed: int
    meta: dict[str, Any]

    def problem(self, clearance: float = 0.0) -> Problem:
        return Problem.create(self.grid, self.start, self.goal, clearance, name=self.name)


@cache
def _load(name: str) -> Preset:
    raw = json.loads(resources.files("planners.formats.data").joinpath(f"{name}.json").read_text())
    return Preset(
        name=raw["name"],
        description=raw["description"],
        grid=raw["grid"],
        start=tuple(raw["start"]),
        goal=tuple(raw["goal"]),
        exact_length=raw.get("exact_length"),
        seed=raw["seed"],
        meta=raw.get("meta", {}),
    )


def preset_info(name: str) -> Preset:
    """The preset's data, or ``UnknownPreset``."""
    if name not in PRESET_NAMES:
        raise UnknownPreset(f"unknown preset {name!r}; known: {', '.join(PRESET_NAMES)}")
    return _load(name)


def get_preset(name: str, clearance: float = 0.0) -> Problem:
    """The preset as a validated :class:`Problem` (its own start and goal)."""
    return preset_info(name).problem(clearance)
