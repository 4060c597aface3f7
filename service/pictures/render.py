"""Pictures of a job for a report: the map with its path (SVG or PNG) and the convergence plot (SVG).

Both map pictures share one layout (:class:`Layout`): a title line (map, algorithm,
length, clearance), the map with axes and ticks (metres in the map's frame when it has
one, cells otherwise: :func:`~service.pictures.view.axis_ticks`), and a footer with a
legend and a scale bar (cells, and metres when the job has a frame). Start is a dark disc
with a white rim, goal a light diamond with a dark rim: told apart by shape and by a 4.4:1
contrast. Unknown cells (ROS ``-1``) have their own colour and legend entry, whether the
planners took them as blocked or as free.

A picture draws a window of the map (:class:`~service.pictures.view.Window`: the whole map,
or cropped to the known part, the path, or given cells) at a size of its own (``width``).
Inside the SVG, ``g#map`` draws in grid units of the whole map (cell ``(x, y)`` is the square
``[x-½, x+½] × [y-½, y+½]``), so the path's ``points`` are the job's own path whatever the
window; obstacles are horizontal runs of blocked cells (one ``<rect>`` per run), or one
embedded PNG past ``MAX_RUNS`` runs. Row 0 is drawn at the top, except for maps with a
frame (``flip_y``), whose row 0 is the lowest world y and is drawn at the bottom. The root
``svg`` says what it shows: ``data-crop`` (the window, cells ``x0,y0,x1,y1``) and ``data-axes``.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any
from xml.sax.saxutils import escape

import numpy as np
from numpy.typing import NDArray

from planners.errors import InvalidParameter

from .view import Layout, Window, axis_ticks, crop_window, heading_lines, layout, legend_rows, nice_step

__all__ = [
    "ALGORITHM_LABELS",
    "GOAL",
    "ITERATIVE",
    "MAX_RUNS",
    "START",
    "UNKNOWN",
    "ZONE_COLOURS",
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
UNKNOWN = "#90a4ae"
"""Unknown cells: a blue grey, unlike free (white), blocked (dark grey), the margin (pink) and costs (orange)."""
START = "#1b5e20"  # relative luminance 0.083
GOAL = "#ffb300"  # relative luminance 0.535: contrast (0.535 + .05) / (0.083 + .05) = 4.4
ALGORITHM_LABELS = {"mga": "MGA*", "mpso": "MPSO*", "astar": "A*", "thetastar": "Theta*", "exact": "Exact", "hybrid": "Hybrid-A*"}
ITERATIVE = frozenset({"mga", "mpso"})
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


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _fine(v: float) -> str:
    """A number to 10 digits: the transform and the map's box, where a cell size that is a
    fraction of a pixel (``width``) would otherwise drift by the far edge of a large map."""
    return f"{v:.10g}"


def _num(v: float) -> str:
    """A number for people: 4 significant decimals at most, no trailing zeros."""
    return f"{v:.4f}".rstrip("0").rstrip(".") if abs(v) < 1e6 else f"{v:.4g}"


def _points(path: Sequence[Sequence[float]]) -> str:
    return " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in path)


_COST = "#ef6c00"
"""Cells with a cost, at an opacity that grows with it (Nav2's 252 nearly opaque)."""


ZONE_COLOURS = {"speed": "#fdd835", "keepout": "#c62828", "obstacles": "#795548"}
"""A job's layers (``POST /maps/{id}/layers``): speed zones a see-through yellow over the free
cells, keepout zones red and temporary obstacles brown over the cells they block."""
ZONE_LABELS = {"speed": "speed zone", "keepout": "keepout zone", "obstacles": "temporary obstacle"}
_ZONE_OPACITY = {"speed": 0.55, "keepout": 1.0, "obstacles": 1.0}


def _mask_png_uri(mask: NDArray[np.bool_], colour: str, opacity: float) -> str:
    """Cells as an RGBA PNG in one colour (the rest clear): a zone too fragmented for runs."""
    from PIL import Image

    rgba = np.zeros((*mask.shape, 4), dtype=np.uint8)
    rgba[mask] = (*_rgb(colour), round(255 * opacity))
    buf = io.BytesIO()
    Image.fromarray(rgba, mode="RGBA").save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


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


def _rgb(hex_colour: str) -> tuple[int, int, int]:
    return int(hex_colour[1:3], 16), int(hex_colour[3:5], 16), int(hex_colour[5:7], 16)


def _blend(colour: str, under: str, opacity: float) -> str:
    """``colour`` at ``opacity`` over ``under``, as one opaque colour (the PNG paints cells whole)."""
    mixed = [round(opacity * a + (1 - opacity) * b) for a, b in zip(_rgb(colour), _rgb(under), strict=True)]
    return "#" + "".join(f"{v:02x}" for v in mixed)


def _png_uri(grid: NDArray[np.bool_], unknown: NDArray[np.bool_] | None = None) -> str:
    """The cells as one PNG: blocked dark, free white, unknown (when given) in :data:`UNKNOWN`."""
    from PIL import Image

    if unknown is None:
        img = Image.fromarray(np.where(grid, 51, 255).astype(np.uint8), mode="L")
    else:
        rgb = np.full((*grid.shape, 3), 255, dtype=np.uint8)
        rgb[grid] = _rgb(_BLOCKED)
        rgb[unknown] = _rgb(UNKNOWN)
        img = Image.fromarray(rgb, mode="RGB")
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _scale(lay: Layout, resolution: float | None) -> tuple[int, str]:
    """A scale bar of about 100 px: its length in cells and its label."""
    cells = int(max(1, nice_step(100 / lay.s, 1)))
    label = f"{cells} cell" + ("s" if cells != 1 else "")
    if resolution:
        label += f" = {_num(cells * resolution)} m"
    return cells, label


SOURCES = {
    "ros_map_server": "ROS map",
    "ros_occupancy_grid": "ROS OccupancyGrid",
    "movingai": "MovingAI map",
    "image": "image map",
    "grid": "grid",
}
"""How a title names a map by where it came from (its record's ``source``)."""


def map_name(
    map_id: str, *, preset: str | None = None, source: str | None = None, size: tuple[int, int] | None = None
) -> str:
    """A map's name for a title: the preset's, else its source and size with a short id
    (``ROS map 384x384 · 1a2b3c4d``), never the bare 64-digit hash."""
    if preset:
        return preset
    what = SOURCES.get(source or "", "map")
    dims = f" {size[0]}x{size[1]}" if size else ""
    return f"{what}{dims} · {str(map_id)[:8]}"


def job_caption(row: Mapping[str, Any], name: str | None = None) -> dict[str, Any]:
    """Title line, scale resolution and no-path note of a stored job (for :func:`map_svg` / :func:`map_png`).

    ``name`` is the map's (:func:`map_name`); without one, the job's preset or a short map id.
    """
    res = row.get("result") or {}
    frame = row.get("frame") or {}
    resolution = frame.get("resolution")
    algo = ALGORITHM_LABELS.get(row["algorithm"], row["algorithm"])
    if row.get("variant") == "paper":
        algo += " (paper)"
    name = name or map_name(row["map_id"], preset=row.get("preset"))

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
    return {"heading": " · ".join(parts), "resolution": resolution, "note": note, "frame": row.get("frame")}


def _unknown_label(grid: NDArray[np.bool_], unknown: NDArray[np.bool_]) -> str:
    """The unknown cells' legend entry: how the planners took them (map upload's ``unknown_blocked``)."""
    return "unknown (planned as blocked)" if bool((grid & unknown).any()) else "unknown (planned as free)"


def _legend(
    clearance: float,
    has_path: bool,
    unknown: str | None = None,
    has_costs: bool = False,
    zones: Mapping[str, NDArray[np.bool_]] | None = None,
) -> list[tuple[str, str]]:
    items = [("start", "start"), ("goal", "goal")]
    items += [("path", "path")] if has_path else []
    items.append(("obstacle", "obstacle"))
    items += [(kind, ZONE_LABELS[kind]) for kind in ZONE_COLOURS if zones and kind in zones]
    if unknown:
        items.append(("unknown", unknown))
    if clearance > 0:
        items.append(("dilated", "clearance margin"))
    if has_costs:
        items.append(("cost", "cost (Nav2 inflation)"))
    return items


def _diamond(cx: float, cy: float, r: float) -> list[tuple[float, float]]:
    return [(cx, cy - r), (cx + r, cy), (cx, cy + r), (cx - r, cy)]


def _axes_of(frame: Mapping[str, Any] | None, axes: str | None) -> str:
    """``metres`` by default on a map with a frame, ``cells`` otherwise; metres without a frame is refused."""
    if axes is None:
        return "metres" if frame else "cells"
    if axes not in ("cells", "metres"):
        raise InvalidParameter(f"axes must be cells or metres, got {axes!r}")
    if axes == "metres" and not frame:
        raise InvalidParameter("axes=metres needs a map with a frame (resolution and origin); this map has none")
    return axes


def _view(
    grid: NDArray[np.bool_],
    unknown: NDArray[np.bool_] | None,
    points: Sequence[Sequence[float]],
    crop: str | tuple[int, int, int, int],
    width: int | None,
    flip_y: bool,
    legend: Sequence[str],
    heading: str | None,
) -> tuple[Window, Layout]:
    """The window a picture draws (:func:`crop_window`) and its layout."""
    h, w = grid.shape
    win = crop_window(w, h, crop, points, unknown)
    lay = layout(win.w, win.h, flip_y=flip_y, width=width, x0=win.x0, y0=win.y0, legend=legend, heading=heading or "")
    return win, lay


def _svg_open(lay: Layout, win: Window, axes: str, title: str | None, heading: str | None, extra: str = "") -> list[str]:
    """The root element, title, canvas, heading and the window's background (in pixels)."""
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{lay.width}" height="{lay.height}" '
            f'viewBox="0 0 {lay.width} {lay.height}" font-family="sans-serif" font-size="{_FONT}" '
            f'data-crop="{win.attr()}" data-axes="{axes}"{extra}>'
        ),
    ]
    if title:
        parts.append(f"<title>{escape(title)}</title>")
    parts.append(f'<rect id="canvas" width="{lay.width}" height="{lay.height}" fill="#ffffff"/>')
    if heading:  # one text, a tspan per line when it had to be broken
        lines, size = heading_lines(heading, lay.width)
        spans = "".join(
            f'<tspan x="{lay.left}" dy="{0 if k == 0 else 18}">{escape(line)}</tspan>' for k, line in enumerate(lines)
        )
        body = escape(heading) if len(lines) == 1 else spans
        parts.append(
            f'<text id="heading" x="{lay.left}" y="20" font-size="{_fmt(size)}" font-weight="bold">{body}</text>'
        )
    bw, bh = _fine(lay.w * lay.s), _fine(lay.h * lay.s)
    parts.append(
        f'<rect id="background" x="{lay.left}" y="{lay.top}" width="{bw}" height="{bh}" fill="{_FREE}" '
        f'stroke="{_GRID}" stroke-width="1"/>'
    )
    # everything in grid units is clipped to the window (a margin or a path past a crop stays inside)
    parts.append(
        f'<clipPath id="window"><rect x="{lay.left}" y="{lay.top}" width="{bw}" height="{bh}"/></clipPath>'
        '<g clip-path="url(#window)">'
    )
    parts.append(f'<g id="map" transform="{_transform(lay)}">')
    return parts


def _transform(lay: Layout) -> str:
    """Grid units of the whole map to pixels: ``g#map``'s and ``g#markers``' transform."""
    ox, oy = lay.px(0, 0)
    return f"matrix({_fine(lay.s)} 0 0 {_fine(-lay.s if lay.flip_y else lay.s)} {_fine(ox)} {_fine(oy)})"


def _markers_open(lay: Layout) -> str:
    """Start and goal markers go in a group of their own, not clipped: one on the map's edge stays whole."""
    return f'<g id="markers" transform="{_transform(lay)}">'


def _svg_cells(
    grid: NDArray[np.bool_],
    unknown: NDArray[np.bool_] | None,
    win: Window,
    clearance: float = 0.0,
    costs: NDArray[np.floating[Any]] | None = None,
) -> list[str]:
    """The window's cells in grid units: costs (``image#costs``), the clearance margin
    (``g#dilated``), known obstacles (``g#obstacles``) and unknown cells (``g#unknown``), as runs
    or, past :data:`MAX_RUNS`, one ``image#obstacles`` holding obstacles and unknown cells."""
    sub = grid[win.rows(), win.cols()]
    unk = None if unknown is None else unknown[win.rows(), win.cols()]
    known = sub if unk is None else sub & ~unk
    x0, y0 = win.x0, win.y0
    box = f'x="{_fmt(x0 - 0.5)}" y="{_fmt(y0 - 0.5)}" width="{win.w}" height="{win.h}"'
    pixelated = 'style="image-rendering:pixelated" preserveAspectRatio="none"'
    parts = []
    if costs is not None:
        sliced = np.asarray(costs)[win.rows(), win.cols()]
        parts.append(f'<image id="costs" {box} {pixelated} href="{_cost_png_uri(sliced)}"/>')
    blocked, unknown_runs = runs(known), ([] if unk is None else runs(unk))
    if len(blocked) + len(unknown_runs) > MAX_RUNS:
        parts.append(f'<image id="obstacles" {box} {pixelated} href="{_png_uri(known, unk)}"/>')
        return parts
    if clearance > 0:
        c = clearance
        parts.append(f'<g id="dilated" fill="{_DILATED}" shape-rendering="crispEdges">')
        parts.extend(
            f'<rect x="{_fmt(x0 + a - 0.5 - c)}" y="{_fmt(y0 + y - 0.5 - c)}" width="{_fmt(b - a + 1 + 2 * c)}" '
            f'height="{_fmt(1 + 2 * c)}"/>'
            for y, a, b in runs(sub)
        )
        parts.append("</g>")
    for gid, fill, these in (("obstacles", _BLOCKED, blocked), ("unknown", UNKNOWN, unknown_runs)):
        if gid == "unknown" and unk is None:
            continue
        parts.append(f'<g id="{gid}" fill="{fill}" shape-rendering="crispEdges">')  # no seams between rows
        parts.extend(
            f'<rect x="{_fmt(x0 + a - 0.5)}" y="{_fmt(y0 + y - 0.5)}" width="{b - a + 1}" height="1"/>'
            for y, a, b in these
        )
        parts.append("</g>")
    return parts


def _svg_zones(zones: Mapping[str, NDArray[np.bool_]], win: Window) -> list[str]:
    """The window's layer cells (``g.zone#zone-keepout`` etc., ``data-cells`` their count): as runs,
    or one ``image`` per kind past :data:`MAX_RUNS`."""
    x0, y0 = win.x0, win.y0
    parts = []
    for kind, colour in ZONE_COLOURS.items():
        if kind not in zones:
            continue
        sub = np.asarray(zones[kind])[win.rows(), win.cols()]
        these = runs(sub)
        head = (f'<g id="zone-{kind}" class="zone" data-kind="{kind}" data-cells="{int(sub.sum())}" fill="{colour}" '
                f'fill-opacity="{_ZONE_OPACITY[kind]:g}" shape-rendering="crispEdges">')  # fmt: skip
        parts.append(head)
        if len(these) > MAX_RUNS:
            parts.append(
                f'<image x="{_fmt(x0 - 0.5)}" y="{_fmt(y0 - 0.5)}" width="{win.w}" height="{win.h}" '
                f'style="image-rendering:pixelated" preserveAspectRatio="none" '
                f'href="{_mask_png_uri(sub, colour, _ZONE_OPACITY[kind])}"/>'
            )
        else:
            parts.extend(
                f'<rect x="{_fmt(x0 + a - 0.5)}" y="{_fmt(y0 + y - 0.5)}" width="{b - a + 1}" height="1"/>'
                for y, a, b in these
            )
        parts.append("</g>")
    return parts


def _svg_note(lay: Layout, note: str) -> str:
    """A message over the middle of the map (no path, no solution)."""
    cx, cy = lay.left + lay.w * lay.s / 2, lay.top + lay.h * lay.s / 2
    tw = 7.2 * len(note) + 24
    return (
        f'<g id="note"><rect x="{_fmt(cx - tw / 2)}" y="{_fmt(cy - 16)}" width="{_fmt(tw)}" height="32" rx="4" '
        f'fill="#ffffff" fill-opacity="0.92" stroke="#b00020" stroke-width="2"/>'
        f'<text x="{_fmt(cx)}" y="{_fmt(cy + 5)}" text-anchor="middle" fill="#b00020">{escape(note)}</text></g>'
    )


def _job_points(
    start: Sequence[float], goal: Sequence[float], path: Sequence[Sequence[float]] | None
) -> list[Sequence[float]]:
    """What ``crop=path`` keeps in view: the path's vertices, start and goal."""
    return [start, goal, *(path or [])]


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
    unknown: NDArray[np.bool_] | None = None,
    frame: Mapping[str, Any] | None = None,
    axes: str | None = None,
    crop: str | tuple[int, int, int, int] = "auto",
    width: int | None = None,
    zones: Mapping[str, NDArray[np.bool_]] | None = None,
) -> str:
    """The map, obstacles dilated by ``clearance`` (square dilation, as the planners see it), start, goal, path.

    ``costs`` (a job's cost layer, Nav2's 0–254 per cell) shades every cell with a cost
    (``image#costs``, its own legend entry); ``poses`` (a point planner's ``[x, y, yaw]``
    per vertex) adds the robot's outline at the goal (the clearance's square, ``rect#robot``)
    and arrows for the start's and the goal's headings (``g#headings``). ``unknown`` (the
    map's unknown cells) draws them in :data:`UNKNOWN` (``g#unknown``) with a legend entry
    instead of as obstacles.

    ``heading`` is the visible title line (``text#heading``), ``title`` the SVG ``<title>``;
    ``note`` (e.g. a closed environment) is drawn over the map as ``g#note``. ``vehicle``
    (a hybrid job's ``poses`` and its ``robot_radius`` or ``footprint``, cells) adds the
    footprint at a few poses along the path (``g#footprints``) and their headings (``g#headings``).

    ``frame`` (the job's: ``resolution``, ``origin``) with ``axes`` (``metres``, the default
    with a frame, or ``cells``) labels the axes; ``crop`` and ``width`` choose the window and
    the picture's width (:mod:`service.pictures.view`). ``zones`` (the cells of the job's
    layers by kind: ``keepout``, ``obstacles``, ``speed``) draws each kind in its own colour
    (:data:`ZONE_COLOURS`, ``g.zone``) with a legend entry.
    """
    axes = _axes_of(frame, axes)
    unknown_label = None if unknown is None or not unknown.any() else _unknown_label(grid, unknown)
    legend = _legend(clearance, bool(path), unknown_label, costs is not None, zones)
    points = _job_points(start, goal, path) + [p[:2] for p in (vehicle or {}).get("poses") or []]
    win, lay = _view(grid, unknown, points, crop, width, flip_y, [label for _, label in legend], heading)
    parts = _svg_open(lay, win, axes, title, heading)
    parts.extend(_svg_cells(grid, unknown, win, clearance, costs))
    if zones:
        parts.extend(_svg_zones(zones, win))
    s = lay.s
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
    parts.append("</g></g>")
    parts.append(_markers_open(lay))
    r = lay.marker_r / s
    if win.holds(start[0], start[1]):
        parts.append(
            f'<circle id="start" cx="{_fmt(start[0])}" cy="{_fmt(start[1])}" r="{_fmt(r)}" fill="{START}" '
            f'stroke="#ffffff" stroke-width="2" {nss}><title>start</title></circle>'
        )
    gr = 1.25 * r
    if win.holds(goal[0], goal[1]):
        parts.append(
            f'<polygon id="goal" points="{_points(_diamond(goal[0], goal[1], gr))}" fill="{GOAL}" '
            f'stroke="#000000" stroke-width="1.5" {nss} data-x="{_fmt(goal[0])}" data-y="{_fmt(goal[1])}">'
            "<title>goal</title></polygon>"
        )
    parts.append("</g>")
    parts.extend(_svg_axes(lay, frame, axes))
    parts.extend(_svg_footer(lay, legend, resolution))
    if note:
        parts.append(_svg_note(lay, note))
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


def _svg_axes(lay: Layout, frame: Mapping[str, Any] | None = None, axes: str = "cells") -> list[str]:
    """Ticks and labels under and left of the map (``line.tick-x`` / ``line.tick-y``), and the axis titles."""
    xs, ys, xtitle, ytitle = axis_ticks(lay, frame, axes)
    b, left = lay.map_bottom, lay.left
    out = [f'<g id="axes" stroke="none" fill="#222222" data-axes="{axes}">']
    out.extend(
        f'<line class="tick-x" x1="{_fmt(x)}" y1="{_fmt(b)}" x2="{_fmt(x)}" y2="{_fmt(b + 5)}" stroke="{_INK}"/>'
        f'<text class="tick-x" x="{_fmt(x)}" y="{_fmt(b + 18)}" text-anchor="middle">{k}</text>'
        for k, x in xs
    )
    out.extend(
        f'<line class="tick-y" x1="{left - 5}" y1="{_fmt(y)}" x2="{left}" y2="{_fmt(y)}" stroke="{_INK}"/>'
        f'<text class="tick-y" x="{left - 8}" y="{_fmt(y + 4)}" text-anchor="end">{k}</text>'
        for k, y in ys
    )
    mid = lay.top + lay.h * lay.s / 2
    out.append(
        f'<text id="x-title" x="{_fmt(lay.left + lay.w * lay.s / 2)}" y="{_fmt(b + 32)}" text-anchor="middle">'
        f"{escape(xtitle)}</text>"
    )
    out.append(
        f'<text id="y-title" x="12" y="{_fmt(mid)}" text-anchor="middle" '
        f'transform="rotate(-90 12 {_fmt(mid)})">{escape(ytitle)}</text>'
    )
    out.append("</g>")
    return out


def _legend_swatch(key: str, x: float, y: float) -> str:
    """The legend's symbol for ``key``, 14 px wide, left at ``x``, on the baseline ``y``."""
    if key == "start":
        return f'<circle cx="{_fmt(x + 7)}" cy="{_fmt(y - 4)}" r="6" fill="{START}" stroke="#ffffff" stroke-width="2"/>'
    if key == "goal":
        corners = _points(_diamond(x + 7, y - 4, 7))
        return f'<polygon points="{corners}" fill="{GOAL}" stroke="#000000" stroke-width="1.5"/>'
    if key == "path":
        return f'<line x1="{_fmt(x)}" y1="{_fmt(y - 4)}" x2="{_fmt(x + 16)}" y2="{_fmt(y - 4)}" stroke="{_PATH}" stroke-width="3"/>'
    colour = _SWATCHES.get(key, _DILATED)
    return f'<rect x="{_fmt(x + 1)}" y="{_fmt(y - 10)}" width="12" height="12" fill="{colour}" stroke="{_GRID}"/>'


_SWATCHES = {"obstacle": _BLOCKED, "cost": _COST, "unknown": UNKNOWN, "dilated": _DILATED, **ZONE_COLOURS}


def _svg_footer(lay: Layout, legend: Sequence[tuple[str, str]], resolution: float | None) -> list[str]:
    """The legend (``g#legend``, wrapped into rows) and the scale bar (``g#scale``) under it."""
    out = ['<g id="legend">']
    places = legend_rows([label for _, label in legend], lay.left, lay.width - 20)
    for (key, label), (row, x) in zip(legend, places, strict=True):
        y = lay.legend_y + 20 * row
        out.append(_legend_swatch(key, x, y))
        out.append(
            f'<text class="legend-item" data-key="{key}" x="{_fmt(x + 20)}" y="{_fmt(y)}">{escape(label)}</text>'
        )
    out.append("</g>")
    cells, label = _scale(lay, resolution)
    bx, y = lay.left, lay.legend_y + 20 * (lay.legend_rows - 1) + 22  # its own row under the legend
    out.append(
        f'<g id="scale" data-cells="{cells}"'
        + (f' data-metres="{_fmt(cells * resolution)}"' if resolution else "")
        + f'><rect x="{_fmt(bx)}" y="{_fmt(y - 7)}" width="{_fmt(cells * lay.s)}" height="6" fill="{_INK}"/>'
        f'<text x="{_fmt(bx + cells * lay.s + 8)}" y="{_fmt(y)}">scale: {escape(label)}</text></g>'
    )
    return out


def _png_cells(img: Any, cells: NDArray[np.bool_], colour: str, lay: Layout) -> None:
    """Paints ``cells`` (the window's, row 0 first) in ``colour``, each cell ``s`` × ``s`` pixels."""
    from PIL import Image

    if not cells.any():
        return
    rows = cells[::-1] if lay.flip_y else cells
    size = (max(1, round(lay.w * lay.s)), max(1, round(lay.h * lay.s)))
    mask = Image.fromarray((rows * 255).astype(np.uint8), mode="L").resize(size, Image.Resampling.NEAREST)
    img.paste(Image.new("RGB", mask.size, colour), (lay.left, lay.top), mask)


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
    unknown: NDArray[np.bool_] | None = None,
    frame: Mapping[str, Any] | None = None,
    axes: str | None = None,
    crop: str | tuple[int, int, int, int] = "auto",
    width: int | None = None,
    zones: Mapping[str, NDArray[np.bool_]] | None = None,
) -> bytes:
    """The same picture as :func:`map_svg` (without costs and robot outlines), rasterised with Pillow."""
    from PIL import Image, ImageDraw, ImageFont

    axes = _axes_of(frame, axes)
    unknown_label = None if unknown is None or not unknown.any() else _unknown_label(grid, unknown)
    legend = _legend(clearance, bool(path), unknown_label, zones=zones)
    labels = [lb for _, lb in legend]
    win, lay = _view(grid, unknown, _job_points(start, goal, path), crop, width, flip_y, labels, heading)
    s = lay.s
    img = Image.new("RGB", (lay.width, lay.height), "#ffffff")
    draw = ImageDraw.Draw(img)
    font = ImageFont.load_default(size=_FONT)
    box = (lay.left, lay.top, lay.left + round(lay.w * s), round(lay.map_bottom))
    sub = grid[win.rows(), win.cols()]
    unk = None if unknown is None else unknown[win.rows(), win.cols()]
    if clearance > 0:
        c = clearance
        for y, x0, x1 in runs(sub):
            ax, ay = lay.px(win.x0 + x0 - 0.5 - c, win.y0 + y - 0.5 - c)
            bx, by = lay.px(win.x0 + x1 + 0.5 + c, win.y0 + y + 0.5 + c)
            draw.rectangle((min(ax, bx), min(ay, by), max(ax, bx) - 1, max(ay, by) - 1), fill=_DILATED)
    _png_cells(img, sub if unk is None else sub & ~unk, _BLOCKED, lay)
    if unk is not None:
        _png_cells(img, unk, UNKNOWN, lay)
    for kind, colour in ZONE_COLOURS.items():
        if zones and kind in zones:
            cells = np.asarray(zones[kind])[win.rows(), win.cols()]
            _png_cells(img, cells, colour if _ZONE_OPACITY[kind] == 1 else _blend(colour, _FREE, _ZONE_OPACITY[kind]), lay)
    if path:
        pts = [lay.px(x, y) for x, y in path]
        draw.line(pts, fill="#ffffff", width=round(lay.path_w + 2), joint="curve")
        draw.line(pts, fill=_PATH, width=round(lay.path_w), joint="curve")
    # what the window holds never bleeds out of it (a margin, a marker or a path past a crop)
    draw.rectangle((0, 0, lay.width, lay.top - 1), fill="#ffffff")
    draw.rectangle((0, box[3], lay.width, lay.height), fill="#ffffff")
    draw.rectangle((0, 0, lay.left - 1, lay.height), fill="#ffffff")
    draw.rectangle((box[2], 0, lay.width, lay.height), fill="#ffffff")
    draw.rectangle((box[0] - 1, box[1] - 1, box[2], box[3]), outline=_GRID)
    r = lay.marker_r  # markers over the edge, whole; none for a point outside the window
    cx, cy = lay.px(*start)
    if win.holds(start[0], start[1]):
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=START, outline="#ffffff", width=2)
    gx, gy = lay.px(*goal)
    if win.holds(goal[0], goal[1]):
        draw.polygon(_diamond(gx, gy, 1.25 * r), fill=GOAL, outline="#000000", width=2)
    lines, size = heading_lines(heading or "", lay.width)
    for k, line in enumerate(lines):  # each line shrunk further if Pillow's font runs wider than the estimate
        room = lay.width - lay.left - 8
        fit = size * min(1.0, room / max(1.0, draw.textlength(line, font=ImageFont.load_default(size=size))))
        draw.text((lay.left, 20 + 18 * k), line, fill=_INK, font=ImageFont.load_default(size=fit), anchor="ls")
    xs, ys, xtitle, ytitle = axis_ticks(lay, frame, axes)
    b = lay.map_bottom
    for kx, tx in xs:
        draw.line((tx, b, tx, b + 5), fill=_INK)
        draw.text((tx, b + 18), kx, fill=_INK, font=font, anchor="ms")
    for ky, ty in ys:
        draw.line((lay.left - 5, ty, lay.left, ty), fill=_INK)
        draw.text((lay.left - 8, ty + 4), ky, fill=_INK, font=font, anchor="rs")
    draw.text((lay.left + lay.w * s / 2, b + 32), xtitle, fill=_INK, font=font, anchor="ms")
    long = int(draw.textlength(ytitle, font=font)) + 8
    ylab = Image.new("RGBA", (long, 16), (255, 255, 255, 0))
    ImageDraw.Draw(ylab).text((long / 2, 12), ytitle, fill=_INK, font=font, anchor="ms")
    ylab = ylab.rotate(90, expand=True)
    img.paste(ylab, (4, int(lay.top + lay.h * s / 2 - long / 2)), ylab)
    places = legend_rows([label for _, label in legend], lay.left, lay.width - 20)
    for (key, label), (row, x) in zip(legend, places, strict=True):
        fy = lay.legend_y + 20 * row
        if key == "start":
            draw.ellipse((x + 1, fy - 10, x + 13, fy + 2), fill=START, outline="#ffffff", width=2)
        elif key == "goal":
            draw.polygon(_diamond(x + 7, fy - 4, 7), fill=GOAL, outline="#000000", width=1)
        elif key == "path":
            draw.line((x, fy - 4, x + 16, fy - 4), fill=_PATH, width=3)
        else:
            draw.rectangle((x + 1, fy - 10, x + 13, fy + 2), fill=_SWATCHES.get(key, _DILATED), outline=_GRID)
        draw.text((x + 20, fy), label, fill=_INK, font=font, anchor="ls")
    n, label = _scale(lay, resolution)
    bx, fy = lay.left, lay.legend_y + 20 * (lay.legend_rows - 1) + 22
    draw.rectangle((bx, fy - 7, bx + max(1, round(n * s)) - 1, fy - 2), fill=_INK)
    draw.text((bx + n * s + 8, fy), f"scale: {label}", fill=_INK, font=font, anchor="ls")
    if note:
        cx, cy = lay.left + lay.w * s / 2, lay.top + lay.h * s / 2
        tw = draw.textlength(note, font=font) + 24
        note_box = (cx - tw / 2, cy - 16, cx + tw / 2, cy + 16)
        draw.rounded_rectangle(note_box, radius=4, fill="#ffffff", outline="#b00020", width=2)
        draw.text((cx, cy + 5), note, fill="#b00020", font=font, anchor="ms")
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def convergence_caption(row: Mapping[str, Any], preset: str | None = None) -> dict[str, Any]:
    """What :func:`convergence_svg` needs of a stored job beyond its history (``preset``: the
    job's preset, also one sent by its map id; default the row's)."""
    res = row.get("result") or {}
    optimum = None
    preset = preset or row.get("preset")
    if preset:
        from planners.formats.presets import preset_info

        try:
            p = preset_info(preset)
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


_PLOT_FONT = 12
_PLOT_CHAR = 0.62
"""Label width per character in ems: above sans-serif's average (about 0.55), so labels said to be apart are."""
_BAND = "#e8e8e8"


def _text_w(text: str, size: float = _PLOT_FONT) -> float:
    """A label's estimated width in pixels."""
    return _PLOT_CHAR * size * len(text)


def _spread(ticks: Sequence[tuple[float, str]], fixed: Sequence[tuple[float, str]] = (), gap: float = 8.0) -> list[tuple[float, str]]:
    """The ``(x, label)`` ticks, left to right, without those whose centred label would come
    within ``gap`` px of one kept before or of a ``fixed`` one (kept whatever happens)."""
    kept: list[tuple[float, str]] = list(fixed)

    def clear(x: float, label: str) -> bool:
        return all(abs(x - kx) >= (_text_w(label) + _text_w(kl)) / 2 + gap for kx, kl in kept)

    for x, label in sorted(ticks):
        if clear(x, label):
            kept.append((x, label))
    return sorted(kept)


def _leading_infeasible(history: Sequence[float | None]) -> int:
    """How many first entries have no feasible path yet (None, or not a finite length)."""
    k = 0
    for v in history:
        if v is not None and math.isfinite(v):
            break
        k += 1
    return k


def _plot_legend(items: Sequence[tuple[str, str, str]], left: float, right: float, y0: float) -> tuple[list[str], float]:
    """The legend under the plot: ``(kind, label, id)`` items wrapped into rows; its parts and last baseline."""
    out, x, y = ['<g id="plot-legend">'], left, y0
    for kind, label, ident in items:
        advance = 24 + _text_w(label) + 18
        if x > left and x + advance - 18 > right:
            x, y = left, y + 18
        if kind == "line":
            out.append(f'<line x1="{_fmt(x)}" y1="{_fmt(y - 4)}" x2="{_fmt(x + 18)}" y2="{_fmt(y - 4)}" stroke="{_PATH}" stroke-width="2"/>')
        elif kind == "optimum":
            out.append(
                f'<line x1="{_fmt(x)}" y1="{_fmt(y - 4)}" x2="{_fmt(x + 18)}" y2="{_fmt(y - 4)}" stroke="#2e7d32" '
                'stroke-width="1.5" stroke-dasharray="6 4"/>'
            )
        elif kind == "band":
            out.append(f'<rect x="{_fmt(x)}" y="{_fmt(y - 11)}" width="18" height="12" fill="{_BAND}" stroke="#999999"/>')
        else:
            out.append(f'<circle cx="{_fmt(x + 9)}" cy="{_fmt(y - 4)}" r="3" fill="{_PATH}"/>')
        attr = f' id="{ident}"' if ident else ""
        out.append(f'<text class="legend-item"{attr} x="{_fmt(x + 24)}" y="{_fmt(y)}">{escape(label)}</text>')
        x += advance
    out.append("</g>")
    return out, y


def convergence_svg(
    history: Sequence[float | None],
    *,
    title: str | None = None,
    algorithm: str | None = None,
    iterations: int | None = None,
    optimum: float | None = None,
) -> str:
    """Best length per iteration; iterations before the first feasible path are a shaded band.

    Plot frame: x = history entry ``i`` (the best after iteration ``i + 1``), y = length.
    The ``polyline#convergence`` points are in pixels: ``x = L + i / max(n-1, 1) W`` and
    ``y = T + (hi - v) / (hi - lo) H``, with the padded range ``lo``/``hi`` in its ``data-``
    attributes; every point is also a ``circle.point`` (a single point stays visible).
    Leading entries without a feasible path (None) are ``rect#infeasible`` (``data-iterations``
    of them) from the left edge to halfway to the first point, labelled when it is wide
    enough and always named in the legend. A history one longer than ``iterations`` ends
    with the final refinement, labelled so. ``optimum`` (a known exact length) is the dashed
    ``line#optimum``. Values are named in the legend under the plot (``g#plot-legend``:
    the final value ``text#last``, the optimum, the band), not on it, and x tick labels that
    would touch are dropped, so no two labels overlap. Planners that do not iterate
    (``algorithm`` not in :data:`ITERATIVE`) get a short empty-state picture, no frame.
    """
    W, H, L, T = 560.0, 260.0, 70.0, 20.0
    width = W + L + 40
    head = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{_fmt(width)}" height="{{h}}" '
            f'viewBox="0 0 {_fmt(width)} {{h}}" font-family="sans-serif" font-size="{_PLOT_FONT}">'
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
        if history:
            empty = f"no feasible path in {len(history)} iteration" + ("s" if len(history) != 1 else "") + ": nothing to plot"
    if empty:
        head[1] = head[1].replace("{h}", "40")
        return "\n".join([*head, f'<text id="empty" x="10" y="25" fill="#555555">{escape(empty)}</text>', "</svg>"])
    parts: list[str] = []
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

    skipped = _leading_infeasible(history)
    if skipped:
        right = (X(skipped - 1) + X(skipped)) / 2
        parts.append(
            f'<rect id="infeasible" x="{_fmt(L)}" y="{_fmt(T)}" width="{_fmt(right - L)}" height="{_fmt(H)}" '
            f'fill="{_BAND}" data-iterations="{skipped}"><title>no feasible path yet</title></rect>'
        )
        note = "no feasible path yet"
        if _text_w(note) + 8 <= right - L:
            parts.append(
                f'<text id="infeasible-label" x="{_fmt((L + right) / 2)}" y="{_fmt(T + 16)}" text-anchor="middle" '
                f'fill="#555555">{note}</text>'
            )
    parts.append(
        f'<rect x="{_fmt(L)}" y="{_fmt(T)}" width="{_fmt(W)}" height="{_fmt(H)}" fill="none" stroke="#999999"/>'
    )
    step = nice_step(hi - lo, 5)
    for k in range(math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9) + 1):
        v, y = k * step, Y(k * step)
        parts.append(
            f'<line class="tick-y" x1="{_fmt(L - 5)}" y1="{_fmt(y)}" x2="{_fmt(L)}" y2="{_fmt(y)}" stroke="#222222"/>'
            f'<text class="tick-y" x="{_fmt(L - 8)}" y="{_fmt(y + 4)}" text-anchor="end">{_num(v)}</text>'
        )
    refined = iterations is not None and n == iterations + 1 and pts[-1][0] == n - 1
    xstep = max(1, int(nice_step(max(n - 1, 1), 6)))
    fixed = [(X(n - 1), "refined")] if refined else []
    regular = [(X(i), str(i + 1)) for i in range(0, n, xstep) if not (refined and i == n - 1)]
    for x, text in _spread(regular, fixed):  # entry i is the best after iteration i + 1; the refinement step says so
        parts.append(
            f'<line class="tick-x" x1="{_fmt(x)}" y1="{_fmt(T + H)}" x2="{_fmt(x)}" y2="{_fmt(T + H + 5)}" '
            f'stroke="#222222"/><text class="tick-x" x="{_fmt(x)}" y="{_fmt(T + H + 18)}" text-anchor="middle">{text}</text>'
        )
    if optimum is not None:
        parts.append(
            f'<line id="optimum" x1="{_fmt(L)}" y1="{_fmt(Y(optimum))}" x2="{_fmt(L + W)}" y2="{_fmt(Y(optimum))}" '
            f'stroke="#2e7d32" stroke-width="1.5" stroke-dasharray="6 4" data-length="{optimum!r}"/>'
        )
    coords = [(X(i), Y(v)) for i, v in pts]
    parts.append(
        f'<polyline id="convergence" points="{_points(coords)}" fill="none" stroke="{_PATH}" stroke-width="2" '
        f'data-lo="{lo!r}" data-hi="{hi!r}" data-iterations="{n}" data-last="{pts[-1][1]!r}" '
        f'data-infeasible="{skipped}"/>'
    )
    parts.extend(f'<circle class="point" cx="{_fmt(x)}" cy="{_fmt(y)}" r="3" fill="{_PATH}"/>' for x, y in coords)
    xlabel = "iteration (best length so far, cells)" + ("; last step: final refinement" if refined else "")
    parts.append(f'<text id="x-title" x="{_fmt(L + W / 2)}" y="{_fmt(T + H + 38)}" text-anchor="middle">{xlabel}</text>')
    items = [("line", "best length so far", "")]
    if optimum is not None:
        items.append(("optimum", f"exact optimum {_num(optimum)}", "optimum-label"))
    if skipped:
        which = "iteration 1" if skipped == 1 else f"iterations 1–{skipped}"
        items.append(("band", f"no feasible path yet ({which})", "infeasible-note"))
    items.append(("point", f"{'after refinement' if refined else 'final'}: {_num(pts[-1][1])}", "last"))
    legend, bottom = _plot_legend(items, L, width - 10, T + H + 60)
    parts.extend(legend)
    head[1] = head[1].replace("{h}", _fmt(bottom + 12))
    return "\n".join([*head, *parts, "</svg>"])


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


def mapf_caption(row: Mapping[str, Any], name: str | None = None) -> dict[str, Any]:
    """What :func:`mapf_svg` needs of a stored ``mapf`` job besides its grid (``name``: the map's, :func:`map_name`)."""
    res = row.get("result") or {}
    inputs = row.get("inputs") or {}
    frame = row.get("frame") or {}
    name = name or map_name(row["map_id"], preset=row.get("preset"))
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
        "frame": row.get("frame"),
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
    unknown: NDArray[np.bool_] | None = None,
    frame: Mapping[str, Any] | None = None,
    axes: str | None = None,
    crop: str | tuple[int, int, int, int] = "auto",
    width: int | None = None,
) -> str:
    """The map and every agent's path, each in its own colour, with its start (a disc) and goal (a diamond).

    Inside ``g#map`` (grid units, as :func:`map_svg`) agent ``i``'s path is
    ``polyline.agent-path[data-agent=i]`` whose points are ``paths[i]`` step by step (a wait
    repeats its cell); starts are ``circle.agent-start``, goals ``polygon.agent-goal`` (in
    ``g#markers``, same transform). With ``t``, ``g#positions[data-t]`` holds each agent's
    ``circle.agent-at`` at step ``t`` (its goal once its path has ended). ``g#legend`` ends
    with ``text#mapf-summary``. ``unknown``, ``frame``, ``axes``, ``crop`` and ``width`` as in
    :func:`map_svg` (``crop=path`` keeps every agent's path, start and goal in view).
    """
    n = len(starts)
    axes = _axes_of(frame, axes)
    unknown_label = None if unknown is None or not unknown.any() else _unknown_label(grid, unknown)
    items = _mapf_legend(bool(paths), unknown_label) + [("summary", _mapf_summary(n, sum_of_costs, makespan, t))]
    points = [*starts, *goals, *(p for path in paths or [] for p in path)]
    win, lay = _view(grid, unknown, points, crop, width, flip_y, [label for _, label in items], heading)
    parts = _svg_open(lay, win, axes, title, heading, f' data-agents="{n}"')
    parts.extend(_svg_cells(grid, unknown, win))
    s = lay.s
    nss = 'vector-effect="non-scaling-stroke"'
    width_px = _fmt(max(1.5, min(4.0, lay.path_w * 0.6)))
    if paths:
        parts.append('<g id="paths" fill="none" stroke-linejoin="round" stroke-linecap="round">')
        parts.extend(
            f'<polyline class="agent-path" data-agent="{i}" points="{_points(p)}" stroke="{agent_colour(i)}" '
            f'stroke-width="{width_px}" stroke-opacity="0.85" {nss}><title>agent {i}: {len(p) - 1} steps</title></polyline>'
            for i, p in enumerate(paths)
        )
        parts.append("</g>")
    parts.append("</g></g>")
    parts.append(_markers_open(lay))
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
    parts.extend(_svg_axes(lay, frame, axes))
    parts.extend(_mapf_footer(lay, items, n, sum_of_costs, makespan, resolution))
    if note:
        parts.append(_svg_note(lay, note))
    parts.append("</svg>")
    return "\n".join(parts)


def _mapf_legend(has_paths: bool, unknown: str | None) -> list[tuple[str, str]]:
    items = [("start", "start"), ("goal", "goal")] + ([("paths", "path (a colour per agent)")] if has_paths else [])
    return items + [("obstacle", "obstacle")] + ([("unknown", unknown)] if unknown else [])


def _mapf_summary(n: int, soc: int | None, makespan: int | None, t: int | None) -> str:
    summary = [f"{n} agent" + ("s" if n != 1 else "")]
    if soc is not None:
        summary.append(f"sum of costs {soc}")
    if makespan is not None:
        summary.append(f"makespan {makespan}")
    if t is not None:
        summary.append(f"positions at t = {t}")
    return " · ".join(summary)


def _mapf_footer(
    lay: Layout, items: Sequence[tuple[str, str]], n: int, soc: int | None, makespan: int | None, resolution: float | None
) -> list[str]:
    """The legend in agent colours, ending with the bold ``text#mapf-summary``, and the scale bar."""
    out = ['<g id="legend">']
    places = legend_rows([label for _, label in items], lay.left, lay.width - 20)
    for (key, label), (row, x) in zip(items, places, strict=True):
        y = lay.legend_y + 20 * row
        if key == "summary":
            attrs = f'data-agents="{n}"' + (f' data-sum-of-costs="{soc}"' if soc is not None else "")
            attrs += f' data-makespan="{makespan}"' if makespan is not None else ""
            out.append(
                f'<text id="mapf-summary" x="{_fmt(x)}" y="{_fmt(y)}" font-weight="bold" {attrs}>{escape(label)}</text>'
            )
            continue
        if key == "start":
            out.append(f'<circle cx="{_fmt(x + 7)}" cy="{_fmt(y - 4)}" r="6" fill="{agent_colour(0)}" stroke="#ffffff" stroke-width="2"/>')
        elif key == "goal":
            corners = _points(_diamond(x + 7, y - 4, 7))
            out.append(f'<polygon points="{corners}" fill="#ffffff" stroke="{agent_colour(0)}" stroke-width="2"/>')
        elif key == "paths":
            out.extend(
                f'<line x1="{_fmt(x)}" y1="{_fmt(y - 8 + 4 * k)}" x2="{_fmt(x + 16)}" y2="{_fmt(y - 8 + 4 * k)}" '
                f'stroke="{agent_colour(k)}" stroke-width="2.5"/>'
                for k in range(3)
            )
        else:
            out.append(_legend_swatch(key, x, y))
        out.append(
            f'<text class="legend-item" data-key="{key}" x="{_fmt(x + 20)}" y="{_fmt(y)}">{escape(label)}</text>'
        )
    out.append("</g>")
    cells, label = _scale(lay, resolution)
    bx, y = lay.left, lay.legend_y + 20 * (lay.legend_rows - 1) + 22
    out.append(
        f'<g id="scale" data-cells="{cells}"><rect x="{_fmt(bx)}" y="{_fmt(y - 7)}" width="{_fmt(cells * lay.s)}" height="6" '
        f'fill="{_INK}"/><text x="{_fmt(bx + cells * lay.s + 8)}" y="{_fmt(y)}">scale: {escape(label)}</text></g>'
    )
    return out
