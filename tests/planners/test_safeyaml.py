"""planners.formats.safeyaml: plain map YAML reads as ``yaml.safe_load`` does; bombs are refused fast."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from planners.errors import InvalidMap
from planners.formats import safeyaml

ROS = Path(__file__).resolve().parents[3] / "shared" / "data" / "ros"
REAL = sorted(ROS.glob("*/*.yaml")) if ROS.is_dir() else []

PLAIN = [
    "resolution: 0.05\norigin: [-10.0, -10.0, 0.0]\nimage: map.pgm\nnegate: 0\n",
    "a: 'it''s'\nb: [1, \"]\", [2, {c: 3}]]  # a comment [[[\n",
    "base: &b {x: 1}\nderived: {<<: *b, y: 2}\nlist: [*b, *b]\n",
    "",
]


def laughs(levels: int) -> str:
    """The "billion laughs": level k holds nine aliases of level k-1 (9**levels strings)."""
    lines = ['l0: &l0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"l{i}: &l{i} [" + ",".join([f"*l{i - 1}"] * 9) + "]" for i in range(1, levels)]
    lines += [f"resolution: *l{levels - 1}", "origin: [0, 0, 0]"]
    return "\n".join(lines)


@pytest.mark.parametrize("text", PLAIN + [p.read_text() for p in REAL])
def test_plain_yaml_reads_like_safe_load(text: str) -> None:
    assert safeyaml.load(text) == yaml.safe_load(text)
    assert safeyaml.load(text.encode()) == yaml.safe_load(text)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (laughs(8), "expands"),
        (laughs(9), "expands"),
        ("a: &a [*a]\n", "expands"),  # an alias inside its own anchor
        ("[" * 1000 + "]" * 1000, "nested deeper"),
        ("{a: " * 1000 + "1" + "}" * 1000, "nested deeper"),
        ("- " * 1000 + "x", "nested deeper"),
        ('[ "]" ' * 40, "nested deeper"),  # quoted brackets do not hide the depth
        ("resolution: " + "9" * 5000, "cannot be read"),  # over Python's int-string limit
        ("x: " + "y" * 20_000, "bytes"),
        ("!!python/object/apply:os.system ['true']", "not valid YAML"),
        ("a: [1, 2", "not valid YAML"),
        (b"a: \xff\xfe", "UTF-8"),
    ],
    ids=["laughs-8", "laughs-9", "self-alias", "flow-1000", "map-1000", "block-1000", "quoted-brackets",
         "huge-int", "too-long", "python-tag", "unclosed", "not-utf8"],
)
def test_hostile_yaml_is_invalid_map(text: str | bytes, words: str) -> None:
    with pytest.raises(InvalidMap, match=words) as info:
        safeyaml.load(text)
    assert len(info.value.message) < 500


def test_limits_are_parameters() -> None:
    doc = "a: [[[1]]]\n"
    assert safeyaml.load(doc, max_depth=4) == {"a": [[[1]]]}
    with pytest.raises(InvalidMap, match="nested deeper than 3"):
        safeyaml.load(doc, max_depth=3)
    with pytest.raises(InvalidMap, match="expands"):
        safeyaml.load("a: &a [1, 2, 3]\nb: [*a, *a, *a]\n", max_expanded=12)
