"""The paper presets match docs/design.md §3 (sizes, counts, endpoints, optimum ranges)."""

from __future__ import annotations

import numpy as np
import pytest

from planners.errors import PlanningError
from planners.formats.presets import PRESET_NAMES, get_preset, preset_info


@pytest.mark.parametrize(
    ("name", "w", "h", "blocked", "start", "goal"),
    [("paper-env1", 23, 31, 76, (1, 1), (22, 30)), ("paper-env2", 20, 20, 94, (1, 1), (7, 6))],
)
def test_open_presets_have_the_papers_numbers(name, w, h, blocked, start, goal):
    p = get_preset(name)
    assert (p.width, p.height) == (w, h)
    assert int(p.grid.sum()) == blocked
    assert p.start == start and p.goal == goal
    assert p.geometry.connected(p.start, p.goal)


def test_optima_lie_in_the_ranges_of_design_md():
    env1, env2 = preset_info("paper-env1"), preset_info("paper-env2")
    assert 35.81 <= env1.exact_length <= 36.68
    assert 16 <= env2.exact_length <= 19


@pytest.mark.parametrize("name", ["paper-env1-closed", "paper-env2-closed"])
def test_closed_presets_wall_in_the_goal(name):
    closed = get_preset(name)
    open_ = get_preset(name.removesuffix("-closed"))
    assert closed.start == open_.start and closed.goal == open_.goal
    assert not closed.geometry.connected(closed.start, closed.goal)
    # only cells next to the goal were added
    added = np.argwhere(closed.grid & ~open_.grid)
    assert len(added) > 0
    assert (np.abs(added[:, ::-1] - np.array(closed.goal)).max(axis=1) == 1).all()


def test_all_presets_load_and_unknown_is_refused():
    for name in PRESET_NAMES:
        assert get_preset(name).name == name
    with pytest.raises(PlanningError) as info:
        get_preset("paper-env9")
    assert info.value.code == "invalid_parameter"
