"""The board's side of the wire protocol around the DSP twin, independent of the transport.

:class:`FirmwareLink` is what the DSP firmware's communication task does
(``docs/protocol.md``, "What the firmware implements"): decode host frames, apply them to the
controller (configure, command, e-stop, clear faults; every valid frame feeds the heartbeat
watchdog), answer with ACK/NACK, and every telemetry period send the raw values of all fingers
plus one FAULT frame per supervisor trip. The real-time server (pseudo-terminal or TCP,
:mod:`device.emulator.server`) and the simulated-time transport (``sim://``,
:mod:`device.emulator.protocol_sim`) both drive this same object; they differ only in who
calls :meth:`FirmwareLink.tick` and where the bytes go.

Wire-level fault injection (:class:`WireFaults`) acts here, on whole frames the board sends
and on the chunks it receives, so every transport offers it.
"""

from __future__ import annotations

import random
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from device.contract import FaultCode
from device.control.supervisor import SupervisorLimits
from device.emulator.firmware import CommandError, ConfigError, FingerFaultedError
from device.protocol import (
    ALL_FINGERS,
    PROTOCOL_MAJOR,
    PROTOCOL_MINOR,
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
    NackReason,
    SequenceTracker,
    Telemetry,
    decode_message,
    encode_message,
    new_decoder,
)
from device.protocol.messages import Ack

FIRMWARE_ID = "exohand-emulator 0.1"
WATCHDOG_S: float = SupervisorLimits._field_defaults["watchdog_s"]
# Ticks the simulated-time transport runs per call of the compiled loop: bounds how late (in
# simulated time) a host write takes effect, 10 ms, at ~10 us per tick instead of ~60 us.
SIM_CHUNK_TICKS = 10
# The same for a transport paced to real time (``rate`` > 0): 25 ms, never more than a read
# of the host waits for (the driver reads with a 20 ms timeout) and never past a telemetry
# frame. A paced twin runs in the service process next to the sessions it serves: half the
# calls of 10-tick chunks (~28 -> ~21 us per tick of four fingers on the 2-core test machine).
SIM_PACED_CHUNK_TICKS = 25


@dataclass
class FrameFaults:
    """Drop or corrupt (flip one random bit of) frames in one direction.

    ``drop_next``/``corrupt_next`` act on the next N frames deterministically; the rates act
    on every frame at random (seeded). Thread-safe: the control commands come from other
    threads than the link's.
    """

    drop_rate: float = 0.0
    corrupt_rate: float = 0.0
    seed: int = 0
    dropped: int = 0
    corrupted: int = 0
    _drop_next: int = 0
    _corrupt_next: int = 0
    _rng: random.Random = field(default_factory=random.Random)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self._rng.seed(self.seed)

    def drop_next(self, n: int) -> None:
        with self._lock:
            self._drop_next += n

    def corrupt_next(self, n: int) -> None:
        with self._lock:
            self._corrupt_next += n

    def apply(self, frame: bytes) -> bytes | None:
        """``frame`` as it leaves the faulty wire, or ``None`` if it is lost."""
        with self._lock:
            if self._drop_next > 0 or (self.drop_rate and self._rng.random() < self.drop_rate):
                self._drop_next = max(0, self._drop_next - 1)
                self.dropped += 1
                return None
            if self._corrupt_next > 0 or (
                self.corrupt_rate and self._rng.random() < self.corrupt_rate
            ):
                self._corrupt_next = max(0, self._corrupt_next - 1)
                self.corrupted += 1
                bit = self._rng.randrange(len(frame) * 8)
                damaged = bytearray(frame)
                damaged[bit // 8] ^= 1 << (bit % 8)
                return bytes(damaged)
            return frame


@dataclass
class WireFaults:
    """Fault injection on both directions: ``tx`` = board to host, ``rx`` = host to board."""

    tx: FrameFaults = field(default_factory=FrameFaults)
    rx: FrameFaults = field(default_factory=FrameFaults)


@dataclass
class LinkCounters:
    """What the board's side saw (reported by the emulator's ``stats`` command)."""

    frames_rx: int = 0
    frames_tx: int = 0
    nacks_tx: int = 0
    telemetry_tx: int = 0
    faults_tx: int = 0
    host_lost_frames: int = 0  # gaps in the host's sequence numbers


class FirmwareLink:
    """Protocol endpoint of the board around ``twin`` (a :class:`~device.emulator.DspTwin`).

    Not thread-safe by itself: one thread at a time (the scheduler, or the simulated-time
    endpoint under its lock) calls :meth:`receive`, :meth:`advance` and :meth:`take_output`.
    ``watchdog_s`` is only reported in HELLO_ACK; the twin's supervisor enforces it.
    """

    def __init__(
        self,
        twin: Any,
        *,
        telemetry_period_s: float = 0.05,
        watchdog_s: float = WATCHDOG_S,
        faults: WireFaults | None = None,
        firmware: str = FIRMWARE_ID,
        sample_log: int = 0,
    ) -> None:
        self.twin = twin
        self.n_fingers = int(twin.n_fingers)
        self.period_s = float(twin.dt)
        self.ticks_per_telemetry = max(1, round(telemetry_period_s / self.period_s))
        self.watchdog_s = watchdog_s
        self.faults = faults or WireFaults()
        self.firmware = firmware
        self.counters = LinkCounters()
        self.decoder = new_decoder()
        self.host_seq = SequenceTracker()
        self._seq = 0
        self._tick = round(twin.time_s / self.period_s)
        self._out = bytearray()
        # (tick, caller's time stamp) of recent telemetry frames, for latency measurements.
        self.sample_times: deque[tuple[int, float]] = deque(maxlen=sample_log or 1)
        self._log_samples = sample_log > 0

    @property
    def tick_count(self) -> int:
        """Control periods run so far (the TICK field of telemetry and faults)."""
        return self._tick

    def reset_connection(self) -> None:
        """The cable was pulled: forget partial input and unsent output."""
        self.decoder.reset()
        self.host_seq.reset()
        self._out.clear()

    def take_output(self) -> bytes:
        """Bytes to send to the host since the last call (after fault injection)."""
        out = bytes(self._out)
        self._out.clear()
        return out

    def receive(self, data: bytes) -> None:
        """Host bytes in; frames are applied at once, answers queued for :meth:`take_output`."""
        damaged = self.faults.rx.apply(data)
        if damaged is None:
            return
        for frame in self.decoder.feed(damaged):
            self.counters.frames_rx += 1
            self.counters.host_lost_frames += max(0, self.host_seq.observe(frame.seq))
            self.twin.heartbeat()
            try:
                msg = decode_message(frame)
            except MessageError as err:
                self._nack(frame.type, frame.seq, err.reason, err.detail)
                continue
            self._apply(msg, frame.type, frame.seq)

    def ticks_to_telemetry(self) -> int:
        """Control periods until the next telemetry frame is due (1..ticks_per_telemetry)."""
        return self.ticks_per_telemetry - self._tick % self.ticks_per_telemetry

    def tick(self, now: float = 0.0) -> None:
        """One control period (the real-time scheduler's step); see :meth:`advance`."""
        self.advance(1, now)

    def advance(self, n: int, now: float = 0.0) -> None:
        """``n`` control periods of the twin (at most up to the next telemetry frame); then
        the fault frames of the trips, and telemetry if it is due.

        ``now`` is the caller's time stamp of this sample, logged with its tick when the link
        keeps a sample log (the latency benchmark); it does not affect the behaviour.
        """
        n = min(n, self.ticks_to_telemetry())
        if n == 1:
            self.twin.tick()
        else:
            self.twin.run_for(n * self.period_s)
        self._tick += n
        for report in self.twin.drain_faults():
            self._send_fault(report)
        if self._tick % self.ticks_per_telemetry == 0:
            raws = tuple(self.twin.raw(f) for f in range(self.n_fingers))
            if self._log_samples:
                self.sample_times.append((self._tick, now))
            self._emit(Telemetry(self._tick, raws))
            self.counters.telemetry_tx += 1

    def _send_fault(self, report: Any) -> None:
        time_s, finger, code, detail = report
        board = finger is None or finger < 0
        tick = round(time_s / self.period_s)
        self._emit(Fault(tick, ALL_FINGERS if board else finger, FaultCode(code), str(detail)))
        self.counters.faults_tx += 1

    def _emit(self, msg: Message) -> None:
        frame = self.faults.tx.apply(encode_message(msg, self._seq))
        self._seq = (self._seq + 1) & 0xFFFF
        if frame is not None:
            self._out += frame
            self.counters.frames_tx += 1

    def _ack(self, msg_type: int, seq: int) -> None:
        self._emit(Ack(msg_type, seq))

    def _nack(self, msg_type: int, seq: int, reason: NackReason, detail: str) -> None:
        self.counters.nacks_tx += 1
        self._emit(Nack(msg_type, seq, reason, detail))

    def _check_finger(self, finger: int) -> str | None:
        if finger == ALL_FINGERS or 0 <= finger < self.n_fingers:
            return None
        return f"finger {finger} not on this board (0..{self.n_fingers - 1})"

    def _apply(self, msg: Message, msg_type: int, seq: int) -> None:
        twin = self.twin
        if isinstance(msg, Hello):
            self._emit(
                HelloAck(
                    PROTOCOL_MAJOR,
                    PROTOCOL_MINOR,
                    self.n_fingers,
                    sum(1 << f for f in range(self.n_fingers) if twin.configured(f)),
                    round(self.period_s * 1e6),
                    round(self.ticks_per_telemetry * self.period_s * 1e3),
                    round(self.watchdog_s * 1e3),
                    self._tick,
                    self.firmware,
                )
            )
        elif isinstance(msg, Heartbeat):
            pass  # every valid frame already fed the watchdog
        elif isinstance(msg, EStop):
            twin.estop()
            self._ack(msg_type, seq)
        elif isinstance(msg, ClearFaults):
            bad = self._check_finger(msg.finger)
            if bad:
                self._nack(msg_type, seq, NackReason.BAD_VALUE, bad)
                return
            fingers = range(self.n_fingers) if msg.finger == ALL_FINGERS else (msg.finger,)
            for f in fingers:
                twin.clear_faults(f)
            self._ack(msg_type, seq)
        elif isinstance(msg, Configure):
            bad = self._check_finger(msg.finger) if msg.finger != ALL_FINGERS else "finger 255"
            if bad:
                self._nack(msg_type, seq, NackReason.BAD_VALUE, bad)
                return
            try:
                twin.configure(msg.finger, msg.config)
            except ConfigError as err:
                self._nack(msg_type, seq, NackReason.CONFIG_REJECTED, str(err))
                return
            self._ack(msg_type, seq)
        elif isinstance(msg, Command):
            for finger, _ in msg.entries:
                bad = self._check_finger(finger)
                if bad:
                    self._nack(msg_type, seq, NackReason.BAD_VALUE, bad)
                    return
            for k, (finger, cmd) in enumerate(msg.entries):
                try:
                    twin.command(finger, cmd)
                except CommandError as err:
                    if isinstance(err, FingerFaultedError):
                        reason = NackReason.REFUSED
                    elif not twin.configured(finger):
                        reason = NackReason.NOT_CONFIGURED
                    else:
                        reason = NackReason.BAD_VALUE
                    self._nack(msg_type, seq, reason, f"entry {k} (finger {finger}): {err}")
                    return
            self._ack(msg_type, seq)
        else:
            self._nack(msg_type, seq, NackReason.UNKNOWN_TYPE, "not a host-to-board message")
