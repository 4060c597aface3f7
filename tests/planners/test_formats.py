"""Map formats against hand-made maps (the expected grids are written out by hand)."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from PIL import Image

from planners.errors import InvalidMap, MapTooLarge
from planners.formats.maps import parse_image, parse_movingai, parse_occupancy_grid, parse_ros_map

# A 3 x 2 world, drawn as seen from above (top row = highest y):
#   y=1:  . # .
#   y=0:  . . #      <- the row at the origin
DRAWN_TOP_FIRST = [[0, 1, 0], [0, 0, 1]]
EXPECTED_Y_UP = [[0, 0, 1], [0, 1, 0]]  # grid[y][x], row 0 at the origin


def _png(pixels: list[list[int]], mode: str = "L", fmt: str = "PNG") -> bytes:
    img = Image.fromarray(np.asarray(pixels, dtype=np.uint8), mode=mode)
    buf = io.BytesIO()
    img.save(buf, format=fmt)
    return buf.getvalue()


def _occ_msg(data, width=3, height=2, **info):
    return {"info": {"width": width, "height": height, "resolution": 0.5, **info}, "data": data}


def test_occupancy_grid_rows_go_up_from_origin():
    # data row 0 is y=0 (at the origin): ". . #" then ". # ."
    m = parse_occupancy_grid(_occ_msg([0, 0, 100, 0, 100, 0], origin=[1.0, 2.0, 0.0]))
    assert m.grid.astype(int).tolist() == EXPECTED_Y_UP
    assert m.resolution == 0.5 and m.origin == (1.0, 2.0, 0.0)
    # cell (2, 0) centre: x = 1 + 2.5 * 0.5, y = 2 + 0.5 * 0.5
    assert m.to_world([[2, 0]]).tolist() == [[2.25, 2.25]]


def test_image_and_occupancy_grid_agree_after_flip():
    yaml_text = (
        "image: m.png\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    png = _png([[255 * (1 - v) for v in row] for row in DRAWN_TOP_FIRST])  # black = occupied
    from_image = parse_ros_map(yaml_text, png)
    from_msg = parse_occupancy_grid(_occ_msg([0, 0, 100, 0, 100, 0], origin=[1.0, 2.0, 0.0]))
    assert from_image.grid.astype(int).tolist() == EXPECTED_Y_UP
    assert np.array_equal(from_image.grid, from_msg.grid)
    # the free cell at world (1.25, 2.75) (top-left as drawn) is grid (0, 1) in both
    assert from_image.to_world([[0, 1]]).tolist() == [[1.25, 2.75]]
    assert not from_image.grid[1, 0]


def test_pose_origin_with_yaw():
    quarter = {
        "position": {"x": 0.0, "y": 0.0},
        "orientation": {"z": math.sin(math.pi / 4), "w": math.cos(math.pi / 4)},
    }
    m = parse_occupancy_grid(_occ_msg([0] * 6, origin=quarter))
    assert m.origin[2] == pytest.approx(math.pi / 2)
    # (x, y) = (0, 0) -> offset (0.25, 0.25) rotated by 90 degrees -> (-0.25, 0.25)
    assert m.to_world([[0, 0]])[0] == pytest.approx([-0.25, 0.25])


def test_unknown_and_threshold():
    msg = _occ_msg([-1, 49, 50, 0, 0, 0])
    assert parse_occupancy_grid(msg).grid[0].tolist() == [True, False, True]
    assert parse_occupancy_grid(msg, unknown_blocked=False).grid[0].tolist() == [False, False, True]
    assert parse_occupancy_grid(msg, threshold=40).grid[0].tolist() == [True, True, True]


@pytest.mark.parametrize(
    "msg",
    [
        [],
        {"data": [0]},
        {"info": {"width": 2, "height": 1, "resolution": 1.0}, "data": [0]},  # too few values
        {"info": {"width": 1, "height": 1, "resolution": 1.0}, "data": [101]},
        {"info": {"width": 1, "height": 1, "resolution": 1.0}, "data": [-2]},
        {"info": {"width": 1, "height": 1, "resolution": 1.0}, "data": ["0"]},
        {"info": {"width": 1, "height": 1, "resolution": 0.0}, "data": [0]},
        {"info": {"width": 1, "height": 1, "resolution": float("nan")}, "data": [0]},
        {"info": {"width": 0, "height": 1, "resolution": 1.0}, "data": []},
        {"info": {"width": 1, "height": 1, "resolution": 1.0, "origin": "here"}, "data": [0]},
    ],
)
def test_malformed_occupancy_grid(msg):
    with pytest.raises(InvalidMap) as e:
        parse_occupancy_grid(msg)
    assert e.value.code == "invalid_map"


def test_occupancy_grid_too_large():
    with pytest.raises(MapTooLarge):
        parse_occupancy_grid(_occ_msg([0] * 6), max_cells=5)


def _yaml(**kw):
    base = {
        "image": "m.pgm",
        "resolution": 0.1,
        "origin": "[0.0, 0.0, 0.0]",
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    base.update(kw)
    return "".join(f"{k}: {v}\n" for k, v in base.items())


def test_pgm_negate():
    # one row: pixel 0 (black), 128, 255 (white); PGM (P5) through Pillow
    pgm = _png([[0, 128, 255]], fmt="PPM")  # Pillow writes an L image as PGM P5
    assert pgm.startswith(b"P5")
    # negate 0: p = (255 - v)/255 -> 1.0 occupied, 0.498 unknown, 0.0 free
    normal = parse_ros_map(_yaml(negate=0), pgm, unknown_blocked=False)
    assert normal.grid.tolist() == [[True, False, False]]
    # negate 1: p = v/255 -> 0.0 free, 0.502 unknown, 1.0 occupied
    neg = parse_ros_map(_yaml(negate=1), pgm, unknown_blocked=False)
    assert neg.grid.tolist() == [[False, False, True]]
    assert parse_ros_map(_yaml(negate=1), pgm).grid.tolist() == [[False, True, True]]  # unknown blocked


def test_trinary_and_scale_modes():
    # p = (255 - v)/255 for v = 255, 200, 130, 100, 0: 0.0, 0.216, 0.490, 0.608, 1.0
    img = _png([[255, 200, 130, 100, 0]])
    tri = parse_ros_map(_yaml(mode="trinary"), img, unknown_blocked=False, threshold=50)
    assert tri.grid.tolist() == [[False, False, False, False, True]]
    tri_u = parse_ros_map(_yaml(mode="trinary"), img)
    assert tri_u.grid.tolist() == [[False, True, True, True, True]]
    # scale: 99 (p - 0.196)/(0.65 - 0.196) -> 4, 64, 90 for the middle three; threshold 50
    sc = parse_ros_map(_yaml(mode="scale"), img, threshold=50)
    assert sc.grid.tolist() == [[False, False, True, True, True]]
    sc70 = parse_ros_map(_yaml(mode="scale"), img, threshold=70)
    assert sc70.grid.tolist() == [[False, False, False, True, True]]


def test_the_readers_keep_the_occupancy_values_in_grid_rows():
    """What a Nav2 speed filter reads: the values themselves, in grid rows (row 0 at the origin)."""
    img = _png([[255, 200, 130, 100, 0], [0, 0, 0, 0, 0]])  # the image's top row is the map's highest
    sc = parse_ros_map(_yaml(mode="scale"), img)
    assert sc.occupancy is not None and sc.occupancy.tolist() == [[100] * 5, [0, 4, 64, 90, 100]]
    assert parse_ros_map(_yaml(mode="raw"), _png([[0, 49, 255]])).occupancy.tolist() == [[0, 49, -1]]
    msg = {"info": {"width": 3, "height": 2, "resolution": 0.1}, "data": [0, -1, 100, 7, 8, 9]}
    assert parse_occupancy_grid(msg).occupancy.tolist() == [[0, -1, 100], [7, 8, 9]]


def test_scale_mode_transparent_is_unknown():
    rgba = Image.fromarray(np.array([[[255, 255, 255, 255], [255, 255, 255, 0]]], dtype=np.uint8), mode="RGBA")
    buf = io.BytesIO()
    rgba.save(buf, format="PNG")
    m = parse_ros_map(_yaml(mode="scale"), buf.getvalue())
    assert m.grid.tolist() == [[False, True]]


def test_raw_mode():
    img = _png([[0, 49, 50, 255]])
    m = parse_ros_map(_yaml(mode="raw"), img, unknown_blocked=False)
    assert m.grid.tolist() == [[False, False, True, False]]


@pytest.mark.parametrize(
    "yaml_text",
    [
        "resolution: [oops\n",  # not YAML
        "- a\n- b\n",  # not a mapping
        _yaml(resolution=-1),
        _yaml(mode="fancy"),
        _yaml(negate=2),
        _yaml(occupied_thresh=0.1),  # below free_thresh
        "image: m.png\nresolution: 0.1\n",  # no origin
        _yaml(origin="[a, b, c]"),
    ],
)
def test_malformed_yaml(yaml_text):
    with pytest.raises(InvalidMap):
        parse_ros_map(yaml_text, _png([[255]]))


@pytest.mark.parametrize("data", [b"", b"not an image", _png([[0, 255]])[:20]])
def test_malformed_image(data):
    with pytest.raises(InvalidMap):
        parse_image(data)
    with pytest.raises(InvalidMap):
        parse_ros_map(_yaml(), data)


def test_plain_image_dark_is_blocked_top_row_first():
    m = parse_image(_png([[0, 255], [255, 90]]))
    assert m.grid.tolist() == [[True, False], [False, True]]
    assert parse_image(_png([[0, 255], [255, 90]]), threshold=0.3).grid.tolist() == [[True, False], [False, False]]
    assert not m.has_frame


def test_image_too_large():
    with pytest.raises(MapTooLarge):
        parse_image(_png([[0] * 10] * 10), max_cells=99)


def test_movingai():
    m = parse_movingai("type octile\nheight 2\nwidth 3\nmap\n.@.\nG.T\n")
    assert m.grid.astype(int).tolist() == [[0, 1, 0], [0, 0, 1]]
    with pytest.raises(InvalidMap):
        parse_movingai("type octile\nheight 2\nwidth 3\nmap\n.@.\n")


def test_world_to_grid_inverts_grid_to_world_with_yaw() -> None:
    import math

    from planners.formats.maps import grid_to_world, world_to_grid

    # origin (1, 2) turned a quarter left, 0.5 m cells: grid (0, 0)'s centre is (0.25, 0.25) m
    # along the map's axes, i.e. (-0.25, 0.25) in the world after the turn
    origin = (1.0, 2.0, math.pi / 2)
    assert grid_to_world([(0, 0)], 0.5, origin)[0] == pytest.approx((0.75, 2.25))
    assert grid_to_world([(2, 0)], 0.5, origin)[0] == pytest.approx((0.75, 3.25))  # +x of the map is +y of the world
    assert world_to_grid([(0.75, 2.25), (0.75, 3.25)], 0.5, origin) == pytest.approx(np.array([[0, 0], [2, 0]]))
    pts = np.random.default_rng(0).uniform(-5, 5, size=(20, 2))
    back = world_to_grid(grid_to_world(pts, 0.05, (-3.0, 4.0, 0.7)), 0.05, (-3.0, 4.0, 0.7))
    assert back == pytest.approx(pts)
