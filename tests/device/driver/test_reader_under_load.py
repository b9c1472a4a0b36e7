"""The link reader keeps up with the board while the host process is busy with Python work.

A service process runs many threads that compute (session runners, the web server's event
loop, JSON encoding); each time the reader thread returns from a blocking call it must win
back the interpreter lock, which a computing thread gives up only every switch interval
(5 ms). pyserial's ``read(1)``, ``in_waiting`` and ``read(n)`` cost five such hand-overs per
wake-up; under load the reader fell behind the board's 20 Hz telemetry (12 samples/s per
session with 8 sessions in the service, under 1 sample/s with three spinning threads) and
the link was declared lost. The reader now takes two (one ``select``, one ``os.read``).

The board is an ``exohand emulator`` process (its own interpreter, as real hardware is) on a
TCP port; the host is this process, with threads spinning in Python next to the driver.
"""

import json
import subprocess
import sys
import threading
import time

import pytest

from device.driver import SerialDevice

TELEMETRY_HZ = 20.0
SPINNERS = 3
WINDOW_S = 4.0


@pytest.fixture
def board_endpoint():
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.entry", "emulator", "--tcp", "127.0.0.1:0", "--fingers",
         "1", "--no-control", "--priority", "0"],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        ready = json.loads(proc.stdout.readline())
        yield ready["endpoint"]
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def spin(stop: threading.Event) -> None:
    x = 0
    while not stop.is_set():
        for i in range(1000):
            x += i


def test_telemetry_keeps_its_rate_while_other_threads_compute(board_endpoint):
    dev = SerialDevice(board_endpoint)
    dev.connect(timeout_s=5.0)
    stop = threading.Event()
    spinners = [threading.Thread(target=spin, args=(stop,), daemon=True) for _ in range(SPINNERS)]
    try:
        for t in spinners:
            t.start()
        time.sleep(0.5)
        before, t0 = dev.stats.telemetry_rx, time.monotonic()
        time.sleep(WINDOW_S)
        rate = (dev.stats.telemetry_rx - before) / (time.monotonic() - t0)
    finally:
        stop.set()
        for t in spinners:
            t.join()
        stats = dev.stats
        dev.close()
    assert rate >= 0.9 * TELEMETRY_HZ, (rate, stats)
    assert stats.link_losses == 0, stats
