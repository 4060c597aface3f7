"""Section 2: the paper's own tables, re-run here with the paper's figures beside ours.

Tables 1 (MGA* iterations), 4/5 (MPSO* swarm size), 3 (MGA* closed environments by
maximum population) and 6 (MPSO* closed environments by particles and iterations). The
paper's times are MATLAB R2012a on a 2.5 GHz Core i5, so only the shape of the time
columns compares, not the values. Closed-environment runs without the pre-check are
capped by a deadline; a capped time is printed as ``≥ cap``.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from planners import Problem
from planners.formats.presets import get_preset, preset_info

from .record import Budget, Config, Recorder
from .runs import Planner, Run, catalogue, ensure_warm, param_name, run
from .stats import fmt_num, fmt_pct, fmt_s, fmt_x, median

__all__ = ["run_paper"]

# Paper Table 1 (1st environment, MGA*, population 100): iterations -> (distance, seconds).
PAPER_MGA_ITERS = {1: (39.4776, 3.0), 2: (38.9300, 4.4), 3: (38.6729, 4.5), 5: (37.9303, 5.63), 10: (36.7174, 9.5), 20: (36.6815, 14.0)}
# Paper Tables 4 and 5 (MPSO*): particles -> (iterations, distance, seconds).
PAPER_MPSO = {
    "paper-env1": {5: (33, 39.4558, 0.95), 10: (31, 39.4558, 0.97), 50: (30, 39.4558, 1.14), 100: (31, 39.4558, 1.41)},
    "paper-env2": {5: (20, 23.0, 1.25), 10: (20, 19.0, 1.41)},  # the paper ran 2, 3, 5, 7, 10 particles here
}
# Paper Table 3 (MGA*, closed): max population -> (env1 s, env2 s).
PAPER_MGA_CLOSED = {500: (4.663363, 0.390006), 1000: (5.202287, 0.560971), 2000: (7.287891, 1.357995), 5000: (20.430164, 6.895290), 10000: (67.191626, 26.559073)}
# Paper Table 6 (MPSO*, closed): (particles, iterations) -> (env1 s, env2 s).
PAPER_MPSO_CLOSED = {
    (5, 10): (0.567463, 0.348209), (10, 10): (0.624700, 0.350721), (50, 10): (0.661831, 0.674306), (100, 10): (0.682113, 0.946107),
    (5, 50): (0.639178, 0.385743), (10, 50): (0.696363, 0.578581), (50, 50): (1.223272, 1.856159), (100, 50): (1.636615, 2.946691),
    (5, 100): (0.669309, 0.460107), (10, 100): (0.753709, 0.709233), (50, 100): (1.656838, 2.655063), (100, 100): (2.893451, 3.499064),
}


def _statuses(runs: list[Run]) -> str:
    c = Counter(r.status for r in runs)
    return ", ".join(f"{k} {v}" for k, v in sorted(c.items()))


def _astar_baseline(rec: Recorder, avail: set[str], reps: int) -> float | None:
    """astar's median time on paper-env1, measured here so the tables carry a same-process ratio."""
    if "astar" not in avail:
        return None
    prob = get_preset("paper-env1")
    t = median([run(prob, Planner("astar")).seconds for _ in range(reps)])
    rec.text(f"Same-process baseline for the *t / t_astar* columns: `astar` on `paper-env1`, median {fmt_s(t)} over {reps} calls.")
    return t


def _why_not(pl: Planner, avail: set[str], missing: dict[str, str], param: str | None, what: str) -> str | None:
    """Why a table has no runs of ``pl``: it is not available, or its algorithm has no ``what``
    parameter (``param`` is the module's name for it); None when it can run."""
    if pl.label not in avail:
        return f"not available: {missing.get(pl.algorithm, 'variant not offered')}"
    if param is None:
        return f"no {what} parameter"
    return None


def _precheck_speedup(
    prob: Problem, pl: Planner, params: dict[str, Any], reps: int, cap_s: float, budget: Budget, **without: Any
) -> tuple[str, str, tuple[str, str, str]]:
    """A closed environment with the pre-check (median of ``reps`` calls; the first one's
    status) and then once without it (capped at ``cap_s``; ``without`` goes to that call),
    as table cells: ``(time with, status with, (time without, status without, speed-up))``;
    the call without is not made once ``budget`` is spent."""
    pre = [run(prob, pl, seed=1, params=params) for _ in range(reps)]
    t_pre = median([r.seconds for r in pre])
    if budget.expired():
        return fmt_s(t_pre), pre[0].status, ("—", "not run: budget spent", "—")
    nopre = run(prob, pl, seed=1, params=params, precheck=False, timeout_s=cap_s, **without)
    capped = nopre.deadline
    t_no = f"≥ {cap_s:g} s (cap)" if capped else fmt_s(nopre.seconds)
    speed = nopre.seconds / t_pre if t_pre else None
    return fmt_s(t_pre), pre[0].status, (t_no, nopre.status, ("≥ " if capped else "") + fmt_x(speed))


def run_paper(cfg: Config, rec: Recorder) -> None:
    q = cfg.quick
    planners, missing = catalogue()
    avail = {p.label for p in planners}
    ensure_warm()
    rec.text(
        "The paper's figures (MATLAB R2012a, 2.5 GHz Core i5) stand beside ours. Its *Distance* is its best run; "
        "ours gives the median and the best over seeds. Our presets are seeded reconstructions of the paper's maps "
        "(docs/design.md §3), so lengths compare only roughly."
    )
    t_astar = _astar_baseline(rec, avail, 5 if q else 21)
    seeds = 2 if q else 10
    # Soft budgets per sub-table (seconds), each also bounded by the section's own.
    B = (
        {"mga1-paper": 4, "mga1-enhanced": 2, "mpso": 0.6, "mga3-paper": 2, "mga3-enhanced": 1, "mpso6-paper": 1.5, "mpso6-enhanced": 1}
        if q else
        {"mga1-paper": 45, "mga1-enhanced": 15, "mpso": 6, "mga3-paper": 15, "mga3-enhanced": 6, "mpso6-paper": 8, "mpso6-enhanced": 8}
    )
    cap_open = {"paper": 2.0 if q else 10.0, "enhanced": 2.0 if q else 5.0}
    exact1 = preset_info("paper-env1").exact_length

    # --- Table 1: MGA* by iterations --------------------------------------------------------
    t1 = rec.table(
        "MGA* on paper-env1 by iterations (paper Table 1; population 100)",
        ["Variant", "Iterations", "Runs", "Success", "Median length", "Best length", "len/exact median", "Median time", "t / t_astar", "Paper length", "Paper time", "Notes"],
    )
    it_name = param_name("mga", "iterations")
    for variant in ("paper", "enhanced"):
        pl = Planner("mga", variant)
        if pl.label not in avail:
            t1.add(variant, "all", "0", "—", "—", "—", "—", "—", "—", "—", "—", f"not available: {missing.get('mga', 'variant not offered')}")
            continue
        budget = rec.budget.sub(B[f"mga1-{variant}"])
        n_seeds = max(1, seeds // 2) if variant == "paper" else seeds  # the paper variant takes seconds per run
        for k, (plen, ptime) in PAPER_MGA_ITERS.items():
            if budget.expired():
                t1.add(variant, k, "0", "—", "—", "—", "—", "—", "—", fmt_num(plen), f"{ptime:g} s", "not run: budget spent")
                continue
            params = {it_name: k} if it_name else None
            runs = [
                run(get_preset("paper-env1"), pl, seed=s, params=params, max_iterations=None if it_name else k, timeout_s=cap_open[variant])
                for s in range(n_seeds)
            ]
            ok = [r for r in runs if r.ok]
            lens = [r.length for r in ok]
            tm = median([r.seconds for r in ok])
            note = "" if it_name else "no iterations parameter: capped through Termination.max_iterations"
            if any(r.status == "deadline_reached" for r in runs):
                note = f"some runs stopped at the {cap_open[variant]:g} s cap; " + note
            if len(ok) < len(runs):
                note += _statuses([r for r in runs if not r.ok])
            t1.add(
                variant, k, len(runs), fmt_pct(len(ok), len(runs)), fmt_num(median(lens)), fmt_num(min(lens) if lens else None),
                fmt_num(median([x / exact1 for x in lens]) if exact1 else None), fmt_s(tm),
                fmt_x(tm / t_astar if tm and t_astar else None), fmt_num(plen), f"{ptime:g} s", note,
            )

    # --- Tables 4/5: MPSO* by swarm size ---------------------------------------------------
    t2 = rec.table(
        "MPSO* by number of particles (paper Tables 4 and 5)",
        ["Map", "Variant", "Particles", "Runs", "Success", "Median iterations", "Median length", "Best length", "len/exact median",
         "Median time", "t / t_astar", "Paper iterations", "Paper length", "Paper time", "Notes"],
    )
    p_name = param_name("mpso", "particles")
    for env in ("paper-env1", "paper-env2"):
        exact = preset_info(env).exact_length
        for variant in ("paper", "enhanced"):
            pl = Planner("mpso", variant)
            why = _why_not(pl, avail, missing, p_name, "particles")
            if why:
                t2.add(env, variant, "all", "0", "—", "—", "—", "—", "—", "—", "—", "—", "—", "—", why)
                continue
            budget = rec.budget.sub(B["mpso"])
            for n in (5, 10, 50, 100):
                paper = PAPER_MPSO[env].get(n)
                pcols = [str(paper[0]), fmt_num(paper[1]), f"{paper[2]:g} s"] if paper else ["—", "—", "—"]
                if budget.expired():
                    t2.add(env, variant, n, "0", "—", "—", "—", "—", "—", "—", "—", *pcols, "not run: budget spent")
                    continue
                runs = [run(get_preset(env), pl, seed=s, params={p_name: n}, timeout_s=cap_open[variant]) for s in range(seeds)]
                ok = [r for r in runs if r.ok]
                lens = [r.length for r in ok]
                tm = median([r.seconds for r in ok])
                note = _statuses([r for r in runs if not r.ok]) if len(ok) < len(runs) else ""
                t2.add(
                    env, variant, n, len(runs), fmt_pct(len(ok), len(runs)), fmt_num(median([r.iterations for r in ok]), 0),
                    fmt_num(median(lens)), fmt_num(min(lens) if lens else None), fmt_num(median([x / exact for x in lens]) if exact else None),
                    fmt_s(tm), fmt_x(tm / t_astar if tm and t_astar else None), *pcols, note,
                )
    rec.text("The paper ran 2, 3, 5, 7 and 10 particles on its 2nd environment; its 5- and 10-particle rows are quoted.")

    # --- Table 3: MGA* closed environments by maximum population ---------------------------------
    cap_closed = 1.0 if q else 4.0
    reps_pre = 5 if q else 21
    t3 = rec.table(
        f"MGA* on the closed environments by maximum population (paper Table 3); without the pre-check, capped at {cap_closed:g} s",
        ["Variant", "Max population", "Map", "With pre-check", "Status", "Without pre-check", "Status", "Speed-up", "Paper time"],
    )
    mp_name = param_name("mga", "max_population")
    for variant in ("paper", "enhanced"):
        pl = Planner("mga", variant)
        why = _why_not(pl, avail, missing, mp_name, "max-population")
        if why:
            t3.add(variant, "all", "both", "—", "—", "—", "—", "—", why)
            continue
        budget = rec.budget.sub(B[f"mga3-{variant}"])
        for mp, paper in PAPER_MGA_CLOSED.items():
            for j, env in enumerate(("paper-env1-closed", "paper-env2-closed")):
                t_pre, pre_status, without = _precheck_speedup(get_preset(env), pl, {mp_name: mp}, reps_pre, cap_closed, budget)
                t3.add(variant, mp, env, t_pre, pre_status, *without, f"{paper[j]:g} s")

    # --- Table 6: MPSO* closed environments by particles x iterations ----------------------------
    t6 = rec.table(
        f"MPSO* on the closed environments by particles and iterations (paper Table 6); without the pre-check, capped at {cap_closed:g} s",
        ["Variant", "Iterations", "Particles", "Map", "With pre-check", "Without pre-check", "Status", "Speed-up", "Paper time"],
    )
    it_mpso = param_name("mpso", "iterations")
    for variant in ("paper", "enhanced"):
        pl = Planner("mpso", variant)
        why = _why_not(pl, avail, missing, p_name, "particles")
        if why:
            t6.add(variant, "all", "all", "both", "—", "—", "—", "—", why)
            continue
        budget = rec.budget.sub(B[f"mpso6-{variant}"])
        for (n, its), paper in PAPER_MPSO_CLOSED.items():
            for j, env in enumerate(("paper-env1-closed", "paper-env2-closed")):
                params = {p_name: n, **({it_mpso: its} if it_mpso else {})}
                t_pre, _, without = _precheck_speedup(
                    get_preset(env), pl, params, reps_pre, cap_closed, budget, max_iterations=None if it_mpso else its
                )
                t6.add(variant, its, n, env, t_pre, *without, f"{paper[j]:g} s")
