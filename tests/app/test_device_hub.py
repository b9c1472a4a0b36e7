"""Device connections: one holder at a time, kept between uses, closed when idle."""

from __future__ import annotations

import threading
import time

import pytest

import app.sessions.devices as devices
from app.sessions.devices import (
    DeviceBusyError,
    DeviceHub,
    DeviceUnavailableError,
    DeviceUrlError,
    parse_emulator_url,
)
from device.interface import LinkState


def test_a_device_has_one_holder_and_stays_connected_for_the_next():
    hub = DeviceHub()
    try:
        conn = hub.acquire(1, "sim://hub-a?rate=1", 115200, "session 1")
        assert conn.device.state is LinkState.CONNECTED
        with pytest.raises(DeviceBusyError, match="in use by session 1"):
            hub.acquire(1, "sim://hub-a?rate=1", 115200, "session 2")
        hub.release(1, "session 2")  # not the holder: nothing happens
        with pytest.raises(DeviceBusyError):
            hub.acquire(1, "sim://hub-a?rate=1", 115200, "calibration 7")
        hub.release(1, "session 1")
        again = hub.acquire(1, "sim://hub-a?rate=1", 115200, "session 2")
        assert again is conn and again.holder == "session 2"
        hub.release(1, "session 2")
        moved = hub.acquire(1, "sim://hub-b?rate=1", 115200, "session 3")  # URL changed
        assert moved is not conn and conn.device.state is LinkState.CLOSED
    finally:
        hub.close()


def test_an_idle_device_is_disconnected():
    hub = DeviceHub(idle_close_s=0.3)
    try:
        conn = hub.acquire(2, "sim://hub-idle?rate=1", 115200, "x")
        hub.release(2, "x")
        time.sleep(0.8)
        assert hub.connection(2) is None and conn.device.state is LinkState.CLOSED
    finally:
        hub.close()


def test_unreachable_and_malformed_devices_are_typed_errors():
    hub = DeviceHub()
    with pytest.raises(DeviceUnavailableError, match="/dev/ttyNOPE"):
        hub.acquire(3, "/dev/ttyNOPE", 115200, "x")
    with pytest.raises(DeviceUrlError, match="unknown emulator:// options"):
        parse_emulator_url("emulator://?speed=3")
    with pytest.raises(DeviceUrlError, match="fingers must be 1..4"):
        parse_emulator_url("emulator://?fingers=7")
    assert parse_emulator_url("emulator://?fingers=2&transport=pty").fingers == 2
    hub.acquire(3, "sim://hub-c?rate=1", 115200, "y")  # the failed open left no lease
    hub.close()


def _wait_state(conn: devices.Connection, state: LinkState, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while conn.device.state is not state:
        assert time.monotonic() < deadline, f"link stayed {conn.device.state.value}"
        time.sleep(0.02)


def test_a_kept_device_whose_link_dropped_is_handed_out_once_it_is_back(monkeypatch):
    monkeypatch.setattr(devices, "RELINK_WAIT_S", 3.0)
    hub = DeviceHub()
    try:
        conn = hub.acquire(4, "emulator://?fingers=1", 115200, "session 1")
        hub.release(4, "session 1")
        assert conn.board is not None
        conn.board.server.call(conn.board.server.transport.unplug).result(2.0)
        _wait_state(conn, LinkState.LOST)
        timer = threading.Timer(0.5, lambda: conn.board.server.call(
            conn.board.server.transport.replug))  # fmt: skip
        timer.start()
        t0 = time.monotonic()
        again = hub.acquire(4, "emulator://?fingers=1", 115200, "session 2")
        assert again is conn and again.device.state is LinkState.CONNECTED
        assert 0.4 < time.monotonic() - t0 < 3.0  # waited for the reconnection, not longer
        hub.release(4, "session 2")

        conn.board.server.call(conn.board.server.transport.unplug).result(2.0)
        _wait_state(conn, LinkState.LOST)
        t0 = time.monotonic()
        with pytest.raises(DeviceUnavailableError, match="did not come back within 3 s"):
            hub.acquire(4, "emulator://?fingers=1", 115200, "session 3")
        assert 2.9 < time.monotonic() - t0 < 4.5 and conn.holder is None  # lease released
    finally:
        hub.close()


def test_a_streaming_device_holds_only_a_few_samples_in_the_service():
    """The service reads telemetry through callbacks; the driver keeps only the last
    ``SAMPLE_BUFFER`` samples, so many connected devices do not fill the interpreter's heap
    (whose full collections stop the heartbeat thread for as long as they take)."""
    import gc

    from device.driver.serial_device import HostSample

    hub = DeviceHub()
    try:
        conn = hub.acquire(4, "sim://hub-heap?rate=4", 115200, "x")
        deadline = time.monotonic() + 20.0
        while conn.device.stats.telemetry_rx < 5 * devices.SAMPLE_BUFFER:
            assert time.monotonic() < deadline, "the device did not stream"
            time.sleep(0.05)
        gc.collect()
        alive = sum(isinstance(o, HostSample) for o in gc.get_objects())
        assert alive <= devices.SAMPLE_BUFFER + 2
        assert conn.device._faults.maxlen >= 1000  # the runner drains faults: keep them all
    finally:
        hub.close()
