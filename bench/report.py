"""Assemble ``docs/benchmarks.md``: header, Targets, then one block per section.

Each section's block carries its measured data as JSON in an HTML comment, so a later
``--only`` run re-renders the sections it did not re-run from the file itself (their
"measured" line keeps their own date and mode).
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import time
from pathlib import Path
from typing import Any

from .record import SectionSpec

__all__ = ["machine_info", "read_previous", "render"]

_BLOCK = re.compile(r"<!-- bench:section (?P<name>[\w.-]+) -->.*?<!-- bench:data (?P<data>.*?) -->.*?<!-- /bench:section (?P=name) -->", re.DOTALL)


def machine_info() -> dict[str, str]:
    """What the figures depend on: cores, CPU, memory, versions, commit, load."""
    info: dict[str, str] = {"nproc": str(os.cpu_count() or "?")}
    try:
        info["nproc"] = subprocess.run(["nproc"], check=False, capture_output=True, text=True, timeout=5).stdout.strip() or info["nproc"]
    except (OSError, subprocess.SubprocessError):
        pass
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    info["cpu"] = cpu
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory"] = f"{int(line.split()[1]) / 2**20:.1f} GiB"
    except OSError:
        pass
    import numba
    import numpy
    import scipy

    info["python"] = platform.python_version()
    info["numpy"] = numpy.__version__
    info["scipy"] = scipy.__version__
    info["numba"] = numba.__version__
    for pkg in ("pathfinding", "pyastar2d"):
        try:
            from importlib.metadata import version

            info[pkg] = version(pkg)
        except Exception:  # noqa: BLE001
            info[pkg] = "not installed"
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], check=False, capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "planners"], check=False, capture_output=True, text=True, timeout=5).stdout.strip()
        info["commit"] = (rev or "?") + (" (planners/ has uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        info["commit"] = "?"
    info["load"] = " ".join(f"{x:.2f}" for x in os.getloadavg())
    return info


def read_previous(path: Path) -> dict[str, dict[str, Any]]:
    """Section data embedded in an existing report, by section name."""
    if not path.exists():
        return {}
    out = {}
    for m in _BLOCK.finditer(path.read_text()):
        try:
            out[m.group("name")] = json.loads(m.group("data"))
        except json.JSONDecodeError:
            continue
    return out


def _cell(s: Any) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _table(block: dict[str, Any]) -> list[str]:
    cols = block["columns"]
    lines = [f"**{block['title']}**", "", "| " + " | ".join(_cell(c) for c in cols) + " |", "|" + "---|" * len(cols)]
    for row in block["rows"]:
        lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
    if not block["rows"]:
        lines.append("| " + " | ".join(["(no rows)"] + [""] * (len(cols) - 1)) + " |")
    lines.append("")
    for note in block.get("notes", []):
        lines += [f"> {note}", ""]
    return lines


def _section(spec_title: str, data: dict[str, Any]) -> list[str]:
    name = data["name"]
    status = data.get("status", "?")
    mode = "quick" if data.get("quick") else "full"
    lines = [f"<!-- bench:section {name} -->", f"## {spec_title}", ""]
    load = f"; 1-min load average {data['load_start']} at start, {data.get('load_end') if data.get('load_end') is not None else '?'} at end" if "load_start" in data else ""
    meta = (
        f"*Measured {data.get('measured_at', '?')} in a {mode} run: {data.get('elapsed_s', 0):.0f} s of a "
        f"{data.get('budget_s', 0):.0f} s budget{load} (2 cores, shared); status **{status}**.*"
    )
    lines += [meta, ""]
    if status in ("cut", "crashed"):
        lines += [f"> **This section did not finish:** {data.get('error') or status}. The rows it measured before that are kept.", ""]
    for block in data.get("blocks", []):
        if block["kind"] == "text":
            lines += [block["text"], ""]
        else:
            lines += _table(block)
    if status == "error" and data.get("error"):
        lines += ["> **The section raised an exception** (the rows before it are kept):", "", "```", data["error"].strip()[-3000:], "```", ""]
    payload = json.dumps(data, ensure_ascii=False).replace("--", "-\\u002d")
    lines += [f"<!-- bench:data {payload} -->", f"<!-- /bench:section {name} -->", ""]
    return lines


def _verdict(t: dict[str, Any] | None) -> str:
    if t is None:
        return "NOT MEASURED"
    met = t.get("met")
    word = "MET" if met is True else "NOT MET" if met is False else "NOT MEASURED"
    if t.get("partial") and met is not None:
        word += f" (partial: {t['partial']})"
    return f"**{word}**"


def render(
    specs: list[SectionSpec],
    data: dict[str, dict[str, Any]],
    missing_providers: dict[str, str],
    info: dict[str, str],
    run: dict[str, Any],
) -> str:
    """The whole markdown document."""
    lines = [
        "# Benchmarks",
        "",
        (
            "Generated by `make bench` (`python -m bench`); do not edit by hand. Not a test: nothing here fails a build. "
            "The machine is shared and noisy, so every time is a median and speed is also given as a ratio to a "
            "baseline measured in the same process right next to it."
        ),
        "",
        f"- Generated: {time.strftime('%Y-%m-%d %H:%M:%S %Z')} by `{run['command']}` "
        f"({'quick' if run['quick'] else 'full'} run of {', '.join(run['ran']) or 'no section'}; {run['elapsed_s']:.0f} s)"
        + (f"; kept from the previous report: {', '.join(run['kept'])} (each section's own line says when and how it was measured)" if run.get("kept") else ""),
        f"- Machine: {info.get('nproc')} cores (`nproc`), {info.get('cpu')}, {info.get('memory', '?')} RAM; load average at start {run.get('load_start', '?')}, at end {info.get('load')}",
        (
            f"- Software: Python {info.get('python')}, numpy {info.get('numpy')}, scipy {info.get('scipy')}, numba {info.get('numba')}, "
            f"pathfinding {info.get('pathfinding')}, pyastar2d {info.get('pyastar2d')}; commit {info.get('commit')}"
        ),
        "",
        "## Targets",
        "",
        "Each verdict is computed from the measured row quoted beside it.",
        "",
        "| Target | Measured | Verdict | Section |",
        "|---|---|---|---|",
    ]
    for spec in specs:
        sd = data.get(spec.name)
        for t in spec.targets:
            got = (sd or {}).get("targets", {}).get(t.id)
            measured = got["measured"] if got else ("section not run" if sd is None else "not decided (section cut or failed before it)")
            lines.append(f"| {_cell(t.text)} | {_cell(measured)} | {_verdict(got)} | {spec.name} |")
    lines.append("")
    for spec in specs:
        sd = data.get(spec.name)
        if sd is None:
            lines += [f"<!-- bench:section-missing {spec.name} -->", f"## {spec.title}", "", f"*Not run yet: `python -m bench --only {spec.name}`.*", ""]
            continue
        lines += _section(spec.title, sd)
    if missing_providers:
        lines += ["## Not available yet", ""]
        for title, why in missing_providers.items():
            lines.append(f"- {title}: not available ({why}).")
        lines.append("")
    return "\n".join(lines)
