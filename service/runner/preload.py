"""Imported once by the pool's forkserver (``set_forkserver_preload``).

Importing this module warms the planners up in the forkserver itself, so every worker
forked from it starts with the modules imported and the JIT kernels loaded: a
replacement for a dead worker is ready at once, and warm-up runs once per server
rather than once per worker. ``make install`` (and the Docker build) compiled the
kernels into numba's disk cache already (``python -m planners.warmup``), so this only
loads them; the log says what it warms and how many kernels it had to compile.
"""

from __future__ import annotations

import logging

from .. import logs
from .process import warm_up

if not logging.getLogger().handlers:  # the forkserver is a fresh process: log to stderr like the server
    from ..settings import get_settings

    settings = get_settings()  # the server's environment, which the forkserver inherits
    logs.configure(settings.log_level, settings.log_format)
logging.getLogger("gridplan.worker").info("warming the planners in the pool's forkserver (clearance 0 and > 0)")

AVAILABLE: list[str] = warm_up()
"""The algorithms whose warm-up succeeded."""
