"""``python -m planners plan`` prints one JSON object and exits by outcome."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

MOVINGAI = Path(__file__).resolve().parents[3] / "shared" / "data" / "movingai"


def run(*args: str) -> tuple[int, dict]:
    proc = subprocess.run([sys.executable, "-m", "planners", "plan", *args], capture_output=True, text=True, timeout=120, check=False)
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, proc.stdout + proc.stderr
    return proc.returncode, json.loads(lines[0])


def test_preset_with_astar():
    code, out = run("paper-env1", "--algorithm", "astar", "--seed", "3")
    assert code == 0
    assert out["status"] == "solved" and out["feasible"] is True and out["seed"] == 3
    assert out["path"][0] == [1.0, 1.0] and out["path"][-1] == [22.0, 30.0]
    assert out["length"] > 35.8


def test_json_map_file(tmp_path):
    f = tmp_path / "m.json"
    f.write_text(json.dumps({"grid": [[0, 0, 0], [1, 1, 0], [0, 0, 0]], "start": [0, 0], "goal": [0, 2]}))
    code, out = run(str(f), "-a", "exact")
    assert code == 0
    # around the wall's end: (0,0) -> (1.5,0.5) -> (1.5,1.5) -> (0,2)
    want = 2 * (1.5**2 + 0.5**2) ** 0.5 + 1.0
    assert out["length"] == pytest.approx(want, abs=1e-6)


@pytest.mark.skipif(not MOVINGAI.is_dir(), reason="shared MovingAI data not present")
def test_movingai_map_needs_endpoints_and_plans_with_them():
    m = str(MOVINGAI / "maze-32-32-2.map")
    code, out = run(m, "-a", "astar")
    assert code == 2 and out["error"]["code"] == "invalid_parameter"
    # first scen line: 15,2 -> 1,27, optimum 64.31370850
    code, out = run(m, "-a", "astar", "--start", "15,2", "--goal", "1,27", "--no-path")
    assert code == 0 and out["length"] == pytest.approx(64.3137085, abs=1e-3) and "path" not in out


def test_closed_environment_exits_nonzero_with_its_code():
    code, out = run("paper-env2-closed", "-a", "mpso")
    assert code == 1 and out["status"] == "closed_environment" and out["error"]["code"] == "closed_environment"


@pytest.mark.parametrize(
    ("args", "code_name"),
    [
        (("paper-env1", "--start", "5,0"), "start_blocked"),
        (("paper-env1", "--goal", "99,1"), "goal_out_of_bounds"),
        (("no-such-map",), "invalid_parameter"),
        (("paper-env1", "-p", "particles=0"), "invalid_parameter"),
        (("paper-env1", "--clearance", "-1"), "invalid_parameter"),
    ],
)
def test_bad_input_exits_2_with_a_code(args, code_name, tmp_path):
    code, out = run(*args)
    assert code == 2 and out["error"]["code"] == code_name


def test_malformed_json_file(tmp_path):
    f = tmp_path / "bad.json"
    f.write_text("{not json")
    code, out = run(str(f))
    assert code == 2 and out["error"]["code"] == "invalid_map"


def test_ros_occupancy_grid_json(tmp_path):
    # 3 x 2, row 0 is the lowest y: the blocked cell (1, 0) sits between start and goal on row 0
    msg = {"info": {"width": 3, "height": 2, "resolution": 0.05, "origin": [0, 0, 0]}, "data": [0, 100, 0, 0, 0, 0]}
    f = tmp_path / "og.json"
    f.write_text(json.dumps(msg))
    code, out = run(str(f), "-a", "exact", "--start", "0,0", "--goal", "2,0")
    assert code == 0
    assert out["length"] == pytest.approx(1 + 2 * 0.5**0.5, abs=1e-6)  # over the block; a wrong flip gives 2


def test_ros_yaml_with_its_image(tmp_path):
    from PIL import Image

    img = Image.new("L", (3, 2), 255)
    img.putpixel((1, 1), 0)  # bottom image row is the lowest y: cell (1, 0) blocked
    img.save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    code, out = run(str(tmp_path / "m.yaml"), "-a", "exact", "--start", "0,0", "--goal", "2,0")
    assert code == 0 and out["length"] == pytest.approx(1 + 2 * 0.5**0.5, abs=1e-6)  # over the block; a wrong flip gives 2
    (tmp_path / "bad.yaml").write_text("image: nowhere.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    code, out = run(str(tmp_path / "bad.yaml"), "--start", "0,0", "--goal", "2,0")
    assert code == 2 and out["error"]["code"] == "invalid_map"


def test_units_metres_on_a_ros_yaml_prints_world_path(tmp_path):
    from PIL import Image

    img = Image.new("L", (3, 2), 255)
    img.putpixel((1, 1), 0)  # cell (1, 0) blocked, as above
    img.save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    # cell (0, 0) centre is (1.05, 2.05) m, cell (2, 0) centre (1.25, 2.05) m
    code, out = run(str(tmp_path / "m.yaml"), "-a", "exact", "--units", "metres", "--start", "1.05,2.05", "--goal", "1.25,2.05")
    assert code == 0, out
    assert out["path"][0] == pytest.approx([0, 0]) and out["path"][-1] == pytest.approx([2, 0])
    assert out["world_path"][0] == pytest.approx([1.05, 2.05]) and out["world_path"][-1] == pytest.approx([1.25, 2.05])
    assert out["length_m"] == pytest.approx(0.1 * (1 + 2 * 0.5**0.5), abs=1e-7)
    # a clearance of 0.02 m is 0.2 cells
    code, out = run(str(tmp_path / "m.yaml"), "-a", "exact", "--units", "metres", "--start", "1.05,2.05",
                    "--goal", "1.25,2.05", "--clearance", "0.02")
    assert code == 0, out
    # metres on a map without a frame is refused
    code, out = run("paper-env1", "--units", "metres")
    assert code == 2 and out["error"]["code"] == "invalid_parameter"


def test_hybrid_plans_a_vehicle_checked_by_the_independent_checker(tmp_path):
    import numpy as np

    from tests.planners.vehicles_reference import reference_problems

    grid = np.zeros((40, 60), dtype=int)
    grid[0:26, 18:21] = 1
    f = tmp_path / "m.json"
    f.write_text(json.dumps({"grid": grid.tolist()}))
    code, out = run(str(f), "-a", "hybrid", "--model", "reeds_shepp", "--turning-radius", "3", "--robot-radius", "1.5",
                    "--start", "5,5,0", "--goal", "55,35,1.5")
    assert code == 0 and out["status"] == "solved" and out["algorithm"] == "hybrid", out
    assert reference_problems(grid.astype(bool), out["poses"], out["reverse"], model="reeds_shepp", radius=3.0,
                              start=(5, 5, 0), goal=(55, 35, 1.5), robot_radius=1.5) == []
    assert out["poses"][-1][2] == pytest.approx(1.5, abs=1e-6)


@pytest.mark.parametrize(
    ("args", "code_name"),
    [
        (("--start", "1,1", "--turning-radius", "2", "--robot-radius", "0.4"), "invalid_parameter"),  # no start yaw
        (("--start", "1,1,0", "--robot-radius", "0.4"), "invalid_parameter"),  # no turning radius
        (("--start", "1,1,0", "--turning-radius", "0", "--robot-radius", "0.4"), "invalid_parameter"),
        (("--start", "1,1,0", "--turning-radius", "2", "--footprint", "[[1,1],[-1,-1],[1,-1],[-1,1.5]]"), "invalid_parameter"),
        (("--start", "5,0,0", "--turning-radius", "2", "--robot-radius", "0.4"), "start_blocked"),
    ],
)
def test_hybrid_bad_input_exits_2_with_a_code(args, code_name):
    code, out = run("paper-env1", "-a", "hybrid", *args)
    assert code == 2 and out["error"]["code"] == code_name, out


def test_a_yaw_on_a_point_planner_is_refused_here():
    code, out = run("paper-env1", "-a", "astar", "--start", "1,1,0.5")
    assert code == 2 and out["error"]["code"] == "invalid_parameter"
