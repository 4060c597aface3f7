"""YAML for untrusted input: ``yaml.safe_load`` with limits on size, depth and alias expansion.

``safe_load`` alone builds no arbitrary objects, but it still lets a 300-byte file of
nested aliases (a "billion laughs") stand for hundreds of millions of values, which the
first ``repr`` or walk of the result then expands, and a document nested 1000 deep
overflows the composer's recursion. A map_server YAML is a dozen flat keys, so the
limits below are generous for it and tight for an attack. The document is composed into
nodes first (aliases are shared nodes there, so this is cheap), its expanded size counted
once per distinct node, and only a document within the limits is built into Python values.
"""

from __future__ import annotations

from typing import Any

from ..errors import InvalidMap

__all__ = ["MAX_DEPTH", "MAX_EXPANDED", "MAX_TEXT_BYTES", "load"]

MAX_TEXT_BYTES = 16 * 1024
"""Largest YAML text accepted, in bytes (a map_server YAML is a few hundred)."""
MAX_DEPTH = 32
"""Deepest nesting of collections accepted."""
MAX_EXPANDED = 100_000
"""Largest document once every alias is expanded: nodes plus characters of scalars."""


def load(
    text: str | bytes,
    *,
    max_bytes: int = MAX_TEXT_BYTES,
    max_depth: int = MAX_DEPTH,
    max_expanded: int = MAX_EXPANDED,
) -> Any:
    """Parse one YAML document of plain data (like ``yaml.safe_load``), or raise ``InvalidMap``."""
    import yaml

    size = len(text.encode("utf-8", "replace") if isinstance(text, str) else text)
    if size > max_bytes:
        raise InvalidMap(f"map YAML is {size} bytes, the limit is {max_bytes}")
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise InvalidMap("map YAML must be UTF-8 text") from None
    if _flow_depth(text) > max_depth:  # PyYAML's scanner is slow on deep flow nesting: refuse it unread
        raise InvalidMap(f"map YAML is nested deeper than {max_depth} levels")
    loader = _loader(yaml, max_depth)(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        weight = _expanded(node, max_expanded)
        if weight > max_expanded:
            raise InvalidMap(f"map YAML expands to more than {max_expanded} values (aliases nested too far)")
        return loader.construct_document(node)
    except yaml.YAMLError as e:
        raise InvalidMap(f"map YAML is not valid YAML: {_short(e)}") from None
    except (ValueError, OverflowError, RecursionError) as e:  # e.g. a 5000-digit integer
        raise InvalidMap(f"map YAML has a value that cannot be read: {_short(e)}") from None
    finally:
        loader.dispose()


def _short(error: Exception, limit: int = 300) -> str:
    text = str(error)
    return text if len(text) <= limit else text[:limit] + "…"


_TOKEN_START = " \t\r\n[{,:"


def _flow_depth(text: str) -> int:
    """Deepest ``[``/``{`` nesting outside quoted strings and comments, in one linear pass.

    A rough YAML lexer (a quote opens a string only where a token may start; ``#`` after a
    space starts a comment); for what it cannot tell apart it errs towards a larger depth.
    """
    depth = deepest = 0
    quote = ""
    prev = "\n"
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if quote:
            if quote == '"' and ch == "\\":
                i += 1
            elif ch == quote:
                quote = ""
        elif ch in "\"'" and prev in _TOKEN_START:
            quote = ch
        elif ch == "#" and prev in " \t\r\n":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(0, depth - 1)
        prev = ch
        i += 1
    return deepest


def _loader(yaml: Any, max_depth: int) -> Any:
    """A pure-Python ``SafeLoader`` whose composer refuses nesting deeper than ``max_depth``."""

    class DepthLimitedLoader(yaml.SafeLoader):
        _depth = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            if not self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent):
                return super().compose_node(parent, index)  # a scalar or an alias
            self._depth += 1
            try:
                if self._depth > max_depth:
                    raise InvalidMap(f"map YAML is nested deeper than {max_depth} levels")
                return super().compose_node(parent, index)
            finally:
                self._depth -= 1

    return DepthLimitedLoader


def _expanded(root: Any, limit: int) -> int:
    """Size of the document with aliases expanded, stopping just past ``limit``.

    Memoised per node object, so a chain of aliases costs its distinct nodes only. The
    depth is already bounded by the composer, so the recursion is shallow.
    """
    import yaml

    sizes: dict[int, int] = {}

    def size(node: Any) -> int:
        known = sizes.get(id(node))
        if known is not None:
            return known
        if isinstance(node, yaml.ScalarNode):
            total = 1 + len(node.value)
        else:
            sizes[id(node)] = limit + 1  # a node reached again inside itself is an endless document
            total = 1
            children = node.value if isinstance(node, yaml.SequenceNode) else [c for kv in node.value for c in kv]
            for child in children:
                total += size(child)
                if total > limit:
                    break
        sizes[id(node)] = total
        return total

    return size(root)
