"""``exohand serve``: run the clinic service with uvicorn.

Creates or upgrades the schema (Alembic) before serving, seeds the demo accounts on an empty
database, and prints the URL and the demo accounts. SQLite file under ``./var/`` unless
``DATABASE_URL`` (or ``--database-url``) says otherwise.
"""

from __future__ import annotations

import argparse
import gc
import sys

from sqlalchemy.engine import make_url


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from app.config import get_settings
    from app.main import create_app, prepare_database
    from app.seed import DEMO_ACCOUNTS

    overrides = {
        k: v
        for k, v in (("host", args.host), ("port", args.port), ("database_url", args.database_url))
        if v is not None
    }
    settings = get_settings().model_copy(update=overrides)
    app = create_app(settings)
    report = prepare_database(app)
    url = make_url(settings.database_url)
    print(f"exohand clinic service: database {url.render_as_string(hide_password=True)}")
    if report.aborted_session_ids:
        print(f"aborted sessions left live by a previous run: {report.aborted_session_ids}")
    if report.demo_accounts:
        print("demo accounts (created on this empty database):")
        for acc in report.demo_accounts:
            print(f"  {acc.role:<10} {acc.email:<28} password: {acc.password}")
    elif settings.seed_demo:
        print("demo accounts (created earlier; password as printed then unless changed):")
        for email, _name, role in DEMO_ACCOUNTS:
            print(f"  {role:<10} {email}")
    base = f"http://{settings.host}:{settings.port}"
    print(f"serving on {base}  (API {base}/api/v1, docs {base}/docs)", flush=True)
    freeze_startup_heap()
    sys.setswitchinterval(settings.switch_interval_s)
    # Live telemetry is small JSON at 20 Hz per viewer: per-message compression would cost
    # more CPU than it saves bytes on a clinic network.
    uvicorn.run(
        app,
        host=settings.host,
        port=settings.port,
        log_level=args.log_level,
        ws_per_message_deflate=False,
        # SIGTERM: open requests get this long, then the lifespan's shutdown aborts the live
        # sessions (fingers IDLE) and the process ends; before, a stuck request held it up.
        timeout_graceful_shutdown=settings.shutdown_grace_s,
    )
    return 0


def freeze_startup_heap() -> None:
    """Move every object alive now (the app, its routes and schemas, the ORM mapping, the
    imported libraries) out of the cyclic collector's reach: they live as long as the
    process. A full collection then walks only what came later; before, it walked them all
    and stopped every thread of the service for 160-240 ms on the 2-core development
    machine, as long as the board's 0.25 s heartbeat watchdog (all six boards of a
    benchmark step tripped it at once). ``docs/service-design.md`` "Collector pauses"."""
    gc.collect()
    gc.freeze()


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("serve", help="run the clinic web service")
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="TCP port (default 8000)")
    p.add_argument("--database-url", default=None, help="overrides DATABASE_URL")
    p.add_argument(
        "--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"]
    )
    p.set_defaults(func=run)
