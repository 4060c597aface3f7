"""Imported once by the pool's forkserver (``set_forkserver_preload``).

Importing this module warms the planners up in the forkserver itself, so every worker
forked from it starts with the modules imported and the JIT kernels compiled: a
replacement for a dead worker is ready at once, and warm-up runs once per server
rather than once per worker.
"""

from __future__ import annotations

from .worker import warm_up

AVAILABLE: list[str] = warm_up()
"""The algorithms whose warm-up succeeded."""
