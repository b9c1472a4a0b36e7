"""The host heartbeat against the real-time emulator (1 kHz wall-clock loop, TCP): a host that
is alive but scheduled late keeps the board's 0.25 s watchdog fed; a host whose control path
hangs or whose process dies lets it trip (docs/protocol.md §6.3, docs/safety.md).

The emulator's loop runs in a thread of the test process (the same code as the ``exohand
emulator`` process); the driver reaches it over ``socket://`` as the service does.
"""

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest

from device.contract import FaultCode, Mode
from device.driver import SerialDevice
from device.emulator.assembly import build_link, design_config
from device.emulator.server import RealTimeServer
from device.emulator.transport import TcpTransport

WATCHDOG_S = 0.25
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(__file__))))


def wait_until(predicate, timeout_s: float = 5.0) -> None:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise AssertionError(f"condition not met within {timeout_s} s")
        time.sleep(0.005)


@pytest.fixture
def board():
    """(server, link, endpoint) of a one-finger board served in real time over TCP."""
    link = build_link(n_fingers=1, seed=11)
    transport = TcpTransport("127.0.0.1", 0)
    server = RealTimeServer(link, transport)
    thread = server.start_thread()
    yield server, link, transport.endpoint()
    server.stop()
    thread.join(timeout=5)
    server.close()


def board_fault(server, link) -> FaultCode:
    """The latched fault of finger 0 as the board holds it (read on the loop thread)."""
    return FaultCode(server.call(lambda: link.twin._ds[0].fault).result(timeout=2))


def driven(endpoint: str) -> SerialDevice:
    dev = SerialDevice(endpoint)
    dev.connect(timeout_s=5.0)
    dev.configure(0, design_config(0)).result(timeout=2)
    dev.set_mode(0, Mode.POSITION, 15.0).result(timeout=2)
    return dev


def watchdog_trips(dev: SerialDevice) -> list:
    return [f for f in dev.faults() if f.code is FaultCode.WATCHDOG]


def test_a_reader_scheduled_late_still_feeds_the_watchdog(board):
    """The reader thread stalls 0.4 s at a time (longer than the 0.25 s watchdog, as a
    service thread woke 100-420 ms late on a loaded machine); the heartbeat thread keeps the
    driven finger supervised but fed. Before, the reader sent the heartbeats and this
    tripped WATCHDOG at the first stall."""
    server, link, endpoint = board
    dev = driven(endpoint)
    try:
        stalls = []

        def late(sample) -> None:  # runs on the reader thread
            if len(stalls) < 4 and sample.tick % 20 == 0:
                stalls.append(sample.tick)
                time.sleep(0.4)

        unsubscribe = dev.subscribe(late)
        wait_until(lambda: len(stalls) >= 4, timeout_s=20.0)
        time.sleep(0.5)
        unsubscribe()
        assert watchdog_trips(dev) == []
        assert board_fault(server, link) is FaultCode.NONE
        assert dev.latest().fingers[0].raw.mode is Mode.POSITION
        assert dev.heartbeats_sent > 0
    finally:
        dev.close()


def test_a_control_loop_that_stops_stamping_lets_the_watchdog_trip(board):
    """A control loop that calls keepalive() keeps the finger driven; once it stops (hung or
    dead thread) the heartbeats stop and the board trips within alive + period + watchdog."""
    server, link, endpoint = board
    dev = driven(endpoint)
    try:
        stop = threading.Event()

        def control() -> None:
            while not stop.wait(0.05):
                dev.keepalive()

        t = threading.Thread(target=control, daemon=True)
        t.start()
        time.sleep(1.0)
        assert watchdog_trips(dev) == [] and board_fault(server, link) is FaultCode.NONE
        stop.set()
        t.join()
        died = time.monotonic()
        wait_until(lambda: board_fault(server, link) is FaultCode.WATCHDOG, timeout_s=5.0)
        took = time.monotonic() - died
        bound = 0.5 + 0.05 + WATCHDOG_S  # alive_timeout + heartbeat period + watchdog
        assert took < bound + 0.5, f"tripped {took:.3f} s after the control loop stopped"
        assert took > 0.5 - 0.1, "tripped before the control loop was stale"
        assert dev.heartbeats_withheld > 0
        # The reader itself kept running: telemetry still arrives, the link is not lost.
        wait_until(lambda: dev.latest().fingers[0].raw.fault is FaultCode.WATCHDOG)
    finally:
        dev.close()


def test_a_hung_reader_lets_the_watchdog_trip(board):
    """The reader blocks for 1.5 s (hung decode or callback): the heartbeat thread is alive
    but withholds the heartbeats once the reader is 0.5 s stale; the board trips."""
    server, link, endpoint = board
    dev = driven(endpoint)
    try:
        hung = []

        def hang(sample) -> None:
            if not hung:
                hung.append(sample.tick)
                time.sleep(1.5)

        dev.subscribe(hang)
        wait_until(lambda: board_fault(server, link) is FaultCode.WATCHDOG, timeout_s=5.0)
        assert dev.heartbeats_withheld > 0
    finally:
        dev.close()


CHILD = textwrap.dedent(
    """
    import sys, time
    from device.contract import Mode
    from device.driver import SerialDevice
    from device.emulator.assembly import design_config
    dev = SerialDevice(sys.argv[1])
    dev.connect(timeout_s=10.0)
    dev.configure(0, design_config(0)).result(timeout=5)
    dev.set_mode(0, Mode.POSITION, 15.0).result(timeout=5)
    print("driving", flush=True)
    while True:
        dev.keepalive()
        time.sleep(0.05)
    """
)


def test_a_killed_host_process_lets_the_watchdog_trip(board):
    """SIGKILL of the host process (no close, no IDLE sent): the board trips WATCHDOG within
    the watchdog bound of the last heartbeat."""
    server, link, endpoint = board
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, endpoint], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "driving"
        time.sleep(0.5)
        assert board_fault(server, link) is FaultCode.NONE
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=5)
        killed = time.monotonic()
        wait_until(lambda: board_fault(server, link) is FaultCode.WATCHDOG, timeout_s=5.0)
        assert time.monotonic() - killed < WATCHDOG_S + 0.5
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_guard_reporting_a_stall_has_the_board_emergency_stopped_at_once(board):
    """A host guard (Device.guard) that reports a stall: the driver e-stops the board at its
    next check (every 25 ms) instead of waiting for the board's 0.25 s watchdog, reports one
    host WATCHDOG fault naming the reason, and withholds heartbeats while the stall lasts."""
    server, link, endpoint = board
    dev = driven(endpoint)
    try:
        stalled: list[float] = []
        dev.guard(lambda: "the test's control loop made no progress" if stalled else None)
        time.sleep(0.5)
        assert watchdog_trips(dev) == [] and board_fault(server, link) is FaultCode.NONE
        assert dev.guard_stops == 0
        withheld = dev.heartbeats_withheld
        stalled.append(time.monotonic())
        wait_until(lambda: board_fault(server, link) is FaultCode.ESTOP, timeout_s=2.0)
        took = time.monotonic() - stalled[0]
        assert took < 0.1, f"stopped {took:.3f} s after the guard reported the stall"
        time.sleep(0.3)  # the stall goes on: still one stop, no heartbeat
        assert dev.guard_stops == 1
        host = [f for f in watchdog_trips(dev) if not f.from_device]
        assert len(host) == 1 and "no progress" in host[0].detail
        assert dev.heartbeats_withheld > withheld + 5
        wait_until(lambda: dev.latest().fingers[0].raw.pwm == 0.0)
    finally:
        dev.guard(None)
        dev.close()


def test_a_guard_that_raises_counts_as_a_stall(board):
    """A broken probe is no proof of life: the board is stopped."""
    server, link, endpoint = board
    dev = driven(endpoint)
    try:
        def broken() -> str | None:
            raise RuntimeError("probe bug")

        dev.guard(broken)
        wait_until(lambda: board_fault(server, link) is FaultCode.ESTOP, timeout_s=2.0)
        host = [f for f in watchdog_trips(dev) if not f.from_device]
        assert host and "probe bug" in host[0].detail
    finally:
        dev.guard(None)
        dev.close()
