"""Host driver over pyserial: the :class:`~device.interface.Device` for the board and emulator.

``SerialDevice(port)`` opens ``port`` with :func:`serial.serial_for_url`: a device name for the
real board (``/dev/ttyACM0``), a pseudo-terminal path or ``socket://host:port`` for the
emulator process, or ``sim://NAME`` for the in-process simulated-time emulator. The code path
after the open is the same for all of them.

Three background threads own the link:

* the *reader* opens the port, shakes hands (HELLO / HELLO_ACK), reads and decodes frames,
  estimates poses, feeds callbacks and buffers, retransmits unacknowledged requests, detects
  link loss (a read error, or no valid frame for ``link_timeout_s``), reports LINK_LOST, and
  reopens the port until the board answers again, then re-sends every acknowledged
  configuration;
* the *writer* takes encoded frames from a queue and writes them, so a slow port never blocks
  the caller;
* the *heartbeat* thread sends HEARTBEAT every ``heartbeat_period_s`` (0.05 s, the host
  period of `sec:board`) on its own schedule, so a reader that wakes late (a loaded machine,
  a slow callback) does not starve the board's 0.25 s watchdog. It sends only while the
  control path is alive: the reader looped within ``alive_timeout_s`` and, once a control
  loop has called :meth:`SerialDevice.keepalive`, that loop stamped itself within
  ``alive_timeout_s`` too. A hung reader or control loop therefore stops the heartbeats and
  the board's watchdog trips at most ``alive_timeout_s + heartbeat_period_s + 0.25 s`` after
  the last sign of life; a killed process or a cut link stops them at once. Over ``sim://``
  (simulated clock, inline writes) the reader sends the heartbeats, with the same gate.
  A host that needs a tighter bound installs a *guard* (:meth:`SerialDevice.guard`): a probe
  of its control path asked at every check (every half heartbeat period, 25 ms); while it
  reports a stall, heartbeats stop and, once per stall, the board is emergency-stopped at
  once (``docs/safety.md``, "Host stall guard").

The caller's thread only validates, encodes and enqueues (``docs/protocol.md``, "Host driver").
"""

from __future__ import annotations

import contextlib
import itertools
import os
import queue
import select
import threading
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

import serial  # type: ignore[import-untyped]

from device.contract import LOAD_OFFSET_MAX_N, FaultCode, FingerCommand, FingerConfig, Mode
from device.driver import tare as tare_
from device.driver.clock import Clock, WallClock, clock_of
from device.driver.pose import GeometryUnavailableError, PoseEstimator
from device.interface import (
    TARE_DURATION_S,
    TARE_MAX_STD_N,
    ConnectError,
    ControlProbe,
    Device,
    DeviceConfigError,
    DeviceError,
    DeviceFault,
    DeviceInfo,
    DeviceTimeoutError,
    FaultCallback,
    FingerSample,
    HostSample,
    LinkLostError,
    LinkState,
    LinkStats,
    NackError,
    NotConnectedError,
    SampleCallback,
    StateCallback,
    TareError,
    TareResult,
)
from device.protocol import (
    ALL_FINGERS,
    PROTOCOL_MAJOR,
    PROTOCOL_MINOR,
    Ack,
    ClearFaults,
    Command,
    Configure,
    EStop,
    Fault,
    Heartbeat,
    Hello,
    HelloAck,
    Message,
    MessageError,
    Nack,
    ScaleRangeError,
    SequenceTracker,
    Telemetry,
    decode_message,
    encode_message,
    new_decoder,
)

# sim:// is served by device.emulator.protocol_sim (the in-process simulated-time emulator).
if "device.emulator" not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append("device.emulator")

_T = TypeVar("_T")
READ_CHUNK_BYTES = 65536  # one read takes everything a backlog holds (frames are < 200 B)


def _file_descriptor(port: Any) -> int | None:
    """The port's file descriptor if it has one (pyserial's ``fileno``), else ``None``."""
    fileno = getattr(port, "fileno", None)
    if fileno is None:
        return None
    try:
        fd = fileno()
    except (AttributeError, OSError, ValueError, serial.SerialException):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


@dataclass
class _Request:
    """A host message waiting for its ACK/NACK; retransmitted with a new SEQ on timeout."""

    msg: Message
    future: Future[None]
    deadline: float
    retries_left: int
    seqs: list[int] = field(default_factory=list)
    on_ack: Callable[[], None] | None = None


class SerialDevice(Device):
    """The exoskeleton behind one serial port or pyserial URL.

    Timing parameters are in seconds of the driver's clock (wall time, or simulated time over
    ``sim://``). Defaults suit the 20 Hz telemetry of the board: the link is declared lost
    after 10 silent telemetry periods; heartbeats go out at the 20 Hz host period while the
    reader (and the control loop, see :meth:`keepalive`) showed life within
    ``alive_timeout_s`` (10 host periods). ``buffer_size`` and ``fault_buffer_size`` bound
    what :meth:`samples` and :meth:`faults` keep until drained (oldest dropped first); a
    caller that takes samples through :meth:`subscribe` only can keep few of them (each is
    14 collector-tracked objects).
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = 115200,
        heartbeat_period_s: float = 0.05,
        alive_timeout_s: float = 0.5,
        link_timeout_s: float = 0.5,
        ack_timeout_s: float = 0.25,
        retries: int = 3,
        reconnect_period_s: float = 0.2,
        read_timeout_s: float = 0.02,
        buffer_size: int = 2000,
        fault_buffer_size: int = 2000,
    ) -> None:
        self.port_name = port
        self._baudrate = baudrate
        if not 0.0 < heartbeat_period_s < 0.25:
            raise ValueError("heartbeat_period_s must be inside the board's 0.25 s watchdog")
        if alive_timeout_s <= 0.0:
            raise ValueError("alive_timeout_s must be positive")
        self._heartbeat_period = heartbeat_period_s
        self._alive_timeout = alive_timeout_s
        self._link_timeout = link_timeout_s
        self._ack_timeout = ack_timeout_s
        self._retries = retries
        self._reconnect_period = reconnect_period_s
        self._read_timeout = read_timeout_s
        self._port_fd: int | None = None
        self._clock: Clock = WallClock()

        self._port: Any = None  # serial.SerialBase while open
        self._port_lock = threading.Lock()
        self._decoder = new_decoder()
        self._rx_seq = SequenceTracker()
        self._tx_seq = itertools.count()
        self._outbox: queue.Queue[bytes | None] = queue.Queue()
        self._tx_lock = threading.Lock()  # SEQ order on the wire; taken after _lock
        self._unwritten = 0  # frames numbered and queued, not yet written (under _tx_lock)
        self._tx_count_lock = threading.Lock()
        self._frames_tx = 0
        self._lock = threading.RLock()  # state below
        self._pending: dict[int, _Request] = {}
        self._configs: dict[int, FingerConfig] = {}
        self._estimators: dict[int, PoseEstimator] = {}
        self._info: DeviceInfo | None = None
        self._state = LinkState.DISCONNECTED
        self._handshaking = False
        self._hello_sent_at = 0.0
        self._opened_at = 0.0
        self._last_rx = 0.0
        self._last_heartbeat = 0.0
        self._reader_alive = 0.0  # driver clock of the reader's last loop
        self._control_alive: float | None = None  # last keepalive(); None: no control loop
        self.heartbeats_sent = 0
        self.heartbeats_withheld = 0  # periods without a heartbeat: the control path was stale
        self._guard: ControlProbe | None = None
        self._guard_tripped = False  # the current stall has already e-stopped the board
        self.guard_stops = 0  # e-stops sent by the guard
        self._write_error: str | None = None
        self._inline_writes = False
        self._stats = LinkStats()
        self._samples: deque[HostSample] = deque(maxlen=buffer_size)
        self._faults: deque[DeviceFault] = deque(maxlen=fault_buffer_size)
        self._latest: HostSample | None = None
        self._fault_seen: dict[int, FaultCode] = {}  # latched fault last reported per finger
        self._estops = 0  # e-stops requested; a tare never re-configures across one
        self._sample_cbs: list[SampleCallback] = []
        self._fault_cbs: list[FaultCallback] = []
        self._state_cbs: list[StateCallback] = []
        self._up = threading.Event()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    # ------------------------------------------------------------------ public interface

    def connect(self, timeout_s: float = 2.0) -> DeviceInfo:
        if self._threads:
            raise ConnectError("connect() called twice; create a new SerialDevice")
        try:
            self._open_port()
        except (serial.SerialException, OSError, ValueError) as err:
            raise ConnectError(f"cannot open {self.port_name!r}: {err}") from err
        self._threads = [
            threading.Thread(target=self._reader, name="exohand-reader", daemon=True),
            threading.Thread(target=self._writer, name="exohand-writer", daemon=True),
        ]
        if not self._inline_writes:
            self._threads.append(
                threading.Thread(target=self._heartbeater, name="exohand-heartbeat", daemon=True)
            )
        for t in self._threads:
            t.start()
        if not self._up.wait(timeout_s):
            hint = ""
            if self._decoder.stats.version_mismatch:
                hint = f"; {self._decoder.stats.version_mismatch} headers of another version"
            self.close()
            raise ConnectError(
                f"no exohand board answered HELLO on {self.port_name!r} within {timeout_s:g} s"
                f" ({self._decoder.stats.frames} frames, {self._decoder.stats.crc_errors} "
                f"corrupt{hint})"
            )
        info = self._info
        assert info is not None
        return info

    def close(self) -> None:
        if self._state is LinkState.CLOSED:
            return
        if self._state is LinkState.CONNECTED and self._info is not None:
            with contextlib.suppress(Exception):
                self.stop().result(timeout=self._ack_timeout * 2 + 0.5)
        self._stop.set()
        self._outbox.put(None)
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=2.0)
        self._close_port()
        self._fail_pending(NotConnectedError("driver closed"))
        self._set_state(LinkState.CLOSED)

    def __enter__(self) -> SerialDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def info(self) -> DeviceInfo | None:
        return self._info

    @property
    def state(self) -> LinkState:
        return self._state

    @property
    def stats(self) -> LinkStats:
        with self._lock:
            s = LinkStats(**vars(self._stats))
        s.frames_tx = self._frames_tx
        d = self._decoder.stats
        s.crc_errors, s.bad_headers = d.crc_errors, d.bad_headers
        s.discarded_bytes = d.discarded_bytes
        s.lost_frames, s.late_frames = self._rx_seq.lost, self._rx_seq.late
        return s

    def configured(self) -> dict[int, FingerConfig]:
        """The acknowledged configuration of each finger, as the device holds it (quantised)."""
        with self._lock:
            return dict(self._configs)

    def configure(self, finger: int, config: FingerConfig) -> Future[None]:
        self._check_finger(finger)
        msg = Configure(finger, config)
        try:
            quantised = Configure.decode(msg.encode()).config
            estimator = PoseEstimator.for_config(quantised)
        except (ScaleRangeError, MessageError, GeometryUnavailableError) as err:
            raise DeviceConfigError(f"finger {finger}: {err}") from err

        def applied() -> None:
            self._configs[finger] = quantised
            self._estimators[finger] = estimator

        return self._request(msg, on_ack=applied)

    def tare(
        self,
        fingers: Sequence[int] | None = None,
        *,
        duration_s: float = TARE_DURATION_S,
        max_std_n: float = TARE_MAX_STD_N,
        max_offset_n: float = LOAD_OFFSET_MAX_N,
    ) -> dict[int, TareResult]:
        try:
            tare_.check_bounds(duration_s, max_std_n, max_offset_n)
        except ValueError as err:
            raise DeviceConfigError(str(err)) from err
        info = self._require_info()
        if info.protocol < (1, 1):
            raise TareError(None, f"the board's firmware speaks protocol "
                            f"{info.protocol[0]}.{info.protocol[1]}, which has no load-cell "
                            "offset (1.1 or later needed)")  # fmt: skip
        configs = self.configured()
        chosen = sorted(configs) if fingers is None else sorted(set(fingers))
        if not chosen:
            raise TareError(None, "no configured finger to tare")
        for f in chosen:
            self._check_finger(f)
            if f not in configs:
                raise TareError(f, "not configured: configure it before the tare")
        wait = self._ack_timeout * (self._retries + 1) + 0.5  # s, the request's last chance
        estops = self._estops
        self._await(self.command({f: FingerCommand(Mode.IDLE) for f in chosen}), wait)
        # Average the `expected` frames that follow the IDLE acknowledgement plus one period
        # (a frame sampled before IDLE took effect is not at rest), waiting at most twice the
        # window on the driver's clock.
        period = info.telemetry_period_s
        expected = round(duration_s / period)
        start = self.now() + period
        deadline = start + 2.0 * duration_s + 0.5
        readings: dict[int, list[Any]] = {f: [] for f in chosen}

        def collect(sample: HostSample) -> None:
            if sample.host_time_s >= start and len(readings[chosen[0]]) < expected:
                for f in chosen:
                    readings[f].append(sample.fingers[f].raw)

        unsubscribe = self.subscribe(collect)
        try:
            while len(readings[chosen[0]]) < expected and self.now() < deadline:
                self._clock.sleep(period / 2)
        finally:
            unsubscribe()
        results = {
            f: tare_.evaluate(f, readings[f], configs[f].load_offset_n, expected, max_std_n,
                              max_offset_n)
            for f in chosen
        }  # fmt: skip
        done: list[int] = []
        for f, r in results.items():
            try:
                self._await(self._configure_unless_estopped(
                    f, replace(configs[f], load_offset_n=r.offset_n), estops), wait)
            except TareError:
                raise  # e-stopped: no finger is re-configured any more
            except DeviceError as err:
                for g in done:  # all or nothing: the fingers already tared get their old offset
                    with contextlib.suppress(DeviceError):
                        self._await(self._configure_unless_estopped(g, configs[g], estops), wait)
                raise TareError(f, f"the board did not take the offset: {err}") from err
            done.append(f)
        return results

    def _configure_unless_estopped(
        self, finger: int, config: FingerConfig, estops: int
    ) -> Future[None]:
        """Configure, unless an e-stop was requested since ``estops`` was read: configuring
        resets a finger and would clear the e-stop's latched fault. The check and the enqueue
        hold the lock :meth:`estop` counts under, so an e-stop is either seen here or queued
        (and applied by the board) after the configuration."""
        with self._lock:
            if self._estops != estops:
                raise TareError(finger, "emergency stop during the tare: offset not applied")
            return self.configure(finger, config)

    def _await(self, fut: Future[None], timeout_s: float) -> None:
        try:
            fut.result(timeout_s)
        except FutureTimeout as err:
            raise DeviceTimeoutError(f"no answer within {timeout_s:g} s") from err

    def command(self, commands: Mapping[int, FingerCommand]) -> Future[None]:
        for finger in commands:
            self._check_finger(finger)
        if not commands:
            raise DeviceConfigError("command() needs at least one finger")
        msg = Command(tuple(sorted(commands.items())))
        try:
            msg.encode()
        except ScaleRangeError as err:
            raise DeviceConfigError(str(err)) from err
        return self._request(msg)

    def stop(self) -> Future[None]:
        n = self._require_info().n_fingers
        return self.command({f: FingerCommand(Mode.IDLE) for f in range(n)})

    def estop(self) -> Future[None]:
        with self._lock:
            self._estops += 1
        return self._request(EStop())

    def clear_faults(self, finger: int | None = None) -> Future[None]:
        if finger is not None:
            self._check_finger(finger)
        return self._request(ClearFaults(ALL_FINGERS if finger is None else finger))

    def subscribe(self, callback: SampleCallback) -> Callable[[], None]:
        return self._add(self._sample_cbs, callback)

    def subscribe_faults(self, callback: FaultCallback) -> Callable[[], None]:
        return self._add(self._fault_cbs, callback)

    def subscribe_state(self, callback: StateCallback) -> Callable[[], None]:
        return self._add(self._state_cbs, callback)

    def samples(self) -> list[HostSample]:
        return _drain(self._samples)

    def faults(self) -> list[DeviceFault]:
        return _drain(self._faults)

    def latest(self) -> HostSample | None:
        return self._latest

    def keepalive(self) -> None:
        """Stamp the control loop alive (call it every control step, e.g. per telemetry
        batch). From the first call on, heartbeats go out only while the last stamp is at
        most ``alive_timeout_s`` old, so a control loop that hangs or dies lets the board's
        watchdog stop the driven fingers. :meth:`release_keepalive` ends that."""
        self._control_alive = self._clock.now()

    def release_keepalive(self) -> None:
        """The control loop has ended (its fingers are IDLE): heartbeats depend on the reader
        alone again, as before the first :meth:`keepalive`."""
        self._control_alive = None

    def guard(self, probe: ControlProbe | None) -> None:
        """Install (or, with ``None``, remove) the host's control-path guard: see
        :meth:`Device.guard` and the module doc."""
        self._guard_tripped = False
        self._guard = probe

    def now(self) -> float:
        return self._clock.now()

    def sleep(self, seconds: float) -> None:
        self._clock.sleep(seconds)

    # ------------------------------------------------------------------ caller-side helpers

    def _add(self, cbs: list[_T], cb: _T) -> Callable[[], None]:
        with self._lock:
            cbs.append(cb)

        def remove() -> None:
            with self._lock, contextlib.suppress(ValueError):
                cbs.remove(cb)

        return remove

    def _require_info(self) -> DeviceInfo:
        if self._state is not LinkState.CONNECTED or self._info is None:
            raise NotConnectedError(f"link to {self.port_name!r} is {self._state.value}")
        return self._info

    def _check_finger(self, finger: int) -> None:
        n = self._require_info().n_fingers
        if not 0 <= finger < n:
            raise DeviceConfigError(f"finger index {finger} outside 0..{n - 1} of this board")

    def _request(self, msg: Message, on_ack: Callable[[], None] | None = None) -> Future[None]:
        self._require_info()
        fut: Future[None] = Future()
        self._transmit(_Request(msg, fut, 0.0, self._retries, on_ack=on_ack))
        return fut

    def _transmit(self, req: _Request) -> None:
        """Encode ``req`` with a fresh SEQ, register it and send it."""
        with self._lock, self._tx_lock:
            seq = next(self._tx_seq) & 0xFFFF
            req.seqs.append(seq)
            req.deadline = self._clock.now() + self._ack_timeout
            self._pending[seq] = req
            frame = encode_message(req.msg, seq)
            if not self._inline_writes:
                self._enqueue(frame)
                return
        self._write(frame)

    def _send(self, msg: Message) -> None:
        with self._tx_lock:
            frame = encode_message(msg, next(self._tx_seq) & 0xFFFF)
            if not self._inline_writes:
                self._enqueue(frame)
                return
        self._write(frame)

    def _enqueue(self, frame: bytes) -> None:
        """Queue a numbered frame for the writer (caller holds ``_tx_lock``)."""
        self._unwritten += 1
        self._outbox.put(frame)

    # ------------------------------------------------------------------ port handling

    def _open_port(self) -> None:
        port = serial.serial_for_url(
            self.port_name,
            baudrate=self._baudrate,
            timeout=self._read_timeout,
            write_timeout=0.5,
        )
        clock = clock_of(port)
        if clock is not None:
            # A transport with its own (simulated) clock is an in-memory wire: write inline,
            # because a hop through the writer thread would let simulated time run past the
            # frame (a heartbeat delivered late in simulated time trips the watchdog).
            self._clock = clock
            self._inline_writes = True
        self._decoder.reset()
        self._rx_seq.reset()
        self._port_fd = _file_descriptor(port)
        with self._port_lock:
            self._port = port
            self._write_error = None
        now = self._clock.now()
        self._opened_at = self._last_rx = now
        self._handshaking = True
        self._hello_sent_at = now
        self._send(Hello(PROTOCOL_MAJOR, PROTOCOL_MINOR))

    def _close_port(self) -> None:
        with self._port_lock:
            port, self._port = self._port, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()

    # ------------------------------------------------------------------ writer thread

    def _writer(self) -> None:
        while True:
            frame = self._outbox.get()
            if frame is None or self._stop.is_set():
                return
            self._write(frame)
            with self._tx_lock:
                self._unwritten -= 1

    # ------------------------------------------------------------------ heartbeat thread

    def _heartbeater(self) -> None:
        """HEARTBEAT every period while the control path is alive (module doc). Wakes every
        half period, so a guard's stall is acted on within 25 ms; a heartbeat goes out when
        the last is at least 0.75 periods old (one every second wake-up). Written by this
        thread itself when nothing is queued (one thread wake, not two), else queued behind
        the frames numbered before it, so SEQ stays in order on the wire."""
        while not self._stop.wait(self._heartbeat_period * 0.5):
            now = self._clock.now()
            if not self._heartbeat_due(now, self._heartbeat_period * 0.75):
                continue
            with self._tx_lock:
                frame = encode_message(Heartbeat(), next(self._tx_seq) & 0xFFFF)
                if self._unwritten:
                    self._enqueue(frame)
                else:
                    self._write(frame)

    def _heartbeat_due(self, now: float, min_gap_s: float) -> bool:
        """Whether a heartbeat goes out now: the link is up, the last one is ``min_gap_s``
        old, and the reader and the control loop (once it stamped) were alive within
        ``alive_timeout_s``. Counts what it decides."""
        if self._state is not LinkState.CONNECTED or self._handshaking or self._port is None:
            return False
        if not self._guard_allows():
            self.heartbeats_withheld += 1
            return False
        if now - self._last_heartbeat < min_gap_s:
            return False
        control = self._control_alive
        if now - self._reader_alive > self._alive_timeout or (
            control is not None and now - control > self._alive_timeout
        ):
            self.heartbeats_withheld += 1
            return False
        self._last_heartbeat = now
        self.heartbeats_sent += 1
        return True

    def _guard_allows(self) -> bool:
        """Whether the installed guard (if any) finds the control path alive. On the first
        check of a stall: the board is emergency-stopped and a host WATCHDOG fault naming the
        probe's reason is reported (once per stall; a probe that raises counts as one)."""
        probe = self._guard
        if probe is None:
            return True
        try:
            reason = probe()
        except Exception as err:  # a broken probe is no proof of life
            reason = f"the control-path probe failed: {err!r}"
        if reason is None:
            self._guard_tripped = False
            return True
        if not self._guard_tripped:
            self._guard_tripped = True
            self.guard_stops += 1
            with contextlib.suppress(DeviceError):
                self.estop()
            self._emit_fault(
                DeviceFault(self._clock.now(), None, FaultCode.WATCHDOG,
                            f"host control path stalled: {reason}; the board was "
                            "emergency-stopped", False)
            )  # fmt: skip
        return False

    def _write(self, frame: bytes) -> None:
        with self._port_lock:
            port = self._port
            if port is None:
                return  # link down: the request's ACK times out or LINK_LOST fails it
            try:
                port.write(frame)
            except (serial.SerialException, OSError) as err:
                self._write_error = f"write failed: {err}"
                return
        with self._tx_count_lock:  # not _lock: the heartbeat thread writes under _tx_lock
            self._frames_tx += 1

    # ------------------------------------------------------------------ reader thread

    def _reader(self) -> None:
        while not self._stop.is_set():
            port = self._port
            if port is None:
                self._reconnect_attempt()
                continue
            try:
                data = self._read_chunk(port)
            except (serial.SerialException, OSError) as err:
                self._link_lost(f"read failed: {err}")
                continue
            now = self._clock.now()
            self._reader_alive = now
            if data:
                for frame in self._decoder.feed(data):
                    self._on_frame(frame, now)
                    # alive per frame handled: one read may bring a backlog of frames, and
                    # slow sample callbacks on a few of them are progress, not a hang
                    self._reader_alive = now = self._clock.now()
            self._housekeeping(now)

    def _read_chunk(self, port: Any) -> bytes:
        """What has arrived, waiting up to the read timeout for the first byte.

        A port with a file descriptor (a serial device, a pseudo-terminal, a ``socket://``
        connection) is read with one ``select`` and one ``os.read`` of everything available:
        two releases of the interpreter lock per wake-up. pyserial's ``read(1)``,
        ``in_waiting`` and ``read(n)`` take five, and under a busy service each re-acquisition
        of the lock waits up to its switch interval, which starved the reader (see
        docs/service-design.md, "Link readers under load"). Ports without one (``sim://``,
        ``loop://``) are read through pyserial.
        """
        fd = self._port_fd
        if fd is None:
            data = port.read(1)
            if data:
                waiting = port.in_waiting
                if waiting:
                    data += port.read(waiting)
            return bytes(data)
        ready, _, _ = select.select([fd], [], [], self._read_timeout)
        if not ready:
            return b""
        with self._port_lock:  # a port closed meanwhile (its fd maybe reused) is not read
            if self._port is not port:
                return b""
            try:
                data = os.read(fd, READ_CHUNK_BYTES)
            except BlockingIOError:
                return b""
        if not data:  # readable but nothing to read: the other end has gone
            raise serial.SerialException("the port reports data but returned none (disconnected)")
        return data

    def _reconnect_attempt(self) -> None:
        self._clock.sleep(self._reconnect_period)
        if self._stop.is_set():
            return
        try:
            self._open_port()
        except (serial.SerialException, OSError, ValueError):
            return

    def _on_frame(self, frame: Any, now: float) -> None:
        with self._lock:
            self._stats.frames_rx += 1
        self._last_rx = now
        gap = self._rx_seq.observe(frame.seq)
        try:
            msg = decode_message(frame)
        except MessageError:
            with self._lock:
                self._stats.malformed += 1
            return
        if isinstance(msg, Telemetry):
            if gap >= 0:
                self._on_telemetry(msg, now)
        elif isinstance(msg, Ack | Nack):
            self._on_answer(msg)
        elif isinstance(msg, Fault):
            self._on_fault(msg, now)
        elif isinstance(msg, HelloAck):
            self._on_hello_ack(msg, now)
        else:
            with self._lock:
                self._stats.malformed += 1  # a host-to-device type coming from the device

    def _on_hello_ack(self, msg: HelloAck, now: float) -> None:
        if not self._handshaking:
            return
        if msg.major != PROTOCOL_MAJOR:
            return  # cannot happen through the decoder (frames carry the major); kept strict
        self._handshaking = False
        self._info = DeviceInfo(
            protocol=(msg.major, msg.minor),
            firmware=msg.firmware,
            n_fingers=msg.n_fingers,
            control_period_s=msg.control_period_us * 1e-6,
            telemetry_period_s=msg.telemetry_period_ms * 1e-3,
            watchdog_s=msg.watchdog_ms * 1e-3,
        )
        self._last_heartbeat = now
        self._reader_alive = now
        reconnect = self._state is LinkState.LOST
        with self._lock:
            if reconnect:
                self._stats.reconnects += 1
            lost = {f: c for f, c in self._configs.items() if not msg.configured_mask & (1 << f)}
        self._set_state(LinkState.CONNECTED)
        for finger, config in lost.items():
            self._reconfigure(finger, config)
        self._up.set()

    def _reconfigure(self, finger: int, config: FingerConfig) -> None:
        """Re-send an acknowledged configuration the board no longer holds (it was reset
        while the link was down); report a refusal. A board that kept its configuration is
        left alone: configuring resets a finger, which would clear a latched fault."""
        fut = self._request(Configure(finger, config))

        def done(f: Future[None]) -> None:
            err = f.exception()
            if err is not None:
                self._emit_fault(
                    DeviceFault(
                        self._clock.now(),
                        finger,
                        FaultCode.CONFIG,
                        f"re-configuration after reconnect failed: {err}",
                        False,
                    )
                )

        fut.add_done_callback(done)

    def _on_telemetry(self, msg: Telemetry, now: float) -> None:
        info = self._info
        period = info.control_period_s if info is not None else 1e-3
        fingers = []
        for i, raw in enumerate(msg.fingers):
            self._check_latched(i, raw.fault, now, msg.tick * period)
            est = self._estimators.get(i)
            if est is None:
                fingers.append(FingerSample(i, raw, None, "finger not configured"))
            else:
                pose, err = est.estimate(raw)
                fingers.append(FingerSample(i, raw, pose, err))
        sample = HostSample(msg.tick, msg.tick * period, now, tuple(fingers))
        with self._lock:
            self._stats.telemetry_rx += 1
            if len(self._samples) == self._samples.maxlen:
                self._stats.samples_dropped += 1
            self._samples.append(sample)
            self._latest = sample
            cbs = list(self._sample_cbs)
        self._call(cbs, sample)

    def _on_answer(self, msg: Ack | Nack) -> None:
        with self._lock:
            req = self._pending.get(msg.acked_seq)
            if req is None or msg.acked_type != req.msg.TYPE:
                return  # answer to a request already resolved (late duplicate)
            for s in req.seqs:
                self._pending.pop(s, None)
            if isinstance(msg, Nack):
                self._stats.nacks += 1
        if isinstance(msg, Ack):
            if req.on_ack is not None:
                with self._lock:
                    req.on_ack()
            _resolve(req.future, None)
        else:
            _fail(req.future, NackError(msg.reason.name, msg.detail))

    def _on_fault(self, msg: Fault, now: float) -> None:
        period = self._info.control_period_s if self._info is not None else 1e-3
        finger = None if msg.finger == ALL_FINGERS else msg.finger
        if finger is not None:
            self._fault_seen[finger] = msg.code
        self._emit_fault(DeviceFault(now, finger, msg.code, msg.detail, True, msg.tick * period))

    def _check_latched(self, finger: int, code: FaultCode, now: float, device_t: float) -> None:
        """Report a latched fault seen in telemetry whose FAULT frame never arrived (lost on
        the wire or sent while unplugged), so no trip goes unreported."""
        if code == FaultCode.NONE:
            self._fault_seen.pop(finger, None)
        elif self._fault_seen.get(finger) != code:
            self._fault_seen[finger] = code
            self._emit_fault(
                DeviceFault(
                    now,
                    finger,
                    code,
                    "latched fault seen in telemetry (its fault report was lost)",
                    True,
                    device_t,
                )
            )

    def _emit_fault(self, fault: DeviceFault) -> None:
        with self._lock:
            self._faults.append(fault)
            cbs = list(self._fault_cbs)
        self._call(cbs, fault)

    def _call(self, cbs: list[Callable[[Any], None]], arg: object) -> None:
        for cb in cbs:
            try:
                cb(arg)
            except Exception:  # a faulty consumer must not stop the link
                with self._lock:
                    self._stats.callback_errors += 1

    def _housekeeping(self, now: float) -> None:
        if self._write_error is not None:
            self._link_lost(self._write_error)
            return
        if self._handshaking:
            if now - self._opened_at > max(self._link_timeout, 2 * self._ack_timeout):
                self._close_port()  # nobody answered: reopen after the reconnect pause
                return
            if now - self._hello_sent_at >= self._ack_timeout:
                self._hello_sent_at = now
                self._send(Hello(PROTOCOL_MAJOR, PROTOCOL_MINOR))
            return
        if now - self._last_rx > self._link_timeout:
            self._link_lost(f"no valid frame for {now - self._last_rx:.3f} s")
            return
        if self._inline_writes and self._heartbeat_due(now, self._heartbeat_period):
            self._send(Heartbeat())  # sim://: simulated clock, no heartbeat thread
        self._retransmit(now)

    def _retransmit(self, now: float) -> None:
        expired: list[_Request] = []
        with self._lock:
            for req in {id(r): r for r in self._pending.values()}.values():
                if now < req.deadline:
                    continue
                if req.retries_left > 0:
                    req.retries_left -= 1
                    self._stats.retransmits += 1
                    self._transmit(req)
                else:
                    for s in req.seqs:
                        self._pending.pop(s, None)
                    expired.append(req)
        for req in expired:
            _fail(
                req.future,
                DeviceTimeoutError(
                    f"{type(req.msg).__name__} not answered after {len(req.seqs)} transmissions"
                ),
            )

    def _link_lost(self, reason: str) -> None:
        self._close_port()
        self._handshaking = False
        self._fail_pending(LinkLostError(f"link to {self.port_name!r} lost: {reason}"))
        if self._stop.is_set():
            return
        if self._state is LinkState.CONNECTED:
            with self._lock:
                self._stats.link_losses += 1
            self._set_state(LinkState.LOST)
            self._emit_fault(
                DeviceFault(self._clock.now(), None, FaultCode.LINK_LOST, reason, False)
            )

    def _fail_pending(self, err: Exception) -> None:
        with self._lock:
            reqs = {id(r): r for r in self._pending.values()}.values()
            self._pending.clear()
        for req in reqs:
            _fail(req.future, err)

    def _set_state(self, state: LinkState) -> None:
        with self._lock:
            if state is self._state:
                return
            self._state = state
            cbs = list(self._state_cbs)
        self._call(cbs, state)


def _drain(buf: deque[_T]) -> list[_T]:
    out = []
    while True:
        try:
            out.append(buf.popleft())
        except IndexError:
            return out


def _resolve(fut: Future[None], value: None) -> None:
    with contextlib.suppress(Exception):
        fut.set_result(value)


def _fail(fut: Future[None], err: Exception) -> None:
    with contextlib.suppress(Exception):
        fut.set_exception(err)
