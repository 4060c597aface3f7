"""MovingAI benchmark files: ``.map`` grids and ``.scen`` problem lists.

These files carry known 8-connected optimal lengths (diagonal sqrt(2), no corner
cutting), so they are the answer key for the grid baselines. Format, from
movingai.com/benchmarks/formats.html and HOG2 (see ``shared/data/movingai/SOURCE.md``):

* ``.map``: a header ``type octile`` / ``height H`` / ``width W`` / ``map``, then H rows
  of W characters. ``.``, ``G`` and ``S`` are passable; every other character
  (``@``, ``O``, ``T``, ``W``, ...) is blocked for a ground agent. Row ``y`` is
  ``grid[y]`` and column ``x`` is ``grid[y][x]``, as in the rest of gridplan.
* ``.scen``: an optional ``version N`` line, then one problem per line with 9
  tab-separated fields: bucket, map, map width, map height, start x, start y,
  goal x, goal y, optimal length.

Quirks handled here: MAPF files name the map bare (``random-32-32-20.map``) while
single-agent files give a path (``maps/dao/arena.map``), so maps are matched by
basename (:attr:`ScenarioLine.map_basename`, :func:`scenario_map_path`); Windows line
endings and trailing blanks are accepted; height and width may come in either order.
Length precision differs between sets (8 decimals vs 6 significant digits): compare
lengths with a tolerance of at least 5e-4.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidMap, MapTooLarge
from ..problem import MAX_CELLS_DEFAULT

__all__ = [
    "PASSABLE",
    "ScenarioLine",
    "load_map",
    "load_scen",
    "parse_map",
    "parse_scen",
    "scenario_map_path",
]

PASSABLE = frozenset(".GS")
"""Terrain characters a ground agent may enter; all others are blocked."""

_HEADER_KEYS = ("type", "height", "width")


@dataclass(frozen=True)
class ScenarioLine:
    """One ``.scen`` problem. Points are ``(x, y)`` = (column, row)."""

    bucket: int
    map_name: str
    width: int
    height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float

    @property
    def map_basename(self) -> str:
        """The map's file name without directories (the sets disagree on the prefix)."""
        return PurePosixPath(self.map_name.replace("\\", "/")).name


def _read_text(path: str | os.PathLike[str]) -> str:
    try:
        return Path(path).read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        raise InvalidMap(f"{path}: not an ASCII text file ({exc.reason} at byte {exc.start})") from exc
    except OSError as exc:
        raise InvalidMap(f"{path}: cannot be read ({exc.strerror or exc})") from exc


def _positive_int(value: str, what: str, line_no: int) -> int:
    try:
        n = int(value)
    except ValueError:
        raise InvalidMap(f"line {line_no}: {what} must be an integer, got {value!r}") from None
    if n <= 0:
        raise InvalidMap(f"line {line_no}: {what} must be positive, got {n}")
    return n


def parse_map(text: str, *, max_cells: int | None = MAX_CELLS_DEFAULT) -> NDArray[np.bool_]:
    """Parse a MovingAI ``.map`` text into a bool grid, True where blocked.

    Parameters
    ----------
    text : the whole file.
    max_cells : refuse (``MapTooLarge``) a header announcing more cells, before
        anything is allocated; None for no limit.

    Returns
    -------
    (H, W) bool array, ``grid[y, x]`` True for every character other than ``.GS``.

    Raises
    ------
    InvalidMap
        Missing or repeated header fields, a map type other than ``octile``, rows
        of the wrong length or number, or text after the last row.

    Examples
    --------
    >>> parse_map("type octile\\nheight 2\\nwidth 3\\nmap\\n.@.\\nG.T\\n").astype(int).tolist()
    [[0, 1, 0], [0, 0, 1]]
    """
    lines = text.splitlines()
    header: dict[str, str] = {}
    i = 0
    while True:
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i == len(lines):
            raise InvalidMap("map header ended before the 'map' line")
        words = lines[i].split()
        key = words[0].lower()
        i += 1
        if key == "map" and len(words) == 1:
            break
        if key not in _HEADER_KEYS or len(words) != 2:
            raise InvalidMap(f"line {i}: expected 'type octile', 'height H', 'width W' or 'map', got {lines[i - 1]!r}")
        if key in header:
            raise InvalidMap(f"line {i}: header field {key!r} given twice")
        header[key] = words[1]
    missing = [k for k in _HEADER_KEYS if k not in header]
    if missing:
        raise InvalidMap(f"map header lacks {', '.join(missing)}")
    if header["type"].lower() != "octile":
        raise InvalidMap(f"map type {header['type']!r} is not supported (only 'octile')")
    height = _positive_int(header["height"], "height", i)
    width = _positive_int(header["width"], "width", i)
    if max_cells is not None and height * width > max_cells:
        raise MapTooLarge(f"map has {height * width} cells, the limit is {max_cells}", details={"limit": max_cells})
    rows = [ln.rstrip(" \t") for ln in lines[i : i + height]]
    if len(rows) < height:
        raise InvalidMap(f"map announces {height} rows but has {len(rows)}")
    for r, row in enumerate(rows):
        if len(row) != width:
            raise InvalidMap(f"map row {r} (line {i + r + 1}) has {len(row)} characters, the header says width {width}")
    extra = [n for n, ln in enumerate(lines[i + height :], start=i + height + 1) if ln.strip()]
    if extra:
        raise InvalidMap(f"line {extra[0]}: text after the last of {height} map rows")
    try:
        chars = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    except UnicodeEncodeError:
        raise InvalidMap("map rows contain non-ASCII characters") from None
    passable = np.zeros(256, dtype=bool)
    passable[[ord(c) for c in PASSABLE]] = True
    return ~passable[chars]


def load_map(path: str | os.PathLike[str], *, max_cells: int | None = MAX_CELLS_DEFAULT) -> NDArray[np.bool_]:
    """Read and parse a ``.map`` file (see :func:`parse_map`)."""
    return parse_map(_read_text(path), max_cells=max_cells)


def _scen_fields(line: str) -> list[str]:
    fields = line.split("\t")
    if len(fields) != 9:  # some copies use spaces; map names have none
        fields = line.split()
    return [f.strip() for f in fields]


def parse_scen(text: str) -> list[ScenarioLine]:
    """Parse a MovingAI ``.scen`` text into its problems, in file order.

    Raises ``InvalidMap`` naming the line for a bad version line, a wrong number of
    fields, non-numeric fields, endpoints outside the stated map size, or a
    negative or non-finite optimal length.
    """
    out: list[ScenarioLine] = []
    lines = text.splitlines()
    for n, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.lower().startswith("version"):
            words = line.split()
            if out or len(words) != 2:
                raise InvalidMap(f"line {n}: a 'version N' line may only come first, got {raw!r}")
            try:
                float(words[1])
            except ValueError:
                raise InvalidMap(f"line {n}: bad version {words[1]!r}") from None
            continue
        f = _scen_fields(raw)
        if len(f) != 9:
            raise InvalidMap(f"line {n}: expected 9 fields (bucket, map, width, height, sx, sy, gx, gy, length), got {len(f)}")
        try:
            bucket, width, height, sx, sy, gx, gy = (int(f[k]) for k in (0, 2, 3, 4, 5, 6, 7))
            length = float(f[8])
        except ValueError:
            raise InvalidMap(f"line {n}: bucket, sizes and coordinates must be integers and the length a number: {raw!r}") from None
        if width <= 0 or height <= 0:
            raise InvalidMap(f"line {n}: map size {width} x {height} is not positive")
        for what, (x, y) in (("start", (sx, sy)), ("goal", (gx, gy))):
            if not (0 <= x < width and 0 <= y < height):
                raise InvalidMap(f"line {n}: {what} ({x}, {y}) lies outside the {width} x {height} map")
        if not math.isfinite(length) or length < 0:
            raise InvalidMap(f"line {n}: optimal length {f[8]!r} is not a finite number >= 0")
        out.append(ScenarioLine(bucket, f[1], width, height, (sx, sy), (gx, gy), length))
    return out


def load_scen(path: str | os.PathLike[str]) -> list[ScenarioLine]:
    """Read and parse a ``.scen`` file (see :func:`parse_scen`)."""
    return parse_scen(_read_text(path))


def scenario_map_path(scen_path: str | os.PathLike[str], line: ScenarioLine) -> Path:
    """The ``.map`` file a scenario line refers to: its basename, next to the ``.scen``."""
    return Path(scen_path).parent / line.map_basename
