"""Issue 22: `exact` against the published C++ Polyanya (Cui, Harabor, Grastien, IJCAI 2017).

Per map, 50 queries, each timed in one session alternating (peer on its mesh, peer on our
mesh, our bare search, our ``plan()``), in rounds; a query's time is the median over rounds
of each batch's median, a map's the median over its queries:

* **peer, triangle mesh**: the peer's own pipeline: grid -> ``gridmap2poly`` -> Fade2D
  constrained triangulation (``poly2mesh``) -> ``meshmerger`` (merged convex polygons);
* **peer, our mesh**: our mesh (:mod:`planners.anyangle.polyanya.mesh`, merged rectangles)
  written in the peer's ``.mesh`` format (version 2): same mesh, other implementation;
* **ours, bare**: :func:`planners.anyangle.polyanya.shortest_path` on the prepared mesh;
* **ours, plan()**: ``plan(problem, "exact")`` warm (mesh cached; the Problem made beforehand).

The peer's searches are timed in ``bench/peer/polyanya_driver.cpp`` (steady_clock around
``SearchInstance::search()`` alone; mesh load excluded), a subprocess fed one query at a
time, so its runs interleave with ours. Lengths must agree to 1e-9 relative: peer vs
``plan()`` on both meshes, and bare vs ``plan()``. The peer's coordinates: cell ``(x, y)`` is
``[x, x+1] x [y, y+1]``, so its endpoints are ours + 0.5 on its own mesh (../shared/DESIGN.md §1);
our exported mesh keeps our coordinates. On our mesh the peer sees every vertex on a wall as a
corner (its format marks a vertex next to an obstacle, not a convex one) and searches the dead-end
polygons that our search skips: what it costs the peer there is part of "mesh quality".

Build the peer (in /tmp/peer; nothing of it goes into this repository)::

    # the Polyanya sources as published with the paper: github.com/ChenJJJ/pathfinding-algorithm
    # (a 2018 upload of the authors' code), commit c3a78a96fd4c1f57ab47d31bba296ed5886887f7, folder polyanya/
    git clone https://github.com/ChenJJJ/pathfinding-algorithm /tmp/peer/src
    git -C /tmp/peer/src checkout c3a78a96fd4c1f57ab47d31bba296ed5886887f7
    cd /tmp/peer/src/polyanya
    g++ -std=c++11 -O3 -march=native -DNDEBUG -Isearch -Istructs -Ihelpers \\
        search/*.cpp structs/*.cpp helpers/*.cpp /work/main/bench/peer/polyanya_driver.cpp -o /tmp/peer/polyanya_driver
    cd utils && mkdir -p bin   # the mesh tool chain (Fade2D: bundled libfade2d.so, student licence; needs libgmp)
    g++ -std=c++11 -O3 -march=native -DNDEBUG -w gridmap2poly.cpp -o bin/gridmap2poly
    g++ -std=c++11 -O3 -march=native -DNDEBUG -w meshmerger.cpp -o bin/meshmerger
    g++ -std=c++11 -O3 -march=native -DNDEBUG -w -Ifadeutils -Ifade2d fadeutils/polymap.cpp poly2mesh.cpp \\
        -o bin/poly2mesh -Llib/ubuntu16.10_x86_64 -lfade2d -Wl,-rpath=$PWD/lib/ubuntu16.10_x86_64

(``github.com/xiangzebo/Polyanya`` is a modified fork, a field added to the search node; its
build loops forever on g++ 12, so it is not the peer.) Then::

    GRIDPLAN_PEER_POLYANYA=/tmp/peer/polyanya_driver \\
    GRIDPLAN_PEER_POLYANYA_UTILS=/tmp/peer/src/polyanya/utils/bin python -m bench.peer_polyanya

Environment: ``GRIDPLAN_PEER_POLYANYA`` the driver (without it: print these steps, exit 0);
``GRIDPLAN_PEER_POLYANYA_UTILS`` the folder of ``gridmap2poly``, ``poly2mesh``, ``meshmerger``
(without it the triangle-mesh column is skipped); ``GRIDPLAN_PEER_WORKDIR`` where meshes,
query files and per-query CSVs go (default ``/tmp/gridplan-peer-polyanya``);
``GRIDPLAN_PEER_QUERIES`` (50), ``GRIDPLAN_PEER_ROUNDS`` (5), ``GRIDPLAN_PEER_MAPS``
(comma-separated map names to keep).
"""

from __future__ import annotations

import gc
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from planners import Problem, plan
from planners.anyangle import polyanya
from planners.anyangle.polyanya import Mesh
from planners.formats.movingai import load_map, load_scen

from .bigmaps import game_map, street_map
from .cases import MOVINGAI_DIR
from .exact import _queries  # the same seeded queries as bench/exact.py's

__all__ = ["export_mesh", "main", "triangle_mesh"]

BUDGET_US = 10_000.0
"""Each batch repeats one query until this many microseconds are spent (between the rep bounds)."""
MIN_REPS, MAX_REPS = 3, 2000
REL_TOL = 1e-9

Query = tuple[tuple[int, int], tuple[int, int]]


def _maps(n: int) -> list[tuple[str, NDArray[np.bool_], list[Query]]]:
    """The four maps and their queries: scenario lines evenly spread over the file, or bench/exact.py's."""
    out = []
    for name, map_path, scen_path in (
        ("8room_000", MOVINGAI_DIR / "8room_000.map", MOVINGAI_DIR / "8room_000.map.scen"),
        ("den520d", MOVINGAI_DIR.parent / "mapf" / "den520d.map", MOVINGAI_DIR.parent / "mapf" / "den520d-random-1.scen"),
    ):
        grid = np.asarray(load_map(map_path), dtype=bool)
        lines = load_scen(scen_path)
        idx = np.linspace(0, len(lines) - 1, n).round().astype(int)
        out.append((name, grid, [(lines[i].start, lines[i].goal) for i in idx]))
    for name, grid in (("street-1024", street_map(1024, 0)), ("game-1024", game_map(1024, 0))):
        out.append((name, grid, _queries(grid, n, 11)))
    return out


def export_mesh(mesh: Mesh, path: Path) -> tuple[int, int]:
    """Write ``mesh`` in Polyanya's ``.mesh`` format, version 2; returns (vertices, polygons).

    Slots at the same line crossing become one vertex; its polygons are those of the four
    quadrants around it (NE, NW, SW, SE: counter-clockwise), consecutive repeats and
    obstacles (-1) merged. Polyanya's neighbour ``p[i]`` faces edge ``v[i-1] -> v[i]``; ours,
    ``enbr[k]``, faces slot ``k -> k+1``: the list is rolled by one.
    """
    nx = len(mesh.xs)
    assert not mesh.repaired  # a built mesh's slots are in polygon order, all of them read
    vi, vj = np.searchsorted(mesh.xs, mesh.vx), np.searchsorted(mesh.ys, mesh.vy)
    assert np.array_equal(mesh.xs[vi], mesh.vx) and np.array_equal(mesh.ys[vj], mesh.vy)
    keys, vid = np.unique(vj * nx + vi, return_inverse=True)
    uj, ui = np.divmod(keys, nx)
    rp = np.asarray(mesh.rect_poly)  # a plain array or a VersionedGrid
    quads = np.stack([rp[uj + 1, ui + 1], rp[uj + 1, ui], rp[uj, ui], rp[uj, ui + 1]], axis=1).tolist()
    xs, ys = mesh.xs[ui].tolist(), mesh.ys[uj].tolist()
    lines = ["mesh", "2", f"{len(keys)} {mesh.n_polygons}"]
    for x, y, q in zip(xs, ys, quads, strict=True):
        around = [p for k, p in enumerate(q) if p != q[k - 1]] or q[:1]
        lines.append(f"{x!r} {y!r} {len(around)} " + " ".join(map(str, around)))
    slots, enbr, vids = mesh.slots.tolist(), mesh.enbr.tolist(), vid.tolist()
    for p in range(mesh.n_polygons):
        s, e = slots[p]
        nbrs = [enbr[e - 1]] + enbr[s : e - 1]
        lines.append(f"{e - s} " + " ".join(map(str, vids[s:e])) + " " + " ".join(map(str, nbrs)))
    path.write_text("\n".join(lines) + "\n")
    return len(keys), mesh.n_polygons


def triangle_mesh(grid: NDArray[np.bool_], utils: Path, stem: Path) -> Path:
    """The peer's own mesh of ``grid``: ``gridmap2poly | poly2mesh | meshmerger`` (Fade2D's licence banner dropped)."""
    rows = ["".join(r) for r in np.where(grid, "@", ".")]  # '@' blocked; the peer reads only S W T @ O as blocked
    text = f"type octile\nheight {grid.shape[0]}\nwidth {grid.shape[1]}\nmap\n" + "\n".join(rows) + "\n"
    stem.with_suffix(".map").write_text(text)
    poly = subprocess.run([utils / "gridmap2poly"], input=text.encode(), capture_output=True, check=True).stdout
    tri = subprocess.run([utils / "poly2mesh"], input=poly, capture_output=True, check=True).stdout
    tri = b"\n".join(ln for ln in tri.splitlines() if ln[:1] not in (b"-", b"*", b" ", b"")) + b"\n"
    merged = subprocess.run([utils / "meshmerger"], input=tri, capture_output=True, check=True).stdout
    out = stem.with_suffix(".merged.mesh")
    out.write_bytes(merged)
    return out


class Peer:
    """One driver process on one mesh and query file; :meth:`run` times one query there."""

    def __init__(self, driver: str, mesh: Path, queries: Path) -> None:
        self.proc = subprocess.Popen([driver, str(mesh), str(queries)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        ready = self.proc.stdout.readline()
        if not ready.startswith("ready"):
            raise RuntimeError(f"peer driver failed on {mesh}: {ready!r}")

    def run(self, i: int) -> tuple[float, float]:
        """(median µs, length) of query ``i``; length inf when the peer finds no path."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(f"{i} {BUDGET_US} {MIN_REPS} {MAX_REPS}\n")
        self.proc.stdin.flush()
        j, us, _, length = self.proc.stdout.readline().split()
        assert int(j) == i
        return float(us), (float(length) if float(length) >= 0 else math.inf)

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def _batch(fn: Callable[[], float]) -> tuple[float, float]:
    """(median µs, length) of ``fn`` repeated as the driver repeats a query (GC off, as in timeit)."""
    times: list[float] = []
    length = math.nan
    enabled = gc.isenabled()
    gc.disable()
    try:
        while len(times) < MIN_REPS or (sum(times) < BUDGET_US and len(times) < MAX_REPS):
            t0 = time.perf_counter_ns()
            length = fn()
            times.append((time.perf_counter_ns() - t0) / 1000)
    finally:
        if enabled:
            gc.enable()
    return statistics.median(times), length


def _measure(k: str, i: int, peers: dict[str, Peer], mesh: Mesh, p: Problem, a: tuple[int, int],
             b: tuple[int, int]) -> tuple[float, float]:
    """One batch of contender ``k`` on query ``i``: (median µs, length)."""
    if k in peers:
        return peers[k].run(i)
    if k == "bare":
        return _batch(lambda: polyanya.shortest_path(mesh, a, b).length)
    return _batch(lambda: _plan_length(p))


def _plan_length(p: Problem) -> float:
    length = plan(p, "exact").length
    return math.inf if length is None else float(length)


def _agree(a: float, b: float) -> bool:
    return a == b or abs(a - b) <= REL_TOL * max(abs(a), abs(b))


@dataclass
class Row:
    """One map's results: per-query times (µs) and length disagreements per contender."""

    name: str
    polygons: dict[str, int] = field(default_factory=dict)
    us: dict[str, list[float]] = field(default_factory=dict)
    bad: dict[str, int] = field(default_factory=dict)


CONTENDERS = ("peer-tri", "peer-ours", "bare", "plan")


def _run_map(name: str, grid: NDArray[np.bool_], queries: list[Query], driver: str, utils: Path | None, work: Path,
             rounds: int) -> Row:
    row = Row(name)
    p0 = Problem.create(grid, *queries[0])
    plan(p0, "exact")
    mesh = polyanya.prepare(p0.geometry)
    problems = [p0.with_endpoints(a, b) for a, b in queries]
    stem = work / name
    ours_q, tri_q = stem.with_suffix(".ours.q"), stem.with_suffix(".tri.q")
    ours_q.write_text("".join(f"{a[0]} {a[1]} {b[0]} {b[1]}\n" for a, b in queries))
    tri_q.write_text("".join(f"{a[0] + 0.5} {a[1] + 0.5} {b[0] + 0.5} {b[1] + 0.5}\n" for a, b in queries))
    _, row.polygons["ours"] = export_mesh(mesh, stem.with_suffix(".ours.mesh"))
    peers = {"peer-ours": Peer(driver, stem.with_suffix(".ours.mesh"), ours_q)}
    if utils is not None:
        t0 = time.perf_counter()
        tri = triangle_mesh(grid, utils, stem)
        print(f"{name}: peer's merged triangle mesh built in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        row.polygons["peer-tri"] = int(tri.read_text().split(maxsplit=4)[3])
        peers["peer-tri"] = Peer(driver, tri, tri_q)
    csv = ["query,contender,round,us,length"]
    row.us = {c: [] for c in CONTENDERS}
    row.bad = dict.fromkeys(CONTENDERS, 0)
    for i, (p, (a, b)) in enumerate(zip(problems, queries, strict=True)):
        per: dict[str, list[float]] = {k: [] for k in CONTENDERS if k in peers or k in ("bare", "plan")}
        lengths: dict[str, float] = {}
        for r in range(rounds):
            for k, times in per.items():  # peer, ours, peer, ours: one after the other
                us, lengths[k] = _measure(k, i, peers, mesh, p, a, b)
                times.append(us)
                csv.append(f"{i},{k},{r},{us:.3f},{lengths[k]!r}")
        for k, times in per.items():
            row.us[k].append(statistics.median(times))
            if k != "plan" and not _agree(lengths[k], lengths["plan"]):
                row.bad[k] += 1
                print(f"{name} query {i} {a}->{b}: {k} length {lengths[k]!r} vs plan() {lengths['plan']!r}", file=sys.stderr)
    for peer in peers.values():
        peer.close()
    stem.with_suffix(".csv").write_text("\n".join(csv) + "\n")
    polyanya.clear_cache()
    return row


def _fmt_us(v: list[float]) -> str:
    return f"{statistics.median(v):,.0f}" if v else "—"


def _ratio(num: list[float], den: list[float]) -> str:
    """Ratio of the medians, then the median of the per-query ratios in brackets."""
    if not num or not den:
        return "—"
    paired = statistics.median(n / d for n, d in zip(num, den, strict=True))
    return f"{statistics.median(num) / statistics.median(den):.2f}× ({paired:.2f}×)"


def table(rows: list[Row], n: int, rounds: int) -> str:
    """The markdown table of medians and ratios."""
    out = [
        (f"Median µs over {n} queries (each: median over {rounds} alternating rounds of a batch's median). "
         "Ratios: of the medians (median of per-query ratios)."),
        "",
        ("| Map | polygons peer-tri / ours | peer, triangle mesh | peer, our mesh | ours, bare | ours, plan() "
         "| plan() / peer-tri | plan() / peer-our-mesh | bare / peer-our-mesh | length disagreements (tri / our mesh / bare) |"),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        u = r.us
        bad = " / ".join(str(r.bad[k]) if u[k] else "—" for k in ("peer-tri", "peer-ours", "bare"))
        out.append(
            f"| {r.name} | {r.polygons.get('peer-tri', '—')} / {r.polygons['ours']} | {_fmt_us(u['peer-tri'])} "
            f"| {_fmt_us(u['peer-ours'])} | {_fmt_us(u['bare'])} | {_fmt_us(u['plan'])} | {_ratio(u['plan'], u['peer-tri'])} "
            f"| {_ratio(u['plan'], u['peer-ours'])} | {_ratio(u['bare'], u['peer-ours'])} | {bad} |"
        )
    return "\n".join(out)


def main() -> int:
    driver = os.environ.get("GRIDPLAN_PEER_POLYANYA")
    if not driver:
        print(__doc__)
        print("GRIDPLAN_PEER_POLYANYA is not set: build the peer as above and point it at the driver.")
        return 0
    utils_env = os.environ.get("GRIDPLAN_PEER_POLYANYA_UTILS")
    utils = Path(utils_env) if utils_env else None
    work = Path(os.environ.get("GRIDPLAN_PEER_WORKDIR", "/tmp/gridplan-peer-polyanya"))
    work.mkdir(parents=True, exist_ok=True)
    n = int(os.environ.get("GRIDPLAN_PEER_QUERIES", "50"))
    rounds = int(os.environ.get("GRIDPLAN_PEER_ROUNDS", "5"))
    keep = {m for m in os.environ.get("GRIDPLAN_PEER_MAPS", "").split(",") if m}
    rows = []
    for name, grid, queries in _maps(n):
        if keep and name not in keep:
            continue
        rows.append(_run_map(name, grid, queries, driver, utils, work, rounds))
        print(f"{name}: done", file=sys.stderr)
    print(table(rows, n, rounds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
