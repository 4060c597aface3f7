"""JSON bodies of the map routes, read as they arrive and parsed off the event loop.

FastAPI's own reading holds the whole body, runs ``json.loads`` on the event loop and then
has pydantic check every cell of a grid there too: seconds for a 4096² map, minutes and
gigabytes for a gzip bomb, with every other request waiting. :class:`StreamedJsonRoute`
(the route class of the routers that take maps) reads the body first, a piece at a time,
feeding :class:`~service.maps.jsonscan.BodyParser` in a thread, so:

* a grid or OccupancyGrid ``data`` past ``GRIDPLAN_MAX_CELLS`` is 413 ``map_too_large``
  while the body is still arriving, and fields other than the map past
  :data:`~service.settings.OTHER_FIELDS_BYTES` are 413 ``body_too_large``;
* FastAPI then gets the parsed value (grids as numpy arrays, validated by the schema in
  constant time), and text ``json.loads`` would refuse raises what it would have raised,
  so malformed and too-deep bodies keep their codes.

Bodies in an encoding other than UTF-8 (JSON allows UTF-16 and 32) are read whole and
parsed with ``json.loads``, still in a thread.
"""

from __future__ import annotations

import email.message
import json
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

from fastapi import Request, Response, params
from fastapi.concurrency import run_in_threadpool
from fastapi.routing import APIRoute
from starlette.types import Receive

from planners import PlanningError

from ..errors import ApiError, MalformedBody
from ..guards.fairness import rate_limit
from ..guards.gzipbody import discard
from ..maps.jsonscan import BodyParser
from ..settings import OTHER_FIELDS_BYTES
from .schemas import cell_accepts

__all__ = ["ParsedJsonRequest", "StreamedJsonRoute", "SubmitJsonRoute", "read_json"]

SMALL_BODY_BYTES = 16 * 1024
"""A body that comes whole in one piece of at most this many bytes is parsed on the event loop:
tens of microseconds, less than the two thread hops that keep a large body's parsing off it."""

STREAMED = b"<streamed: see service.api.bodyroute>"
"""What :meth:`ParsedJsonRequest.body` gives for a non-empty body: FastAPI only asks whether one came."""


@dataclass(frozen=True)
class JsonBody:
    """What reading a JSON body gave: its value, or the error ``json.loads`` would have raised."""

    empty: bool = False
    value: Any = None
    error: BaseException | None = None


class ParsedJsonRequest(Request):
    """A request whose JSON body :func:`read_json` has read already."""

    def __init__(self, request: Request, body: JsonBody) -> None:
        super().__init__(request.scope, request.receive)
        self._parsed = body

    async def body(self) -> bytes:
        return b"" if self._parsed.empty else STREAMED

    async def json(self) -> Any:
        if self._parsed.error is not None:
            raise self._parsed.error
        return self._parsed.value


def is_json(content_type: str | None) -> bool:
    """The content types FastAPI parses as JSON (``application/json``, ``application/*+json``)."""
    if not content_type:
        return False
    message = email.message.Message()
    message["content-type"] = content_type
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (subtype == "json" or subtype.endswith("+json"))


def _no_map_arrays(data: bytes, other_bytes: int) -> bool:
    """Whether :class:`BodyParser` would only hand ``data`` to ``json.loads``: UTF-8 without a
    BOM, within ``other_bytes``, and no key that could name a map array (no ``"grid"`` or
    ``"data"`` anywhere, and no escape that could spell one). Then ``json.loads`` alone gives
    the same value or error, at a few percent of the scan's cost (7 µs against 0.2 ms)."""
    return (
        len(data) <= other_bytes
        and not data.startswith(b"\xef\xbb\xbf")
        and b"\\" not in data
        and b'"grid"' not in data
        and b'"data"' not in data
    )


async def read_json(receive: Receive, *, max_cells: int, other_bytes: int = OTHER_FIELDS_BYTES) -> JsonBody:
    """Read and parse a JSON body off the event loop. ``MapTooLarge`` and ``BodyTooLarge``
    are raised as soon as they apply (after the rest of the body has been dropped)."""
    parser: BodyParser | None = None  # made when needed (50 µs: a plan by map id needs none)
    seen = False
    whole: list[bytes] | None = None  # not UTF-8: kept for json.loads
    more = True
    try:
        while more:
            message = await receive()
            if message["type"] != "http.request":
                more = False
                raise MalformedBody("the client disconnected before the body ended")
            more = bool(message.get("more_body", False))
            data = message.get("body", b"")
            if not data:
                continue
            first = not seen
            if first and json.detect_encoding(data[:4]) not in ("utf-8", "utf-8-sig"):
                whole = []
            seen = True
            if whole is not None:
                whole.append(data)
            elif first and not more and len(data) <= SMALL_BODY_BYTES:
                if _no_map_arrays(data, other_bytes):  # a plan by map id or preset: what json.loads reads
                    return JsonBody(value=json.loads(data))
                parser = BodyParser(max_cells=max_cells, accepts=cell_accepts, other_bytes=other_bytes)
                parser.feed(data)  # all of a small body at once: on the loop (a thread hop costs more)
                return JsonBody(value=parser.finish())
            else:  # each piece at once: a client that stops sending must not hold back what came
                if parser is None:
                    parser = BodyParser(max_cells=max_cells, accepts=cell_accepts, other_bytes=other_bytes)
                await run_in_threadpool(parser.feed, data)
        if not seen:
            return JsonBody(empty=True)
        if whole is not None:
            return JsonBody(value=await run_in_threadpool(json.loads, b"".join(whole)))
        assert parser is not None
        return JsonBody(value=await run_in_threadpool(parser.finish))
    except (PlanningError, ApiError):
        if more:
            await discard(receive)
        raise
    except (ValueError, RecursionError) as exc:  # JSONDecodeError and kin: FastAPI answers them as for json.loads
        if more:
            await discard(receive)
        return JsonBody(error=exc)


class StreamedJsonRoute(APIRoute):
    """A route whose JSON body is read by :func:`read_json` before FastAPI handles the request."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handle = super().get_route_handler()
        if self.body_field is None or isinstance(self.body_field.field_info, params.Form):
            return handle  # no body, or a form (multipart uploads stream through Starlette's parser)

        async def read_then_handle(request: Request) -> Response:
            self.before_body(request)
            if is_json(request.headers.get("content-type")):
                settings = request.app.state.gridplan.settings
                body = await read_json(request.receive, max_cells=settings.max_cells)
                request = ParsedJsonRequest(request, body)
            return await handle(request)

        return read_then_handle

    def before_body(self, request: Request) -> None:
        """What a route checks from the headers alone, before its body is read (nothing here)."""


class SubmitJsonRoute(StreamedJsonRoute):
    """A route that submits work: its key's rate is taken before the body is read, so a
    client over its rate costs no parsing (a map too large to accept is still 429)."""

    def before_body(self, request: Request) -> None:
        caller = (request.scope.get("state") or {}).get("caller")
        if caller is not None:  # None: a key was not needed (the route's own dependency decides)
            rate_limit(request.app.state.gridplan, caller)
