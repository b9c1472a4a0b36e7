"""Service settings (pydantic-settings): one place, read from ``EXOHAND_*`` variables.

``DATABASE_URL`` (no prefix, the common convention) overrides the default SQLite file under
``./var/``; PostgreSQL URLs (``postgresql+psycopg://...``) are supported. Time in s.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from pydantic import AliasChoices, Field
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_DB_PATH = Path("var") / "exohand.db"


class Settings(BaseSettings):
    """Everything the service can be configured with."""

    model_config = SettingsConfigDict(env_prefix="EXOHAND_", extra="ignore")

    database_url: str = Field(
        default=f"sqlite:///{DEFAULT_DB_PATH.as_posix()}",
        validation_alias=AliasChoices("DATABASE_URL", "EXOHAND_DATABASE_URL"),
        description="SQLAlchemy URL; SQLite file by default, PostgreSQL via postgresql+psycopg://",
    )
    host: str = "127.0.0.1"
    port: int = 8000
    token_ttl_s: float = Field(default=12 * 3600.0, gt=0, description="bearer token lifetime, s")
    argon2_time_cost: int = Field(default=3, ge=1)
    argon2_memory_cost_kib: int = Field(default=65536, ge=8)
    argon2_parallelism: int = Field(default=1, ge=1)
    seed_demo: bool = Field(default=True, description="create demo accounts on an empty database")
    demo_password: str = Field(default="exohand-demo", min_length=8)
    max_page_size: int = Field(default=200, ge=1)
    max_body_bytes: int = Field(
        default=2 * 1024 * 1024, ge=1024,
        description="largest request body accepted (413 beyond), bytes",
    )  # fmt: skip
    db_pool_size: int = Field(
        default=12, ge=1, description="database connections of the API's requests"
    )
    db_pool_timeout_s: float = Field(
        default=2.0, gt=0.0, le=30.0,
        description="longest wait of a request for a database connection; then 503, s",
    )  # fmt: skip
    record_pool_size: int = Field(
        default=3, ge=1,
        description="database connections of telemetry, session events and e-stop records "
        "(a pool of their own, outside the requests')",
    )  # fmt: skip
    max_inflight_requests: int = Field(
        default=4, ge=1,
        description="HTTP requests served at once; more wait their turn (admission control)",
    )  # fmt: skip
    max_queued_requests: int = Field(
        default=2000, ge=0, description="requests waiting their turn; beyond, 503 at once"
    )
    max_queue_wait_s: float = Field(
        default=5.0, gt=0.0, description="longest wait for a turn; then 503 with Retry-After, s"
    )
    control_stall_s: float = Field(
        default=0.2, gt=0.0, le=0.22,
        description="a session runner (or other motor path) without progress this long has "
        "the board emergency-stopped (docs/safety.md 'Host stall guard'), s",
    )  # fmt: skip
    loop_stall_s: float = Field(
        default=0.2, gt=0.0, le=0.22,
        description="the event loop without progress this long has the boards it serves "
        "emergency-stopped (docs/safety.md 'Host stall guard'), s",
    )  # fmt: skip
    switch_interval_s: float = Field(
        default=0.005, gt=0.0, le=0.1,
        description="the interpreter's thread switch interval (sys.setswitchinterval) in "
        "exohand serve: how long a thread waiting for the interpreter lock waits before the "
        "running one is asked to let go, s",
    )  # fmt: skip
    shutdown_grace_s: float = Field(
        default=5.0, gt=0.0, description="longest wait for open requests at shutdown, s"
    )
    telemetry_flush_s: float = Field(
        default=0.5, gt=0.0, le=1.0, description="longest span of one telemetry chunk, s"
    )
    viewer_queue: int = Field(
        default=40, ge=1, description="telemetry messages queued per live viewer"
    )
    emg_source: str = Field(
        default="synthetic",
        description="EMG source of mirrored sessions: synthetic, myo[:MAC], lsl:NAME, "
        "replay:PATH",
    )
    emg_synthetic_seed: int = 0
    warm_emulator: bool = Field(
        default=True, description="compile the emulator at start-up (first session starts fast)"
    )


@lru_cache
def get_settings() -> Settings:
    """The process-wide settings, read once from the environment."""
    return Settings()
