"""The FastAPI application factory.

``create_app(settings)`` builds an app bound to one database. At start-up (lifespan) it
upgrades the schema with Alembic, seeds demo data on an empty database when configured,
aborts sessions a previous process left live (:mod:`app.sessions.recovery`) and stores
their outcome measures, and binds the live-session manager to the event loop; at shutdown
it aborts the sessions still live (fingers IDLE) and disconnects the devices.
"""

from __future__ import annotations

import asyncio
import secrets
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import dataclass, field

from fastapi import FastAPI
from sqlalchemy import Engine

from app import web
from app.api import problems
from app.api.admission import Admission
from app.api.body_limit import BodyLimitMiddleware
from app.api.routes import api_router
from app.auth.passwords import make_hasher
from app.auth.principals import PrincipalCache
from app.auth.revocation import RevocationRegistry
from app.auth.stream_guard import StreamGuard
from app.calibration.procedure import CalibrationRuns
from app.config import Settings, get_settings
from app.db import migrate
from app.db.models import TherapySession
from app.db.session import make_engine, make_session_factory
from app.metrics.outcomes import summarize
from app.seed import DemoAccount, seed_demo
from app.sessions.devices import warm_emulator
from app.sessions.manager import SessionManager
from app.sessions.persistence import safe_summary
from app.sessions.recovery import abort_interrupted_sessions


@dataclass
class StartupReport:
    """What start-up did: demo accounts created and sessions aborted after a crash."""

    demo_accounts: list[DemoAccount] = field(default_factory=list)
    aborted_session_ids: list[int] = field(default_factory=list)


def prepare_database(app: FastAPI) -> StartupReport:
    """Migrate to head, seed (if enabled and empty), recover interrupted sessions."""
    settings: Settings = app.state.settings
    migrate.upgrade(settings.database_url)
    report = StartupReport()
    with app.state.session_factory() as db:
        if settings.seed_demo:
            report.demo_accounts = seed_demo(db, app.state.hasher, settings.demo_password)
        report.aborted_session_ids = abort_interrupted_sessions(db)
        for session_id in report.aborted_session_ids:
            s = db.get(TherapySession, session_id)
            if s is not None:
                s.summary = safe_summary(summarize, db, s)
        db.commit()
    app.state.startup_report = report
    return report


def create_app(settings: Settings | None = None, engine: Engine | None = None) -> FastAPI:
    """A service instance for ``settings`` (default: from the environment)."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if app.state.startup_report is None:
            prepare_database(app)
        app.state.sessions.bind_loop(asyncio.get_running_loop())
        app.state.sessions.loop_monitor.start()
        if settings.warm_emulator:
            threading.Thread(target=warm_emulator, name="emulator-warm-up", daemon=True).start()
        try:
            yield
        finally:
            await asyncio.to_thread(app.state.calibration_runs.close)
            await asyncio.to_thread(app.state.sessions.shutdown)
            await app.state.sessions.loop_monitor.stop()
            app.state.engine.dispose()
            app.state.record_engine.dispose()

    app = FastAPI(
        title="exohand clinic service",
        version="0.1.0",
        description="Patients, calibration, protocols and sessions of the exohand exoskeleton.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.engine = engine or make_engine(
        settings.database_url, pool_size=settings.db_pool_size, max_overflow=0,
        pool_timeout=settings.db_pool_timeout_s,
    )  # fmt: skip
    app.state.session_factory = make_session_factory(app.state.engine)
    # Telemetry, session events and e-stop records have connections of their own.
    app.state.record_engine = make_engine(
        settings.database_url, pool_size=settings.record_pool_size, max_overflow=0,
        pool_timeout=30.0,
    )  # fmt: skip
    app.state.record_factory = make_session_factory(app.state.record_engine)
    app.state.hasher = make_hasher(settings)
    app.state.dummy_hash = app.state.hasher.hash(secrets.token_urlsafe(16))
    app.state.startup_report = None
    app.state.sessions = SessionManager(
        app.state.session_factory, settings, record_factory=app.state.record_factory
    )
    app.state.calibration_runs = CalibrationRuns(
        app.state.sessions.hub,
        guard=lambda what: app.state.sessions.guard(what, own_progress=False),
    )
    app.state.revocations = RevocationRegistry()  # access-ended events (app/auth/revocation.py)
    app.state.principals = PrincipalCache()  # who a token is, for e-stops without the database
    app.state.revocations.add_listener(app.state.principals.on_access_event)
    app.state.stream_guard = StreamGuard(app.state.revocations, app.state.session_factory)
    problems.install(app)
    app.add_middleware(
        Admission, limit=settings.max_inflight_requests,
        max_queued=settings.max_queued_requests, max_wait_s=settings.max_queue_wait_s,
    )  # fmt: skip
    app.add_middleware(BodyLimitMiddleware, max_body_bytes=settings.max_body_bytes)  # 413
    app.include_router(api_router)
    web.install(app)
    return app
