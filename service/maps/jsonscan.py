"""A JSON request body parsed as it arrives, its map arrays read by numpy on the way.

:class:`BodyParser` walks the body's structure (objects, keys, strings) with regular
expressions and copies everything to a side text, except the arrays at the map paths
(``grid``, ``map.grid``, ``occupancy_grid.data``, ``map.occupancy_grid.data``): those go to
:class:`~service.maps.jsonarrays.ArrayReader` and leave a placeholder. At the end
``json.loads`` reads the side text (small: a request's other fields) and the placeholders
are replaced by the arrays. So the memory a body takes is its map at a byte a cell plus
its other fields, whatever the body's size, and an oversized map is refused while it is
still arriving.

The other fields together may take at most ``other_bytes`` (413 ``body_too_large`` past
it), except a MovingAI ``text``, which is a map too (bounded by the body limits).
"""

from __future__ import annotations

import json
import re
import secrets
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from ..errors import BodyTooLarge

__all__ = ["MAP_ARRAYS", "MAX_DEPTH", "MAX_TOKEN_BYTES", "BodyParser", "Budget", "Capture"]

MAX_DEPTH = 1000
"""Nesting refused as too deep (``json.loads`` stops near the same depth)."""
MAX_TOKEN_BYTES = 4096
"""Longest number or literal read inside a map array."""
MAP_ARRAYS: dict[tuple[str, ...], Literal["grid", "data"]] = {
    ("grid",): "grid",
    ("map", "grid"): "grid",
    ("occupancy_grid", "data"): "data",
    ("map", "occupancy_grid", "data"): "data",
}
MAP_TEXTS = frozenset({("text",), ("map", "text")})
"""Strings that are maps (MovingAI text): not counted as other fields."""

_STRING_BODY = re.compile(rb'(?:[^"\\]++|\\.)*+', re.DOTALL)
_OUTSIDE_VALUE = re.compile(rb'[^"\[\]{}]*+')
_OUTSIDE = re.compile(rb'[^"\[\]{}:,]*+')
_WS = b" \t\n\r"


class Budget:
    """Bytes the body's other fields may still take; ``BodyTooLarge`` past them."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.used = 0

    def spend(self, n: int) -> None:
        self.used += n
        if self.used > self.limit:
            raise BodyTooLarge(
                f"the request's fields other than the map take more than {self.limit} bytes",
                details={"limit": self.limit},
            )


class Capture:
    """The raw text of one string or object (found inside a map array), fed in pieces."""

    def __init__(self, budget: Budget, where: int, max_depth: int) -> None:
        self.budget = budget
        self.where = where
        self.max_depth = max_depth
        self.parts: list[bytes] = []
        self.depth = 0
        self.in_string = False
        self.done = False

    def feed(self, buf: bytes | bytearray, pos: int) -> int:
        """Take bytes from ``buf[pos:]`` up to the value's end; returns where it stopped."""
        start, end = pos, len(buf)
        while pos < end and not self.done:
            if self.in_string:
                pos = _STRING_BODY.match(buf, pos).end()  # type: ignore[union-attr]
                if pos >= end or buf[pos] != 0x22:  # the end, or a backslash whose escape is not here yet
                    break
                pos += 1
                self.in_string = False
                self.done = self.depth == 0
                continue
            pos = _OUTSIDE_VALUE.match(buf, pos).end()  # type: ignore[union-attr]
            if pos >= end:
                break
            c = buf[pos]
            pos += 1
            if c == 0x22:
                self.in_string = True
            elif c in b"[{":
                self.depth += 1
                if self.depth > self.max_depth:
                    raise RecursionError("maximum recursion depth exceeded while decoding a JSON value")
            else:
                self.depth -= 1
                self.done = self.depth <= 0
        self.budget.spend(pos - start)
        self.parts.append(bytes(buf[start:pos]))
        return pos

    def value(self) -> Any:
        """The value the text stands for (``JSONDecodeError`` if it is not JSON)."""
        text = b"".join(self.parts).decode("utf-8")
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise json.JSONDecodeError(exc.msg, "", self.where + exc.pos) from None


@dataclass
class _Frame:
    is_object: bool
    path: tuple[str, ...] | None  # the keys from the root, while every container on the way is an object
    state: str = "key"  # objects: key, colon, value, comma
    key: str | None = None


class BodyParser:
    """Feed a JSON body in pieces (:meth:`feed`), then :meth:`finish` for the value.

    ``accepts`` says whether pydantic takes a Python value as a grid cell (for spellings the
    numpy pass does not know). Raises ``json.JSONDecodeError`` / ``RecursionError`` for text
    ``json.loads`` would refuse, ``MapTooLarge`` and ``BodyTooLarge`` as soon as they apply.
    """

    def __init__(self, *, max_cells: int, accepts: Callable[[Any], bool], other_bytes: int) -> None:
        from .jsonarrays import ArrayReader

        self._reader_cls = ArrayReader
        self.max_cells = max_cells
        self.accepts = accepts
        self.budget = Budget(other_bytes)
        self.buf = b""
        self.base = 0  # body offset of buf[0]
        self.out: list[bytes] = []
        self.stack: list[_Frame] = []
        self.in_string = False
        self.string_counted = True
        self.key_parts: list[bytes] | None = None
        self.reader: Any = None
        self.reader_path: tuple[str, ...] = ()
        self.arrays: dict[str, tuple[tuple[str, ...], Any]] = {}
        self.cells = 0
        self._tag = secrets.token_hex(8)

    def feed(self, chunk: bytes) -> None:
        self.buf = self.buf + chunk if self.buf else bytes(chunk)
        pos = self._run(self.buf, final=False)
        self.base += pos
        self.buf = self.buf[pos:]

    def finish(self) -> Any:
        """The body's value, map arrays in place (numpy arrays, or their faults)."""
        if self.buf:
            pos = self._run(self.buf, final=True)
            if pos < len(self.buf):  # an unfinished string or token: json.loads says where
                self._emit(self.buf[pos:])
        self.buf = b""
        text = b"".join(self.out)
        self.out.clear()
        value = json.loads(text)
        for placeholder, (path, array) in self.arrays.items():
            holder = value
            for key in path[:-1]:
                holder = holder.get(key) if isinstance(holder, dict) else None
            if isinstance(holder, dict) and holder.get(path[-1]) == placeholder:
                holder[path[-1]] = array
        self.arrays.clear()
        return value

    # -- the walk ---------------------------------------------------------------------------

    def _emit(self, piece: bytes, counted: bool = True) -> None:
        if counted:
            self.budget.spend(len(piece))
        self.out.append(piece)

    def _run(self, buf: bytes, final: bool) -> int:
        pos, end = 0, len(buf)
        while pos < end:
            if self.reader is not None:
                pos = self.reader.feed(buf, pos, self.base, final)
                if not self.reader.done:
                    return pos
                self._array_done()
                continue
            if self.in_string:
                stop = _STRING_BODY.match(buf, pos).end()  # type: ignore[union-attr]
                if stop > pos:
                    self._emit(buf[pos:stop], self.string_counted)
                    if self.key_parts is not None:
                        self.key_parts.append(buf[pos:stop])
                pos = stop
                if pos >= end or buf[pos] != 0x22:
                    return pos
                self._emit(b'"', self.string_counted)
                pos += 1
                self.in_string = False
                if self.key_parts is not None:
                    self._key_done()
                continue
            stop = _OUTSIDE.match(buf, pos).end()  # type: ignore[union-attr]
            if stop > pos:
                span = buf[pos:stop]
                self._emit(span)
                if span.strip(_WS):
                    self._value_seen()
            pos = stop
            if pos >= end:
                return pos
            pos = self._structural(buf, pos)
        return pos

    def _structural(self, buf: bytes, pos: int) -> int:
        c = buf[pos]
        top = self.stack[-1] if self.stack else None
        if c == 0x22:  # "
            self.in_string = True
            self.string_counted = True
            if top is not None and top.is_object and top.state == "key":
                self.key_parts = []
            elif top is not None and top.is_object and top.state == "value":
                if top.path is not None and (*top.path, top.key or "") in MAP_TEXTS:
                    self.string_counted = False
                top.state = "comma"
            self._emit(b'"', self.string_counted)
            return pos + 1
        if c == 0x5B and top is not None and top.is_object and top.state == "value" and top.path is not None:  # [
            array_path = (*top.path, top.key or "")
            kind = MAP_ARRAYS.get(array_path)
            if kind is not None:
                top.state = "comma"
                self.reader_path = array_path
                self.reader = self._reader_cls(
                    kind,
                    max_cells=self.max_cells,
                    accepts=self.accepts,
                    depth=len(self.stack),
                    budget=self.budget,
                    cells_before=self.cells,
                )
                return pos  # the reader starts at the '['
        self._emit(buf[pos : pos + 1])
        if c in b"{[":
            if len(self.stack) >= MAX_DEPTH:
                raise RecursionError("maximum recursion depth exceeded while decoding a JSON body")
            path: tuple[str, ...] | None = None
            if top is None:
                path = ()
            elif top.is_object and top.state == "value" and top.path is not None:
                path = (*top.path, top.key or "")
            self._value_seen()
            self.stack.append(_Frame(c == 0x7B, path if c == 0x7B else None))
        elif c in b"}]":
            if self.stack:
                self.stack.pop()
        elif top is not None and top.is_object:
            if c == 0x3A and top.state == "colon":  # :
                top.state = "value"
            elif c == 0x2C and top.state == "comma":  # ,
                top.state = "key"
        return pos + 1

    def _value_seen(self) -> None:
        top = self.stack[-1] if self.stack else None
        if top is not None and top.is_object and top.state == "value":
            top.state = "comma"

    def _key_done(self) -> None:
        parts, self.key_parts = self.key_parts or [], None
        top = self.stack[-1]
        top.state = "colon"
        raw = b"".join(parts)
        top.key = None
        if len(raw) <= 256:
            try:
                key = json.loads(b'"' + raw + b'"')
            except ValueError:
                key = None  # json.loads of the whole text refuses it later
            top.key = key if isinstance(key, str) else None

    def _array_done(self) -> None:
        reader, self.reader = self.reader, None
        placeholder = f"\u0000{self._tag}:{len(self.arrays)}"
        self._emit(json.dumps(placeholder).encode(), counted=False)
        self.arrays[placeholder] = (self.reader_path, reader.result())
        self.cells += reader.cells
