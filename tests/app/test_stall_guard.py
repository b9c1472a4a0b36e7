"""A stalled service stops the fingers (issue: the service stays safe under faults).

The board's watchdog sees only the driver's heartbeat thread, which keeps running while the
event loop or a session runner is stuck. The host stall guard (``app/sessions/liveness.py``,
``Device.guard``) makes the driver e-stop the board when either has made no progress for
``control_stall_s`` / ``loop_stall_s`` (0.2 s): stall to PWM 0 within 300 ms
(``docs/safety.md``, "Host stall guard"). Measured here from the stall's first instant to
the first telemetry frame that shows the finger at PWM 0 with a latched fault, on a
real-time emulated board.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from tests.app.station import Station, open_station

STALL_TO_SAFE_MAX_S = 0.3
STALL_S = 1.0


@pytest.fixture(scope="module")
def station(sqlite_url: str) -> Iterator[Station]:
    with open_station(sqlite_url) as st:
        yield st


def _moving(station: Station, device_id: int) -> None:
    """Wait until the finger is being driven (POSITION, the ramp under way)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        s = station.device(device_id).latest()
        if s is not None and s.fingers[0].raw.mode.name == "POSITION" and s.fingers[0].raw.pwm:
            return
        time.sleep(0.02)
    raise AssertionError("the finger never moved")


def test_a_stalled_event_loop_has_the_board_stopped_within_300_ms(station: Station):
    device_id = station.add_device("STALL-LOOP")
    sid = station.live(device_id)
    watch = station.watch(device_id)
    _moving(station, device_id)
    started: list[float] = []

    def block_the_loop() -> None:  # a blocking call on the loop, as a bug would make
        started.append(time.monotonic())
        time.sleep(STALL_S)

    station.app.state.sessions.loop.call_soon_threadsafe(block_the_loop)
    while not started:
        time.sleep(0.001)
    took = watch.first_safe_after(started[0])
    assert took <= STALL_TO_SAFE_MAX_S, f"PWM 0 {took * 1e3:.0f} ms after the loop stalled"
    assert took >= station.app.state.settings.loop_stall_s - 0.01  # not before the stall
    s = station.wait_end(sid)
    assert s["state"] == "aborted"
    assert "event loop made no progress" in s["abort_reason"], s["abort_reason"]


def test_a_stalled_session_runner_has_the_board_stopped_within_300_ms(station: Station):
    device_id = station.add_device("STALL-RUNNER")
    sid = station.live(device_id)
    watch = station.watch(device_id)
    _moving(station, device_id)
    runner = station.app.state.sessions.runner(sid)
    step = runner.program.step
    started: list[float] = []

    def stuck_step(dt_s, obs):  # a program step that hangs once (a bug, a lock)
        if not started:
            started.append(time.monotonic())
            time.sleep(STALL_S)
        return step(dt_s, obs)

    runner.program.step = stuck_step
    deadline = time.monotonic() + 2.0
    while not started and time.monotonic() < deadline:
        time.sleep(0.001)
    assert started, "the runner never stepped its program"
    took = watch.first_safe_after(started[0])
    assert took <= STALL_TO_SAFE_MAX_S, f"PWM 0 {took * 1e3:.0f} ms after the runner stalled"
    s = station.wait_end(sid)
    assert s["state"] == "aborted"
    assert f"session {sid} runner made no progress" in s["abort_reason"], s["abort_reason"]


def test_a_live_session_is_not_stopped_while_the_service_keeps_up(station: Station):
    """The guard does not trip on a healthy service: 3 s of a session with requests."""
    device_id = station.add_device("STALL-NONE")
    sid = station.live(device_id)
    _moving(station, device_id)
    with station.http() as c:
        for _ in range(30):
            assert c.get(f"{station.base}/sessions/{sid}").status_code == 200
            time.sleep(0.1)
    assert station.device(device_id).guard_stops == 0
    assert station.session(sid)["state"] == "running"
    station.end(sid)
