"""``sim://NAME``: the emulator in simulated time, as a pyserial URL handler.

The host driver opens ``sim://NAME`` with :func:`serial.serial_for_url` like any port (the
driver adds ``device.emulator`` to ``serial.protocol_handler_packages``, so pyserial finds
this module as the handler of the ``sim`` scheme) and runs its unchanged code over it: the
same codec, framing, heartbeats, retransmissions, link-loss detection and reconnection. Only
the time source differs:

* **Simulated time advances when the host waits.** A ``read`` with timeout ``T`` runs the
  DSP twin period by period until the board has produced a byte or ``T`` *simulated* seconds
  have passed; :meth:`SimClock.sleep` runs it for the given simulated seconds. The port
  exposes that clock as ``port.clock`` and the driver takes it for all its timers, so a
  heartbeat every 0.1 s is every 0.1 simulated seconds however fast the simulation runs.
  The host therefore never falls behind the board (no spurious watchdog trips), and the
  simulation runs as fast as the host's reads (``rate=0``, the default) or paced to
  ``rate`` times real time.
* **Host writes arrive at the current simulated instant** (before the next period).

``NAME`` selects an endpoint registered with :func:`register` (a test builds the twin it
wants, registers it, and keeps the handle for fault injection: :meth:`SimEndpoint.unplug`
with a simulated duration, wire faults on ``endpoint.link.faults``). An unregistered name
creates and registers a default four-finger emulator. Query options:
``sim://NAME?rate=50`` (paced), ``fingers=N``, ``seed=S`` (defaults only).
"""

from __future__ import annotations

import threading
import time
import urllib.parse
from typing import Any

from serial.serialutil import (  # type: ignore[import-untyped]
    PortNotOpenError,
    SerialBase,
    SerialException,
)

from device.emulator.link import SIM_CHUNK_TICKS, SIM_PACED_CHUNK_TICKS, FirmwareLink

_REGISTRY: dict[str, SimEndpoint] = {}
_REGISTRY_LOCK = threading.Lock()


class SimClock:
    """Simulated time of one endpoint: ``now`` is the twin's time, ``sleep`` advances it."""

    def __init__(self, endpoint: SimEndpoint) -> None:
        self._endpoint = endpoint

    def now(self) -> float:
        return self._endpoint.time_s

    def sleep(self, seconds: float) -> None:
        self._endpoint.advance(seconds)


class SimEndpoint:
    """A :class:`FirmwareLink` behind an in-memory wire whose clock is the twin's.

    ``rate`` > 0 paces the simulation to at most ``rate`` simulated seconds per wall second.
    """

    def __init__(self, link: FirmwareLink, rate: float = 0.0) -> None:
        self.link = link
        self.rate = rate
        self.clock = SimClock(self)
        self._lock = threading.RLock()
        self._writers_waiting = 0  # host threads blocked on the lock to write
        self._count_lock = threading.Lock()
        self._rx = bytearray()  # board -> host bytes not yet read
        self._plugged = True
        self._generation = 0  # +1 per unplug: ports opened before are dead
        self._replug_at: float | None = None
        self._offset_s = 0.0  # simulated time before the present board's reset
        self._wall0 = time.monotonic()
        self._sim0 = self.time_s

    @property
    def time_s(self) -> float:
        """Simulated seconds since the endpoint was made (continues across board resets)."""
        return self._offset_s + self.link.tick_count * self.link.period_s

    def power_cycle(self, link: FirmwareLink) -> None:
        """The board is reset: ``link`` (a fresh board) replaces the present one; simulated
        time goes on. Open ports see a disconnection, as when the USB device re-enumerates."""
        with self._lock:
            self._offset_s = self.time_s
            self.link = link
            self._generation += 1
            self._rx.clear()

    @property
    def plugged(self) -> bool:
        return self._plugged

    def unplug(self, for_s: float | None = None) -> None:
        """Pull the cable; plug it back after ``for_s`` simulated seconds if given."""
        with self._lock:
            self._plugged = False
            self._generation += 1
            self._rx.clear()
            self.link.reset_connection()
            self._replug_at = None if for_s is None else self.time_s + for_s

    def replug(self) -> None:
        with self._lock:
            self._plugged = True
            self._replug_at = None

    def advance(self, seconds: float) -> None:
        """Run the twin for ``seconds`` of simulated time (rounded to whole periods)."""
        n = round(seconds / self.link.period_s)
        while n > 0:
            with self._lock:
                n -= self._step(n)
        self._pace()

    def _step(self, max_ticks: int) -> int:
        """Run up to ``max_ticks`` (at most one chunk, never past a telemetry frame)."""
        chunk = SIM_PACED_CHUNK_TICKS if self.rate > 0 else SIM_CHUNK_TICKS
        n = min(max_ticks, chunk, self.link.ticks_to_telemetry())
        self.link.advance(n, self.time_s)
        out = self.link.take_output()
        if self._plugged:
            self._rx += out
        elif self._replug_at is not None and self.time_s >= self._replug_at:
            self.replug()
        return n

    def _pace(self) -> None:
        if self.rate <= 0:
            return
        ahead = (self.time_s - self._sim0) / self.rate - (time.monotonic() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    # ------------------------------------------------------------------ host side

    def open(self) -> int:
        """A host opens the port; returns its connection generation."""
        with self._lock:
            if not self._plugged:
                raise SerialException("sim:// device unplugged")
            return self._generation

    def read(self, generation: int, size: int, timeout_s: float | None) -> bytes:
        """Up to ``size`` board bytes, running the twin up to ``timeout_s`` simulated s."""
        period = self.link.period_s
        budget = 1 << 62 if timeout_s is None else max(0, round(timeout_s / period))
        ran = 0
        while True:
            with self._lock:
                self._check(generation)
                if self._rx:
                    out = bytes(self._rx[:size])
                    del self._rx[:size]
                    return out
                if ran >= budget:
                    return b""
                ran += self._step(budget - ran)
            self._pace()
            if self._writers_waiting:
                time.sleep(0)  # hand the lock to the waiting writer before running on

    def write(self, generation: int, data: bytes) -> None:
        with self._count_lock:
            self._writers_waiting += 1
        try:
            with self._lock:
                self._check(generation)
                self.link.receive(data)
                self._rx += self.link.take_output()
        finally:
            with self._count_lock:
                self._writers_waiting -= 1

    def in_waiting(self, generation: int) -> int:
        with self._lock:
            self._check(generation)
            return len(self._rx)

    def _check(self, generation: int) -> None:
        if generation != self._generation or not self._plugged:
            raise SerialException("sim:// device disconnected (unplugged)")


def register(name: str, endpoint: SimEndpoint) -> str:
    """Make ``endpoint`` reachable as ``sim://name``; returns the URL."""
    with _REGISTRY_LOCK:
        _REGISTRY[name] = endpoint
    return f"sim://{name}"


def unregister(name: str) -> None:
    with _REGISTRY_LOCK:
        _REGISTRY.pop(name, None)


def lookup(url: str) -> SimEndpoint:
    """The endpoint of ``sim://NAME[?options]``, creating a default one for a new NAME."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "sim":
        raise SerialException(f"expected sim://NAME, got {url!r}")
    name = parts.netloc or parts.path.lstrip("/") or "default"
    options = urllib.parse.parse_qs(parts.query)
    known = {"rate", "fingers", "seed"}
    if set(options) - known:
        raise SerialException(f"unknown sim:// options {sorted(set(options) - known)}")
    with _REGISTRY_LOCK:
        endpoint = _REGISTRY.get(name)
        if endpoint is None:
            from device.emulator.assembly import build_link

            try:
                fingers = int(options.get("fingers", ["4"])[0])
                seed = int(options.get("seed", ["0"])[0])
                endpoint = SimEndpoint(build_link(fingers, seed))
            except ValueError as err:
                raise SerialException(f"bad sim:// URL {url!r}: {err}") from err
            _REGISTRY[name] = endpoint
    if "rate" in options:
        endpoint.rate = float(options["rate"][0])
    return endpoint


class Serial(SerialBase):
    """pyserial port on a :class:`SimEndpoint`; ``timeout`` is in simulated seconds."""

    is_open: bool

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.endpoint: SimEndpoint | None = None
        self._generation = -1
        super().__init__(*args, **kwargs)

    @property
    def clock(self) -> SimClock | None:
        return None if self.endpoint is None else self.endpoint.clock

    def open(self) -> None:
        if self.is_open:
            raise SerialException("port already open")
        if self._port is None:
            raise SerialException("port must be configured before it can be used")
        self.endpoint = lookup(self._port)
        self._generation = self.endpoint.open()
        self.is_open = True

    def close(self) -> None:
        self.is_open = False
        super().close()

    def _reconfigure_port(self) -> None:
        """Line settings have no meaning on the in-memory wire."""

    def _endpoint(self) -> SimEndpoint:
        if not self.is_open or self.endpoint is None:
            raise PortNotOpenError()
        return self.endpoint

    @property
    def in_waiting(self) -> int:
        return self._endpoint().in_waiting(self._generation)

    def read(self, size: int = 1) -> bytes:
        return self._endpoint().read(self._generation, size, self._timeout)

    def write(self, data: bytes) -> int:
        b = bytes(data)
        self._endpoint().write(self._generation, b)
        return len(b)

    def reset_input_buffer(self) -> None:
        """Nothing to discard: board output is produced only while the host reads."""

    def reset_output_buffer(self) -> None:
        """Writes are delivered at once."""
