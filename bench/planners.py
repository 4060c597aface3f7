"""The planner-library benchmark sections (issue 2) and the targets they decide.

Each section lives in its own module; this one names them, orders them, and quotes the
issue's targets. Budgets are (full, quick) soft seconds; the whole full run is meant to
fit in about 20 minutes on the 2-core machine, the quick run in about 2.
"""

from __future__ import annotations

from .closed import run_closed
from .exact import TARGETS as EXACT_TARGETS
from .exact import run_exact
from .large import run_large
from .memory import run_memory
from .paper import run_paper
from .peers import run_peers
from .quality import run_quality
from .record import SectionSpec, TargetSpec

__all__ = ["SECTIONS", "TARGETS"]

T = TargetSpec
TARGETS = {
    "mga-env1": T("mga-env1", "enhanced MGA* on `paper-env1`: median length ≤ 1.01 × exact in ≤ 50 ms"),
    "mpso-env1": T("mpso-env1", "enhanced MPSO* on `paper-env1`: ≤ 1.03 × exact in ≤ 5 ms"),
    "mga-movingai": T("mga-movingai", "enhanced MGA*: a feasible path on 100% of the solvable MovingAI lines, no longer than the `.scen` optimum on ≥ 95%"),
    "mpso-movingai": T("mpso-movingai", "enhanced MPSO*: a feasible path on 100% of the solvable MovingAI lines, no longer than the `.scen` optimum on ≥ 95%"),
    "closed-paper": T("closed-paper", "a closed environment reported in ≤ 1 ms on the paper's sizes"),
    "closed-1024": T("closed-1024", "a closed environment reported in ≤ 50 ms on 1024²"),
    "astar-pathfinding": T("astar-pathfinding", "`astar` on the 1024² map ≥ 10× faster than `pathfinding`"),
    "astar-scipy": T("astar-scipy", "`astar` on the 1024² map no slower than 2× `scipy.sparse.csgraph.dijkstra` on the same graph (pyastar2d reported too)"),
    "thetastar-512": T("thetastar-512", "`thetastar` on 512² ≤ 0.5 s"),
    "exact-512": T("exact-512", "`exact` on 512² ≤ 5 s"),
    "memory-1024": T("memory-1024", "peak memory of one plan on the 1024² map ≤ 500 MB"),
}


def _t(*ids: str) -> tuple[TargetSpec, ...]:
    return tuple(TARGETS[i] for i in ids)


SECTIONS = [
    SectionSpec("quality", "1. Planners on every map family", run_quality, (450, 45), _t("mga-env1", "mpso-env1", "mga-movingai", "mpso-movingai")),
    SectionSpec("paper", "2. The paper's tables", run_paper, (120, 15), ()),
    SectionSpec("peers", "3. astar against PyPI and scipy, side by side", run_peers, (120, 15), _t("astar-pathfinding", "astar-scipy")),
    SectionSpec("closed", "4. Closed-environment detection (pre-check)", run_closed, (30, 5), _t("closed-paper", "closed-1024")),
    SectionSpec("large", "5. thetastar and exact on 512²", run_large, (120, 15), _t("thetastar-512", "exact-512")),
    SectionSpec("memory", "6. Peak memory on 1024²", run_memory, (80, 15), _t("memory-1024")),
    SectionSpec("exact", "5b. Prepared exact, Theta* with clearance, astar vs pyastar2d (issue 11)", run_exact, (600, 200), EXACT_TARGETS),
]
