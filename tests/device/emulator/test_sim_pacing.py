"""``sim://`` paced to real time computes the twin in larger chunks than an unpaced one.

A paced endpoint (``rate`` > 0) runs next to the sessions it serves in the service process;
its chunks of :data:`SIM_PACED_CHUNK_TICKS` periods (never past a telemetry frame, never
past what the read waits for) halve the calls of the compiled twin. An unpaced endpoint keeps
:data:`SIM_CHUNK_TICKS`.
"""

from device.emulator.assembly import build_link
from device.emulator.link import SIM_CHUNK_TICKS, SIM_PACED_CHUNK_TICKS
from device.emulator.protocol_sim import SimEndpoint


def _chunks(rate: float, timeout_s: float) -> list[int]:
    link = build_link(n_fingers=1, seed=1)
    endpoint = SimEndpoint(link, rate=rate)
    gen = endpoint.open()
    endpoint.read(gen, 4096, 0.0)  # nothing yet
    calls: list[int] = []
    advance = link.advance

    def counted(n: int, now: float = 0.0) -> None:
        calls.append(n)
        advance(n, now)

    link.advance = counted  # type: ignore[method-assign]
    while link.ticks_to_telemetry() < 30:  # start clear of a telemetry frame
        endpoint.advance(link.period_s)
        endpoint.read(gen, 4096, 0.0)
    calls.clear()
    assert endpoint.read(gen, 4096, timeout_s) == b""
    return calls


def test_a_paced_read_runs_the_twin_in_one_call_per_read_timeout():
    assert SIM_PACED_CHUNK_TICKS > 20
    assert _chunks(rate=100.0, timeout_s=0.02) == [20]


def test_an_unpaced_read_keeps_ten_tick_chunks():
    assert _chunks(rate=0.0, timeout_s=0.02) == [SIM_CHUNK_TICKS, SIM_CHUNK_TICKS]
