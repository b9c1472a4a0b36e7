"""Connections to the exoskeletons: one :class:`~device.interface.Device` per device record.

A device's ``connection_url`` names how to reach it:

* a serial port (``/dev/ttyACM0``) or ``socket://host:port``: the real board (or an
  ``exohand emulator`` process) through :class:`~device.driver.SerialDevice`;
* ``sim://NAME[?rate=R]``: the in-process simulated-time emulator (paced to ``R`` times real
  time; the benchmark runs many of them cheaply);
* ``emulator://[?fingers=N&seed=S&transport=tcp|pty]``: an emulated board started in this
  process, the DSP twin on its 1 kHz wall-clock schedule
  (:class:`~device.emulator.server.RealTimeServer`) behind a TCP port (default) or a
  pseudo-terminal, reached through the same serial driver as the real board. This is what
  the demo seed configures, so ``exohand serve`` runs sessions with no hardware.

:class:`DeviceHub` (one per app) keeps each device connected between sessions and leases it
to at most one user at a time (a session runner or a calibration run), so two sessions can
never drive the same fingers.
"""

from __future__ import annotations

import threading
import time
import urllib.parse
from dataclasses import dataclass

from device.contract import FINGER_IDS
from device.driver import SerialDevice
from device.emulator.assembly import build_link
from device.emulator.link import FirmwareLink
from device.emulator.plant import Plant
from device.emulator.server import RealTimeServer
from device.emulator.transport import PtyTransport, TcpTransport, Transport
from device.interface import ConnectError, Device, LinkState

EMULATOR_SCHEME = "emulator"
# The emulator's first build compiles (or loads) its numba loop; the start-up warm-up and a
# session that starts meanwhile must not do that work twice at the same time.
EMULATOR_BUILD_LOCK = threading.Lock()
CONNECT_TIMEOUT_S = 5.0
# A kept connection whose link dropped (a board reset, a stalled machine) reconnects on its
# own (SerialDevice); a new user waits this long for it before the device counts as down.
RELINK_WAIT_S = 5.0
RELINK_POLL_S = 0.05


class DeviceUnavailableError(RuntimeError):
    """The device cannot be used now: busy with another session, or unreachable."""


class DeviceBusyError(DeviceUnavailableError):
    """Another session or calibration holds the device."""


class DeviceUrlError(ValueError):
    """A ``connection_url`` this service cannot open."""


@dataclass(frozen=True)
class EmulatorOptions:
    """Options of an ``emulator://`` URL."""

    fingers: int = len(FINGER_IDS)
    seed: int = 0
    transport: str = "tcp"


def parse_emulator_url(url: str) -> EmulatorOptions:
    """The options of ``emulator://?fingers=N&seed=S&transport=tcp|pty`` (typed errors)."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != EMULATOR_SCHEME:
        raise DeviceUrlError(f"not an {EMULATOR_SCHEME}:// URL: {url!r}")
    query = urllib.parse.parse_qs(parts.query)
    unknown = set(query) - {"fingers", "seed", "transport"}
    if unknown:
        raise DeviceUrlError(f"unknown emulator:// options {sorted(unknown)} in {url!r}")
    try:
        opts = EmulatorOptions(
            fingers=int(query.get("fingers", [len(FINGER_IDS)])[0]),
            seed=int(query.get("seed", [0])[0]),
            transport=query.get("transport", ["tcp"])[0],
        )
    except ValueError as err:
        raise DeviceUrlError(f"bad emulator:// URL {url!r}: {err}") from err
    if not 1 <= opts.fingers <= len(FINGER_IDS):
        raise DeviceUrlError(f"emulator:// fingers must be 1..{len(FINGER_IDS)}: {url!r}")
    if opts.transport not in ("tcp", "pty"):
        raise DeviceUrlError(f"emulator:// transport must be tcp or pty: {url!r}")
    return opts


class EmulatedBoard:
    """A DSP twin served in real time from a thread of this process (pty or TCP)."""

    def __init__(self, options: EmulatorOptions, plant: Plant | None = None) -> None:
        self.options = options
        with EMULATOR_BUILD_LOCK:
            self.link: FirmwareLink = build_link(options.fingers, options.seed, plant=plant)
        transport: Transport = (
            TcpTransport("127.0.0.1", 0) if options.transport == "tcp" else PtyTransport()
        )
        self.server = RealTimeServer(self.link, transport)
        self._thread = self.server.start_thread()

    @property
    def plant(self) -> Plant:
        """The simulated hand (true joint angles, patient intent, objects)."""
        return self.link.twin.plant  # type: ignore[no-any-return]

    @property
    def endpoint(self) -> str:
        """What the serial driver opens (``socket://127.0.0.1:PORT`` or a pty path)."""
        return self.server.transport.endpoint()

    def close(self) -> None:
        self.server.stop()
        self._thread.join(timeout=2.0)
        self.server.close()


@dataclass
class Connection:
    """One connected device, the emulator behind it (if emulated) and who holds it."""

    url: str
    device: Device
    board: EmulatedBoard | None = None
    holder: str | None = None
    released_at: float | None = None

    def close(self) -> None:
        self.device.close()
        if self.board is not None:
            self.board.close()


def warm_emulator() -> None:
    """Load the emulator's compiled loop now (start-up), so a first session starts fast."""
    from device.emulator.assembly import warm_up

    with EMULATOR_BUILD_LOCK:
        warm_up()


# The service takes telemetry through the driver's callbacks (runner, calibration) and its
# ``latest()``; nothing drains the driver's sample buffer. A full default buffer (2000
# samples, 14 collector-tracked objects each) per connected device is what made the
# interpreter's full collections long enough to stop the heartbeat thread past the board's
# 0.25 s watchdog at 20 devices (docs/service-design.md, "Collector pauses (session 5)").
# The fault buffer keeps the driver's default: the runner drains it every control step.
SAMPLE_BUFFER = 20  # samples (1 s at 20 Hz), kept for diagnostics only


def open_device(url: str, baudrate: int = 115200) -> tuple[Device, EmulatedBoard | None]:
    """Connect to the device at ``url`` (starting an in-process emulator for emulator://)."""
    board = None
    target = url
    if url.startswith(f"{EMULATOR_SCHEME}:"):
        board = EmulatedBoard(parse_emulator_url(url))
        target = board.endpoint
    device = SerialDevice(target, baudrate=baudrate, buffer_size=SAMPLE_BUFFER)
    try:
        device.connect(timeout_s=CONNECT_TIMEOUT_S)
    except ConnectError:
        if board is not None:
            board.close()
        raise
    return device, board


def relinked(dev: Device, timeout_s: float | None = None) -> bool:
    """Whether the link of ``dev`` is up within ``timeout_s`` (wall time, default
    :data:`RELINK_WAIT_S`; the driver reconnects on its own after a loss)."""
    deadline = time.monotonic() + (RELINK_WAIT_S if timeout_s is None else timeout_s)
    while dev.state is not LinkState.CONNECTED:
        if dev.state is LinkState.CLOSED or time.monotonic() >= deadline:
            return False
        time.sleep(RELINK_POLL_S)
    return True


class DeviceHub:
    """Keeps devices connected (by device id) and leases each to one user at a time.

    A device nobody has used for ``idle_close_s`` is disconnected (an emulated board then
    stops; the next user connects again, to a fresh emulated hand).
    """

    def __init__(self, idle_close_s: float = 300.0) -> None:
        self.idle_close_s = idle_close_s
        self._lock = threading.Lock()
        self._connections: dict[int, Connection] = {}
        self._opening: dict[int, str] = {}

    def acquire(self, device_id: int, url: str, baudrate: int, holder: str) -> Connection:
        """The connection of ``device_id``, leased to ``holder`` (connects if needed).

        Raises :class:`DeviceUnavailableError` when another holder has it or it cannot be
        reached, :class:`DeviceUrlError` for a URL this service cannot open.
        """
        stale: Connection | None = None
        with self._lock:
            conn = self._connections.get(device_id)
            busy = self._opening.get(device_id) or (conn.holder if conn else None)
            if busy is not None:
                raise DeviceBusyError(f"device {device_id} is in use by {busy}")
            kept = conn if conn is not None and conn.url == url else None
            if kept is not None and kept.device.state is not LinkState.CLOSED:
                kept.holder, kept.released_at = holder, None
            else:
                kept = None
                stale = self._connections.pop(device_id, None)
                self._opening[device_id] = holder
        if kept is not None:
            self._await_link(device_id, kept, holder)
            return kept
        try:
            if stale is not None:
                stale.close()
            device, board = open_device(url, baudrate)
        except (ConnectError, OSError) as err:
            raise DeviceUnavailableError(f"device {device_id} at {url!r}: {err}") from err
        finally:
            with self._lock:
                self._opening.pop(device_id, None)
        conn = Connection(url=url, device=device, board=board, holder=holder)
        with self._lock:
            self._connections[device_id] = conn
        return conn

    def _await_link(self, device_id: int, conn: Connection, holder: str) -> None:
        """Give a kept ``conn`` whose link dropped :data:`RELINK_WAIT_S` to reconnect;
        release it and raise :class:`DeviceUnavailableError` if it stays down."""
        if not relinked(conn.device):
            self.release(device_id, holder)
            raise DeviceUnavailableError(
                f"device {device_id} at {conn.url!r}: the link is {conn.device.state.value} "
                f"and did not come back within {RELINK_WAIT_S:.0f} s"
            )

    def release(self, device_id: int, holder: str) -> None:
        """End ``holder``'s lease; the device stays connected for the next user."""
        with self._lock:
            conn = self._connections.get(device_id)
            if conn is None or conn.holder != holder:
                return
            conn.holder = None
            conn.released_at = released = time.monotonic()
        timer = threading.Timer(self.idle_close_s, self._close_idle, (device_id, conn, released))
        timer.daemon = True
        timer.start()

    def _close_idle(self, device_id: int, conn: Connection, released: float) -> None:
        with self._lock:
            if self._connections.get(device_id) is not conn or conn.released_at != released:
                return  # used again since, or replaced
            self._connections.pop(device_id)
        conn.close()

    def connection(self, device_id: int) -> Connection | None:
        """The current connection of ``device_id`` (leased or not), if any."""
        with self._lock:
            return self._connections.get(device_id)

    def close(self) -> None:
        """Disconnect every device and stop the emulators (service shutdown)."""
        with self._lock:
            conns = list(self._connections.values())
            self._connections.clear()
        for conn in conns:
            conn.close()
