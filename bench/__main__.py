"""``python -m bench [--quick] [--only SECTION ...]``: run the benchmarks, (re)write the report.

The sections run in a worker subprocess (one for the whole run, so numba compiles once).
The parent watches each section's wall time; past its hard cap it kills the worker, marks
the section ``cut`` (its saved rows are kept) and starts a new worker for the sections
left. So a planner that hangs costs one section, never the run.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .record import SectionSpec
from .report import machine_info, read_previous, render
from .sections import load

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
POLL_S = 0.5


def _log(msg: str) -> None:
    print(f"[bench {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _read(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _kill(proc: subprocess.Popen) -> None:
    """End the worker we started, and its children (its own process group)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def _run_sections(specs: list[SectionSpec], quick: bool, outdir: Path) -> dict[str, dict[str, Any]]:
    """Run ``specs`` in worker subprocesses; return each section's data by name."""
    results: dict[str, dict[str, Any]] = {}
    remaining = [s.name for s in specs]
    by_name = {s.name: s for s in specs}
    while remaining:
        cmd = [sys.executable, "-m", "bench.worker", str(outdir), *(["--quick"] if quick else []), *remaining]
        with open(outdir / "worker.log", "ab") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, cwd=Path(__file__).resolve().parent.parent)
        current, started, last_note = None, time.time(), 0.0
        cut: str | None = None
        while proc.poll() is None:
            time.sleep(POLL_S)
            prog = _read(outdir / "progress.json")
            if prog and prog.get("section") != current:
                if current:
                    _log(f"{current}: done in {time.time() - started:.0f} s")
                current, started = prog.get("section"), prog.get("started", time.time())
                if current:
                    _log(f"{current}: started (budget {by_name[current].budget(quick):.0f} s, hard cap {by_name[current].hard_cap(quick):.0f} s)")
            if current and time.time() - started > by_name[current].hard_cap(quick):
                _log(f"{current}: over its hard cap, killing the worker")
                _kill(proc)
                cut = current
                break
            if current and time.time() - last_note > 30:
                last_note = time.time()
                d = _read(outdir / f"{current}.json")
                rows = sum(len(b.get("rows", [])) for b in (d or {}).get("blocks", []))
                _log(f"{current}: {time.time() - started:.0f} s, {rows} rows so far")
        if current and cut is None and proc.returncode == 0:
            _log(f"{current}: done in {time.time() - started:.0f} s")
        # Collect what every section saved; decide what is left.
        for name in list(remaining):
            d = _read(outdir / f"{name}.json")
            if d is None:
                continue
            if d.get("status") == "running":
                if name == cut:
                    d["status"] = "cut"
                    d["elapsed_s"] = round(time.time() - started, 1)
                    d["error"] = f"killed at its hard cap of {by_name[name].hard_cap(quick):.0f} s"
                else:
                    d["status"] = "crashed"
                    tail = (outdir / "worker.log").read_text(errors="replace").strip().splitlines()[-5:]
                    d["error"] = f"the worker exited with code {proc.returncode}: " + " / ".join(tail)
            results[name] = d
        done = [n for n in remaining if n in results]
        if not done:
            tail = (outdir / "worker.log").read_text(errors="replace").strip().splitlines()[-5:]
            _log("the worker failed before any section: " + " / ".join(tail))
            break
        remaining = [n for n in remaining if n not in results]
        if remaining:
            _log(f"restarting the worker for: {', '.join(remaining)}")
    return results


def main(argv: list[str] | None = None) -> int:
    sections, missing = load()
    names = [s.name for s in sections]
    ap = argparse.ArgumentParser(prog="python -m bench", description="Run gridplan's benchmarks and write docs/benchmarks.md.")
    ap.add_argument("--quick", action="store_true", help="few seeds and lines (development; about 2 minutes)")
    ap.add_argument("--only", nargs="+", metavar="SECTION", choices=names, help=f"run only these sections, keep the others from the existing report ({', '.join(names)})")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="report path (default docs/benchmarks.md)")
    ap.add_argument("--list", action="store_true", help="list the sections and exit")
    args = ap.parse_args(argv)
    if args.list:
        for s in sections:
            print(f"{s.name:10s} {s.title}  (budget {s.budget(False):.0f} s full, {s.budget(True):.0f} s quick)")
        for title, why in missing.items():
            print(f"{'-':10s} {title}: not available ({why})")
        return 0
    chosen = [s for s in sections if not args.only or s.name in args.only]
    load_start = " ".join(f"{x:.2f}" for x in os.getloadavg())
    t0 = time.time()
    _log(f"running {', '.join(s.name for s in chosen)} ({'quick' if args.quick else 'full'}); planned budget {sum(s.budget(args.quick) for s in chosen):.0f} s")
    with tempfile.TemporaryDirectory(prefix="gridplan-bench-") as tmp:
        results = _run_sections(chosen, args.quick, Path(tmp))
    data = read_previous(args.out) if args.only else {}
    data = {k: v for k, v in data.items() if k in names}
    kept = [k for k in names if k in data and k not in results]
    data.update(results)
    elapsed = time.time() - t0
    run = {
        "command": "python -m bench" + (" --quick" if args.quick else "") + (" --only " + " ".join(args.only) if args.only else ""),
        "quick": args.quick,
        "ran": [s.name for s in chosen],
        "elapsed_s": elapsed,
        "load_start": load_start,
        "kept": kept,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(render(sections, data, missing, machine_info(), run))
    _log(f"wrote {args.out} in {elapsed:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
