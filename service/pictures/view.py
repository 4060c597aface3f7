"""Which part of a map a picture shows, how big, and what its axes count: cells or metres.

A map picture draws a *window* of cells (:class:`Window`, the whole map unless cropped) at
``s`` pixels per cell (:class:`Layout`). Cropping matters for ROS maps: a map_server map is
mostly unknown cells around a small known part (turtlebot3_world: 94 %), so the default
(``auto``) draws the known part and whatever the job put outside it, not the padding.
Axes count metres in the map's frame when it has one (the ticks sit at round world
coordinates, so they can be read against RViz or the map's YAML), cells otherwise.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planners.errors import InvalidParameter

__all__ = [
    "AXES",
    "CROPS",
    "MAX_WIDTH",
    "MIN_WIDTH",
    "Layout",
    "Window",
    "axis_ticks",
    "crop_margin",
    "crop_window",
    "heading_lines",
    "layout",
    "legend_rows",
    "nice_step",
    "parse_crop",
]

AXES = ("cells", "metres")
CROPS = ("auto", "none", "path")
MIN_WIDTH, MAX_WIDTH = 300, 2400
"""Bounds of a requested picture width in pixels: legible at the low end, a PNG of a tall
map still well under 100 MB of pixels at the high end."""
_TITLE_H, _LEFT, _RIGHT, _AXIS_H, _FOOT_H, _MIN_W = 30, 50, 20, 36, 56, 600
_LEGEND_ROW = 20
_HEADING_ROW = 18
HEADING_CHAR = 8.2
"""Pixels per character of the 14 px bold heading (an over-estimate, so a heading that is said to fit does)."""
MIN_HEADING_PX = 10.0
LEGEND_CHAR = 7.2
"""Pixels per character of a 13 px legend label (wider than sans-serif's average, so labels never collide)."""


def nice_step(span: float, target: int = 8) -> float:
    """A 1-2-5 step giving about ``target`` intervals over ``span`` (axis ticks, scale bars)."""
    if not span > 0:
        return 1.0
    raw = span / target
    mag = 10 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)


@dataclass(frozen=True)
class Window:
    """The cells a picture draws: ``x0..x1`` and ``y0..y1``, inclusive."""

    x0: int
    y0: int
    x1: int
    y1: int

    @classmethod
    def full(cls, w: int, h: int) -> Window:
        return cls(0, 0, w - 1, h - 1)

    @property
    def w(self) -> int:
        return self.x1 - self.x0 + 1

    @property
    def h(self) -> int:
        return self.y1 - self.y0 + 1

    def rows(self) -> slice:
        return slice(self.y0, self.y1 + 1)

    def cols(self) -> slice:
        return slice(self.x0, self.x1 + 1)

    def holds(self, x: float, y: float) -> bool:
        """Whether grid point ``(x, y)`` lies in the window's cells (a marker outside a crop is not drawn)."""
        return self.x0 - 0.5 <= x <= self.x1 + 0.5 and self.y0 - 0.5 <= y <= self.y1 + 0.5

    def attr(self) -> str:
        """The window as the SVG's ``data-crop`` (what ``?crop=x0,y0,x1,y1`` would ask for)."""
        return f"{self.x0},{self.y0},{self.x1},{self.y1}"


def parse_crop(text: str) -> str | tuple[int, int, int, int]:
    """``auto``, ``none``, ``path`` or four cell indices ``x0,y0,x1,y1``; anything else is ``invalid_parameter``."""
    if text in CROPS:
        return text
    parts = text.split(",")
    try:
        x0, y0, x1, y1 = (int(p) for p in parts)
    except ValueError:
        raise InvalidParameter(f"crop must be auto, none, path or x0,y0,x1,y1 (cells), got {text!r}") from None
    return x0, y0, x1, y1


def crop_margin(w: int, h: int) -> int:
    """Cells kept around a cropped box: a tenth of its long side, at least 5 (markers and
    footprints stay inside, and the path keeps some of its surroundings)."""
    return max(5, math.ceil(0.1 * max(w, h)))


def _box(points: NDArray[np.float64]) -> tuple[int, int, int, int]:
    """The cells holding ``points`` (a grid point ``p`` lies in cell ``floor(p + 1/2)``)."""
    cells = np.floor(points + 0.5).astype(np.int64)
    (x0, y0), (x1, y1) = cells.min(axis=0), cells.max(axis=0)
    return int(x0), int(y0), int(x1), int(y1)


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


def crop_window(
    w: int,
    h: int,
    crop: str | tuple[int, int, int, int],
    points: Iterable[Sequence[float]],
    unknown: NDArray[np.bool_] | None = None,
) -> Window:
    """The window a picture draws of a ``w`` × ``h`` map.

    ``none``: the whole map. ``path``: the cells of ``points`` (the path's vertices, start,
    goal, every agent's) plus :func:`crop_margin`. ``auto``: on a map with unknown cells, the
    known cells and ``points`` plus the margin (the unknown padding of a ROS map is left
    out); the whole map otherwise. Four indices: exactly those cells, which must lie in the
    map with ``x0 <= x1`` and ``y0 <= y1`` (else ``invalid_parameter``). Boxes are clamped
    to the map.
    """
    full = Window.full(w, h)
    if isinstance(crop, tuple):
        x0, y0, x1, y1 = crop
        if not (0 <= x0 <= x1 < w and 0 <= y0 <= y1 < h):
            raise InvalidParameter(
                f"crop {x0},{y0},{x1},{y1} is not a window of this {w} x {h} map "
                f"(cells x0..x1, y0..y1 with 0 <= x0 <= x1 <= {w - 1} and 0 <= y0 <= y1 <= {h - 1})"
            )
        return Window(x0, y0, x1, y1)
    if crop not in CROPS:
        raise InvalidParameter(f"crop must be auto, none, path or x0,y0,x1,y1 (cells), got {crop!r}")
    pts = np.asarray([p[:2] for p in points], dtype=np.float64).reshape(-1, 2)
    box: tuple[int, int, int, int] | None = _box(pts) if len(pts) else None
    if crop == "none" or (crop == "path" and box is None):
        return full
    if crop == "auto":
        if unknown is None or unknown.all() or not unknown.any():
            return full
        rows, cols = np.nonzero(~unknown)
        known = (int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max()))
        box = known if box is None else _union(known, box)
    assert box is not None
    m = crop_margin(box[2] - box[0] + 1, box[3] - box[1] + 1)
    return Window(max(0, box[0] - m), max(0, box[1] - m), min(w - 1, box[2] + m), min(h - 1, box[3] + m))


@dataclass(frozen=True)
class Layout:
    """Where everything goes, in pixels; ``s`` pixels per cell, the window's top-left at ``(left, top)``.

    ``w`` × ``h`` is the window's size in cells and ``(x0, y0)`` its first cell (the whole
    map: ``(0, 0)``); ``legend_rows`` rows of legend sit under the axes.
    """

    w: int
    h: int
    s: float
    left: int
    top: int
    width: int
    height: int
    flip_y: bool
    x0: int = 0
    y0: int = 0
    legend_rows: int = 1

    def px(self, x: float, y: float) -> tuple[float, float]:
        """Grid point to pixel (the centre of cell (x, y) for integers)."""
        yy = y - self.y0
        if self.flip_y:
            yy = self.h - 1 - yy
        return (self.left + (x - self.x0 + 0.5) * self.s, self.top + (yy + 0.5) * self.s)

    @property
    def marker_r(self) -> float:
        return float(min(12.0, max(6.0, 0.45 * self.s)))

    @property
    def path_w(self) -> float:
        return float(min(8.0, max(3.0, self.s / 4)))

    @property
    def map_bottom(self) -> float:
        return self.top + self.h * self.s

    @property
    def legend_y(self) -> float:
        """The baseline of the legend's first row."""
        return self.map_bottom + _AXIS_H + 18


def legend_rows(labels: Sequence[str], left: float, right: float) -> list[tuple[int, float]]:
    """Each legend item's row and x (swatch, then its label), wrapping before ``right``."""
    out: list[tuple[int, float]] = []
    row, x = 0, float(left)
    for label in labels:
        advance = 32 + LEGEND_CHAR * len(label)
        if x > left and x + advance - 12 > right:
            row, x = row + 1, float(left)
        out.append((row, x))
        x += advance
    return out


def heading_lines(heading: str, width: int, left: int = _LEFT) -> tuple[list[str], float]:
    """The heading's lines and font size for a picture ``width`` wide: one line at 14 px, shrunk
    to at least :data:`MIN_HEADING_PX` to fit, else broken at its `` · `` separators."""
    room = width - left - 8
    if not heading:
        return [], 14.0
    size = 14.0 * room / (HEADING_CHAR * len(heading))
    if size >= MIN_HEADING_PX:
        return [heading], min(14.0, size)
    per_line = max(8, int(room / (HEADING_CHAR * MIN_HEADING_PX / 14.0)))
    lines: list[str] = []
    for part in heading.split(" · "):
        if lines and len(lines[-1]) + 3 + len(part) <= per_line:
            lines[-1] += " · " + part
        else:
            lines.append(part)
    return lines, MIN_HEADING_PX


def layout(
    w: int,
    h: int,
    *,
    flip_y: bool = False,
    width: int | None = None,
    x0: int = 0,
    y0: int = 0,
    legend: Sequence[str] = (),
    heading: str = "",
) -> Layout:
    """The picture's layout for a window of ``w`` × ``h`` cells.

    By default about 960 px on the long side, a whole number of pixels a cell (at least 1,
    so every cell is a pixel); with ``width``, exactly that many pixels wide and the cells
    as large as fit (a fraction of a pixel on a large map). ``legend`` (the labels) and
    ``heading`` only decide how many rows the legend and the title need.
    """
    if width is None:
        s: float = max(1, min(24, 960 // max(w, h)))
        total_w = max(_MIN_W, _LEFT + int(w * s) + _RIGHT)
    else:
        s = (width - _LEFT - _RIGHT) / w
        total_w = width
    rows = 1 + max((r for r, _ in legend_rows(legend, _LEFT, total_w - _RIGHT)), default=0)
    top = _TITLE_H + _HEADING_ROW * max(0, len(heading_lines(heading, total_w)[0]) - 1)
    height = math.ceil(top + h * s + _AXIS_H + _FOOT_H + _LEGEND_ROW * (rows - 1))
    return Layout(w, h, s, _LEFT, top, total_w, height, flip_y, x0, y0, rows)


def _frame_offset(frame: Mapping[str, Any]) -> tuple[float, float, bool]:
    """The world coordinates of the outer corner of cell (0, 0) along the map's axes, and
    whether they are the world's axes (yaw 0). A turned map is labelled in metres along its
    own axes from that corner: a grid line is not a line of constant world x then."""
    ox, oy, yaw = (list(frame["origin"]) + [0.0])[:3]
    if abs(math.remainder(float(yaw), 2 * math.pi)) < 1e-9:
        return float(ox), float(oy), True
    return 0.0, 0.0, False


def _metre_ticks(lo_cell: int, n: int, s: float, res: float, offset: float) -> list[tuple[str, float]]:
    """Round world coordinates over cells ``lo_cell .. lo_cell + n - 1`` and their offset in pixels from the window's edge."""
    lo, hi = offset + lo_cell * res, offset + (lo_cell + n) * res
    step = max(nice_step(hi - lo), nice_step(50 / s * res, 1))
    ks = range(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1)
    return [(_label(k * step), ((k * step - offset) / res - lo_cell) * s) for k in ks]


def _label(v: float) -> str:
    """A tick value: at most 4 decimals, no trailing zeros, no ``-0``."""
    text = f"{round(v, 4) + 0.0:.4f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def axis_ticks(
    lay: Layout, frame: Mapping[str, Any] | None, axes: str
) -> tuple[list[tuple[str, float]], list[tuple[str, float]], str, str]:
    """Tick labels with their pixel positions on x and y, and the two axis titles.

    ``cells``: cell indices at a 1-2-5 step, at least 40 px apart. ``metres``: round world
    coordinates (at least 50 px apart) placed where the world coordinate falls, so a tick
    ``v`` on x sits at grid ``x = (v - origin_x) / resolution - 1/2``.
    """
    if axes == "metres" and frame is not None:
        res = float(frame["resolution"])
        ox, oy, world = _frame_offset(frame)
        xs = [(t, lay.left + d) for t, d in _metre_ticks(lay.x0, lay.w, lay.s, res, ox)]
        ys = []
        for t, d in _metre_ticks(lay.y0, lay.h, lay.s, res, oy):  # d from the window's lowest row's outer edge
            ys.append((t, lay.top + (lay.h * lay.s - d if lay.flip_y else d)))
        if world:
            return xs, ys, "x (m)", "y (m)"
        return xs, ys, "x along the map (m from its origin)", "y along the map (m)"
    step_x = max(nice_step(lay.w), nice_step(40 / lay.s, 1))
    step_y = max(nice_step(lay.h), nice_step(40 / lay.s, 1))
    xs = [(str(int(k)), lay.px(k, lay.y0)[0]) for k in _multiples(lay.x0, lay.x0 + lay.w - 1, step_x)]
    ys = [(str(int(k)), lay.px(lay.x0, k)[1]) for k in _multiples(lay.y0, lay.y0 + lay.h - 1, step_y)]
    return xs, ys, "x (cells)", "y (cells)"


def _multiples(lo: int, hi: int, step: float) -> list[float]:
    """The multiples of ``step`` in ``lo..hi`` (cell indices to label)."""
    step = max(1.0, float(round(step)))
    return [k * step for k in range(math.ceil(lo / step), math.floor(hi / step) + 1)]
