"""The real-time loop wakes every ``ticks_per_wake`` periods yet stays on the 1 kHz schedule.

Between wake-ups the twin's periods are computed in one call; input must still act at the
period boundary it arrived in (the periods due by then are computed first), telemetry must
leave at its own tick's deadline, and the loop must wake about ``1000 / ticks_per_wake``
times a second, not 1000.
"""

import threading
import time

from device.emulator.assembly import build_link
from device.emulator.server import RealTimeServer
from device.emulator.transport import TcpTransport

PERIOD_S = 0.001


def _served(ticks_per_wake: int, sample_log: int = 0):
    link = build_link(n_fingers=1, seed=2, sample_log=sample_log)
    server = RealTimeServer(link, TcpTransport("127.0.0.1", 0), ticks_per_wake=ticks_per_wake)
    return link, server, server.start_thread()


def _stop(server: RealTimeServer, thread: threading.Thread) -> None:
    server.stop()
    thread.join(timeout=5)
    server.close()


def test_input_between_wake_ups_acts_at_the_period_it_arrived_in():
    link, server, thread = _served(ticks_per_wake=50)
    try:
        lags = []
        for k in range(20):
            time.sleep(0.003 + 0.0017 * k)  # land anywhere between two wake-ups

            def lag() -> int:  # periods due by now that the twin has not computed
                due = int((time.monotonic() - server._t0) / PERIOD_S)
                return due - link.tick_count

            lags.append(server.call(lag).result(timeout=2))
        # one period of slack: the period ending between the catch-up and the check
        assert max(lags) <= 1, lags
    finally:
        _stop(server, thread)


def test_wake_ups_are_batched_and_telemetry_leaves_on_its_tick():
    link, server, thread = _served(ticks_per_wake=10, sample_log=100)
    try:
        server.call(server.jitter.clear).result(timeout=2)
        t = time.monotonic()
        time.sleep(1.0)
        n = server.call(lambda: server.jitter.summary()["n"]).result(timeout=2)
        wall = time.monotonic() - t
        assert 0.5 * 100 * wall < n < 1.5 * 100 * wall, n  # ~100 wake-ups/s, not 1000
        samples = server.call(lambda: list(link.sample_times)).result(timeout=2)
        assert len(samples) >= 10
        for tick, stamp in samples:
            assert tick % link.ticks_per_telemetry == 0
            # computed at (or after) its own deadline, never ahead of the wall clock
            assert stamp >= server._t0 + tick * PERIOD_S - 1e-6
    finally:
        _stop(server, thread)


def test_one_tick_per_wake_is_the_one_period_loop():
    link, server, thread = _served(ticks_per_wake=1)
    try:
        server.call(server.jitter.clear).result(timeout=2)
        t = time.monotonic()
        time.sleep(0.5)
        n = server.call(lambda: server.jitter.summary()["n"]).result(timeout=2)
        assert n > 0.5 * 1000 * (time.monotonic() - t), n
    finally:
        _stop(server, thread)
