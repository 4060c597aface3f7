"""Section 1: every planner and variant on every map family: success, quality, time.

Quality is ``length / reference`` per run, where the reference is the exact optimum from
``planners.anyangle.exact`` run on the same query, falling back (and saying so in the Ref column)
to the preset's stored exact optimum, the ``.scen`` 8-connected optimum, or the astar
8-connected optimum where exact is missing, too slow or skipped. Time is the wall time of
the whole ``plan()`` call on a map whose geometry is already built (map preparation is
reported separately), and also a ratio to ``astar`` timed on the same query right before.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from .cases import MOVINGAI, Case, movingai_cases, prepare, preset_case, random_case
from .record import Config, Meter, Recorder
from .runs import Planner, Run, catalogue, ensure_warm, run
from .stats import fmt_num, fmt_pct, fmt_s, fmt_x, median, p95

__all__ = ["SCEN_TOL", "run_quality"]

SCEN_TOL = 1e-3
"""``.scen`` lengths carry 6 significant digits (SOURCE.md): compare within 1e-3."""

ORDER = (
    Planner("astar"), Planner("exact"), Planner("thetastar"),
    Planner("mga", "enhanced"), Planner("mpso", "enhanced"), Planner("mga", "paper"), Planner("mpso", "paper"),
)


@dataclass
class Group:
    """A map family the report aggregates over, and how hard to push each planner on it."""

    name: str
    cases: Callable[[], list[Case]]
    small: bool
    """Paper variants run only on small maps (their random initialisation is for small maps)."""
    seeds: int
    reps: int
    timeout_s: float
    budget_s: float
    exact: bool = True
    skip: dict[str, str] = field(default_factory=dict)
    """Planner label -> reason it is not run on this group."""


def _groups(quick: bool) -> list[Group]:
    """The map families with their (full | quick) settings: seeds per query, timing repetitions of
    deterministic planners, per-call deadline (s) and per-planner compute budget on the family (s)."""

    def f(full: float, quick_: float) -> float:
        return quick_ if quick else full

    n_lines = int(f(50, 5))
    big = "map too large for the paper variant (random initialisation and the straight-line error term are meant for small maps)"
    no_paper = {"mga (paper)": big, "mpso (paper)": big}
    groups = [
        Group(name, (lambda name=name: [preset_case(name)]), True, int(f(20, 3)), int(f(5, 2)), f(10, 3), f(40, 3))
        for name in ("paper-env1", "paper-env2")
    ]
    for name, scen in MOVINGAI:
        large = name == "8room_000"
        groups.append(
            Group(
                name, (lambda name=name, scen=scen: movingai_cases(name, scen, n_lines)), not large, 1, 1,
                f(10, 3) if large else f(5, 2), f(50, 4) if large else f(20, 2), skip=no_paper if large else {},
            )
        )
    groups += [
        Group("random-64²", lambda: [random_case(64, s) for s in range(int(f(5, 2)))], True, int(f(4, 1)), int(f(2, 1)), f(5, 2), f(20, 2)),
        Group("random-256²", lambda: [random_case(256, s) for s in range(int(f(3, 1)))], False, int(f(2, 1)), 1, f(10, 3), f(30, 3), skip=no_paper),
        Group(
            "random-1024²", lambda: [random_case(1024, 0)], False, int(f(2, 1)), 1, f(15, 4), f(20, 4), exact=False,
            skip={**no_paper, "exact": "exact on 1024² is left to §5's 512² runs (bounded cost); ratios use the astar 8-connected optimum"},
        ),
    ]
    return groups


@dataclass
class _Cell:
    """Runs of one planner on one group."""

    runs: list[Run] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)
    vs_astar: list[float] = field(default_factory=list)
    scen_ok: int = 0
    scen_n: int = 0
    ref_kinds: Counter = field(default_factory=Counter)
    skipped: str | None = None
    cut: int = 0  # cases not run because the budget ran out
    below_exact: int = 0  # feasible runs shorter than the exact optimum: a bug (geometry or exact)


def _reference(case: Case, exact_run: Run | None, astar_run: Run | None) -> tuple[float | None, str]:
    if exact_run is not None and exact_run.ok and exact_run.status == "solved":  # at a deadline exact returns an unproven path
        return exact_run.length, "exact"
    if case.known_exact:
        return case.known_exact, "exact (preset)"
    if case.scen_length is not None:
        return case.scen_length, ".scen (8-conn)"
    if astar_run is not None and astar_run.ok:
        return astar_run.length, "astar (8-conn)"
    return None, "none"


def _runs_for(case: Case, pl: Planner, group: Group, case_idx: int, meter: Meter) -> list[Run]:
    """The seeds (stochastic) or timing repetitions (deterministic) of one planner on one query."""
    if pl.stochastic:
        runs = []
        for k in range(group.seeds):
            if k and meter.expired():
                break
            runs.append(run(case.problem, pl, seed=1000 * case_idx + k, timeout_s=group.timeout_s))
            meter.add(runs[-1].seconds)
        return runs
    runs = [run(case.problem, pl, timeout_s=group.timeout_s) for _ in range(group.reps)]
    meter.add(sum(r.seconds for r in runs))
    best = runs[0]
    best.seconds = float(median([r.seconds for r in runs]))  # one result, median time
    return [best]


def _summarise(group: Group, pl: Planner, cell: _Cell, n_cases: int) -> list[str]:
    runs = cell.runs
    ok = [r for r in runs if r.ok]
    fails = Counter(r.status for r in runs if not r.ok)
    notes = []
    if fails:
        notes.append(", ".join(f"{k} {v}" for k, v in sorted(fails.items())))
    errs = {r.error for r in runs if r.error}
    if errs:
        notes.append("error: " + min(errs))
    reached = sum(1 for r in ok if r.status == "deadline_reached")
    if reached:
        notes.append(f"{reached} stopped at the {group.timeout_s:g} s deadline (best path so far)")
    if cell.below_exact:
        notes.append(f"**{cell.below_exact} runs shorter than the exact optimum**: a feasibility or `exact` bug")
    if cell.cut:
        notes.append(f"{cell.cut} of {n_cases} queries not run: this planner's {group.budget_s:g} s budget on this map was spent")
    refs = ", ".join(f"{k} {v}" if len(cell.ref_kinds) > 1 else k for k, v in cell.ref_kinds.most_common())
    scen = fmt_pct(cell.scen_ok, cell.scen_n) if cell.scen_n else "—"
    return [
        group.name, pl.label, str(len(runs)), fmt_pct(len(ok), len(runs)),
        fmt_num(median(cell.ratios)), fmt_num(p95(cell.ratios)), scen,
        fmt_s(median([r.seconds for r in ok])), fmt_s(p95([r.seconds for r in ok])),
        fmt_x(median(cell.vs_astar)), refs or "—", "; ".join(notes),
    ]


COLUMNS = [
    "Map", "Planner", "Runs", "Success", "len/ref median", "len/ref p95", "≤ .scen",
    "Time median", "Time p95", "t / t_astar", "Ref", "Notes",
]


def run_quality(cfg: Config, rec: Recorder) -> None:
    planners, missing = catalogue()
    avail = {p.label for p in planners}
    warm = ensure_warm()
    rec.text(
        "Every planner is called twice on a small map and on `paper-env1` before anything is timed "
        "(numba compiles on first use); the first-call time minus the second is the compile and "
        "import overhead, excluded from every figure below."
    )
    wt = rec.table("Warm-up (compile time, excluded from timings)", ["Planner", "First call", "Second call", "Compile + import ≈", "Status"])
    for pl, first, second, status in warm:
        wt.add(pl.label, fmt_s(first), fmt_s(second), fmt_s(max(first - second, 0.0)), status)
    for name, why in missing.items():
        wt.add(name, "—", "—", "—", f"not available: {why}")

    rec.text(
        "Time is the wall time of one `plan()` call (validation, pre-check, search, feasibility re-check) "
        "with the map's geometry already built; *t / t_astar* is the median over runs of that time divided by "
        "`astar`'s on the same query, timed in the same process just before. *len/ref* is length ÷ reference: "
        "the exact optimum of `planners.anyangle.exact` on the same query unless the Ref column says otherwise. "
        "*≤ .scen*: runs no longer than the MovingAI 8-connected optimum (+1e-3, its printed precision)."
    )
    groups = _groups(cfg.quick)
    st = rec.table(
        "Settings per map family (bounded cost)",
        ["Map", "Seeds per query (mga, mpso)", "Timing repetitions (baselines)", "Deadline per call", "Compute budget per planner", "Paper variants"],
    )
    for g in groups:
        st.add(g.name, g.seeds, g.reps, f"{g.timeout_s:g} s", f"{g.budget_s:g} s", "yes" if g.small else "no (too large)")
    st.note(
        "A planner that spends its budget on a map family skips that family's remaining queries (the Notes column says how "
        "many). A call that overruns its deadline by 50% + 2 s is interrupted and counted as a failure (`ignored_deadline`)."
    )
    table = rec.table("Planners on every map family", COLUMNS)
    prep = rec.table("Map preparation (once per map, not in the times above)", ["Map", "Cells", "Problem.create (geometry)", "Connectivity labels", "Convex corners", "Corners"])
    movingai_cells: dict[str, _Cell] = {"mga (enhanced)": _Cell(), "mpso (enhanced)": _Cell()}
    env1: dict[str, tuple[_Cell, list[str]]] = {}

    for group in groups:
        if rec.budget.expired():
            table.add(group.name, "all", "0", "—", "—", "—", "—", "—", "—", "—", "—", "not run: section budget spent")
            continue
        try:
            cases = group.cases()
        except Exception as exc:  # noqa: BLE001 - a missing loader skips the group, visibly
            table.add(group.name, "all", "0", "—", "—", "—", "—", "—", "—", "—", "—", f"not available: {type(exc).__name__}: {exc}")
            continue
        seen_maps = set()
        for c in cases:
            info = prepare(c.problem)
            key = id(c.problem.geometry)
            if key not in seen_maps:
                seen_maps.add(key)
                if len(seen_maps) <= 2:
                    prep.add(c.label, f"{c.problem.width}×{c.problem.height}", fmt_s(c.meta.get("create_s")), fmt_s(info["labels_s"]), fmt_s(info["corners_s"]), f"{info['n_corners']:.0f}")
        cells = {pl.label: _Cell() for pl in ORDER}
        # Each planner may spend group.budget_s of its own compute time on this group.
        budgets = {pl.label: Meter(group.budget_s) for pl in ORDER}
        for pl in ORDER:
            if pl.label not in avail:
                cells[pl.label].skipped = f"not available: {missing.get(pl.algorithm, 'variant not offered')}"
            elif pl.label in group.skip:
                cells[pl.label].skipped = f"skipped: {group.skip[pl.label]}"
        for idx, case in enumerate(cases):
            done: dict[str, list[Run]] = {}
            for pl in ORDER:
                cell = cells[pl.label]
                if cell.skipped:
                    continue
                if budgets[pl.label].expired() or rec.budget.expired():
                    cell.cut += 1
                    continue
                done[pl.label] = _runs_for(case, pl, group, idx, budgets[pl.label])
            astar = done.get("astar", [None])[0]
            ref, kind = _reference(case, done.get("exact", [None])[0] if group.exact else None, astar)
            for label, runs in done.items():
                cell = cells[label]
                cell.runs += runs
                cell.ref_kinds[kind] += 1
                for r in runs:
                    if case.scen_length is not None:
                        cell.scen_n += 1  # a failure counts as "longer"
                    if not r.ok:
                        continue
                    if ref:
                        cell.ratios.append(r.length / ref)
                        if kind.startswith("exact") and r.length < ref * (1 - 1e-6):
                            cell.below_exact += 1
                    if astar is not None and astar.seconds > 0:
                        cell.vs_astar.append(r.seconds / astar.seconds)
                    if case.scen_length is not None:
                        cell.scen_ok += int(r.length <= case.scen_length + SCEN_TOL)
        for pl in ORDER:
            cell = cells[pl.label]
            if cell.skipped:
                table.add(group.name, pl.label, "0", "—", "—", "—", "—", "—", "—", "—", "—", cell.skipped)
                continue
            row = _summarise(group, pl, cell, len(cases))
            table.add(*row)
            if group.name == "paper-env1":
                env1[pl.label] = (cell, row)
            if group.name in dict(MOVINGAI) and pl.label in movingai_cells:
                agg = movingai_cells[pl.label]
                agg.runs += cell.runs
                agg.scen_ok += cell.scen_ok
                agg.scen_n += cell.scen_n

    _targets(cfg, rec, env1, movingai_cells, n_lines=(5 if cfg.quick else 50) * len(MOVINGAI))


def _targets(cfg: Config, rec: Recorder, env1: dict[str, tuple[_Cell, list[str]]], mai: dict[str, _Cell], n_lines: int) -> None:
    partial = "quick run" if cfg.quick else None
    for tid, label, ratio_max, time_max in (("mga-env1", "mga (enhanced)", 1.01, 0.050), ("mpso-env1", "mpso (enhanced)", 1.03, 0.005)):
        if label not in env1:
            rec.target(tid, f"`{label}` not measured on paper-env1 (module missing or section cut)", None)
            continue
        cell, row = env1[label]
        r, t = median(cell.ratios), median([x.seconds for x in cell.runs if x.ok])
        vs = median(cell.vs_astar)
        n_ok = sum(1 for x in cell.runs if x.ok)
        met = r is not None and t is not None and n_ok == len(cell.runs) and r <= ratio_max and t <= time_max
        rec.target(
            tid,
            f"paper-env1, {label}: success {row[3]}, median len/exact {fmt_num(r)}, median time {fmt_s(t, 4)} "
            f"({fmt_x(vs)} astar's on the same map, same process) (target ≤ {ratio_max}× in ≤ {time_max * 1e3:g} ms)",
            met,
            partial,
        )
    for label in ("mga (enhanced)", "mpso (enhanced)"):
        tid = f"{label.split()[0]}-movingai"
        cell = mai[label]
        n = len(cell.runs)
        if n == 0:
            rec.target(tid, f"`{label}` not run on the MovingAI lines (module missing or section cut)", None)
            continue
        ok = sum(1 for r in cell.runs if r.ok)
        met = ok == n and cell.scen_ok >= 0.95 * n
        cut = n < n_lines
        rec.target(
            tid,
            f"{label} on {n} MovingAI lines (4 maps): feasible {fmt_pct(ok, n)}, no longer than .scen {fmt_pct(cell.scen_ok, n)} "
            f"(target 100% and ≥ 95%)",
            met,
            partial or (f"only {n} of {n_lines} lines ran (budget)" if cut else None),
        )
