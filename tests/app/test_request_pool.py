"""Requests that cannot get a database connection are answered quickly, and what a live
session stores never waits behind them.

* The requests' pool gives a connection within ``db_pool_timeout_s`` (2 s by default) or
  the request is a 503 problem with ``Retry-After``, never a 30 s hang.
* Telemetry, events and e-stop records use a pool of their own (``record_pool_size``):
  with every request connection held, a running session still stores all its telemetry.
* Past ``max_inflight_requests``, requests wait their turn; one that cannot get a turn within
  ``max_queue_wait_s`` is a 503 ``overloaded`` with ``Retry-After``, and the e-stop never
  waits for a turn.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack

import pytest
from sqlalchemy import func, select

from app.config import Settings
from app.db.models import TelemetryChunk
from tests.app.station import Station, open_station

POOL_TIMEOUT_S = 0.5


@pytest.fixture(scope="module")
def station(database_url: str) -> Iterator[Station]:
    with open_station(database_url, db_pool_size=2, db_pool_timeout_s=POOL_TIMEOUT_S,
                      max_inflight_requests=2, max_queue_wait_s=1.0) as st:  # fmt: skip
        yield st


def test_the_default_pool_timeout_is_about_two_seconds():
    assert Settings().db_pool_timeout_s == 2.0


def _hold_request_pool(station: Station, stack: ExitStack) -> None:
    engine = station.app.state.engine
    for _ in range(engine.pool.size()):
        stack.enter_context(engine.connect())


def test_no_connection_within_the_pool_timeout_is_a_fast_503(station: Station):
    with ExitStack() as held, station.http() as c:
        _hold_request_pool(station, held)
        t0 = time.monotonic()
        r = c.get(station.base)
        took = time.monotonic() - t0
    assert r.status_code == 503, r.text
    assert r.headers["retry-after"] and r.json()["type"].endswith("database-unavailable")
    assert POOL_TIMEOUT_S - 0.05 <= took <= POOL_TIMEOUT_S + 1.0, took
    with station.http() as c:
        assert c.get(station.base).status_code == 200  # served again once freed


def _stored_samples(station: Station, session_id: int) -> int:
    with station.app.state.record_factory() as db:
        return int(db.scalar(select(func.coalesce(func.sum(TelemetryChunk.sample_count), 0))
                             .where(TelemetryChunk.session_id == session_id)))  # fmt: skip


def test_a_live_session_stores_its_telemetry_while_every_request_connection_is_held(
    station: Station,
):
    device_id = station.add_device(f"POOL-{time.monotonic_ns()}")
    sid = station.live(device_id)
    runner = station.app.state.sessions.runner(sid)
    time.sleep(0.5)
    with ExitStack() as held:
        _hold_request_pool(station, held)
        before = runner.recorder.chunks_written
        time.sleep(2.0)  # 4 chunks of 0.5 s
        during = runner.recorder.chunks_written - before
    assert during >= 3, f"{during} chunks stored while the requests' pool was held"
    station.end(sid)
    assert runner.recorder.write_failures == 0
    assert runner.samples > 40 and _stored_samples(station, sid) == runner.samples


@pytest.fixture(scope="module")
def queued_station(database_url: str) -> Iterator[Station]:
    """Two turns, each of which waits 3 s for a connection, and a 1 s wait for a turn."""
    with open_station(database_url, db_pool_size=2, db_pool_timeout_s=3.0,
                      max_inflight_requests=2, max_queue_wait_s=1.0) as st:  # fmt: skip
        yield st


def test_past_the_admission_limit_requests_wait_then_get_a_fast_503_and_estops_pass(
    queued_station: Station,
):
    station = queued_station
    device_id = station.add_device(f"ADMIT-{time.monotonic_ns()}")
    sid = station.live(device_id)
    results: list[int] = []
    with ExitStack() as held:
        _hold_request_pool(station, held)  # the admitted requests now wait for connections

        def call() -> None:
            with station.http() as c:
                results.append(c.get(station.base).status_code)

        slow = [threading.Thread(target=call) for _ in range(2)]  # take both turns
        for t in slow:
            t.start()
        time.sleep(0.1)
        with station.http() as c:
            t0 = time.monotonic()
            waited = c.get(station.base)  # no turn within max_queue_wait_s (1 s)
            took_wait = time.monotonic() - t0
            t0 = time.monotonic()
            stop = c.post(f"{station.base}/sessions/{sid}/estop")  # never waits for a turn
            took_stop = time.monotonic() - t0
        for t in slow:
            t.join()
    assert waited.status_code == 503 and waited.json()["type"].endswith(":overloaded")
    assert waited.headers["retry-after"] == "1" and 0.9 <= took_wait <= 2.0, took_wait
    assert stop.status_code == 200 and stop.json()["device_acknowledged"] is True, stop.text
    assert took_stop < 0.5, took_stop
    assert results == [503, 503]  # the admitted ones: no connection within the pool timeout
    assert station.wait_end(sid)["state"] == "aborted"
