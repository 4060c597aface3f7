"""Pictures of a job for a report: the map with its path (SVG or PNG) and the convergence plot (SVG).

Both map pictures share one layout (:class:`Layout`): a title line (map, algorithm,
length, clearance), the map with axes and ticks in cells, and a footer with a legend and
a scale bar (cells, and metres when the job has a frame). Start is a dark disc with a white
rim, goal a light diamond with a dark rim: told apart by shape and by a 4.4:1 contrast.

Inside the SVG, ``g#map`` draws in grid units (cell ``(x, y)`` is the square
``[x-½, x+½] × [y-½, y+½]``), so the path's ``points`` are the job's own path; obstacles are
horizontal runs of blocked cells (one ``<rect>`` per run), or one embedded PNG past
``MAX_RUNS`` runs. Row 0 is drawn at the top, except for maps with a frame (``flip_y``),
whose row 0 is the lowest world y and is drawn at the bottom.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import escape

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ALGORITHM_LABELS",
    "GOAL",
    "ITERATIVE",
    "MAX_RUNS",
    "START",
    "Layout",
    "agent_colour",
    "at_step",
    "convergence_caption",
    "convergence_svg",
    "job_caption",
    "layout",
    "map_png",
    "map_svg",
    "mapf_caption",
    "mapf_svg",
    "nice_step",
    "runs",
]

MAX_RUNS = 20_000
_FREE, _BLOCKED, _DILATED, _PATH, _INK, _GRID = "#ffffff", "#333333", "#f2b8b8", "#1565c0", "#222222", "#888888"
START = "#1b5e20"  # relative luminance 0.083
GOAL = "#ffb300"  # relative luminance 0.535: contrast (0.535 + .05) / (0.083 + .05) = 4.4
ALGORITHM_LABELS = {"mga": "MGA*", "mpso": "MPSO*", "astar": "A*", "thetastar": "Theta*", "exact": "Exact", "hybrid": "Hybrid-A*"}
ITERATIVE = frozenset({"mga", "mpso"})
_TITLE_H, _LEFT, _RIGHT, _AXIS_H, _FOOT_H, _MIN_W = 30, 50, 20, 36, 56, 600
_FONT = 13


def runs(grid: NDArray[np.bool_]) -> list[tuple[int, int, int]]:
    """Horizontal runs of blocked cells as ``(y, x0, x1)`` (inclusive), row by row."""
    out: list[tuple[int, int, int]] = []
    padded = np.zeros((grid.shape[0], grid.shape[1] + 2), dtype=np.int8)
    padded[:, 1:-1] = grid
    d = np.diff(padded, axis=1)
    for y in range(grid.shape[0]):
        starts = np.flatnonzero(d[y] == 1)
        ends = np.flatnonzero(d[y] == -1) - 1
        out.extend((y, int(a), int(b)) for a, b in zip(starts, ends, strict=True))
    return out


def nice_step(span: float, target: int = 8) -> float:
    """A 1-2-5 step giving about ``target`` intervals over ``span`` (axis ticks, scale bars)."""
    if not span > 0:
        return 1.0
    raw = span / target
    mag = 10 ** math.floor(math.log10(raw))
    return next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _num(v: float) -> str:
    """A number for people: 4 significant decimals at most, no trailing zeros."""
    return f"{v:.4f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.4g}"


def _points(path: Sequence[Sequence[float]]) -> str:
    return " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in path)


_COST = "#ef6c00"
"""Cells with a cost, at an opacity that grows with it (Nav2's 252 nearly opaque)."""


def _cost_png_uri(costs: NDArray[np.floating[Any]]) -> str:
    """The cost layer as an RGBA PNG: the cost colour, alpha ∝ min(c, 253)/253 (free cells clear)."""
    from PIL import Image

    c = np.minimum(np.asarray(costs, dtype=np.float64), 253.0) / 253.0
    rgba = np.zeros((*c.shape, 4), dtype=np.uint8)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = 0xEF, 0x6C, 0x00
    rgba[..., 3] = np.rint(200 * c).astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgba, mode="RGBA").save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _png_uri(grid: NDArray[np.bool_]) -> str:
    from PIL import Image

    img = Image.fromarray(np.where(grid, 51, 255).astype(np.uint8), mode="L")
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


@dataclass(frozen=True)
class Layout:
    """Where everything goes, in pixels; ``s`` pixels per cell, the map's top-left at ``(left, top)``."""

    w: int
    h: int
    s: int
    left: int
    top: int
    width: int
    height: int
    flip_y: bool

    def px(self, x: float, y: float) -> tuple[float, float]:
        """Grid point to pixel (the centre of cell (x, y) for integers)."""
        yy = (self.h - 1 - y) if self.flip_y else y
        return (self.left + (x + 0.5) * self.s, self.top + (yy + 0.5) * self.s)

    @property
    def marker_r(self) -> float:
        return float(min(12.0, max(6.0, 0.45 * self.s)))

    @property
    def path_w(self) -> float:
        return float(min(8.0, max(3.0, self.s / 4)))

    @property
    def map_bottom(self) -> int:
        return self.top + self.h * self.s


def layout(w: int, h: int, *, flip_y: bool = False) -> Layout:
    """The picture's layout for a ``w`` × ``h`` map (about 960 px on the long side, at least 1 px a cell)."""
    s = max(1, min(24, 960 // max(w, h)))
    width = max(_MIN_W, _LEFT + w * s + _RIGHT)
    height = _TITLE_H + h * s + _AXIS_H + _FOOT_H
    return Layout(w, h, s, _LEFT, _TITLE_H, width, height, flip_y)


def _ticks(lay: Layout) -> tuple[list[tuple[int, float]], list[tuple[int, float]]]:
    """Cell indices to label on x and y with their pixel positions (at least 40 px apart)."""
    step_x = max(nice_step(lay.w), nice_step(40 / lay.s, 1))
    step_y = max(nice_step(lay.h), nice_step(40 / lay.s, 1))
    xs = [(int(k), lay.px(k, 0)[0]) for k in np.arange(0, lay.w, step_x)]
    ys = [(int(k), lay.px(0, k)[1]) for k in np.arange(0, lay.h, step_y)]
    return xs, ys


def _scale(lay: Layout, resolution: float | None) -> tuple[int, str]:
    """A scale bar of about 100 px: its length in cells and its label."""
    cells = int(max(1, nice_step(100 / lay.s, 1)))
    label = f"{cells} cell" + ("s" if cells != 1 else "")
    if resolution:
        label += f" = {_num(cells * resolution)} m"
    return cells, label


def job_caption(row: Mapping[str, Any]) -> dict[str, Any]:
    """Title line, scale resolution and no-path note of a stored job (for :func:`map_svg` / :func:`map_png`)."""
    res = row.get("result") or {}
    frame = row.get("frame") or {}
    resolution = frame.get("resolution")
    algo = ALGORITHM_LABELS.get(row["algorithm"], row["algorithm"])
    if row.get("variant") == "paper":
        algo += " (paper)"
    name = row.get("preset") or f"map {str(row['map_id'])[:12]}"

    def metres(v: float) -> str:
        return f" ({_num(v * resolution)} m)" if resolution else ""

    length = res.get("length")
    parts = [name, algo]
    parts.append(f"length {_num(length)} cells{metres(length)}" if length is not None else "no path")
    vehicle = (row.get("inputs") or {}).get("vehicle")
    if vehicle:  # a hybrid job: its model and turning radius instead of a clearance
        radius = vehicle["min_turning_radius"]
        parts.append(f"{vehicle['model'].replace('_', '-')} R {_num(radius)} cells{metres(radius)}")
    else:
        parts.append(f"clearance {_num(row['clearance'])} cells{metres(row['clearance'])}")
    code = res.get("status") if length is None else None
    code = code or (row.get("error_code") if length is None else None)
    note = None
    if length is None and code == "closed_environment":
        note = "No path: closed environment (the goal cannot be reached from the start)"
    elif length is None and code:
        note = f"No path: {code.replace('_', ' ')}"
    elif length is None:
        note = f"No path yet (job {row.get('status', 'queued')})"
    return {"heading": " · ".join(parts), "resolution": resolution, "note": note}


def _legend(clearance: float, has_path: bool) -> list[tuple[str, str]]:
    items = [("start", "start"), ("goal", "goal")]
    items += [("path", "path")] if has_path else []
    items.append(("obstacle", "obstacle"))
    if clearance > 0:
        items.append(("dilated", "clearance margin"))
    return items


def _diamond(cx: float, cy: float, r: float) -> list[tuple[float, float]]:
    return [(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)]


def map_svg(
    grid: NDArray[np.bool_],
    start: Sequence[float],
    goal: Sequence[float],
    path: Sequence[Sequence[float]] | None,
    clearance: float = 0.0,
    *,
    flip_y: bool = False,
    title: str | None = None,
    heading: str | None = None,
    resolution: float | None = None,
    note: str | None = None,
    vehicle: Mapping[str, Any] | None = None,
    costs: NDArray[np.floating[Any]] | None = None,
    poses: Sequence[Sequence[float]] | None = None,
) -> str:
    """The map, obstacles dilated by ``clearance`` (square dilation, as the planners see it), start, goal, path.

    ``costs`` (a job's cost layer, Nav2's 0–254 per cell) shades every cell with a cost
    (``image#costs``, its own legend entry); ``poses`` (a point planner's ``[x, y, yaw]``
    per vertex) adds the robot's outline at the goal (the clearance's square, ``rect#robot``)
    and arrows for the start's and the goal's headings (``g#headings``).

    ``heading`` is the visible title line (``text#heading``), ``title`` the SVG ``<title>``;
    ``note`` (e.g. a closed environment) is drawn over the map as ``g#note``. ``vehicle``
    (a hybrid job's ``poses`` and its ``robot_radius`` or ``footprint``, cells) adds the
    footprint at a few poses along the path (``g#footprints``) and their headings (``g#headings``).
    """
    h, w = grid.shape
    lay = layout(w, h, flip_y=flip_y)
    s = lay.s
    ox, oy = lay.px(0, 0)
    transform = f"matrix({s} 0 0 {-s if flip_y else s} {_fmt(ox)} {_fmt(oy)})"
    blocked = runs(grid)
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{lay.width}" height="{lay.height}" '
            f'viewBox="0 0 {lay.width} {lay.height}" font-family="sans-serif" font-size="{_FONT}">'
        ),
    ]
    if title:
        parts.append(f"<title>{escape(title)}</title>")
    parts.append(f'<rect id="canvas" width="{lay.width}" height="{lay.height}" fill="#ffffff"/>')
    if heading:
        parts.append(
            f'<text id="heading" x="{lay.left}" y="20" font-size="14" font-weight="bold">{escape(heading)}</text>'
        )
    parts.append(
        f'<rect id="background" x="{lay.left}" y="{lay.top}" width="{w * s}" height="{h * s}" fill="{_FREE}" '
        f'stroke="{_GRID}" stroke-width="1"/>'
    )
    parts.append(f'<g id="map" transform="{transform}">')
    if costs is not None:
        parts.append(
            f'<image id="costs" x="-0.5" y="-0.5" width="{w}" height="{h}" style="image-rendering:pixelated" '
            f'preserveAspectRatio="none" href="{_cost_png_uri(costs)}"/>'
        )
    if len(blocked) > MAX_RUNS:
        parts.append(
            f'<image id="obstacles" x="-0.5" y="-0.5" width="{w}" height="{h}" '
            f'style="image-rendering:pixelated" preserveAspectRatio="none" href="{_png_uri(grid)}"/>'
        )
    else:
        if clearance > 0:
            c = clearance
            parts.append(f'<g id="dilated" fill="{_DILATED}">')
            parts.extend(
                f'<rect x="{_fmt(x0 - 0.5 - c)}" y="{_fmt(y - 0.5 - c)}" width="{_fmt(x1 - x0 + 1 + 2 * c)}" '
                f'height="{_fmt(1 + 2 * c)}"/>'
                for y, x0, x1 in blocked
            )
            parts.append("</g>")
        parts.append(f'<g id="obstacles" fill="{_BLOCKED}">')
        parts.extend(
            f'<rect x="{_fmt(x0 - 0.5)}" y="{_fmt(y - 0.5)}" width="{x1 - x0 + 1}" height="1"/>'
            for y, x0, x1 in blocked
        )
        parts.append("</g>")
    nss = 'vector-effect="non-scaling-stroke"'
    if path:
        pts = _points(path)
        parts.append(
            f'<polyline id="path-casing" points="{pts}" fill="none" stroke="#ffffff" {nss} '
            f'stroke-width="{_fmt(lay.path_w + 2)}" stroke-linejoin="round" stroke-linecap="round"/>'
        )
        parts.append(
            f'<polyline id="path" points="{pts}" fill="none" stroke="{_PATH}" {nss} '
            f'stroke-width="{_fmt(lay.path_w)}" stroke-linejoin="round" stroke-linecap="round"/>'
        )
    if vehicle and vehicle.get("poses"):
        parts.extend(_vehicle_parts(vehicle, lay, nss))
    elif poses:
        parts.extend(_robot_parts(poses, clearance, lay, nss))
    r = lay.marker_r / s
    parts.append(
        f'<circle id="start" cx="{_fmt(start[0])}" cy="{_fmt(start[1])}" r="{_fmt(r)}" fill="{START}" '
        f'stroke="#ffffff" stroke-width="2" {nss}><title>start</title></circle>'
    )
    gr = 1.25 * r
    parts.append(
        f'<polygon id="goal" points="{_points(_diamond(goal[0], goal[1], gr))}" fill="{GOAL}" '
        f'stroke="#000000" stroke-width="1.5" {nss} data-x="{_fmt(goal[0])}" data-y="{_fmt(goal[1])}">'
        "<title>goal</title></polygon>"
    )
    parts.append("</g>")
    parts.extend(_svg_axes(lay))
    parts.extend(_svg_footer(lay, clearance, resolution, bool(path), costs is not None))
    if note:
        cx, cy = lay.left + w * s / 2, lay.top + h * s / 2
        tw = 7.2 * len(note) + 24
        parts.append(
            f'<g id="note"><rect x="{_fmt(cx - tw / 2)}" y="{_fmt(cy - 16)}" width="{_fmt(tw)}" height="32" rx="4" '
            f'fill="#ffffff" fill-opacity="0.92" stroke="#b00020" stroke-width="2"/>'
            f'<text x="{_fmt(cx)}" y="{_fmt(cy + 5)}" text-anchor="middle" fill="#b00020">{escape(note)}</text></g>'
        )
    parts.append("</svg>")
    return "\n".join(parts)


FOOTPRINTS = 8
"""Footprint outlines drawn along a vehicle's path (the first and last pose among them)."""
_FOOTPRINT = "#6a1b9a"


def _arrow(x: float, y: float, yaw: float, length: float, data: str, nss: str) -> str:
    tip = (x + length * math.cos(yaw), y + length * math.sin(yaw))
    barb = 0.3 * length
    wings = [(tip[0] - barb * math.cos(yaw + a), tip[1] - barb * math.sin(yaw + a)) for a in (0.5, -0.5)]
    return (
        f'<g class="heading" {data}><line x1="{_fmt(x)}" y1="{_fmt(y)}" x2="{_fmt(tip[0])}" y2="{_fmt(tip[1])}" {nss}/>'
        f'<polygon points="{_points([tip, *wings])}" {nss}/></g>'
    )


def _robot_parts(poses: Sequence[Sequence[float]], clearance: float, lay: Layout, nss: str) -> list[str]:
    """A point planner's robot: the clearance's square at the goal (what §1's dilation keeps free)
    and the headings at the first and last pose."""
    first, last = poses[0], poses[-1]
    out = []
    if clearance > 0:
        x, y, d = float(last[0]), float(last[1]), float(clearance)
        out.append(
            f'<rect id="robot" x="{_fmt(x - d)}" y="{_fmt(y - d)}" width="{_fmt(2 * d)}" height="{_fmt(2 * d)}" '
            f'fill="{_FOOTPRINT}" fill-opacity="0.12" stroke="{_FOOTPRINT}" stroke-width="1.5" {nss}/>'
        )
    length = max(float(clearance), 3.0 * lay.marker_r / lay.s)
    out.append(f'<g id="headings" stroke="{_FOOTPRINT}" stroke-width="2" fill="{_FOOTPRINT}">')
    for i, (x, y, yaw) in ((0, first), (len(poses) - 1, last)):
        out.append(_arrow(float(x), float(y), float(yaw), length, f'data-pose="{i}" data-yaw="{_fmt(float(yaw))}"', nss))
    out.append("</g>")
    return out


def _vehicle_parts(vehicle: Mapping[str, Any], lay: Layout, nss: str) -> list[str]:
    """The footprint at ``FOOTPRINTS`` poses spread along the path, each with a heading arrow (grid units)."""
    poses = np.asarray(vehicle["poses"], dtype=float)
    picks = sorted(set(np.rint(np.linspace(0, len(poses) - 1, min(FOOTPRINTS, len(poses)))).astype(int).tolist()))
    radius = vehicle.get("robot_radius")
    polygon: list[list[float]] = vehicle.get("footprint") or []
    reach = float(radius) if radius else float(np.hypot(*np.asarray(polygon, dtype=float).T).max())
    arrow = max(reach, 3.0 * lay.marker_r / lay.s)
    outlines = [f'<g id="footprints" fill="{_FOOTPRINT}" fill-opacity="0.12" stroke="{_FOOTPRINT}" stroke-width="1.5">']
    heads = [f'<g id="headings" stroke="{_FOOTPRINT}" stroke-width="2" fill="{_FOOTPRINT}">']
    for i in picks:
        x, y, yaw = poses[i]
        c, sn = math.cos(yaw), math.sin(yaw)
        data = f'data-pose="{i}" data-yaw="{_fmt(yaw)}"'
        if radius:
            outlines.append(f'<circle class="footprint" {data} cx="{_fmt(x)}" cy="{_fmt(y)}" r="{_fmt(float(radius))}" {nss}/>')
        else:
            pts = [(x + c * px - sn * py, y + sn * px + c * py) for px, py in polygon]
            outlines.append(f'<polygon class="footprint" {data} points="{_points(pts)}" {nss}/>')
        heads.append(_arrow(x, y, yaw, arrow, data, nss))
    return [*outlines, "</g>", *heads, "</g>"]


def _svg_axes(lay: Layout) -> list[str]:
    xs, ys = _ticks(lay)
    b, left = lay.map_bottom, lay.left
    out = ['<g id="axes" stroke="none" fill="#222222">']
    out.extend(
        f'<line class="tick-x" x1="{_fmt(x)}" y1="{b}" x2="{_fmt(x)}" y2="{b + 5}" stroke="{_INK}"/>'
        f'<text x="{_fmt(x)}" y="{b + 18}" text-anchor="middle">{k}</text>'
        for k, x in xs
    )
    out.extend(
        f'<line class="tick-y" x1="{left - 5}" y1="{_fmt(y)}" x2="{left}" y2="{_fmt(y)}" stroke="{_INK}"/>'
        f'<text x="{left - 8}" y="{_fmt(y + 4)}" text-anchor="end">{k}</text>'
        for k, y in ys
    )
    out.append(f'<text x="{_fmt(lay.left + lay.w * lay.s / 2)}" y="{b + 32}" text-anchor="middle">x (cells)</text>')
    out.append(f'<text x="12" y="{_fmt(lay.top + lay.h * lay.s / 2)}" text-anchor="middle" '
               f'transform="rotate(-90 12 {_fmt(lay.top + lay.h * lay.s / 2)})">y (cells)</text>')
    out.append("</g>")
    return out


def _svg_footer(lay: Layout, clearance: float, resolution: float | None, has_path: bool, has_costs: bool = False) -> list[str]:
    y = lay.map_bottom + _AXIS_H + 18
    out = ['<g id="legend">']
    x = float(lay.left)
    for key, label in _legend(clearance, has_path) + ([("cost", "cost (Nav2 inflation)")] if has_costs else []):
        if key == "start":
            out.append(f'<circle cx="{x + 7}" cy="{y - 4}" r="6" fill="{START}" stroke="#ffffff" stroke-width="2"/>')
        elif key == "goal":
            corners = _points(_diamond(x + 7, y - 4, 7))
            out.append(f'<polygon points="{corners}" fill="{GOAL}" stroke="#000000" stroke-width="1.5"/>')
        elif key == "path":
            out.append(f'<line x1="{x}" y1="{y - 4}" x2="{x + 16}" y2="{y - 4}" stroke="{_PATH}" stroke-width="3"/>')
        else:
            colour = {"obstacle": _BLOCKED, "cost": _COST}.get(key, _DILATED)
            out.append(f'<rect x="{x + 1}" y="{y - 10}" width="12" height="12" fill="{colour}" stroke="{_GRID}"/>')
        out.append(f'<text class="legend-item" x="{x + 20}" y="{y}">{label}</text>')
        x += 32 + 7.2 * len(label)
    out.append("</g>")
    cells, label = _scale(lay, resolution)
    bx, y = lay.left, y + 22  # its own row under the legend
    out.append(
        f'<g id="scale" data-cells="{cells}"'
        + (f' data-metres="{_fmt(cells * resolution)}"' if resolution else "")
        + f'><rect x="{_fmt(bx)}" y="{y - 7}" width="{cells * lay.s}" height="6" fill="{_INK}"/>'
        f'<text x="{_fmt(bx + cells * lay.s + 8)}" y="{y}">scale: {escape(label)}</text></g>'
    )
    return out


def map_png(
    grid: NDArray[np.bool_],
    start: Sequence[float],
    goal: Sequence[float],
    path: Sequence[Sequence[float]] | None,
    clearance: float = 0.0,
    *,
    flip_y: bool = False,
    heading: str | None = None,
    resolution: float | None = None,
    note: str | None = None,
) -> bytes:
    """The same picture as :func:`map_svg`, rasterised with Pillow."""
    from PIL import Image, ImageDraw, ImageFont

    h, w = grid.shape
    lay = layout(w, h, flip_y=flip_y)
    s = lay.s
    img = Image.new("RGB", (lay.width, lay.height), "#ffffff")
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=_FONT)
    bold = ImageFont.load_default(size=14)
    box = (lay.left, lay.top, lay.left + w * s, lay.map_bottom)
    if clearance > 0:
        for y, x0, x1 in runs(grid):
            c = clearance
            (ax, ay), (bx, by) = lay.px(x0 - 0.5 - c, y - 0.5 - c), lay.px(x1 + 0.5 + c, y + 0.5 + c)
            draw.rectangle((min(ax, bx), min(ay, by), max(ax, bx) - 1, max(ay, by) - 1), fill=_DILATED)
        draw.rectangle((0, 0, lay.width, lay.top - 1), fill="#ffffff")  # the margin never bleeds out of the box
        draw.rectangle((0, lay.map_bottom, lay.width, lay.height), fill="#ffffff")
        draw.rectangle((0, 0, lay.left - 1, lay.height), fill="#ffffff")
        draw.rectangle((box[2], 0, lay.width, lay.height), fill="#ffffff")
    cells = grid[::-1] if flip_y else grid
    mask = Image.fromarray((np.repeat(np.repeat(cells, s, axis=0), s, axis=1) * 255).astype(np.uint8), mode="L")
    img.paste(Image.new("RGB", mask.size, _BLOCKED), (lay.left, lay.top), mask)
    draw.rectangle((box[0] - 1, box[1] - 1, box[2], box[3]), outline=_GRID)
    if path:
        pts = [lay.px(x, y) for x, y in path]
        draw.line(pts, fill="#ffffff", width=round(lay.path_w + 2), joint="curve")
        draw.line(pts, fill=_PATH, width=round(lay.path_w), joint="curve")
    r = lay.marker_r
    cx, cy = lay.px(*start)
    draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=START, outline="#ffffff", width=2)
    gx, gy = lay.px(*goal)
    draw.polygon(_diamond(gx, gy, 1.25 * r), fill=GOAL, outline="#000000", width=2)
    if heading:
        draw.text((lay.left, 20), heading, fill=_INK, font=bold, anchor="ls")
    xs, ys = _ticks(lay)
    b = lay.map_bottom
    for kx, tx in xs:
        draw.line((tx, b, tx, b + 5), fill=_INK)
        draw.text((tx, b + 18), str(kx), fill=_INK, font=font, anchor="ms")
    for ky, ty in ys:
        draw.line((lay.left - 5, ty, lay.left, ty), fill=_INK)
        draw.text((lay.left - 8, ty + 4), str(ky), fill=_INK, font=font, anchor="rs")
    draw.text((lay.left + w * s / 2, b + 32), "x (cells)", fill=_INK, font=font, anchor="ms")
    ylab = Image.new("RGBA", (80, 16), (255, 255, 255, 0))
    ImageDraw.Draw(ylab).text((40, 12), "y (cells)", fill=_INK, font=font, anchor="ms")
    ylab = ylab.rotate(90, expand=True)
    img.paste(ylab, (4, int(lay.top + h * s / 2 - 40)), ylab)
    fy = b + _AXIS_H + 18
    x = float(lay.left)
    for key, label in _legend(clearance, bool(path)):
        if key == "start":
            draw.ellipse((x + 1, fy - 10, x + 13, fy + 2), fill=START, outline="#ffffff", width=2)
        elif key == "goal":
            draw.polygon(_diamond(x + 7, fy - 4, 7), fill=GOAL, outline="#000000", width=1)
        elif key == "path":
            draw.line((x, fy - 4, x + 16, fy - 4), fill=_PATH, width=3)
        else:
            fill = _BLOCKED if key == "obstacle" else _DILATED
            draw.rectangle((x + 1, fy - 10, x + 13, fy + 2), fill=fill, outline=_GRID)
        draw.text((x + 20, fy), label, fill=_INK, font=font, anchor="ls")
        x += 32 + draw.textlength(label, font=font)
    n, label = _scale(lay, resolution)
    bx, fy = lay.left, fy + 22
    draw.rectangle((bx, fy - 7, bx + n * s - 1, fy - 2), fill=_INK)
    draw.text((bx + n * s + 8, fy), f"scale: {label}", fill=_INK, font=font, anchor="ls")
    if note:
        cx, cy = lay.left + w * s / 2, lay.top + h * s / 2
        tw = draw.textlength(note, font=font) + 24
        frame = (cx - tw / 2, cy - 16, cx + tw / 2, cy + 16)
        draw.rounded_rectangle(frame, radius=4, fill="#ffffff", outline="#b00020", width=2)
        draw.text((cx, cy + 5), note, fill="#b00020", font=font, anchor="ms")
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def convergence_caption(row: Mapping[str, Any]) -> dict[str, Any]:
    """What :func:`convergence_svg` needs of a stored job beyond its history."""
    res = row.get("result") or {}
    optimum = None
    if row.get("preset"):
        from planners.formats.presets import preset_info

        try:
            p = preset_info(row["preset"])
        except Exception:  # noqa: BLE001 - an unknown preset name only means no known optimum
            p = None
        same = p is not None and tuple(p.start) == (row["start_x"], row["start_y"]) and tuple(p.goal) == (
            row["goal_x"],
            row["goal_y"],
        )
        if p is not None and same and row["clearance"] == 0 and p.exact_length is not None:
            optimum = float(p.exact_length)
    return {
        "algorithm": row["algorithm"],
        "iterations": res.get("iterations"),
        "optimum": optimum,
    }


def convergence_svg(
    history: Sequence[float | None],
    *,
    title: str | None = None,
    algorithm: str | None = None,
    iterations: int | None = None,
    optimum: float | None = None,
) -> str:
    """Best length per iteration; iterations without a feasible path yet are left out.

    Plot frame: x = history entry ``i`` (the best after iteration ``i + 1``), y = length.
    The ``polyline#convergence`` points are in pixels: ``x = L + i / max(n-1, 1) W`` and
    ``y = T + (hi - v) / (hi - lo) H``, with the padded range ``lo``/``hi`` in its ``data-``
    attributes; every point is also a ``circle.point`` (a single point stays visible).
    A history one longer than ``iterations`` ends with the final refinement, labelled so.
    ``optimum`` (a known exact length) is the dashed ``line#optimum``. Planners that do not
    iterate (``algorithm`` not in :data:`ITERATIVE`) get a short empty-state picture, no frame.
    """
    W, H, L, T = 560.0, 260.0, 70.0, 20.0
    width, height = W + L + 20, H + T + 50
    head = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{_fmt(width)}" height="{{h}}" '
            f'viewBox="0 0 {_fmt(width)} {{h}}" font-family="sans-serif" font-size="12">'
        ),
    ]
    if title:
        head.append(f"<title>{escape(title)}</title>")
    pts = [(i, float(v)) for i, v in enumerate(history) if v is not None and math.isfinite(v)]
    label = ALGORITHM_LABELS.get(algorithm or "", algorithm or "this planner")
    empty = None
    if algorithm is not None and algorithm not in ITERATIVE:
        empty = f"{label} does not iterate: no convergence plot"
    elif not pts:
        empty = "no feasible path yet: nothing to plot"
    if empty:
        head[1] = head[1].replace("{h}", "40")
        return "\n".join([*head, f'<text id="empty" x="10" y="25" fill="#555555">{escape(empty)}</text>', "</svg>"])
    head[1] = head[1].replace("{h}", _fmt(height))
    parts = head
    n = len(history)
    vals = [v for _, v in pts] + ([optimum] if optimum is not None else [])
    lo, hi = min(vals), max(vals)
    pad = 0.08 * (hi - lo) if hi > lo else max(0.05 * abs(hi), 0.5)
    lo, hi = lo - pad, hi + pad
    span = hi - lo

    def X(i: float) -> float:
        return L + (i / max(n - 1, 1)) * W if n > 1 else L + W / 2

    def Y(v: float) -> float:
        return T + (hi - v) / span * H

    parts.append(
        f'<rect x="{_fmt(L)}" y="{_fmt(T)}" width="{_fmt(W)}" height="{_fmt(H)}" fill="none" stroke="#999999"/>'
    )
    step = nice_step(hi - lo, 5)
    for k in np.arange(math.ceil(lo / step) * step, hi, step):
        y = Y(float(k))
        parts.append(
            f'<line class="tick-y" x1="{_fmt(L - 5)}" y1="{_fmt(y)}" x2="{_fmt(L)}" y2="{_fmt(y)}" stroke="#222222"/>'
            f'<text x="{_fmt(L - 8)}" y="{_fmt(y + 4)}" text-anchor="end">{_num(float(k))}</text>'
        )
    refined = iterations is not None and n == iterations + 1 and pts[-1][0] == n - 1
    xstep = max(1, int(nice_step(max(n - 1, 1), 6)))
    ticks = sorted(set(range(0, n, xstep)) | ({n - 1} if refined else set()))
    for i in ticks:  # entry i is the best after iteration i + 1; the refinement step says so
        label = "refined" if refined and i == n - 1 else str(i + 1)
        parts.append(
            f'<line class="tick-x" x1="{_fmt(X(i))}" y1="{_fmt(T + H)}" x2="{_fmt(X(i))}" y2="{_fmt(T + H + 5)}" '
            f'stroke="#222222"/><text x="{_fmt(X(i))}" y="{_fmt(T + H + 18)}" text-anchor="middle">{label}</text>'
        )
    if optimum is not None:
        parts.append(
            f'<line id="optimum" x1="{_fmt(L)}" y1="{_fmt(Y(optimum))}" x2="{_fmt(L + W)}" y2="{_fmt(Y(optimum))}" '
            f'stroke="#2e7d32" stroke-width="1.5" stroke-dasharray="6 4" data-length="{optimum!r}"/>'
            f'<text x="{_fmt(L + W - 4)}" y="{_fmt(Y(optimum) + 14)}" text-anchor="end" fill="#2e7d32">'
            f"exact optimum {_num(optimum)}</text>"
        )
    coords = [(X(i), Y(v)) for i, v in pts]
    parts.append(
        f'<polyline id="convergence" points="{_points(coords)}" fill="none" stroke="{_PATH}" stroke-width="2" '
        f'data-lo="{lo!r}" data-hi="{hi!r}" data-iterations="{n}" data-last="{pts[-1][1]!r}"/>'
    )
    parts.extend(f'<circle class="point" cx="{_fmt(x)}" cy="{_fmt(y)}" r="3" fill="{_PATH}"/>' for x, y in coords)
    last_v = pts[-1][1]
    note = f"{'after refinement' if refined else 'final'}: {_num(last_v)}"
    lx, ly = coords[-1]
    tx, ty = min(lx, L + W - 4), max(ly - 8, T + 12)
    parts.append(f'<text id="last" x="{_fmt(tx)}" y="{_fmt(ty)}" text-anchor="end">{note}</text>')
    xlabel = "iteration (best length so far, cells)" + ("; last step: final refinement" if refined else "")
    parts.append(f'<text x="{_fmt(L + W / 2)}" y="{_fmt(T + H + 38)}" text-anchor="middle">{xlabel}</text>')
    parts.append("</svg>")
    return "\n".join(parts)


# -- many agents (MAPF) ------------------------------------------------------------------

_AGENT_COLOURS = (
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f00", "#3949ab",
)


def agent_colour(i: int) -> str:
    """Agent ``i``'s colour: ten well-separated ones, then hues a golden angle apart."""
    if i < len(_AGENT_COLOURS):
        return _AGENT_COLOURS[i]
    return f"hsl({_fmt((i * 137.508) % 360)}, 70%, 40%)"


def at_step(path: Sequence[Sequence[int]], t: int) -> tuple[int, int]:
    """An agent's cell at step ``t``: after its path ends it waits at its goal."""
    x, y = path[min(t, len(path) - 1)]
    return int(x), int(y)


def mapf_caption(row: Mapping[str, Any]) -> dict[str, Any]:
    """What :func:`mapf_svg` needs of a stored ``mapf`` job besides its grid."""
    res = row.get("result") or {}
    inputs = row.get("inputs") or {}
    frame = row.get("frame") or {}
    name = row.get("preset") or f"map {str(row['map_id'])[:12]}"
    solver = str(inputs.get("solver", "lacam"))
    starts = [tuple(p) for p in inputs.get("starts") or []]
    goals = [tuple(p) for p in inputs.get("goals") or []]
    paths = res.get("paths")
    parts = [name, solver, f"{len(starts)} agent" + ("s" if len(starts) != 1 else "")]
    note = None
    if paths is not None:
        parts.append(f"sum of costs {res['sum_of_costs']} (≥ {res['sum_of_costs_lower_bound']})")
        parts.append(f"makespan {res['makespan']} (≥ {res['makespan_lower_bound']})")
        if res.get("proven_optimal"):
            parts.append("proven optimal")
    elif row.get("error_code") == "closed_environment":
        note = "No solution: the solver proved that none exists"
    elif row.get("error_code"):
        note = f"No solution: {str(row['error_code']).replace('_', ' ')}"
    else:
        note = f"No solution yet (job {row.get('status', 'queued')})"
    return {
        "starts": starts,
        "goals": goals,
        "paths": paths,
        "sum_of_costs": res.get("sum_of_costs"),
        "makespan": res.get("makespan"),
        "heading": " · ".join(parts),
        "resolution": frame.get("resolution"),
        "note": note,
        "flip_y": row.get("frame") is not None,
    }


def mapf_svg(
    grid: NDArray[np.bool_],
    starts: Sequence[Sequence[int]],
    goals: Sequence[Sequence[int]],
    paths: Sequence[Sequence[Sequence[int]]] | None,
    *,
    sum_of_costs: int | None = None,
    makespan: int | None = None,
    t: int | None = None,
    flip_y: bool = False,
    title: str | None = None,
    heading: str | None = None,
    resolution: float | None = None,
    note: str | None = None,
) -> str:
    """The map and every agent's path, each in its own colour, with its start (a disc) and goal (a diamond).

    Inside ``g#map`` (grid units, as :func:`map_svg`) agent ``i``'s path is
    ``polyline.agent-path[data-agent=i]`` whose points are ``paths[i]`` step by step (a wait
    repeats its cell); starts are ``circle.agent-start``, goals ``polygon.agent-goal``. With
    ``t``, ``g#positions[data-t]`` holds each agent's ``circle.agent-at`` at step ``t`` (its
    goal once its path has ended). ``g#legend`` ends with ``text#mapf-summary``.
    """
    h, w = grid.shape
    lay = layout(w, h, flip_y=flip_y)
    s = lay.s
    ox, oy = lay.px(0, 0)
    transform = f"matrix({s} 0 0 {-s if flip_y else s} {_fmt(ox)} {_fmt(oy)})"
    blocked = runs(grid)
    n = len(starts)
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{lay.width}" height="{lay.height}" '
            f'viewBox="0 0 {lay.width} {lay.height}" font-family="sans-serif" font-size="{_FONT}" data-agents="{n}">'
        ),
    ]
    if title:
        parts.append(f"<title>{escape(title)}</title>")
    parts.append(f'<rect id="canvas" width="{lay.width}" height="{lay.height}" fill="#ffffff"/>')
    if heading:
        parts.append(
            f'<text id="heading" x="{lay.left}" y="20" font-size="14" font-weight="bold">{escape(heading)}</text>'
        )
    parts.append(
        f'<rect id="background" x="{lay.left}" y="{lay.top}" width="{w * s}" height="{h * s}" fill="{_FREE}" '
        f'stroke="{_GRID}" stroke-width="1"/>'
    )
    parts.append(f'<g id="map" transform="{transform}">')
    if len(blocked) > MAX_RUNS:
        parts.append(
            f'<image id="obstacles" x="-0.5" y="-0.5" width="{w}" height="{h}" '
            f'style="image-rendering:pixelated" preserveAspectRatio="none" href="{_png_uri(grid)}"/>'
        )
    else:
        parts.append(f'<g id="obstacles" fill="{_BLOCKED}">')
        parts.extend(
            f'<rect x="{_fmt(x0 - 0.5)}" y="{_fmt(y - 0.5)}" width="{x1 - x0 + 1}" height="1"/>'
            for y, x0, x1 in blocked
        )
        parts.append("</g>")
    nss = 'vector-effect="non-scaling-stroke"'
    width = _fmt(max(1.5, min(4.0, lay.path_w * 0.6)))
    if paths:
        parts.append('<g id="paths" fill="none" stroke-linejoin="round" stroke-linecap="round">')
        parts.extend(
            f'<polyline class="agent-path" data-agent="{i}" points="{_points(p)}" stroke="{agent_colour(i)}" '
            f'stroke-width="{width}" stroke-opacity="0.85" {nss}><title>agent {i}: {len(p) - 1} steps</title></polyline>'
            for i, p in enumerate(paths)
        )
        parts.append("</g>")
    r = 0.8 * lay.marker_r / s
    parts.append('<g id="starts">')
    parts.extend(
        f'<circle class="agent-start" data-agent="{i}" cx="{_fmt(x)}" cy="{_fmt(y)}" r="{_fmt(r)}" '
        f'fill="{agent_colour(i)}" stroke="#ffffff" stroke-width="1.5" {nss}><title>agent {i} start</title></circle>'
        for i, (x, y) in enumerate(starts)
    )
    parts.append('</g><g id="goals">')
    parts.extend(
        f'<polygon class="agent-goal" data-agent="{i}" points="{_points(_diamond(x, y, 1.2 * r))}" fill="#ffffff" '
        f'stroke="{agent_colour(i)}" stroke-width="2" {nss}><title>agent {i} goal</title></polygon>'
        for i, (x, y) in enumerate(goals)
    )
    parts.append("</g>")
    if paths and t is not None:
        parts.append(f'<g id="positions" data-t="{t}">')
        for i, p in enumerate(paths):
            x, y = at_step(p, t)
            parts.append(
                f'<circle class="agent-at" data-agent="{i}" cx="{x}" cy="{y}" r="{_fmt(1.1 * r)}" '
                f'fill="{agent_colour(i)}" stroke="#000000" stroke-width="1.5" {nss}>'
                f"<title>agent {i} at t = {t}</title></circle>"
            )
        parts.append("</g>")
    parts.append("</g>")
    parts.extend(_svg_axes(lay))
    parts.extend(_mapf_footer(lay, n, sum_of_costs, makespan, t, bool(paths), resolution))
    if note:
        cx, cy = lay.left + w * s / 2, lay.top + h * s / 2
        tw = 7.2 * len(note) + 24
        parts.append(
            f'<g id="note"><rect x="{_fmt(cx - tw / 2)}" y="{_fmt(cy - 16)}" width="{_fmt(tw)}" height="32" rx="4" '
            f'fill="#ffffff" fill-opacity="0.92" stroke="#b00020" stroke-width="2"/>'
            f'<text x="{_fmt(cx)}" y="{_fmt(cy + 5)}" text-anchor="middle" fill="#b00020">{escape(note)}</text></g>'
        )
    parts.append("</svg>")
    return "\n".join(parts)


def _mapf_footer(
    lay: Layout, n: int, soc: int | None, makespan: int | None, t: int | None, has_paths: bool, resolution: float | None
) -> list[str]:
    y = lay.map_bottom + _AXIS_H + 18
    out = ['<g id="legend">']
    x = float(lay.left)
    items = ["start", "goal"] + (["path (a colour per agent)"] if has_paths else []) + ["obstacle"]
    for label in items:
        if label == "start":
            out.append(f'<circle cx="{x + 7}" cy="{y - 4}" r="6" fill="{agent_colour(0)}" stroke="#ffffff" stroke-width="2"/>')
        elif label == "goal":
            corners = _points(_diamond(x + 7, y - 4, 7))
            out.append(f'<polygon points="{corners}" fill="#ffffff" stroke="{agent_colour(0)}" stroke-width="2"/>')
        elif label == "obstacle":
            out.append(f'<rect x="{x + 1}" y="{y - 10}" width="12" height="12" fill="{_BLOCKED}" stroke="{_GRID}"/>')
        else:
            for k in range(3):
                out.append(
                    f'<line x1="{x}" y1="{y - 8 + 4 * k}" x2="{x + 16}" y2="{y - 8 + 4 * k}" '
                    f'stroke="{agent_colour(k)}" stroke-width="2.5"/>'
                )
        out.append(f'<text class="legend-item" x="{x + 20}" y="{y}">{escape(label)}</text>')
        x += 32 + 7.2 * len(label)
    summary = [f"{n} agent" + ("s" if n != 1 else "")]
    if soc is not None:
        summary.append(f"sum of costs {soc}")
    if makespan is not None:
        summary.append(f"makespan {makespan}")
    if t is not None:
        summary.append(f"positions at t = {t}")
    attrs = f'data-agents="{n}"' + (f' data-sum-of-costs="{soc}"' if soc is not None else "")
    attrs += f' data-makespan="{makespan}"' if makespan is not None else ""
    out.append(f'<text id="mapf-summary" x="{_fmt(x)}" y="{y}" font-weight="bold" {attrs}>{escape(" · ".join(summary))}</text>')
    out.append("</g>")
    cells, label = _scale(lay, resolution)
    bx, y = lay.left, y + 22
    out.append(
        f'<g id="scale" data-cells="{cells}"><rect x="{_fmt(bx)}" y="{y - 7}" width="{cells * lay.s}" height="6" '
        f'fill="{_INK}"/><text x="{_fmt(bx + cells * lay.s + 8)}" y="{y}">scale: {escape(label)}</text></g>'
    )
    return out
