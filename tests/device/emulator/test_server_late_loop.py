"""A real-time emulator whose 1 kHz loop runs late still hears the host.

On the board the UART receives bytes whatever the control loop is doing; the emulator reads
host bytes while it waits for the next period. A loop that is behind its schedule (a loaded
machine: every deadline already passed) must still read them between ticks, or the host's
heartbeats pile up unread and the supervisor trips ``WATCHDOG`` on a host that kept sending
(seen with 4 boards on a loaded 2-core machine: "no host heartbeat for 0.251 s").
"""

import time

from device.contract import FaultCode, Mode
from device.driver import SerialDevice
from device.emulator.assembly import build_link, design_config
from device.emulator.server import RealTimeServer
from device.emulator.transport import TcpTransport

PERIOD_S = 0.001


def test_a_loop_behind_its_schedule_still_reads_the_host():
    link = build_link(n_fingers=1, seed=3)
    advance = link.advance

    def slow_advance(n: int, now: float = 0.0) -> None:
        # 1.3 periods per period computed: every deadline is in the past
        before = link.tick_count
        advance(n, now)
        time.sleep(1.3 * PERIOD_S * (link.tick_count - before))  # (sleeping, not spinning)

    link.advance = slow_advance  # type: ignore[method-assign]
    server = RealTimeServer(link, TcpTransport("127.0.0.1", 0))
    thread = server.start_thread()
    dev = SerialDevice(server.transport.endpoint())
    try:
        dev.connect(timeout_s=5.0)  # HELLO is read although the loop never waits
        dev.configure(0, design_config(0)).result(timeout=2.0)
        dev.set_mode(0, Mode.POSITION, 10.0).result(timeout=2.0)
        end = time.monotonic() + 2.0
        seen = 0
        while time.monotonic() < end:  # the host heartbeats (0.1 s) keep the watchdog fed
            sample = dev.latest()
            if sample is None:
                time.sleep(0.05)
                continue
            seen += 1
            assert sample.fingers[0].raw.fault is FaultCode.NONE, sample.fingers[0].raw
            time.sleep(0.05)
        assert seen >= 5
        assert server.jitter.summary()["p50_us"] > 100.0  # the loop did run late
    finally:
        dev.close()
        server.stop()
        thread.join(timeout=5)
        server.close()
