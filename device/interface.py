"""The ``Device`` interface the application uses, the same over the real board and the emulator.

A device is reached through the wire protocol (``docs/protocol.md``); the only
implementation, :class:`device.driver.SerialDevice`, opens a serial port by name (the real
board) or a pyserial URL (the emulator: a pseudo-terminal path, ``socket://host:port`` or
``sim://`` for simulated time). Nothing here blocks the caller for longer than it takes to
encode a frame: commands return a :class:`concurrent.futures.Future` resolved by the device's
ACK (or failed by its NACK, a timeout or a link loss), telemetry arrives through callbacks
and a bounded buffer.

Threading: callbacks run on the driver's reader thread; they must return quickly (hand the
sample to a queue or an event loop). An exception in a callback is counted in
:attr:`LinkStats.callback_errors` and never stops the driver.
Units: mm, rad, N, s; PWM as a fraction in [-1, 1].
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass
from enum import Enum

from device.contract import (
    LOAD_OFFSET_MAX_N,
    FaultCode,
    FingerCommand,
    FingerConfig,
    FingerRaw,
    Mode,
)
from device.kinematics import TickPose


class DeviceError(Exception):
    """Base of the errors the device layer raises to the application."""


class NotConnectedError(DeviceError):
    """The link is not up (never connected, lost, or closed); nothing was sent."""


class LinkLostError(DeviceError):
    """The link went down before the device answered; the request may not have been applied."""


class DeviceTimeoutError(DeviceError):
    """The device did not answer a request after every retransmission."""


class ConnectError(DeviceError):
    """No exohand board answered the handshake on the port (or it speaks another version)."""


class DeviceConfigError(DeviceError):
    """A configuration or command is invalid on the host side; nothing was sent."""


class NackError(DeviceError):
    """The device refused a request; ``reason`` is the protocol's NACK reason name."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"device refused the request: {reason}: {detail}")
        self.reason = reason
        self.detail = detail


class TareError(DeviceError):
    """The load-cell tare was refused; no offset was applied and the fingers are IDLE.

    ``finger`` is the finger whose reading was refused (``None``: the whole board, e.g. a
    firmware without the tare field); ``reason`` says why, in words for the therapist.
    """

    def __init__(self, finger: int | None, reason: str) -> None:
        where = "board" if finger is None else f"finger {finger}"
        super().__init__(f"load-cell tare refused ({where}): {reason}")
        self.finger = finger
        self.reason = reason


# Tare defaults (docs/safety.md "Load-cell tare"): half a second of telemetry (10 frames at the
# 20 Hz host link), and a spread a relaxed finger on a sound cell stays under (the cell chain
# resolves 0.009 N per ADC code with about 0.02 N of noise).
TARE_DURATION_S = 0.5
TARE_MAX_STD_N = 0.1


@dataclass(frozen=True)
class TareResult:
    """One finger's tare: the offset now configured on the board and how it was measured."""

    finger: int
    offset_n: float  # load-cell reading at zero force, subtracted by the DSP (N)
    change_n: float  # offset_n minus the offset configured before (N)
    std_n: float  # spread of the readings at rest (N)
    samples: int  # telemetry frames averaged


class LinkState(Enum):
    """State of the host link."""

    DISCONNECTED = "disconnected"  # before connect()
    CONNECTED = "connected"
    LOST = "lost"  # unplugged or silent: reconnecting in the background
    CLOSED = "closed"  # after close()


@dataclass(frozen=True)
class DeviceInfo:
    """What the board reported in its handshake."""

    protocol: tuple[int, int]  # (major, minor)
    firmware: str
    n_fingers: int
    control_period_s: float
    telemetry_period_s: float
    watchdog_s: float


@dataclass(frozen=True)
class FingerSample:
    """One finger in one telemetry frame: raw values and the pose the host estimates.

    ``pose`` is the analytical FK (`sec:forward_analytical`) with ``J_A`` of the configured
    patient geometry; it is ``None`` when the finger is not configured or the readings admit
    no pose, and ``pose_error`` then says why.
    """

    finger: int
    raw: FingerRaw
    pose: TickPose | None
    pose_error: str | None = None


@dataclass(frozen=True)
class HostSample:
    """One decoded telemetry frame (all fingers sampled in the same control period)."""

    tick: int  # device control-period counter
    device_time_s: float  # tick * control period
    host_time_s: float  # host clock when decoded (time.monotonic, or simulated time)
    fingers: tuple[FingerSample, ...]


@dataclass(frozen=True)
class DeviceFault:
    """A fault report: from the board's supervisor, or LINK_LOST raised by the host."""

    host_time_s: float
    finger: int | None  # None: the whole board (e-stop, link, watchdog of every finger)
    code: FaultCode
    detail: str
    from_device: bool
    device_time_s: float | None = None


@dataclass
class LinkStats:
    """Counters of the host link since the driver was created (never reset)."""

    frames_rx: int = 0
    frames_tx: int = 0
    telemetry_rx: int = 0
    crc_errors: int = 0  # corrupt frames (CRC mismatch)
    bad_headers: int = 0  # sync found, header implausible (garbage or a corrupted header)
    discarded_bytes: int = 0
    lost_frames: int = 0  # sequence gaps in what the device sent
    late_frames: int = 0  # duplicates or out-of-order frames (dropped)
    malformed: int = 0  # CRC-valid frames whose payload did not decode
    nacks: int = 0
    retransmits: int = 0
    samples_dropped: int = 0  # oldest samples evicted from the full buffer
    callback_errors: int = 0
    link_losses: int = 0
    reconnects: int = 0


SampleCallback = Callable[[HostSample], None]
FaultCallback = Callable[[DeviceFault], None]
StateCallback = Callable[[LinkState], None]
ControlProbe = Callable[[], "str | None"]  # None: the control path is alive; else why not


class Device(ABC):
    """Connect, configure, command and stream one exoskeleton (up to four fingers)."""

    @abstractmethod
    def connect(self, timeout_s: float = 2.0) -> DeviceInfo:
        """Open the link and shake hands; raises :class:`ConnectError` if no board answers.

        Afterwards the driver keeps the link: heartbeats, loss detection and reconnection
        (re-sending every acknowledged configuration) run in the background.
        """

    @abstractmethod
    def close(self) -> None:
        """Command every finger to IDLE if possible, stop the background threads, close."""

    @property
    @abstractmethod
    def info(self) -> DeviceInfo | None:
        """The last handshake's answer (``None`` before the first connection)."""

    @property
    @abstractmethod
    def state(self) -> LinkState: ...

    @property
    @abstractmethod
    def stats(self) -> LinkStats: ...

    @abstractmethod
    def configure(self, finger: int, config: FingerConfig) -> Future[None]:
        """Send one finger's geometry id, phalanges, limits, gains and stiffness parameters.

        Raises :class:`DeviceConfigError` at once for values the wire cannot carry or a
        geometry that cannot be loaded. The host estimates the finger's pose with exactly the
        values the device received (after int16 quantisation) once the device acknowledges.
        """

    @abstractmethod
    def tare(
        self,
        fingers: Sequence[int] | None = None,
        *,
        duration_s: float = TARE_DURATION_S,
        max_std_n: float = TARE_MAX_STD_N,
        max_offset_n: float = LOAD_OFFSET_MAX_N,
    ) -> dict[int, TareResult]:
        """Zero the load cells of configured fingers at rest (``None``: every configured one).

        Blocks for about ``duration_s`` of the driver's clock: sets the fingers IDLE (PWM 0),
        averages each load cell over ``duration_s`` of telemetry, and re-sends each finger's
        acknowledged configuration with the offset (``FingerConfig.load_offset_n``), so the
        DSP's supervisor and force loops use the tared force. All or nothing: raises
        :class:`TareError` (nothing applied, fingers IDLE) when a finger is not configured, not
        at rest, faulted, its reading spreads more than ``max_std_n`` or its offset exceeds
        ``max_offset_n``, or the board's firmware has no tare field (protocol < 1.1).
        """

    @abstractmethod
    def command(self, commands: Mapping[int, FingerCommand]) -> Future[None]:
        """Set mode and reference of one or more fingers, applied in the same control period."""

    def set_mode(self, finger: int, mode: Mode, reference: float = 0.0) -> Future[None]:
        """Mode and reference of one finger: stroke in mm (POSITION), force in N (FORCE)."""
        return self.command({finger: FingerCommand(mode, reference)})

    def keepalive(self) -> None:
        """Stamp the caller's control loop alive (once per control step). A driver with a
        host heartbeat sends it only while these stamps are fresh, so a hung control loop
        lets the device's watchdog trip; a device without one ignores it."""
        return None

    def release_keepalive(self) -> None:
        """The control loop has ended (its fingers are IDLE): stop requiring its stamps."""
        return None

    def guard(self, probe: ControlProbe | None) -> None:
        """Install the host's control-path guard (``None`` removes it).

        A driver with a host heartbeat calls ``probe()`` at every heartbeat check (at least
        every 25 ms). While it returns a reason (the host's control path, e.g. a session
        runner or the service's event loop, has made no progress for too long), heartbeats
        stop and, once per stall, the board is emergency-stopped at once and the stall is
        reported as a host fault (``FaultCode.WATCHDOG``, ``from_device`` false, the reason
        as detail): the fingers reach PWM 0 without waiting for the board's own 0.25 s
        watchdog. A device without a host heartbeat ignores it."""
        return None

    @abstractmethod
    def stop(self) -> Future[None]:
        """Every finger to IDLE (PWM 0; the gearbox holds the pose)."""

    @abstractmethod
    def estop(self) -> Future[None]:
        """Emergency stop: every finger to its safe state, latched until :meth:`clear_faults`."""

    @abstractmethod
    def clear_faults(self, finger: int | None = None) -> Future[None]:
        """Clear the latched fault of one finger, or of every finger with ``None``."""

    @abstractmethod
    def subscribe(self, callback: SampleCallback) -> Callable[[], None]:
        """Call ``callback`` for every decoded telemetry frame; returns the unsubscriber."""

    @abstractmethod
    def subscribe_faults(self, callback: FaultCallback) -> Callable[[], None]:
        """Call ``callback`` for every fault report; returns the unsubscriber."""

    @abstractmethod
    def subscribe_state(self, callback: StateCallback) -> Callable[[], None]:
        """Call ``callback`` on every link state change; returns the unsubscriber."""

    @abstractmethod
    def samples(self) -> list[HostSample]:
        """Take every buffered telemetry frame, oldest first; never waits."""

    @abstractmethod
    def faults(self) -> list[DeviceFault]:
        """Take every buffered fault report, oldest first; never waits."""

    @abstractmethod
    def latest(self) -> HostSample | None:
        """The newest telemetry frame (kept even after :meth:`samples` took it)."""

    @abstractmethod
    def now(self) -> float:
        """The driver's clock (s): ``time.monotonic`` or, over ``sim://``, simulated time."""

    @abstractmethod
    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass on the driver's clock (simulated time advances over ``sim://``)."""
