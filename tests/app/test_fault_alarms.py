"""Faults are visible when they happen: a lost device link and a board fault report are an
alarm on every viewer's stream at detection, then stored as session events.

Before, the runner woke only on telemetry, so a lost link showed nothing until the link
returned (2-3 s later) or the session was aborted for silence.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from tests.app.station import Station, open_station

AT_DETECTION_S = 0.3  # from the driver's detection to the viewer's alarm


@pytest.fixture(scope="module")
def station(sqlite_url: str) -> Iterator[Station]:
    with open_station(sqlite_url) as st:
        yield st


def _alarm(viewer, code: str, timeout_s: float) -> dict:
    return viewer.wait_for(
        lambda m: m["type"] == "alarm" and m["data"].get("code") == code, timeout_s
    )


def test_a_lost_link_is_an_alarm_on_every_viewer_when_it_is_detected(station: Station):
    device_id = station.add_device("ALARM-LINK")
    sid = station.live(device_id)
    viewers = [station.viewer(sid), station.viewer(sid, "patient")]
    viewers[0].wait_for(lambda m: m["type"] == "telemetry", 5.0)
    dev = station.device(device_id)
    detected: list[float] = []
    unsubscribe = dev.subscribe_faults(
        lambda f: detected.append(time.time()) if f.code.name == "LINK_LOST" else None
    )
    board = station.app.state.sessions.hub.connection(device_id).board
    cut = time.time()
    board.server.call(board.server.transport.unplug).result(2.0)
    try:
        for v in viewers:
            alarm = _alarm(v, "LINK_LOST", 2.0)
            arrived = v.arrivals[v.messages.index(alarm)]
            assert detected, "the driver did not report the lost link"
            assert arrived - detected[0] <= AT_DETECTION_S, (arrived - detected[0], arrived - cut)
            assert alarm["priority"] == "alarm" and "LINK_LOST" in alarm["message"]
        # still unplugged: the alarm did not wait for the link to return
        assert board.server.call(lambda: board.server.transport.plugged).result(2.0) is False
        stored = viewers[0].wait_for(
            lambda m: m["type"] == "event" and m["data"].get("alarm_id") == alarm["data"][
                "alarm_id"], 5.0)  # fmt: skip
        assert stored["kind"] == "alarm" and stored["data"]["code"] == "LINK_LOST"
    finally:
        unsubscribe()
        board.server.call(board.server.transport.replug).result(2.0)
        station.end(sid)


def test_a_board_fault_report_is_an_alarm_at_once(station: Station):
    device_id = station.add_device("ALARM-FAULT")
    sid = station.live(device_id)
    viewer = station.viewer(sid)
    viewer.wait_for(lambda m: m["type"] == "telemetry", 5.0)
    dev = station.device(device_id)
    reported: list[float] = []
    unsubscribe = dev.subscribe_faults(
        lambda f: reported.append(time.time()) if f.from_device else None
    )
    try:
        dev.estop()  # the board's supervisor latches ESTOP and reports it
        alarm = _alarm(viewer, "ESTOP", 2.0)
        arrived = viewer.arrivals[viewer.messages.index(alarm)]
        assert reported and arrived - reported[0] <= AT_DETECTION_S
        assert alarm["data"]["from_device"] is True
        s = station.wait_end(sid)
        assert s["state"] == "aborted" and "ESTOP" in s["abort_reason"]
    finally:
        unsubscribe()
