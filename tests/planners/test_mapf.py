"""planners.mapf: instance checks, the validator, LaCAM* and CBS against an independent reference.

The reference (``mapf_reference.py``) is a separate plain-Python checker and a brute-force
joint-state optimum for tiny instances; the benchmark instances are prefixes of the
MovingAI MAPF scen files in ``../shared/data/mapf`` (skipped without them).
"""

from __future__ import annotations

import random
import time
from pathlib import Path

import numpy as np
import pytest

from planners.errors import InvalidParameter, PlanningError
from planners.mapf import CODES, Instance, MapfInputError, costs, load_instance, parse_instance, solve, validate
from planners.mapf import api as mapf_api
from tests.planners import mapf_reference as ref

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "mapf"

needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="shared MAPF benchmark not present")


def _bench(map_name: str, agents: int, scen: int = 1) -> Instance:
    return load_instance(None, DATA / f"{map_name}-random-{scen}.scen", agents)


def _ref_check(inst: Instance, paths: list[np.ndarray]) -> list[str]:
    grid = inst.grid.tolist()
    starts = [tuple(s) for s in inst.starts.tolist()]
    goals = [tuple(g) for g in inst.goals.tolist()]
    return ref.check(grid, starts, goals, [p.tolist() for p in paths])


def _assert_sound(inst: Instance, r: mapf_api.MapfResult) -> None:
    """Valid for both validators; costs, makespan and bounds consistent."""
    assert r.paths is not None and r.stopped is None
    assert _ref_check(inst, r.paths) == []
    assert validate(inst, r.paths) == []
    goals = [tuple(g) for g in inst.goals.tolist()]
    assert r.sum_of_costs == ref.soc(goals, [p.tolist() for p in r.paths])
    assert r.sum_of_costs == int(costs(r.paths, inst.goals).sum())
    assert r.makespan == max(len(p) - 1 for p in r.paths)
    assert r.sum_of_costs >= r.sum_of_costs_lower_bound
    assert r.makespan >= r.makespan_lower_bound


# ------------------------------------------------------------------ instance checks

OPEN3 = np.zeros((3, 3), dtype=bool)


@pytest.mark.parametrize(
    ("starts", "goals", "grid", "code"),
    [
        ([[3, 0]], [[0, 0]], OPEN3, "start_out_of_bounds"),
        ([[0, 0]], [[0, -1]], OPEN3, "goal_out_of_bounds"),
        ([[1, 1]], [[0, 0]], np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], bool), "start_blocked"),
        ([[0, 0]], [[1, 1]], np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], bool), "goal_blocked"),
        ([[0, 0], [0, 0]], [[1, 0], [2, 0]], OPEN3, "duplicate_start"),
        ([[0, 0], [1, 0]], [[2, 2], [2, 2]], OPEN3, "duplicate_goal"),
        ([[0, 0], [1, 0], [0, 0]], [[1, 0], [0, 0], [1, 0]], np.array([[0, 0, 1]], bool), "too_many_agents"),
        ([[0, 0]], [[2, 0]], np.array([[0, 1, 0]], bool), "goal_unreachable"),
        ([[0, 0]], [[1, 0], [2, 0]], OPEN3, "invalid_instance"),
        ([[0.5, 0]], [[1, 0]], OPEN3, "invalid_instance"),
        ([], [], OPEN3, "invalid_instance"),
    ],
)
def test_bad_instances_are_refused_with_their_code(starts, goals, grid, code):
    with pytest.raises(MapfInputError) as exc:
        Instance.create(grid, starts, goals)
    assert exc.value.code == code and code in CODES
    assert isinstance(exc.value, PlanningError)
    assert exc.value.to_dict()["code"] == code


def test_error_details_name_the_agents_and_cell():
    with pytest.raises(MapfInputError) as exc:
        Instance.create(OPEN3, [[0, 0], [1, 1], [2, 2]], [[0, 1], [2, 0], [0, 1]])
    assert exc.value.details == {"agent": 2, "other": 0, "cell": [0, 1]}
    with pytest.raises(MapfInputError) as exc:
        Instance.create(np.array([[0, 1, 0]], bool), [[0, 0]], [[2, 0]])
    assert exc.value.details["agent"] == 0 and exc.value.details["cell"] == [2, 0]


def test_movingai_text_loader_takes_the_first_n_lines():
    map_text = "type octile\nheight 2\nwidth 3\nmap\n.@.\nG.T\n"
    scen = "version 1\n0\tm.map\t3\t2\t0\t0\t1\t1\t2\n0\tm.map\t3\t2\t1\t1\t0\t0\t2\n0\tm.map\t3\t2\t2\t0\t0\t1\t9\n"
    inst = parse_instance(map_text, scen, 2)
    assert inst.n_agents == 2 and inst.starts.tolist() == [[0, 0], [1, 1]] and inst.goals.tolist() == [[1, 1], [0, 0]]
    assert inst.grid.tolist() == [[False, True, False], [False, False, True]]
    assert inst.sum_of_costs_lower_bound == 4 and inst.makespan_lower_bound == 2  # 4-connected, not octile
    with pytest.raises(MapfInputError) as exc:
        parse_instance(map_text, scen, 4)
    assert exc.value.code == "invalid_instance"
    with pytest.raises(MapfInputError) as exc:  # (2, 0) -> (0, 1): the blocked (1, 0) and (2, 1) cut it off
        parse_instance(map_text, scen, 3)
    assert exc.value.code == "goal_unreachable"


@needs_data
def test_benchmark_lower_bounds_are_4_connected_distances():
    inst = _bench("empty-32-32", 20)
    manhattan = np.abs(inst.starts - inst.goals).sum(axis=1)
    assert inst.shortest.tolist() == manhattan.tolist()  # no obstacles: BFS = Manhattan
    assert inst.sum_of_costs_lower_bound == int(manhattan.sum()) and inst.makespan_lower_bound == int(manhattan.max())


# ------------------------------------------------------------------------ validator

CORRIDOR = np.zeros((1, 4), dtype=bool)


def _corridor(starts, goals) -> Instance:
    return Instance.create(CORRIDOR, starts, goals)


def test_validator_accepts_a_padded_solution():
    inst = _corridor([[0, 0], [3, 0]], [[1, 0], [2, 0]])
    paths = [np.array([[0, 0], [1, 0]]), np.array([[3, 0], [3, 0], [2, 0]])]
    assert validate(inst, paths) == [] and _ref_check(inst, paths) == []
    assert costs(paths, inst.goals).tolist() == [1, 2]


@pytest.mark.parametrize(
    ("paths", "word"),
    [
        ([[[1, 0], [2, 0]], [[2, 0], [1, 0]]], "swap"),  # head-on exchange
        ([[[1, 0], [2, 0]], [[3, 0], [2, 0]]], "vertex"),  # both into (2, 0)
        ([[[1, 0], [3, 0]], [[2, 0], [2, 0], [1, 0], [1, 0]]], "jumps"),
        ([[[0, 0], [1, 0], [2, 0]], [[2, 0], [1, 0]]], "starts at"),
        ([[[1, 0], [1, 0]], [[2, 0], [3, 0]]], "ends at"),
        ([[[1, 0], [1, 1], [2, 0]], [[2, 0], [3, 0], [2, 0], [1, 0]]], "outside"),
    ],
)
def test_validator_rejects_hand_made_invalid_solutions(paths, word):
    inst = _corridor([[1, 0], [2, 0]], [[2, 0], [1, 0]])
    arrays = [np.array(p) for p in paths]
    errors = validate(inst, arrays)
    assert any(word in e for e in errors), errors
    assert _ref_check(inst, arrays) != []


def test_validator_rejects_a_swap_after_an_agent_rests_and_a_blocked_cell():
    grid = np.array([[0, 0, 0], [0, 1, 0]], bool)
    inst = Instance.create(grid, [[0, 0], [2, 0]], [[2, 0], [0, 0]])
    through_wall = [np.array([[0, 0], [0, 1], [1, 1], [2, 1], [2, 0]]), np.array([[2, 0], [1, 0], [0, 0]])]
    assert any("blocked" in e for e in validate(inst, through_wall))
    # agent 1 finishes at (0, 0) at t=2 and rests; agent 0 runs into it at t=2 from (1, 0)
    resting = [np.array([[0, 0], [1, 0], [0, 0], [1, 0], [2, 0]]), np.array([[2, 0], [1, 0], [0, 0]])]
    assert any("conflict" in e for e in validate(inst, resting))
    assert _ref_check(inst, resting) != []


# ---------------------------------------------------------------- tiny instances vs brute force


def _tiny_cases(count: int, seed: int) -> list[tuple[np.ndarray, list[tuple[int, int]], list[tuple[int, int]]]]:
    """Seeded random tiny instances: 2 agents on <= 12 free cells or 3 on <= 8, start and goal connected."""
    rng = random.Random(seed)
    out = []
    while len(out) < count:
        agents = rng.choice((2, 2, 3))
        w, h = rng.randint(2, 4), rng.randint(2, 3)
        cells = [(x, y) for y in range(h) for x in range(w)]
        rng.shuffle(cells)
        free = cells[: min(len(cells) - rng.randint(0, 3), 12 if agents == 2 else 8)]
        if len(free) <= agents:
            continue
        grid = np.ones((h, w), dtype=bool)
        for x, y in free:
            grid[y, x] = False
        starts, goals = rng.sample(free, agents), rng.sample(free, agents)
        try:
            Instance.create(grid, starts, goals)
        except MapfInputError as exc:
            assert exc.code == "goal_unreachable"
            continue
        out.append((grid, starts, goals))
    return out


def test_cbs_optimum_equals_brute_force_and_lacam_is_sound_on_tiny_instances():
    solved = infeasible = lacam_optimal = 0
    cases = _tiny_cases(40, seed=2024)
    for grid, starts, goals in cases:
        inst = Instance.create(grid, starts, goals)
        best = ref.brute_force_soc(grid.tolist(), starts, goals)
        lac = solve(inst, "lacam", deadline_s=3, anytime_s=0.5, seed=1, refine_lns=False)
        if best is None:  # infeasible (e.g. a swap in a corridor): LaCAM never claims otherwise
            infeasible += 1
            assert lac.paths is None and lac.stopped in ("infeasible", "deadline_exceeded")
            continue
        _assert_sound(inst, lac)
        assert lac.sum_of_costs >= best
        if lac.proven_optimal:
            lacam_optimal += 1
            assert lac.sum_of_costs == best
        r = solve(inst, "cbs", deadline_s=2)
        if r.paths is None:  # CBS is complete but exponential on tightly coupled corners
            assert r.stopped == "deadline_exceeded"
            continue
        solved += 1
        _assert_sound(inst, r)
        assert r.proven_optimal and r.sum_of_costs == best
    feasible = len(cases) - infeasible
    assert solved >= 0.9 * feasible and lacam_optimal >= 0.5 * feasible, (solved, lacam_optimal, feasible)


def test_brute_force_reference_on_known_cases():
    # two agents passing in a corridor with one side pocket: one must step aside (2 extra steps)
    grid = [[False, False, False], [True, False, True]]
    assert ref.brute_force_soc(grid, [(0, 0), (2, 0)], [(2, 0), (0, 0)]) == 7  # one waits in the pocket
    assert ref.brute_force_soc([[False, False]], [(0, 0), (1, 0)], [(1, 0), (0, 0)]) is None
    assert ref.brute_force_soc([[False, False, False]], [(0, 0), (1, 0)], [(1, 0), (2, 0)]) == 2


def test_a_side_pocket_swap_is_solved_optimally_by_both():
    inst = Instance.create(np.array([[0, 0, 0], [1, 0, 1]], bool), [[0, 0], [2, 0]], [[2, 0], [0, 0]])
    for solver in ("cbs", "lacam"):
        r = solve(inst, solver, deadline_s=5, anytime_s=1.0)
        _assert_sound(inst, r)
        assert r.sum_of_costs == 7 and r.proven_optimal


def test_agents_already_at_their_goals_cost_nothing():
    inst = Instance.create(OPEN3, [[0, 0], [2, 2]], [[0, 0], [2, 2]])
    for solver in ("cbs", "lacam"):
        r = solve(inst, solver)
        _assert_sound(inst, r)
        assert r.sum_of_costs == 0 and r.makespan == 0 and r.proven_optimal
        assert [p.tolist() for p in r.paths] == [[[0, 0]], [[2, 2]]]


# ------------------------------------------------------------------------ benchmark


@needs_data
@pytest.mark.parametrize(("map_name", "agents"), [("random-32-32-20", 50), ("random-32-32-20", 200), ("room-32-32-4", 100), ("warehouse-10-20-10-2-1", 150)])
def test_lacam_first_solutions_on_the_benchmark_are_valid(map_name, agents):
    inst = _bench(map_name, agents)
    r = solve(inst, "lacam", deadline_s=20, seed=3)
    _assert_sound(inst, r)
    assert r.stats["first_solution_s"] is not None and r.stats["first_solution_s"] <= r.stats["elapsed_s"]


@needs_data
def test_lacam_anytime_improves_and_stays_valid():
    inst = _bench("random-32-32-20", 100, scen=2)
    first = solve(inst, "lacam", deadline_s=20, seed=0)
    better = solve(inst, "lacam", deadline_s=20, anytime_s=2.0, seed=0)
    _assert_sound(inst, better)
    assert better.sum_of_costs < first.sum_of_costs
    assert better.stats["lacam_sum_of_costs"] >= better.sum_of_costs


@needs_data
def test_lacam_is_reproducible_from_its_seed():
    inst = _bench("room-32-32-4", 60)
    a, b = (solve(inst, "lacam", seed=7) for _ in range(2))
    assert [p.tolist() for p in a.paths] == [p.tolist() for p in b.paths]


@needs_data
@pytest.mark.parametrize(("map_name", "agents", "scen"), [("random-32-32-20", 10, 1), ("random-32-32-20", 20, 2), ("room-32-32-4", 10, 1)])
def test_cbs_on_the_benchmark_is_valid_and_optimal(map_name, agents, scen):
    inst = _bench(map_name, agents, scen)
    r = solve(inst, "cbs", deadline_s=30)
    _assert_sound(inst, r)
    assert r.proven_optimal
    lac = solve(inst, "lacam", deadline_s=10, anytime_s=1.0)
    assert lac.sum_of_costs >= r.sum_of_costs  # the optimum bounds every other solution


# --------------------------------------------------------------------- stopping rules


@needs_data
@pytest.mark.parametrize("solver", ["lacam", "cbs"])
def test_a_deadline_that_is_too_short_returns_no_paths(solver):
    inst = _bench("random-32-32-20", 300 if solver == "lacam" else 60)
    inst.dist  # noqa: B018 - build the tables first, so the deadline falls inside the search
    r = solve(inst, solver, deadline_s=1e-4)
    assert r.paths is None and r.stopped == "deadline_exceeded"
    assert r.sum_of_costs is None and r.makespan is None and not r.proven_optimal
    assert r.sum_of_costs_lower_bound == inst.sum_of_costs_lower_bound


def test_an_infeasible_instance_is_proven_so_by_lacam_and_times_out_in_cbs():
    inst = Instance.create(np.zeros((1, 2), bool), [[0, 0], [1, 0]], [[1, 0], [0, 0]])
    r = solve(inst, "lacam", deadline_s=5)
    assert r.paths is None and r.stopped == "infeasible"
    t = time.perf_counter()
    r = solve(inst, "cbs", deadline_s=0.3)
    assert r.paths is None and r.stopped == "deadline_exceeded" and time.perf_counter() - t < 2.0


def test_bad_parameters_raise():
    inst = _corridor([[0, 0]], [[3, 0]])
    with pytest.raises(InvalidParameter) as exc:
        solve(inst, "astar")
    assert exc.value.code == "invalid_parameter"
    for kwargs in ({"deadline_s": 0}, {"deadline_s": float("inf")}, {"anytime_s": -1}, {"seed": -1}, {"seed": 1.5}):
        with pytest.raises(InvalidParameter):
            solve(inst, "lacam", **kwargs)


def test_a_solver_bug_never_reaches_the_caller(monkeypatch):
    inst = _corridor([[1, 0], [2, 0]], [[2, 0], [1, 0]])  # infeasible; pretend LaCAM "solved" it by a swap
    v = inst.graph.vertex(np.array([[1, 0], [2, 0]]))

    def fake(*args, **kwargs):
        return _Fake(np.array([[v[0], v[1]], [v[1], v[0]]], dtype=np.int32))

    monkeypatch.setattr(mapf_api, "lacam", fake)
    r = solve(inst, "lacam", refine_lns=False)
    assert r.paths is None and r.stopped == "invalid_solution"
    assert any("swap" in e for e in r.stats["validation_errors"])


class _Fake:
    def __init__(self, configs: np.ndarray) -> None:
        self.configs = configs
        self.exhausted = False
        self.stats = {"first_solution_s": 0.0}


def test_random_crowded_instances_are_valid_for_lacam():
    rng = random.Random(5)
    grid = np.zeros((4, 6), dtype=bool)
    grid[1:3, 2] = True  # a wall in the middle: biconnected, not a cycle, so always solvable
    grid[2, 4] = True
    free = [(x, y) for y in range(4) for x in range(6) if not grid[y, x]]
    for _ in range(10):
        n = rng.randint(2, 8)
        starts = rng.sample(free, n)
        goals = rng.sample(free, n)
        inst = Instance.create(grid, starts, goals)
        r = solve(inst, "lacam", deadline_s=5, anytime_s=0.2, seed=rng.randrange(100))
        _assert_sound(inst, r)


def test_both_validators_agree_on_mutated_solutions():
    """Random one-cell edits of valid solutions: the library validator and the reference agree."""
    rng = random.Random(11)
    grid = np.zeros((4, 5), dtype=bool)
    grid[1, 1] = grid[2, 3] = True
    free = [(x, y) for y in range(4) for x in range(5) if not grid[y, x]]
    disagreements = []
    rejected = 0
    for trial in range(60):
        n = rng.randint(2, 6)
        inst = Instance.create(grid, rng.sample(free, n), rng.sample(free, n))
        r = solve(inst, "lacam", deadline_s=5, seed=trial)
        assert r.paths is not None
        paths = [p.copy() for p in r.paths]
        i = rng.randrange(n)
        t = rng.randrange(len(paths[i]))
        paths[i][t] = rng.choice([*free, (5, 0), (1, 1)])
        if rng.random() < 0.3:
            paths[i] = paths[i][: max(1, len(paths[i]) - 1)]
        mine, theirs = validate(inst, paths) == [], _ref_check(inst, paths) == []
        rejected += not mine
        if mine != theirs:
            disagreements.append((trial, validate(inst, paths), _ref_check(inst, paths)))
    assert disagreements == []
    assert rejected >= 20  # the edits do break solutions


def test_warmup_runs_every_solver():
    from planners.mapf import warmup

    assert 0 < warmup() < 120
