"""Section 5: ``thetastar`` and ``exact`` on 512² maps (8room_000 and a random 512²).

Each query is timed *cold* (a fresh ``Problem.create`` from the bool array, so nothing the
planner may cache on the map's geometry survives from an earlier query; the targets are
judged on it) and, for the first query of each map, *warm* (the same call again). ``astar`` runs on the same fresh problem right before, as the
same-process baseline. The 8room queries are the last ``.scen`` lines (the longest).
"""

from __future__ import annotations

import time

import numpy as np

from planners import Problem

from .cases import MOVINGAI_DIR, random_grid
from .record import Config, Recorder
from .runs import Planner, catalogue, ensure_warm, run
from .stats import fmt_num, fmt_pct, fmt_s, fmt_x, median

__all__ = ["EXACT_MAX_S", "THETA_MAX_S", "run_large"]

THETA_MAX_S = 0.5
EXACT_MAX_S = 5.0


def _queries(quick: bool) -> list[tuple[str, np.ndarray, tuple, tuple, float | None]]:
    out = []
    try:
        from planners.formats.movingai import load_map, load_scen

        grid = np.asarray(load_map(MOVINGAI_DIR / "8room_000.map"), dtype=bool)
        lines = load_scen(MOVINGAI_DIR / "8room_000.map.scen")
        pick = lines[-(1 if quick else 3):]
        out += [("8room_000", grid, ln.start, ln.goal, float(ln.optimal_length)) for ln in pick]
    except Exception as exc:  # noqa: BLE001
        out.append(("8room_000", np.zeros((0, 0), bool), (0, 0), (0, 0), f"not available: {type(exc).__name__}: {exc}"))  # type: ignore[arg-type]
    for seed in range(1):
        grid, s, g = random_grid(512, seed)
        out.append(("random-512²", grid, s, g, None))
    return out


def run_large(cfg: Config, rec: Recorder) -> None:
    q = cfg.quick
    planners, missing = catalogue()
    avail = {p.label for p in planners}
    ensure_warm()
    timeout = 8.0 if q else 45.0
    rec.text(
        "*Cold*: `Problem.create` from the bool array plus `plan()`, so nothing cached on a map's geometry survives from "
        f"an earlier query (the targets are judged on the per-map median of it). *Warm*: the same call again, first query "
        f"of each map only, when the cold call took ≤ 5 s. Each call is capped at {timeout:g} s. 8room_000 queries are its last `.scen` lines (the longest); "
        "random 512² queries go corner to corner."
    )
    table = rec.table(
        "thetastar and exact on 512² maps",
        ["Map", "Planner", "Queries", "Success", "Cold median", "Cold max", "Warm median", "Cold t / t_astar", "len/exact median", "len/.scen median", "Notes"],
    )
    per: dict[tuple[str, str], dict[str, list]] = {}
    notes: dict[str, str] = {}
    for name, grid, s, g, scen in _queries(q):
        if isinstance(scen, str):
            notes[name] = scen
            continue
        for pl in (Planner("astar"), Planner("exact"), Planner("thetastar")):
            key = (name, pl.label)
            d = per.setdefault(key, {"cold": [], "warm": [], "ok": [], "len": [], "vs_astar": [], "scen": [], "status": []})
            if pl.label not in avail or rec.budget.expired():
                continue
            t0 = time.perf_counter()
            prob = Problem.create(grid, s, g, name=name)
            create = time.perf_counter() - t0
            r = run(prob, pl, timeout_s=timeout)
            cold = create + r.seconds
            # Warm: the same call again, once per map and planner (exact is expensive).
            w = run(prob, pl, timeout_s=timeout) if r.ok and not d["cold"] and cold <= 5.0 else None
            d["cold"].append(cold)
            d["warm"].append(w.seconds if w else None)
            d["ok"].append(r.ok and (pl.algorithm != "exact" or r.status == "solved"))  # exact at a deadline is unproven
            d["len"].append(r.length)
            d["scen"].append(scen)
            d["status"].append(r.status)
            a = per[(name, "astar")]["cold"]
            if pl.algorithm != "astar" and a:
                d["vs_astar"].append(cold / a[-1])
    verdict: dict[str, list[tuple[float, str, str]]] = {"thetastar": [], "exact": []}
    unmeasured: dict[str, list[str]] = {}
    for (name, label), d in per.items():
        if label not in avail:
            table.add(name, label, "0", "—", "—", "—", "—", "—", "—", "—", f"not available: {missing.get(label, '')}")
            continue
        n = len(d["cold"])
        if n == 0:
            table.add(name, label, "0", "—", "—", "—", "—", "—", "—", "—", "not run: section budget spent")
            unmeasured.setdefault(label, []).append(name)
            continue
        ex = per.get((name, "exact"), {}).get("len", [])
        ratios = [ln / e for ln, e in zip(d["len"], ex) if ln and e] if len(ex) == n else []
        vs_scen = [ln / sc for ln, sc in zip(d["len"], d["scen"]) if ln and sc]
        bad = [st for st, ok in zip(d["status"], d["ok"]) if not ok]
        table.add(
            name, label, n, fmt_pct(sum(d["ok"]), n), fmt_s(median(d["cold"])), fmt_s(max(d["cold"])), fmt_s(median(d["warm"])),
            fmt_x(median(d["vs_astar"])), fmt_num(median(ratios)), fmt_num(median(vs_scen)),
            ("failed: " + ", ".join(bad)) if bad else "",
        )
        if label in verdict:
            med = median(d["cold"])
            verdict[label].append((float(med) if all(d["ok"]) and med is not None else float("inf"), name, ", ".join(bad)))
    for name, why in notes.items():
        table.add(name, "all", "0", "—", "—", "—", "—", "—", "—", "—", why)
    partial = "quick run" if q else None
    for label, bound in (("thetastar", THETA_MAX_S), ("exact", EXACT_MAX_S)):
        vals = verdict[label]
        if not vals:
            rec.target(f"{label}-512", f"`{label}` not measured on 512² ({missing.get(label, 'section budget')})", None)
            continue
        worst = max(v[0] for v in vals)
        per_map = "; ".join(f"{name} {fmt_s(v, 4)}" if np.isfinite(v) else f"{name} failed ({bad})" for v, name, bad in vals)
        rec.target(
            f"{label}-512",
            f"{label}, cold median per 512² map: {per_map} (target ≤ {fmt_s(bound)} on each)",
            worst <= bound, partial or (f"not run on {', '.join(unmeasured[label])}" if label in unmeasured else None),
        )
