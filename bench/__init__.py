"""gridplan's benchmark harness: ``python -m bench`` (``make bench``) writes ``docs/benchmarks.md``.

Not a test: it measures, it never fails a build. Layout:

* :mod:`bench.__main__`: the command line and the orchestration. Sections run in a
  worker subprocess (:mod:`bench.worker`); a section that overruns its hard cap is
  killed and reported as cut, so a hung planner never hangs the run.
* :mod:`bench.sections`: the registry. A section is a :class:`~bench.record.SectionSpec`
  exposed by a module's ``SECTIONS`` list; modules that are not written yet (the
  service and Celery benchmarks, ``bench/service.py`` and ``bench/celery.py``) show a
  visible "not available" note instead.
* :mod:`bench.record`: what a section writes (tables, notes, targets), saved as JSON
  after every row so a cut section keeps what it measured.
* :mod:`bench.report`: assembles the markdown (header, Targets, one block per section).
  ``--only`` re-runs some sections and keeps the others' blocks from the existing file.
* :mod:`bench.planners` names the planner sections of issue 2 and their targets:
  :mod:`bench.quality` (every planner on every map family), :mod:`bench.paper` (the
  paper's tables), :mod:`bench.peers` (PyPI ``pathfinding``, ``pyastar2d``,
  ``scipy.sparse.csgraph``), :mod:`bench.closed` (closed-environment detection),
  :mod:`bench.large` (512² maps), :mod:`bench.memory` (peak RSS in a subprocess). Helpers:
  :mod:`bench.cases` (maps and queries), :mod:`bench.runs` (safe, timed planner calls with
  a hard stop for a planner that ignores its deadline), :mod:`bench.stats`.

The machine is shared and noisy: every figure is a median, and speed is also given as a
ratio to a baseline measured in the same process right next to it.
"""
