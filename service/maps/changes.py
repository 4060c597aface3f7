"""A map's next version: the cells a change covers, set blocked or free, in order.

One rule covers every shape: a change covers the cells whose **centres** lie in the
closed shape (inside or on its boundary, within ``TOL``). A ``rect`` in cells is the
closed box of centres ``[x0, x1] x [y0, y1]``, hence the cells x0..x1, y0..y1 inclusive,
and the polygon with those four centres as vertices covers exactly the same cells. In
metres, points go to grid coordinates through the map's frame first (an affine map, so
a rectangle of the frame becomes a possibly rotated polygon, and is treated as one).

Why centres: it is the usual rasterisation (scanline fill), unbiased (a shape covers
about its area in cells) and the same for blocking and freeing. "Every cell the shape
touches" would grow every drawn obstacle by up to a cell on each side and free cells a
shape only grazes; a robot's margin is what ``clearance`` is for. Where a polygon
crosses itself, the even-odd rule decides.

A changed cell is known afterwards: its unknown (ROS ``-1``) bit is cleared, because a
change states what is there. The result is packed like any upload (same frame and
source), so its id is exactly the id of uploading that grid whole.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planners import InvalidParameter
from planners.formats.maps import world_to_grid
from planners.geometry import TOL

from ..errors import ChangeOutOfBounds, EmptyPolygon, InvalidPolygon, NoMapFrame, TooManyCells
from .packing import PackedMap, pack, unpack, unpack_unknown

__all__ = ["MAX_LISTED_POINTS", "Applied", "apply_changes", "covered_cells", "polygon_cells"]

MAX_LISTED_POINTS = 100_000
"""Cells and polygon vertices one PATCH may list in all (a rectangle counts as one)."""


@dataclass(frozen=True)
class Applied:
    """The new version, packed, with how many cells it blocked and freed."""

    packed: PackedMap
    grid: NDArray[np.bool_]
    blocked: int
    freed: int
    cells: tuple[int, int, int, int] | None = None
    """The bounding box ``(x0, y0, x1, y1)`` of the cells that differ from the parent (None: none):
    what a worker repairing the parent's mesh compares instead of the whole map."""

    @property
    def changed(self) -> bool:
        return self.blocked > 0 or self.freed > 0


def apply_changes(parent: PackedMap, units: str, changes: Sequence[Any]) -> Applied:
    """``parent`` with ``changes`` (validated :class:`~service.api.version_schemas.Change` models) applied in order.

    Typed refusals: ``no_map_frame`` (metres without a frame), ``change_out_of_bounds``,
    ``invalid_polygon``, ``empty_polygon``, ``too_many_cells``, ``invalid_parameter``.
    Nothing is stored here."""
    metres = units == "metres"
    if metres and parent.frame is None:
        raise NoMapFrame(
            f"units metres needs a map with a world frame; map {parent.id} has none: send the change in cells",
        )
    listed = sum(len(getattr(c, "cells", None) or getattr(c, "polygon", None) or ()) for c in changes)
    if listed > MAX_LISTED_POINTS:
        raise TooManyCells(
            f"the change lists {listed} cells and vertices; at most {MAX_LISTED_POINTS} a PATCH (use rectangles or polygons)",
            details={"listed": listed, "limit": MAX_LISTED_POINTS},
        )
    old = unpack(parent.width, parent.height, parent.cells)
    grid = old.copy()
    unknown = unpack_unknown(parent)
    unknown = None if unknown is None else unknown.copy()
    reach: list[tuple[int, int, int, int] | None] = []  # each change's bounding box (x0, y0, x1, y1)
    for index, change in enumerate(changes):
        mask = covered_cells(change, index, parent, metres)
        grid[mask] = bool(change.blocked)
        if unknown is not None:
            unknown[mask] = False
        reach.append(_bounding_box(mask))
    grid.flags.writeable = False
    packed = pack(grid, frame=parent.frame, unknown=unknown, source=parent.source)
    blocked, freed, cells = _difference(old, grid, reach)
    return Applied(packed, grid, blocked, freed, cells)


def _bounding_box(index: NDArray[np.bool_] | tuple[Any, ...]) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` of what :func:`covered_cells` returned (a slice pair or a mask; None: nothing)."""
    if isinstance(index, tuple):
        rows, cols = index
        return cols.start, rows.start, cols.stop - 1, rows.stop - 1
    return _mask_box(index)


def _mask_box(mask: NDArray[np.bool_]) -> tuple[int, int, int, int] | None:
    """``(x0, y0, x1, y1)`` of the True cells of ``mask`` (None: none)."""
    ys, xs = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if len(ys) == 0:
        return None
    return int(xs[0]), int(ys[0]), int(xs[-1]), int(ys[-1])


def _difference(
    old: NDArray[np.bool_], new: NDArray[np.bool_], reach: list[tuple[int, int, int, int] | None]
) -> tuple[int, int, tuple[int, int, int, int] | None]:
    """Cells blocked and freed from ``old`` to ``new``, and their bounding box, compared only
    inside the union of the changes' boxes ``reach`` (no cell outside them can differ)."""
    boxes = [b for b in reach if b is not None]
    if not boxes:
        return 0, 0, None
    x0, y0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    x1, y1 = max(b[2] for b in boxes), max(b[3] for b in boxes)
    now = new[y0 : y1 + 1, x0 : x1 + 1]
    diff = old[y0 : y1 + 1, x0 : x1 + 1] != now
    blocked = int(np.count_nonzero(diff & now))
    freed = int(np.count_nonzero(diff)) - blocked
    box = _mask_box(diff)
    return blocked, freed, None if box is None else (x0 + box[0], y0 + box[1], x0 + box[2], y0 + box[3])


def covered_cells(
    change: Any, index: int, parent: PackedMap, metres: bool, field: str = "changes"
) -> NDArray[np.bool_] | tuple[Any, ...]:
    """What one change (or a layer's zone: ``field`` names the list in messages) covers, as an
    index into the ``(H, W)`` grid (a mask or a slice)."""
    w, h = parent.width, parent.height
    if getattr(change, "rect", None) is not None:
        x0, y0, x1, y1 = change.rect
        if metres:
            corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            if not (x0 <= x1 and y0 <= y1):
                raise InvalidParameter(
                    f"{field}[{index}].rect: x0 <= x1 and y0 <= y1 are needed, got {list(change.rect)}",
                    details={field.rstrip("s"): index},
                )
            return polygon_cells(_to_grid(corners, parent), w, h, index, "rect", field)
        xs = _cell_indices([x0, y0, x1, y1], index, "rect", field)
        x0i, y0i, x1i, y1i = xs
        if not (x0i <= x1i and y0i <= y1i):
            raise InvalidParameter(
                f"{field}[{index}].rect: x0 <= x1 and y0 <= y1 are needed, got {list(change.rect)}",
                details={field.rstrip("s"): index},
            )
        if x0i < 0 or y0i < 0 or x1i >= w or y1i >= h:
            raise _out_of_bounds(index, "rect", list(change.rect), w, h, field=field)
        return (slice(y0i, y1i + 1), slice(x0i, x1i + 1))
    if getattr(change, "polygon", None) is not None:
        pts = [tuple(p) for p in change.polygon]
        if len(pts) < 3:
            raise InvalidPolygon(
                f"{field}[{index}].polygon needs at least 3 vertices, got {len(pts)}",
                details={field.rstrip("s"): index, "reason": "too_few_vertices"},
            )
        grid_pts = _to_grid(pts, parent) if metres else np.asarray(pts, dtype=float)
        return polygon_cells(grid_pts, w, h, index, "polygon", field)
    listed = np.asarray(change.cells, dtype=float).reshape(-1, 2)
    if metres:
        cells = np.rint(_to_grid(listed, parent)).astype(np.int64)
    else:
        cells = np.asarray([_cell_indices(p, index, "cells", field) for p in listed], dtype=np.int64).reshape(-1, 2)
    bad = (cells[:, 0] < 0) | (cells[:, 0] >= w) | (cells[:, 1] < 0) | (cells[:, 1] >= h)
    if bad.any():
        k = int(np.argmax(bad))
        raise _out_of_bounds(index, "cells", list(change.cells[k]), w, h, item=k, field=field)
    mask = np.zeros((h, w), dtype=bool)
    mask[cells[:, 1], cells[:, 0]] = True
    return mask


def polygon_cells(
    pts: NDArray[np.float64], w: int, h: int, index: int = 0, kind: str = "polygon", field: str = "changes"
) -> NDArray[np.bool_]:
    """Cells of a ``w x h`` grid whose centres lie in the closed polygon ``pts`` (grid coordinates).

    Scanline fill with the even-odd rule on each row of centres, plus every centre within
    ``TOL`` of an edge (the boundary belongs to the polygon). Refuses a vertex outside the
    map (``change_out_of_bounds``), a polygon with no area or covering no centre (``empty_polygon``).
    """
    pts = np.asarray(pts, dtype=float).reshape(-1, 2)
    outside = (
        (pts[:, 0] < -0.5 - TOL) | (pts[:, 0] > w - 0.5 + TOL) | (pts[:, 1] < -0.5 - TOL) | (pts[:, 1] > h - 0.5 + TOL)
    )
    if outside.any():
        k = int(np.argmax(outside))
        raise _out_of_bounds(index, kind, pts[k].tolist(), w, h, item=k, cells=True, field=field)
    a, b = pts, np.roll(pts, -1, axis=0)
    area = 0.5 * float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))
    if abs(area) <= TOL:
        raise EmptyPolygon(
            f"{field}[{index}].{kind} has no area",
            details={field.rstrip("s"): index, "reason": "zero_area"},
        )
    mask = np.zeros((h, w), dtype=bool)
    ylo = max(0, int(np.ceil(pts[:, 1].min() - TOL)))
    yhi = min(h - 1, int(np.floor(pts[:, 1].max() + TOL)))
    ax, ay, bx, by = a[:, 0], a[:, 1], b[:, 0], b[:, 1]
    for y in range(ylo, yhi + 1):
        # edges crossing the row, half-open in y so a vertex on the row counts once
        cross = ((ay <= y) & (by > y)) | ((by <= y) & (ay > y))
        if cross.any():
            t = (y - ay[cross]) / (by[cross] - ay[cross])
            xs = np.sort(ax[cross] + t * (bx[cross] - ax[cross]))
            for left, right in zip(xs[0::2], xs[1::2], strict=False):
                lo, hi = max(0, int(np.ceil(left - TOL))), min(w - 1, int(np.floor(right + TOL)))
                if lo <= hi:
                    mask[y, lo : hi + 1] = True
    _mark_boundary(mask, a, b)
    if not mask.any():
        raise EmptyPolygon(
            f"{field}[{index}].{kind} covers no cell centre (a cell is covered when its centre lies inside)",
            details={field.rstrip("s"): index, "reason": "covers_no_cell"},
        )
    return mask


def _mark_boundary(mask: NDArray[np.bool_], a: NDArray[np.float64], b: NDArray[np.float64]) -> None:
    """Mark the cell centres lying on an edge (within TOL): the scanline's half-open rule leaves
    out horizontal edges and the top vertex of each edge."""
    h, w = mask.shape
    for (x0, y0), (x1, y1) in zip(a, b, strict=True):
        if abs(y1 - y0) >= abs(x1 - x0):  # steep: one x per integer row
            lo, hi = int(np.ceil(min(y0, y1) - TOL)), int(np.floor(max(y0, y1) + TOL))
            ys = np.arange(max(lo, 0), min(hi, h - 1) + 1)
            if len(ys) == 0:
                continue
            xs = x0 + (ys - y0) * ((x1 - x0) / (y1 - y0)) if y1 != y0 else np.full(len(ys), x0)
            xr = np.rint(xs)
            ok = (np.abs(xs - xr) <= TOL) & (xr >= 0) & (xr < w)
            mask[ys[ok], xr[ok].astype(np.int64)] = True
        else:  # flat: one y per integer column
            lo, hi = int(np.ceil(min(x0, x1) - TOL)), int(np.floor(max(x0, x1) + TOL))
            xs_i = np.arange(max(lo, 0), min(hi, w - 1) + 1)
            if len(xs_i) == 0:
                continue
            ys_f = y0 + (xs_i - x0) * ((y1 - y0) / (x1 - x0))
            yr = np.rint(ys_f)
            ok = (np.abs(ys_f - yr) <= TOL) & (yr >= 0) & (yr < h)
            mask[yr[ok].astype(np.int64), xs_i[ok]] = True


def _to_grid(points: Any, parent: PackedMap) -> NDArray[np.float64]:
    assert parent.frame is not None
    return world_to_grid(points, parent.frame.resolution, parent.frame.origin)


def _cell_indices(values: Sequence[float], index: int, kind: str, field: str = "changes") -> list[int]:
    """Cell indices in cells: integers (1.0 is 1), anything else is ``invalid_parameter``."""
    out = []
    for v in values:
        if float(v) != int(v):
            raise InvalidParameter(
                f"{field}[{index}].{kind}: cell indices are integers in units cells, got {v}",
                details={field.rstrip("s"): index},
            )
        out.append(int(v))
    return out


def _out_of_bounds(
    index: int, kind: str, value: Any, w: int, h: int, *, item: int | None = None, cells: bool = False, field: str = "changes"
) -> ChangeOutOfBounds:
    where = f"{field}[{index}].{kind}" + ("" if item is None else f"[{item}]")
    span = f"x -0.5..{w - 0.5}, y -0.5..{h - 0.5} in cells" if cells else f"cells 0..{w - 1} x 0..{h - 1}"
    details: dict[str, Any] = {field.rstrip("s"): index, "value": value, "width": w, "height": h}
    if item is not None:
        details["item"] = item
    return ChangeOutOfBounds(f"{where} {value} is outside the map ({span})", details=details)
