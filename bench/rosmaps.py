"""Section: real ROS maps and a 4096² map through the service (issue 8).

For each shared ROS map (TurtleBot3 world, Nav2 depot and warehouse) and a synthetic
4096 × 4096 warehouse, a fresh ``gridplan serve`` with one pool worker: the upload time
of the map_server YAML + image (``POST /maps/upload`` through :mod:`service.client`), then
per algorithm and clearance (0 and 0.2 m, in metres through ``units: metres``) the first
plan (the worker builds the map's geometry) and the warm plan (median of two repeats of
the same request), and at the end the worker's peak resident set (Linux ``VmHWM`` of the
pool's processes). Plans have a deadline, so a row may say ``deadline_exceeded``; that
is the figure, not hidden.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from .record import Config, Recorder, SectionSpec, TargetSpec
from .service import Server, _descendants

ONE_WORKER_ENV = {"GRIDPLAN_LOG_LEVEL": "info", "GRIDPLAN_WORKERS": "1", "GRIDPLAN_KILL_GRACE_S": "5"}

__all__ = ["SECTIONS", "run_rosmaps"]

RSS_MAX_MB = 1536.0
RADIUS_M = 0.2
ALGORITHMS: dict[str, dict[str, Any]] = {
    "astar": {},
    "thetastar": {},
    "exact": {},
    "mga": {"params": {"iterations": 5}},
    "mpso": {},  # default parameters: with the route guidance it needs no cap (4096²: 140-170 iterations)
}
BIG_ALGORITHMS = ("astar", "thetastar", "exact", "mpso", "mga")  # all: MGA* too, since it draws from the mesh (it took minutes on the visibility graph)


def _big_map(tmp: Path, n: int = 4096, resolution: float = 0.05) -> tuple[Path, tuple[float, float], tuple[float, float]]:
    """A synthetic n x n warehouse (outer wall, rows of shelves) as map_server YAML + PGM."""
    from PIL import Image

    occ = np.zeros((n, n), dtype=bool)
    occ[:4, :] = occ[-4:, :] = occ[:, :4] = occ[:, -4:] = True
    for top in range(100, n - 200, 60):
        for left in range(100, n - 300, 320):
            occ[top : top + 12, left : left + 260] = True
    img = np.where(occ, 0, 254).astype(np.uint8)
    Image.fromarray(img, mode="L").save(tmp / "big.pgm")
    (tmp / "big.yaml").write_text(
        f"image: big.pgm\nresolution: {resolution}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    # free corridors: row 70 near the top-left, row n - 110 near the bottom-right
    start = ((50 + 0.5) * resolution, (n - 1 - 70 + 0.5) * resolution)
    goal = ((n - 60 + 0.5) * resolution, (110 + 0.5) * resolution)
    return tmp / "big.yaml", start, goal


def _cases(tmp: Path) -> list[tuple[str, Path, tuple[float, float], tuple[float, float], tuple[str, ...]]]:
    out = []
    try:
        from tests.service import rosmaps
    except ImportError:  # pragma: no cover - the bench runs from the repository
        rosmaps = None  # type: ignore[assignment]
    if rosmaps is not None and rosmaps.ros_data_dir() is not None:
        for name in rosmaps.MAPS:
            m = rosmaps.load(name)
            start, goal = m.endpoints(RADIUS_M)
            algs = BIG_ALGORITHMS if name == "nav2_warehouse" else tuple(ALGORITHMS)
            out.append((name, m.yaml_path, start, goal, algs))
    path, start, goal = _big_map(tmp)
    out.append(("synthetic 4096²", path, start, goal, BIG_ALGORITHMS))
    return out


def _peak_rss_mb(server: Server) -> float | None:
    assert server.proc is not None
    peaks = []
    for pid in _descendants(server.proc.pid):
        if pid == server.proc.pid:
            continue
        try:
            with open(f"/proc/{pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmHWM:"):
                        peaks.append(int(line.split()[1]) / 1024)
        except OSError:
            continue
    return max(peaks) if peaks else None


def _plan(gp: Any, body: dict[str, Any]) -> tuple[float, str, float | None]:
    t0 = time.perf_counter()
    job = gp.plan(body, wait=60)
    if job.status not in ("succeeded", "failed", "cancelled"):
        job = gp.wait(job, timeout=120, check=False)
    elapsed = time.perf_counter() - t0
    status = job.status if job.error is None else job.error.code
    return elapsed, status, None if job.result is None else job.result.length_m


def run_rosmaps(cfg: Config, rec: Recorder) -> None:
    from service.client import Client, GridplanError

    rec.text(
        "One fresh server per map with `GRIDPLAN_WORKERS=1`; times are wall seconds seen by the client "
        "(`POST /plan?wait=60`, polling after that), so they include the HTTP round trip and the job's "
        "queueing. *first* is the first plan at that clearance (the worker unpacks the map and builds its "
        "geometry), *warm* the median of two repeats. Plans have a 30 s deadline. Measured on a shared, "
        "loaded 2-core machine."
    )
    table = rec.table(
        "ROS maps and a 4096² map through the service",
        ["map", "cells", "upload s", "algorithm", "clearance m", "first s", "warm s", "status", "length m"],
    )
    rss_table = rec.table("Peak resident set of the pool worker", ["map", "cells", "peak RSS MB"])
    big_rss: float | None = None
    big_killed = False
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        for name, yaml_path, start, goal, algs in _cases(tmp):
            if rec.budget.expired():
                table.note(f"{name}: skipped, the section's budget ran out")
                continue
            folder = tmp / name.replace(" ", "_").replace("²", "2")
            folder.mkdir(exist_ok=True)
            server = Server(folder, ONE_WORKER_ENV)  # one pool worker, so warm plans reach the warm worker
            server.start()
            try:
                with Client(server.base, timeout=300) as gp:
                    t0 = time.perf_counter()
                    info = gp.upload_ros_map(yaml_path)
                    upload_s = time.perf_counter() - t0
                    cells = info.width * info.height
                    peak = 0.0
                    for algorithm in algs:
                        for clearance in (0.0, RADIUS_M):
                            if rec.budget.expired():
                                break
                            body = {
                                "map": {"id": info.id}, "units": "metres", "start": list(start), "goal": list(goal),
                                "clearance": clearance, "algorithm": algorithm, "seed": 1, "timeout_s": 30,
                                **ALGORITHMS[algorithm],
                            }
                            try:
                                first, status, length = _plan(gp, body)
                                peak = max(peak, _peak_rss_mb(server) or 0.0)  # before a kill can replace it
                                warm = statistics.median(_plan(gp, {**body, "seed": s})[0] for s in (2, 3))
                                peak = max(peak, _peak_rss_mb(server) or 0.0)
                            except GridplanError as exc:
                                first, warm, status, length = float("nan"), float("nan"), exc.code, None
                            table.add(
                                name, f"{cells:,}", f"{upload_s:.2f}", algorithm, f"{clearance:g}", f"{first:.2f}",
                                f"{warm:.2f}", status, "" if length is None else f"{length:.2f}",
                            )
                    rss = max(peak, _peak_rss_mb(server) or 0.0) or None
                    rss_table.add(name, f"{cells:,}", "?" if rss is None else f"{rss:.0f}")
                    if cells >= 4096 * 4096:
                        big_rss = rss
                        big_killed = any(r[0] == name and r[7] == "deadline_exceeded" for r in table.rows)
            finally:
                server.stop()
    if big_rss is None:
        rec.target("rosmaps-rss", "not measured", None)
    elif big_killed:  # a worker killed at its deadline is replaced: its peak is a lower bound only
        rec.target("rosmaps-rss", f"≥ {big_rss:.0f} MB (lower bound)", None,
                   partial="plans on the 4096² map hit their deadline and their worker was replaced")
    else:
        rec.target("rosmaps-rss", f"{big_rss:.0f} MB", big_rss <= RSS_MAX_MB)


SECTIONS = [
    SectionSpec(
        "rosmaps",
        "9. ROS maps and 4096² maps through the service (issue 8)",
        run_rosmaps,
        (900, 300),
        (TargetSpec("rosmaps-rss", f"ROS maps: peak RSS of a worker ≤ {RSS_MAX_MB:.0f} MB at 4096²"),),
    ),
]
