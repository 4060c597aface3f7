"""The worker subprocess: runs the named sections in order, saving each as JSON as it goes.

``python -m bench.worker OUTDIR [--quick] SECTION ...``. Before each section it writes
``OUTDIR/progress.json`` (which section, since when), so the parent can kill a section that
overruns its hard cap; each section's data is ``OUTDIR/<name>.json``, rewritten after
every row. An exception ends the section (status ``error``, traceback kept), not the run.
"""

from __future__ import annotations

import argparse
import json
import time
import traceback
import warnings
from pathlib import Path

from .record import Config, Recorder
from .sections import load

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.worker")
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("sections", nargs="+")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # planner warnings would only clutter the worker log
    specs = {s.name: s for s in load()[0]}
    cfg = Config(quick=args.quick)
    for name in args.sections:
        spec = specs[name]
        prog = args.outdir / "progress.json"
        prog.write_text(json.dumps({"section": name, "started": time.time()}))
        rec = Recorder(spec, cfg, args.outdir / f"{name}.json")
        try:
            spec.run(cfg, rec)
        except Exception:  # noqa: BLE001 - one broken section must not end the run
            rec.finish("error", traceback.format_exc())
        else:
            rec.finish("ok")
    (args.outdir / "progress.json").write_text(json.dumps({"section": None, "started": time.time()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
