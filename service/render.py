"""Pictures of a job: the map with its path (SVG or PNG) and the convergence plot (SVG).

Obstacles are drawn as horizontal runs of blocked cells (one ``<rect>`` per run, not
per cell), so large maps stay small to send and fast to draw; past ``MAX_RUNS`` runs the
map is embedded as one PNG instead. Coordinates inside the drawing are grid units
(cell ``(x, y)`` is the square ``[x-½, x+½] × [y-½, y+½]``), so the path's ``points`` are
the job's own path. Row 0 is drawn at the top, except for ROS maps (``flip_y``), whose row
0 is the lowest world y and is drawn at the bottom.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Sequence
from xml.sax.saxutils import escape

import numpy as np
from numpy.typing import NDArray

__all__ = ["MAX_RUNS", "convergence_svg", "map_png", "map_svg", "runs"]

MAX_RUNS = 20_000
_FREE, _BLOCKED, _DILATED, _PATH = "#ffffff", "#333333", "#f2b8b8", "#1565c0"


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


def _points(path: Sequence[Sequence[float]]) -> str:
    return " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in path)


def _png_uri(grid: NDArray[np.bool_]) -> str:
    from PIL import Image

    img = Image.fromarray(np.where(grid, 51, 255).astype(np.uint8), mode="L")
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def map_svg(
    grid: NDArray[np.bool_],
    start: Sequence[float],
    goal: Sequence[float],
    path: Sequence[Sequence[float]] | None,
    clearance: float = 0.0,
    *,
    flip_y: bool = False,
    title: str | None = None,
) -> str:
    """The map, obstacles dilated by ``clearance`` (square dilation, as the planners see it), start, goal, path."""
    h, w = grid.shape
    scale = max(1.0, min(24.0, 960.0 / max(w, h)))
    dot = max(0.18, 4.0 / scale)
    stroke = max(0.08, 1.5 / scale)
    transform = f"matrix(1 0 0 -1 0 {_fmt(h - 1)})" if flip_y else "matrix(1 0 0 1 0 0)"
    blocked = runs(grid)
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{_fmt(w * scale)}" height="{_fmt(h * scale)}" '
            f'viewBox="-0.5 -0.5 {w} {h}">'
        ),
    ]
    if title:
        parts.append(f"<title>{escape(title)}</title>")
    parts.append(f'<rect id="background" x="-0.5" y="-0.5" width="{w}" height="{h}" fill="{_FREE}"/>')
    parts.append(f'<g id="map" transform="{transform}">')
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
    if path:
        parts.append(
            f'<polyline id="path" points="{_points(path)}" fill="none" stroke="{_PATH}" '
            f'stroke-width="{_fmt(stroke)}" stroke-linejoin="round"/>'
        )
    parts.append(f'<circle id="start" cx="{_fmt(start[0])}" cy="{_fmt(start[1])}" r="{_fmt(dot)}" fill="#2e7d32"/>')
    parts.append(f'<circle id="goal" cx="{_fmt(goal[0])}" cy="{_fmt(goal[1])}" r="{_fmt(dot)}" fill="#c62828"/>')
    parts.append("</g></svg>")
    return "\n".join(parts)


def map_png(
    grid: NDArray[np.bool_],
    start: Sequence[float],
    goal: Sequence[float],
    path: Sequence[Sequence[float]] | None,
    clearance: float = 0.0,
    *,
    flip_y: bool = False,
) -> bytes:
    """The same picture as :func:`map_svg`, rasterised with Pillow."""
    from PIL import Image, ImageDraw

    h, w = grid.shape
    s = max(1, min(24, 960 // max(w, h)))
    img = Image.new("RGB", (w * s, h * s), _FREE)
    draw = ImageDraw.Draw(img)

    def px(x: float, y: float) -> tuple[float, float]:
        yy = (h - 1 - y) if flip_y else y
        return ((x + 0.5) * s, (yy + 0.5) * s)

    blocked = runs(grid)
    for colour, c in ((_DILATED, clearance), (_BLOCKED, 0.0)):
        if colour == _DILATED and clearance <= 0:
            continue
        for y, x0, x1 in blocked:
            (ax, ay), (bx, by) = px(x0 - 0.5 - c, y - 0.5 - c), px(x1 + 0.5 + c, y + 0.5 + c)
            draw.rectangle((min(ax, bx), min(ay, by), max(ax, bx), max(ay, by)), fill=colour)
    if path:
        draw.line([px(x, y) for x, y in path], fill=_PATH, width=max(1, s // 6 + 1), joint="curve")
    r = max(2.0, s * 0.3)
    for (x, y), colour in ((start, "#2e7d32"), (goal, "#c62828")):
        cx, cy = px(x, y)
        draw.ellipse((cx - r, cy - r, cx + r, cy + r), fill=colour)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def convergence_svg(history: Sequence[float | None], *, title: str | None = None) -> str:
    """Best length per iteration; iterations without a feasible path yet are left out.

    Plot frame: x = iteration (0 at the left), y = length (the smallest at the bottom).
    The ``polyline#convergence`` points are in pixels: ``x = L + i / max(n-1, 1) W`` and
    ``y = T + (hi - v) / (hi - lo) H``, with ``lo``/``hi`` in its ``data-`` attributes.
    """
    W, H, L, T = 560.0, 280.0, 70.0, 20.0
    pts = [(i, float(v)) for i, v in enumerate(history) if v is not None and math.isfinite(v)]
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{_fmt(W + L + 20)}" height="{_fmt(H + T + 50)}" '
            f'viewBox="0 0 {_fmt(W + L + 20)} {_fmt(H + T + 50)}" font-family="sans-serif" font-size="12">'
        ),
    ]
    if title:
        parts.append(f"<title>{escape(title)}</title>")
    parts.append(f'<rect x="{_fmt(L)}" y="{_fmt(T)}" width="{_fmt(W)}" height="{_fmt(H)}" fill="none" stroke="#999"/>')
    if not pts:
        parts.append(f'<text x="{_fmt(L + 10)}" y="{_fmt(T + 20)}">no best-length history</text></svg>')
        return "\n".join(parts)
    n = len(history)
    lo, hi = min(v for _, v in pts), max(v for _, v in pts)
    span = hi - lo if hi > lo else 1.0
    coords = [(L + (i / max(n - 1, 1)) * W, T + (hi - v) / span * H) for i, v in pts]
    parts.append(
        f'<polyline id="convergence" points="{_points(coords)}" fill="none" stroke="{_PATH}" stroke-width="2" '
        f'data-lo="{lo!r}" data-hi="{hi!r}" data-iterations="{n}"/>'
    )
    parts.append(f'<text x="{_fmt(L - 6)}" y="{_fmt(T + 4)}" text-anchor="end">{_fmt(hi)}</text>')
    parts.append(f'<text x="{_fmt(L - 6)}" y="{_fmt(T + H)}" text-anchor="end">{_fmt(lo)}</text>')
    parts.append(f'<text x="{_fmt(L)}" y="{_fmt(T + H + 18)}">0</text>')
    parts.append(f'<text x="{_fmt(L + W)}" y="{_fmt(T + H + 18)}" text-anchor="end">{n - 1}</text>')
    parts.append(
        f'<text x="{_fmt(L + W / 2)}" y="{_fmt(T + H + 38)}" text-anchor="middle">iteration (best length so far)</text>'
    )
    parts.append("</svg>")
    return "\n".join(parts)
