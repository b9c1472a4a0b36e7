"""A link that drops while a session is being configured (before any session motion) is
waited for and the configuration sent again from the start; a link that stays down refuses
the start with the reason, the session stays scheduled and the device is released.

The device is an ``emulator://`` board (TCP, one finger) reached through the serial driver;
its transport is unplugged inside the first finger configuration.
"""

from __future__ import annotations

import threading
import time

import pytest

import app.sessions.devices as devices
import app.sessions.manager as manager
from app.api.problems import ProblemError
from app.db.enums import SessionState
from app.db.models import Device, FingerMeasurement, TherapySession, User
from device.interface import LinkState
from tests.app.conftest import World
from tests.app.live_helpers import LONG_RAMP, end_live_session


def _scheduled(w: World, serial: str) -> tuple[int, int]:
    """A scheduled session (and its device id) on a new one-finger emulated board."""
    with w.db() as db:
        d = Device(serial=serial, fingers_fitted=["index"], connection_url="emulator://?fingers=1")
        db.add(d)
        db.add(FingerMeasurement(patient_id=w.patient_id, finger="index", proximal_mm=50.0,
                                 middle_mm=30.0))  # fmt: skip
        db.flush()
        s = TherapySession(patient_id=w.patient_id, protocol=LONG_RAMP, device_id=d.id)
        db.add(s)
        db.commit()
        return s.id, d.id


def _start(w: World, sid: int) -> None:
    with w.db() as db:
        admin = db.query(User).filter(User.role == "admin").first()
        w.app.state.sessions.start(db, db.get(TherapySession, sid), admin.id, None)


def _unplug_during_first_configuration(
    w: World, device_id: int, monkeypatch, replug_after_s: float | None
) -> list[float]:
    """Unplug the board's wire inside the first finger configuration (wait for the driver to
    see the loss), replugging it ``replug_after_s`` later (None: never); the call times."""
    real = manager.enter_range
    calls: list[float] = []

    def flaky(dev, channel, config):
        calls.append(time.monotonic())
        if len(calls) == 1:
            board = w.app.state.sessions.hub.connection(device_id).board
            board.server.call(board.server.transport.unplug).result(2.0)
            deadline = time.monotonic() + 3.0
            while dev.state is LinkState.CONNECTED and time.monotonic() < deadline:
                time.sleep(0.02)
            if replug_after_s is not None:
                threading.Timer(replug_after_s, lambda: board.server.call(
                    board.server.transport.replug)).start()  # fmt: skip
        real(dev, channel, config)

    monkeypatch.setattr(manager, "enter_range", flaky)
    return calls


def test_a_link_lost_while_configuring_is_waited_for_and_configured_again(
    matrix_world, monkeypatch
):
    w = matrix_world
    sid, device_id = _scheduled(w, "RELINK-1")
    calls = _unplug_during_first_configuration(w, device_id, monkeypatch, replug_after_s=0.5)
    _start(w, sid)
    try:
        assert len(calls) == 2  # the finger configured again after the reconnection
        runner = w.app.state.sessions.runner(sid)
        assert runner is not None and not runner.ended.is_set()
    finally:
        end_live_session(w, sid)


def test_a_link_that_stays_down_refuses_the_start_and_keeps_the_session(
    matrix_world, monkeypatch
):
    w = matrix_world
    monkeypatch.setattr(devices, "RELINK_WAIT_S", 1.0)
    sid, device_id = _scheduled(w, "RELINK-2")
    calls = _unplug_during_first_configuration(w, device_id, monkeypatch, replug_after_s=None)
    with pytest.raises(ProblemError, match="refused the configuration: link to .* is lost"):
        _start(w, sid)
    assert len(calls) == 1
    with w.db() as db:
        s = db.get(TherapySession, sid)
        assert s.state is SessionState.SCHEDULED
        conn = w.app.state.sessions.hub.connection(device_id)
        assert conn is not None and conn.holder is None  # released for the next start
