"""Map arrays read straight from JSON text with numpy, piece by piece as the body arrives:
a grid's rows of cells and an OccupancyGrid's ``data``.

Why: ``json.loads`` building 16.7 M Python objects and pydantic then validating them one
by one took seconds on the event loop and gigabytes for a 4096² map. Here a piece of text
costs a few numpy passes, a cell is kept as one byte, and a grid is refused
(``map_too_large``) the moment it has more cells than the limit, before the rest arrives.

The outcome is the one the lists had: the usual spellings (``0``, ``1``, ``0.0``, ``1.0``,
``true``, ``false``) are checked in bulk; any other value (``1e0``, ``0.5``, ``"1"``, a
nested list) goes through Python one at a time and is accepted or recorded as a
:class:`GridProblem` that :mod:`service.api.schemas` turns into the same pydantic errors;
malformed text raises :class:`json.JSONDecodeError` and nesting past :data:`MAX_DEPTH`
:class:`RecursionError`, as ``json.loads`` would.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from planners.errors import InvalidMap, MapTooLarge

from .jsonscan import MAX_DEPTH, MAX_TOKEN_BYTES, Budget, Capture

__all__ = ["ArrayReader", "DataFault", "GridFault", "GridProblem"]

SEGMENT = 256 * 1024
"""Bytes handled by one round of passes: bounds the temporaries, and how long the parsing thread
holds the GIL before it lets the event loop have it (``time.sleep(0)`` after each round)."""
MAX_PROBLEMS = 20
"""Bad cells or rows recorded for the error (the reply lists 20 errors at most)."""

# byte classes inside an array
TOK, START, COMMA, OPEN, CLOSE, CAPTURE, BAD, WS = 0, 1, 2, 3, 4, 5, 6, 7
_CLASS = np.zeros(256, dtype=np.int8)  # every other byte belongs to a scalar token
_CLASS[list(b" \t\n\r")] = WS
_CLASS[ord(",")], _CLASS[ord("[")], _CLASS[ord("]")] = COMMA, OPEN, CLOSE
_CLASS[ord('"')] = _CLASS[ord("{")] = CAPTURE
_CLASS[ord("}")] = _CLASS[ord(":")] = BAD
# _BAD[previous item, this item]: the pairs JSON does not allow inside an array (START: nothing yet)
_BAD = np.ones((5, 5), dtype=bool)
_BAD[START, OPEN] = False
for _prev in (OPEN, COMMA):
    _BAD[_prev, TOK] = _BAD[_prev, OPEN] = False
_BAD[OPEN, CLOSE] = False
for _prev in (TOK, CLOSE):
    _BAD[_prev, COMMA] = _BAD[_prev, CLOSE] = False
_EXPECT = {TOK: "Expecting ',' delimiter", CLOSE: "Expecting ',' delimiter"}
_SPELLINGS = ((b"t", b"true", b"1"), (b"f", b"false", b"0"), (b".", b"1.0", b"1"), (b".", b"0.0", b"0"))
"""(a byte that must be there, a spelling, its digit): the byte is looked for first, much faster."""
_WS = b" \t\n\r"
_SEPARATORS = b" \t\n\r,[]"
# neighbours in a grid without whitespace: digit 0, ',' 1, '[' 2, ']' 3; the pairs JSON does not allow
_PAIR_CODE = np.zeros(256, dtype=np.uint8)
_PAIR_CODE[ord(",")], _PAIR_CODE[ord("[")], _PAIR_CODE[ord("]")] = 1, 2, 3
_PAIR_BAD = np.zeros(16, dtype=bool)
for _a, _b in ("00", "02", "11", "13", "21", "30", "32"):
    _PAIR_BAD[int(_a) * 4 + int(_b)] = True


@dataclass(frozen=True)
class GridProblem:
    """A grid part pydantic would refuse: ``level`` says which type it fails (``cell``,
    ``row`` or the whole ``grid``), ``loc`` where, ``value`` what was there."""

    level: Literal["grid", "row", "cell"]
    loc: tuple[int, ...]
    value: Any


@dataclass
class GridFault:
    """A grid that is not valid: its pydantic problems, or (when it has none) the error
    parsing the lists would have raised (``not rectangular``), raised where the grid is parsed."""

    problems: list[GridProblem] = field(default_factory=list)
    deferred: InvalidMap | None = None


@dataclass(frozen=True)
class DataFault:
    """OccupancyGrid ``data`` that is not all integers in -1..100: its length, and the error."""

    count: int
    message: str


class ArrayReader:
    """One JSON array at a map path, from its ``[`` to the matching ``]``.

    ``kind`` ``grid``: rows of cells, the result a read-only bool array (or a
    :class:`GridFault`); ``data``: a flat list of integers, the result an int8 array (or a
    :class:`DataFault`). ``cells`` counts cells across the body's arrays against the limit.
    """

    def __init__(
        self,
        kind: Literal["grid", "data"],
        *,
        max_cells: int,
        accepts: Callable[[Any], bool],
        depth: int,
        budget: Budget,
        cells_before: int = 0,
    ) -> None:
        self.kind = kind
        self.max_cells = max_cells
        self.accepts = accepts  # does pydantic take this (Python) value as a cell?
        self.outer_depth = depth
        self.budget = budget
        self.cells_before = cells_before
        self.done = False
        self.depth = 0  # arrays open inside this one, itself included
        self.prev = START
        self.cells = 0  # grid: cells; data: values
        self.rows = 0
        self.row_start = 0  # cells before the current row
        self.width0: int | None = None
        self.ragged: InvalidMap | None = None
        self.problems: list[GridProblem] = []
        self.not_integers = False
        self.out_of_range: tuple[int, int] | None = None
        self.chunks: list[NDArray[Any]] = []
        self.capture: Capture | None = None
        self.capture_depth = 0
        self._slow: dict[bytes, tuple[bool, Any]] = {}
        self._slow_by_index: dict[int, tuple[bool, Any]] = {}

    # -- feeding -----------------------------------------------------------------------

    def feed(self, buf: bytes | bytearray, pos: int, base: int, final: bool) -> int:
        """Consume from ``buf[pos:]`` (``base``: the body offset of ``buf[0]``); returns where it
        stopped: after the closing ``]`` (``done``), or before an unfinished token."""
        end = len(buf)
        while pos < end and not self.done:
            if self.capture is not None:
                pos = self.capture.feed(buf, pos)
                if not self.capture.done:
                    return pos
                self._captured(self.capture, base)
                self.capture = None
                continue
            stop = min(end, pos + SEGMENT)
            seg = bytes(buf[pos:stop])
            found = [i for i in (seg.find(c) for c in b'"{}:') if i >= 0]
            limit = min(found) if found else len(seg)
            usable = limit
            if usable == len(seg) and (stop < end or not final) and usable and seg[usable - 1] not in _SEPARATORS:
                usable = max(seg.rfind(c) for c in _SEPARATORS) + 1  # the last token may go on in the next piece
                if usable == 0:
                    if len(seg) > MAX_TOKEN_BYTES:
                        raise json.JSONDecodeError("Expecting value (a token too long)", "", base + pos)
                    return pos
            if usable:
                pos += self._segment(seg[:usable] if usable < len(seg) else seg, base + pos)
                time.sleep(0)  # the event loop thread may be waiting for the GIL: let it go first
                continue
            if limit < len(seg):  # a special byte right here
                c = buf[pos]
                if c in b"}:":
                    raise json.JSONDecodeError("Expecting value", "", base + pos)
                if _BAD[self.prev, TOK]:
                    raise json.JSONDecodeError(_EXPECT.get(self.prev, "Expecting value"), "", base + pos)
                self.capture = Capture(self.budget, base + pos, MAX_DEPTH - self.outer_depth - self.depth)
                self.capture_depth = self.depth
                continue
            return pos
        return pos

    # -- one numpy round ----------------------------------------------------------------

    def _segment(self, seg: bytes, at: int) -> int:
        """Items of ``seg`` (no strings or objects in it); returns the bytes consumed."""
        if self.kind == "grid" and not self.problems and self.ragged is None:
            done = self._fast_grid(seg)
            if done is not None:
                return done
        elif self.kind == "data" and not self.not_integers and self.out_of_range is None:
            done = self._fast_data(seg)
            if done is not None:
                return done
        view = np.frombuffer(seg, dtype=np.uint8)
        cls = _CLASS[view]
        is_tok = cls == TOK
        starts_mask = is_tok.copy()
        starts_mask[1:] &= ~is_tok[:-1]
        item = starts_mask | ((cls >= COMMA) & (cls <= CLOSE))
        ipos = np.flatnonzero(item)
        if ipos.size == 0:
            return len(view)
        itype = cls[ipos]
        step = (itype == OPEN).astype(np.int64) - (itype == CLOSE)
        depth = np.cumsum(step) + self.depth
        closed = np.flatnonzero(depth == 0)
        consumed = len(view)
        if closed.size:
            k = int(closed[0]) + 1
            ipos, itype, depth = ipos[:k], itype[:k], depth[:k]
            consumed = int(ipos[-1]) + 1
            self.done = True
        prev = np.empty_like(itype)
        prev[0] = self.prev
        prev[1:] = itype[:-1]
        bad = _BAD[prev, itype]
        if bad.any():
            i = int(np.argmax(bad))
            raise json.JSONDecodeError(_EXPECT.get(int(prev[i]), "Expecting value"), "", at + int(ipos[i]))
        if int(depth.max()) + self.outer_depth > MAX_DEPTH:
            raise RecursionError("maximum recursion depth exceeded while decoding a JSON array")
        self.prev = int(itype[-1])
        self.depth = int(depth[-1])
        cont = depth + (itype == CLOSE) - (itype == OPEN)  # the array each item is in (this one: 1)

        tok_items = itype == TOK
        starts = ipos[tok_items]
        ends = self._token_ends(is_tok, starts)
        values, slow_idx = self._tokens(view, starts, ends, at)
        if self.kind == "grid":
            self._grid_items(itype, cont, tok_items, values, slow_idx)
        else:
            self._data_items(itype, cont, tok_items, values, slow_idx)
        return consumed

    @staticmethod
    def _token_ends(is_tok: NDArray[np.bool_], starts: NDArray[np.intp]) -> NDArray[np.intp]:
        ends_mask = is_tok.copy()
        ends_mask[:-1] &= ~is_tok[1:]
        ends = np.flatnonzero(ends_mask) + 1
        return ends[: starts.size]

    def _tokens(
        self, view: NDArray[np.uint8], starts: NDArray[np.intp], ends: NDArray[np.intp], at: int
    ) -> tuple[NDArray[Any], NDArray[np.intp]]:
        """Each token's value (0/1 for a grid, the integer for data) and the indices of the
        tokens that need Python (their value is then in ``self._slow``)."""
        n = len(view)
        length = ends - starts
        first = view[starts]

        def at_(k: int) -> NDArray[np.uint8]:
            return view[np.minimum(starts + k, n - 1)]

        if self.kind == "grid":
            digit = (first == 48) | (first == 49)
            fast = digit & (length == 1)
            fast |= digit & (length == 3) & (at_(1) == 46) & (at_(2) == 48)  # 0.0, 1.0
            fast |= (first == 116) & (length == 4) & (at_(1) == 114) & (at_(2) == 117) & (at_(3) == 101)
            fast |= (first == 102) & (length == 5) & (at_(1) == 97) & (at_(2) == 108) & (at_(3) == 115) & (at_(4) == 101)
            values = ((first == 49) | (first == 116)).astype(np.int16)
        else:
            neg = first == 45
            dstart = starts + neg
            ndig = ends - dstart
            fast = (ndig >= 1) & (ndig <= 3)
            values = np.zeros(starts.size, dtype=np.int16)
            for k in range(3):
                has = k < ndig
                d = view[np.minimum(dstart + k, n - 1)].astype(np.int16) - 48
                fast &= ~has | ((d >= 0) & (d <= 9))
                if k == 0:
                    fast &= ~((d == 0) & (ndig > 1))  # JSON has no leading zeros
                values = np.where(has, values * 10 + d, values)
            values = np.where(neg, -values, values)
        slow_idx = np.flatnonzero(~fast)
        self._slow_by_index = {}
        for i in slow_idx.tolist():
            s, e = int(starts[i]), int(ends[i])
            self._slow_by_index[i] = self._slow_token(view[s:e].tobytes(), at + s)
        return values, slow_idx

    def _slow_token(self, text: bytes, where: int) -> tuple[bool, Any]:
        """(accepted, value) of a token that is not one of the usual spellings, cached by text."""
        known = self._slow.get(text)
        if known is not None:
            return known
        try:
            value = json.loads(text)
        except json.JSONDecodeError as exc:  # where in the body (other ValueErrors, e.g. 5000 digits, go as they are)
            raise json.JSONDecodeError(exc.msg, "", where + exc.pos) from None
        if isinstance(value, (str, list, dict)):  # a token is never one of these; '"' and '[' are not token bytes
            raise json.JSONDecodeError("Expecting value", "", where)
        if self.kind == "grid":
            out = (self.accepts(value), value)
        else:
            out = (isinstance(value, int) and not isinstance(value, bool), value)
        if len(self._slow) < 4096:
            self._slow[text] = out
        return out

    # -- grid ---------------------------------------------------------------------------

    def _fast_grid(self, seg: bytes) -> int | None:
        """Rows of cells in the usual spellings, checked with bytes methods and a few numpy
        passes over the brackets only; None (nothing changed) when the exact pass must decide."""
        text = seg
        for mark, old, new in _SPELLINGS:  # before dropping whitespace: "t rue" must stay invalid
            if mark in text and old in text:
                text = text.replace(old, new)
        text = text.translate(None, _WS)
        if not text:
            return len(seg)
        if text.translate(None, b"01,[]") or _BAD[self.prev, _CLASS[text[0]]]:
            return None
        # neighbours JSON allows: without the brackets, digits and commas alternate ...
        flat = text.translate(None, b"[]")
        even, odd = flat[0::2], flat[1::2]
        if even.translate(None, b"01") and (even.translate(None, b",") or odd.translate(None, b"01")):
            return None
        if not even.translate(None, b"01") and odd.translate(None, b","):
            return None
        a = np.frombuffer(text, dtype=np.uint8)
        br = np.flatnonzero(a >= 91)
        if br.size:  # ... and each bracket's neighbours are allowed ones
            left, right = br[br > 0], br[br + 1 < len(a)]
            if _PAIR_BAD[_PAIR_CODE[a[left - 1]] * 4 + _PAIR_CODE[a[left]]].any():
                return None
            if _PAIR_BAD[_PAIR_CODE[a[right]] * 4 + _PAIR_CODE[a[right + 1]]].any():
                return None
        opens = a[br] == 91
        depth = np.cumsum(np.where(opens, 1, -1)) + self.depth
        ends = np.flatnonzero(depth == 0)
        if ends.size:  # the grid ends here: read up to its ']' only
            raw = np.frombuffer(seg, dtype=np.uint8)
            raw_br = np.flatnonzero((raw == 91) | (raw == 93))
            cut = int(raw_br[ends[0]]) + 1
            if cut < len(seg):
                return self._fast_grid(seg[:cut])
        if br.size and (int(depth.max()) > 2 or int(depth.min()) < 0):
            return None
        # no scalar where a row should be: after '[' of the grid or a row's ']' (depth 1) comes '[', ',[' or ']'
        at_one = np.flatnonzero(depth == 1)
        after = br[at_one] + 1
        gaps = np.append(br, len(text))[at_one + 1] - after
        if (gaps > 1).any() or (a[after[gaps == 1]] != 44).any():
            return None
        if self.depth == 1 and text[: int(br[0]) if br.size else len(text)] not in (b"", b","):
            return None
        row_open = opens & (depth == 2)
        row_close = ~opens & (depth == 1)
        first_close = 0
        head = 0
        if self.depth == 2 and br.size:  # a row goes on from the last piece and ends here
            if opens[0]:
                return None
            head = text.count(b"0", 0, int(br[0])) + text.count(b"1", 0, int(br[0]))
            first_close = 1
        pairs_open = br[row_open]
        pairs_close = br[row_close][first_close:]
        complete = min(pairs_open.size, pairs_close.size)
        widths = (pairs_close[:complete] - pairs_open[:complete]) // 2
        if (widths == 0).any():
            return None  # an empty row: a pydantic error
        digits = text.translate(None, b",[]")
        n = len(digits)
        if self.cells_before + self.cells + n > self.max_cells:
            return None  # the exact pass says where
        if ends.size and self.rows + int(row_open.sum()) == 0:
            return None  # an empty grid: a pydantic error
        first_row = self.rows - (1 if self.depth == 2 else 0)  # the first row that ends here
        ended = widths
        if self.depth == 2 and br.size:
            ended = np.concatenate([np.array([self.cells - self.row_start + head]), widths])
        if (ended == 0).any():
            return None  # a row that went on from the last piece is empty
        if ended.size:
            if self.width0 is None and first_row == 0:
                self.width0 = int(ended[0])
            off = np.flatnonzero(ended != self.width0) if self.width0 is not None else ended[:0]
            if off.size:
                r, w = first_row + int(off[0]), int(ended[off[0]])
                self.ragged = InvalidMap(f"grid is not rectangular: row {r} has {w} cells, row 0 has {self.width0}")
        self.chunks.append(np.frombuffer(digits, dtype=np.uint8) - 48)
        new_rows = int(row_open.sum())
        self.cells += n
        if new_rows:
            last_open = int(pairs_open[-1])
            tail = text.count(b"0", last_open) + text.count(b"1", last_open)
            self.row_start = self.cells - tail
        self.rows += new_rows
        if br.size:
            self.depth = int(depth[-1])
        self.prev = int(_CLASS[text[-1]])
        if ends.size:
            self.done = True
        return len(seg)

    def _grid_items(
        self,
        itype: NDArray[np.int8],
        cont: NDArray[np.int64],
        tok_items: NDArray[np.bool_],
        values: NDArray[np.int16],
        slow_idx: NDArray[np.intp],
    ) -> None:
        is_value = tok_items | (itype == OPEN)
        is_cell = is_value & (cont == 2)
        is_row = is_value & (cont == 1)
        n_cells = int(is_cell.sum())
        cc = np.cumsum(is_cell) + self.cells  # cells so far, this item included
        row = np.cumsum(is_row) + (self.rows - 1)  # the row each item is in
        start = np.where(is_row, cc, -1)  # cells before each row (a row start is no cell)
        start[0] = max(start[0], self.row_start)
        start = np.maximum.accumulate(start)
        if self.cells_before + self.cells + n_cells > self.max_cells:
            over = int(np.argmax(is_cell & (cc + self.cells_before > self.max_cells)))
            raise MapTooLarge(
                f"map has more than {self.max_cells} cells: row {int(row[over])}, column "
                f"{int(cc[over] - 1 - start[over])} is past the limit of {self.max_cells}",
                details={"limit": self.max_cells},
            )
        row_end = (itype == CLOSE) & (cont == 2)
        widths = (cc - start)[row_end]
        grid_end = (itype == CLOSE) & (cont == 1)
        if len(self.problems) < MAX_PROBLEMS:
            self._grid_problems(itype, cont, tok_items, values, slow_idx, is_cell, cc, row, start, row_end, widths)
        if widths.size and self.ragged is None:
            rows_ended = row[row_end]
            if self.width0 is None and int(rows_ended[0]) == 0:
                self.width0 = int(widths[0])
            if self.width0 is not None:
                off = np.flatnonzero(widths != self.width0)
                if off.size:
                    r, w = int(rows_ended[off[0]]), int(widths[off[0]])
                    self.ragged = InvalidMap(f"grid is not rectangular: row {r} has {w} cells, row 0 has {self.width0}")
        if grid_end.any() and self.rows + int(is_row.sum()) == 0:
            self._problem(GridProblem("grid", (), []))
        if not self.problems and n_cells:
            cell_tokens = is_cell[tok_items]
            vals = values[cell_tokens].astype(np.uint8)
            if slow_idx.size:  # accepted slow tokens: their value; nested lists are problems already
                slow_cells = np.flatnonzero(cell_tokens[slow_idx])
                pos_in_cells = np.cumsum(cell_tokens) - 1
                for j in slow_cells.tolist():
                    i = int(slow_idx[j])
                    ok, v = self._slow_by_index[i]
                    vals[pos_in_cells[i]] = 1 if ok and v else 0
            if vals.size == n_cells:
                self.chunks.append(vals)
        elif self.problems:
            self.chunks.clear()
        self.cells += n_cells
        self.rows += int(is_row.sum())
        self.row_start = int(start[-1])

    def _grid_problems(
        self,
        itype: NDArray[np.int8],
        cont: NDArray[np.int64],
        tok_items: NDArray[np.bool_],
        values: NDArray[np.int16],
        slow_idx: NDArray[np.intp],
        is_cell: NDArray[np.bool_],
        cc: NDArray[np.int64],
        row: NDArray[np.int64],
        start: NDArray[np.int64],
        row_end: NDArray[np.bool_],
        widths: NDArray[np.int64],
    ) -> None:
        """Record, in text order, the cells and rows pydantic would refuse."""
        found: list[tuple[int, GridProblem]] = []
        tok_where = np.flatnonzero(tok_items)
        slow_set = {int(i): self._slow_by_index[int(i)] for i in slow_idx.tolist()}
        for i in np.flatnonzero((itype == OPEN) & (cont == 2)).tolist():
            found.append((i, GridProblem("cell", (int(row[i]), int(cc[i] - 1 - start[i])), [])))
        for i in np.flatnonzero(tok_items & (cont == 1)).tolist():  # a scalar where a row should be
            t = int(np.searchsorted(tok_where, i))
            value = slow_set[t][1] if t in slow_set else int(values[t])
            found.append((i, GridProblem("row", (int(row[i]),), value)))
        for t, (ok, value) in slow_set.items():
            i = int(tok_where[t])
            if not ok and is_cell[i]:
                found.append((i, GridProblem("cell", (int(row[i]), int(cc[i] - 1 - start[i])), value)))
        empty = np.flatnonzero(row_end)[widths == 0]
        for i in empty.tolist():
            found.append((i, GridProblem("row", (int(row[i]),), [])))
        for _, p in sorted(found, key=lambda x: x[0]):
            self._problem(p)

    def _problem(self, p: GridProblem) -> None:
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(p)
        self.chunks.clear()

    # -- data ---------------------------------------------------------------------------

    def _fast_data(self, seg: bytes) -> int | None:
        """Integers in -1..100, ``,`` or ``, `` between them, checked in bulk; None (nothing
        changed) when the exact pass must decide."""
        text = seg[1:] if seg[:1] == b" " else seg  # a piece may begin with the space of a ", "
        spaces = text.count(b" ")
        if spaces and spaces == text.count(b", "):  # json.dumps' separators: every space follows a comma
            text = text.translate(None, b" ")
        if text.translate(None, b"0123456789-,[]"):
            return None
        close = text.find(b"]")
        if close >= 0 and close + 1 < len(text):  # the array ends here: read up to its ']' only
            cut = seg.find(b"]") + 1
            return self._fast_data(seg[:cut]) if cut < len(seg) else None
        body = text[:close] if close >= 0 else text
        prev = self.prev
        if prev == START:
            if not body.startswith(b"["):
                return None
            body, prev = body[1:], OPEN
        if b"[" in body:
            return None  # a nested list: not integers
        if not body:
            if close >= 0 and prev == COMMA:
                return None  # ",]"
            return self._data_done(len(seg), np.zeros(0, dtype=np.int8), prev, close >= 0)
        if (body[0] == 44) != (prev == TOK) or (close >= 0 and body[-1] == 44):
            return None  # ",," "[," "1 2"-like joins, ",]"
        a = np.frombuffer(body, dtype=np.uint8)
        commas = np.flatnonzero(a == 44)
        starts = np.concatenate(([0], commas + 1))
        ends = np.concatenate((commas, [len(a)]))
        if prev == TOK:  # the first span is the empty one before the leading ','
            starts, ends = starts[1:], ends[1:]
        last = COMMA if body[-1] == 44 else TOK
        if last == COMMA:  # the span after a trailing ',' is the next piece's
            starts, ends = starts[:-1], ends[:-1]
        n = len(a)
        neg = a[np.minimum(starts, n - 1)] == 45
        ds = starts + neg
        nd = ends - ds
        if starts.size and ((nd < 1).any() or (nd > 3).any()):
            return None
        values = np.zeros(starts.size, dtype=np.int16)
        for k in range(3):
            has = k < nd
            d = a[np.minimum(ds + k, n - 1)].astype(np.int16) - 48
            if ((d < 0) & has).any():  # a '-' inside a token
                return None
            if k == 0 and ((d == 0) & (nd > 1)).any():
                return None  # a leading zero
            values = np.where(has, values * 10 + d, values)
        values = np.where(neg, -values, values)
        if ((values < -1) | (values > 100)).any():
            return None  # the exact pass names the first one
        if self.cells_before + self.cells + values.size > self.max_cells:
            return None
        return self._data_done(len(seg), values.astype(np.int8), CLOSE if close >= 0 else last, close >= 0)

    def _data_done(self, consumed: int, values: NDArray[np.int8], prev: int, closed: bool) -> int:
        if values.size:
            self.chunks.append(values)
        self.cells += values.size
        self.prev = prev
        if prev != START and self.depth == 0:
            self.depth = 1
        if closed:
            self.depth, self.done = 0, True
        return consumed

    def _data_items(
        self,
        itype: NDArray[np.int8],
        cont: NDArray[np.int64],
        tok_items: NDArray[np.bool_],
        values: NDArray[np.int16],
        slow_idx: NDArray[np.intp],
    ) -> None:
        is_value = (tok_items | (itype == OPEN)) & (cont == 1)
        n = int(is_value.sum())
        if self.cells_before + self.cells + n > self.max_cells:
            raise MapTooLarge(
                f"OccupancyGrid data has more than {self.max_cells} values; the limit is {self.max_cells} cells",
                details={"limit": self.max_cells},
            )
        if ((itype == OPEN) & (cont == 1)).any():
            self.not_integers = True
        value_tokens = is_value[tok_items]
        vals = values[value_tokens]
        index = np.cumsum(value_tokens) - 1  # position in vals of each token
        exact: dict[int, int] = {}
        for j in slow_idx.tolist():
            if not value_tokens[j]:
                continue
            ok, v = self._slow_by_index[j]
            if not ok:
                self.not_integers = True
                continue
            k = int(index[j])
            if -1 <= v <= 100:
                vals[k] = v
            else:
                vals[k], exact[k] = 127, v
        if self.out_of_range is None and vals.size:
            bad = (vals < -1) | (vals > 100)
            if bad.any():
                k = int(np.argmax(bad))
                self.out_of_range = (self.cells + k, exact.get(k, int(vals[k])))
        if not self.not_integers and self.out_of_range is None and vals.size:
            self.chunks.append(vals.astype(np.int8))
        self.cells += n

    # -- strings and objects inside the array ----------------------------------------------

    def _captured(self, capture: Capture, base: int) -> None:
        """A string or object just ended at the current depth: a bad cell, row or value."""
        value = capture.value()
        self.prev = TOK
        level = self.capture_depth
        if self.kind == "data":
            if level == 1:
                if self.cells_before + self.cells + 1 > self.max_cells:
                    raise MapTooLarge(
                        f"OccupancyGrid data has more than {self.max_cells} values; the limit is {self.max_cells} cells",
                        details={"limit": self.max_cells},
                    )
                self.cells += 1
                self.not_integers = True
                self.chunks.clear()
            return
        if level == 2:
            if self.cells_before + self.cells + 1 > self.max_cells:
                raise MapTooLarge(
                    f"map has more than {self.max_cells} cells: row {self.rows - 1}, column "
                    f"{self.cells - self.row_start} is past the limit of {self.max_cells}",
                    details={"limit": self.max_cells},
                )
            self._problem(GridProblem("cell", (self.rows - 1, self.cells - self.row_start), value))
            self.cells += 1
        elif level == 1:
            self._problem(GridProblem("row", (self.rows,), value))
            self.rows += 1
            self.row_start = self.cells

    # -- the outcome ----------------------------------------------------------------------

    def result(self) -> NDArray[Any] | GridFault | DataFault:
        """The array read, or what is wrong with it (call once ``done``)."""
        if self.kind == "data":
            if self.not_integers:
                return DataFault(self.cells, "OccupancyGrid data must be integers (-1 unknown, 0..100)")
            if self.out_of_range is not None:
                i, v = self.out_of_range
                return DataFault(self.cells, f"OccupancyGrid data[{i}] = {v} is outside -1..100")
            out = np.concatenate(self.chunks) if self.chunks else np.zeros(0, dtype=np.int8)
            self.chunks.clear()
            return out
        if self.problems:
            return GridFault(list(self.problems))
        if self.ragged is not None:
            return GridFault(deferred=self.ragged)
        cells = np.concatenate(self.chunks) if self.chunks else np.zeros(0, dtype=np.uint8)
        self.chunks.clear()
        grid = cells.view(np.bool_).reshape(self.rows, self.cells // max(self.rows, 1))
        grid.flags.writeable = False
        return grid

