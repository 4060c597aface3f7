"""``gridplan``: serve the API, migrate the database, plan from the command line.

* ``gridplan serve [--host H] [--port P]`` applies the migrations, then runs uvicorn;
* ``gridplan worker [--concurrency N]`` runs a Celery worker (``GRIDPLAN_QUEUE=celery``);
* ``gridplan db upgrade [REV]`` / ``db downgrade REV`` / ``db current``;
* ``gridplan keys create NAME [--admin] [--rate R] [--max-queued N]`` / ``keys list`` /
  ``keys revoke NAME``: API keys (the new key is printed alone on standard output);
* ``gridplan plan …`` is the planners' own CLI (``planners/cli.py``).
"""

from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import logging
import logging.config
import math
import os
import sys
from collections.abc import Sequence

__all__ = ["build_parser", "main"]


GC_YOUNG_THRESHOLD = 20_000
"""Allocations between collections of the youngest generation in the server process."""


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from .guards.auth import is_loopback
    from .guards.connections import ConnectionLimits, fit_fd_limit, protocol_for
    from .logs import log_config
    from .settings import get_settings
    from .storage import migrate

    settings = get_settings()
    host = args.host or settings.host
    port = settings.port if args.port is None else args.port
    if host != settings.host:  # the app (made by uvicorn's factory) reads the bind host from settings
        os.environ["GRIDPLAN_HOST"] = host
        get_settings.cache_clear()
        settings = get_settings()
    migrate.upgrade(settings.database_url)
    if settings.auth == "auto" and not is_loopback(host) and not _has_keys(settings.database_url):
        print(
            f"gridplan serve: refusing to serve on {host} (not loopback) with no API key: "
            "create one with `gridplan keys create NAME`, or set GRIDPLAN_AUTH=off to serve without keys",
            file=sys.stderr,
        )
        return 2
    # A request allocates thousands of short-lived objects: collecting the young
    # generation every 700 allocations (the default) cost about 5 % of a request's CPU.
    gc.set_threshold(GC_YOUNG_THRESHOLD, 50, 100)
    limits = ConnectionLimits.from_settings(settings)
    cap = fit_fd_limit(limits.max_connections, limits.headroom)
    if cap != limits.max_connections:
        limits = ConnectionLimits.from_settings(settings, cap)
    uvicorn.run(
        "service.app:create_app",
        factory=True,
        host=host,
        port=port,
        log_level=settings.log_level,
        log_config=log_config(settings.log_level, settings.log_format),
        access_log=settings.access_log,
        timeout_graceful_shutdown=math.ceil(settings.stop_grace_s),
        # header, drain and keep-alive timers and the connection cap (service/guards/connections.py)
        http=protocol_for(limits),
        timeout_keep_alive=math.ceil(settings.keep_alive_s),  # the guard closes idle ones on time
        ws="none",  # no WebSocket routes: no upgrades either
    )
    return 0


def _worker(args: argparse.Namespace) -> int:
    from .logs import log_config
    from .queue.celery import worker_app, worker_argv
    from .settings import get_settings

    settings = get_settings()
    logging.config.dictConfig(log_config(settings.log_level, settings.log_format))
    app = worker_app(settings)
    app.worker_main(worker_argv(settings, args.concurrency))
    return 0


def _db(args: argparse.Namespace) -> int:
    from .settings import get_settings
    from .storage import migrate

    url = args.url or get_settings().database_url
    if args.db_command == "upgrade":
        migrate.upgrade(url, args.revision)
    elif args.db_command == "downgrade":
        migrate.downgrade(url, args.revision)
    else:
        migrate.current(url)
    return 0


def _has_keys(url: str) -> bool:
    from .guards.keys import any_keys
    from .storage.engine import make_engine

    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return any_keys(conn)
    finally:
        engine.dispose()


def _keys(args: argparse.Namespace) -> int:
    from .guards import keys
    from .settings import get_settings
    from .storage import migrate
    from .storage.engine import make_engine

    url = args.url or get_settings().database_url
    migrate.upgrade(url)
    engine = make_engine(url)
    try:
        with engine.begin() as conn:
            if args.keys_command == "create":
                try:
                    key = keys.create_key(
                        conn, args.name, admin=args.admin, rate=args.rate, max_queued=args.max_queued
                    )
                except ValueError as exc:
                    print(f"gridplan keys create: {exc}", file=sys.stderr)
                    return 2
                print(key)
            elif args.keys_command == "revoke":
                if not keys.revoke_key(conn, args.name):
                    print(f"gridplan keys revoke: no live key named {args.name!r}", file=sys.stderr)
                    return 1
                print(f"revoked {args.name}", file=sys.stderr)
            else:
                for k in keys.list_keys(conn):
                    state = f"revoked {k.revoked_at:%Y-%m-%dT%H:%M:%SZ}" if k.revoked_at else "live"
                    print(
                        f"{k.name}\t{'admin' if k.admin else 'user'}\trate={k.rate or '-'}"
                        f"\tmax_queued={k.max_queued or '-'}\t{state}"
                    )
    finally:
        engine.dispose()
    return 0


def _plan_unavailable(args: argparse.Namespace) -> int:
    print(
        "gridplan plan: the planners' command line (planners/cli.py) is not installed in this build",
        file=sys.stderr,
    )
    return 2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gridplan",
        description="Path planning for mobile robots: the gridplan service and planners.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    serve = sub.add_parser("serve", help="apply the database migrations and serve the HTTP API")
    serve.add_argument("--host", help="bind address (default: GRIDPLAN_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=int, help="bind port (default: GRIDPLAN_PORT or 8000)")
    serve.set_defaults(func=_serve)

    worker = sub.add_parser(
        "worker",
        help="run a Celery worker for GRIDPLAN_QUEUE=celery (GRIDPLAN_BROKER_URL, GRIDPLAN_DATABASE_URL)",
    )
    worker.add_argument("--concurrency", type=int, help="planning processes (default: GRIDPLAN_WORKERS)")
    worker.set_defaults(func=_worker)

    db = sub.add_parser("db", help="database migrations (Alembic)")
    db.add_argument("--url", help="database URL (default: GRIDPLAN_DATABASE_URL)")
    dbsub = db.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    up = dbsub.add_parser("upgrade", help="migrate up (to head by default)")
    up.add_argument("revision", nargs="?", default="head")
    down = dbsub.add_parser("downgrade", help="migrate down to REV (e.g. base, -1)")
    down.add_argument("revision")
    dbsub.add_parser("current", help="show the database's revision")
    db.set_defaults(func=_db)

    keys = sub.add_parser("keys", help="API keys (Authorization: Bearer KEY)")
    keys.add_argument("--url", help="database URL (default: GRIDPLAN_DATABASE_URL)")
    ksub = keys.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    create = ksub.add_parser("create", help="make a key and print it (only its hash is stored)")
    create.add_argument("name", help="the key's name (its jobs' owner)")
    create.add_argument("--admin", action="store_true", help="sees and cancels every key's jobs")
    create.add_argument("--rate", type=float, help="jobs per second it may submit (token bucket)")
    create.add_argument("--max-queued", type=int, help="jobs it may have waiting at once")
    ksub.add_parser("list", help="names, roles and limits (never the keys)")
    revoke = ksub.add_parser("revoke", help="revoke a key (honoured within a second)")
    revoke.add_argument("name")
    keys.set_defaults(func=_keys)

    if importlib.util.find_spec("planners.cli") is not None:
        importlib.import_module("planners.cli").register(sub)
    else:
        p = sub.add_parser("plan", help="plan a path (needs planners/cli.py)")
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(func=_plan_unavailable)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
