"""Message types of the wire protocol and their payload codecs (``docs/protocol.md``).

One codec for both ends: the host driver encodes host messages and decodes device messages,
the emulator's link does the reverse with the same functions. Payload fields are
little-endian; physical values are int16 counts at the LSB sizes of
:mod:`device.protocol.scale`. Decoders ignore trailing bytes after the fields they know
(a newer minor version may append fields) and raise only :class:`MessageError`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import ClassVar, Self

from device.contract import (
    FINGER_IDS,
    FaultCode,
    FingerCommand,
    FingerConfig,
    FingerLimits,
    FingerRaw,
    ForceGains,
    Mode,
    PositionGains,
    RenderStrategy,
    StiffnessParams,
)
from device.protocol import scale as sc
from device.protocol.framing import MAX_PAYLOAD, Frame, encode_frame

PROTOCOL_MINOR = 1  # 1.1: CONFIGURE carries the load-cell offset (tare)
MAX_FINGERS = len(FINGER_IDS)
ALL_FINGERS = 0xFF  # finger field value meaning "every finger" (clear faults, board faults)
MAX_TEXT = 120  # bytes of UTF-8 detail text in NACK and FAULT


class MsgType(IntEnum):
    """Message type byte. Host-to-device below 0x80, device-to-host from 0x80."""

    HELLO = 0x01
    HEARTBEAT = 0x02
    CONFIGURE = 0x03
    COMMAND = 0x04
    ESTOP = 0x05
    CLEAR_FAULTS = 0x06
    HELLO_ACK = 0x81
    ACK = 0x82
    NACK = 0x83
    TELEMETRY = 0x84
    FAULT = 0x85


class NackReason(IntEnum):
    """Why a CRC-valid frame was refused."""

    BAD_LENGTH = 1  # payload shorter than its type requires
    UNKNOWN_TYPE = 2  # type not implemented by the receiver
    BAD_VALUE = 3  # a field outside its allowed set (finger index, mode, geometry id)
    CONFIG_REJECTED = 4  # the configuration was refused by the controller's checks
    NOT_CONFIGURED = 5  # command for a finger that has no valid configuration
    VERSION = 6  # HELLO with another protocol major version
    REFUSED = 7  # the device refused the command in its current state (e.g. latched fault)


class MessageError(ValueError):
    """A frame's payload does not decode; ``reason`` is what a NACK would carry."""

    def __init__(self, reason: NackReason, detail: str) -> None:
        super().__init__(f"{reason.name}: {detail}")
        self.reason = reason
        self.detail = detail


class _Reader:
    """Sequential little-endian reader over a payload; short payloads raise BAD_LENGTH."""

    def __init__(self, payload: bytes, what: str, min_len: int) -> None:
        if len(payload) < min_len:
            raise MessageError(
                NackReason.BAD_LENGTH, f"{what}: {len(payload)} bytes, needs at least {min_len}"
            )
        self._p = payload
        self._i = 0
        self._what = what

    def _take(self, fmt: str) -> int:
        size = struct.calcsize(fmt)
        if self._i + size > len(self._p):
            raise MessageError(
                NackReason.BAD_LENGTH, f"{self._what}: payload of {len(self._p)} bytes too short"
            )
        (value,) = struct.unpack_from(fmt, self._p, self._i)
        self._i += size
        return int(value)

    def u8(self) -> int:
        return self._take("<B")

    def u16(self) -> int:
        return self._take("<H")

    def u32(self) -> int:
        return self._take("<I")

    def i16(self, lsb: float) -> float:
        return sc.from_i16(self._take("<h"), lsb)

    def enum(self, cls: type[IntEnum], name: str) -> IntEnum:
        value = self.u8()
        try:
            return cls(value)
        except ValueError:
            raise MessageError(
                NackReason.BAD_VALUE, f"{self._what}: {name}={value} is not a {cls.__name__}"
            ) from None

    def finger(self, allow_all: bool = False) -> int:
        value = self.u8()
        if value < MAX_FINGERS or (allow_all and value == ALL_FINGERS):
            return value
        raise MessageError(NackReason.BAD_VALUE, f"{self._what}: finger index {value}")

    def remaining(self) -> int:
        """Bytes not read yet (optional fields appended by a newer minor version)."""
        return len(self._p) - self._i

    def text(self) -> str:
        n = self.u8()
        if self._i + n > len(self._p):
            raise MessageError(NackReason.BAD_LENGTH, f"{self._what}: text of {n} bytes cut off")
        raw = self._p[self._i : self._i + n]
        self._i += n
        return raw.decode("utf-8", errors="replace")


def _text(detail: str) -> bytes:
    raw = detail.encode("utf-8")[:MAX_TEXT].decode("utf-8", errors="ignore").encode("utf-8")
    return struct.pack("<B", len(raw)) + raw


def _finger_index(finger: int, allow_all: bool = False) -> int:
    if 0 <= finger < MAX_FINGERS or (allow_all and finger == ALL_FINGERS):
        return finger
    raise sc.ScaleRangeError(f"finger index {finger} outside 0..{MAX_FINGERS - 1}")


def reference_lsb(mode: Mode) -> float:
    """LSB of the reference field for ``mode``: newtons in FORCE, millimetres otherwise."""
    return sc.FORCE_N if mode == Mode.FORCE else sc.MM


def _i16(*pairs: tuple[float, float, str]) -> bytes:
    return struct.pack(f"<{len(pairs)}h", *(sc.to_i16(v, lsb, n) for v, lsb, n in pairs))


@dataclass(frozen=True)
class Hello:
    """Host opens a session: its protocol version. Answered by :class:`HelloAck`."""

    TYPE: ClassVar[MsgType] = MsgType.HELLO
    MIN_LEN: ClassVar[int] = 2
    major: int
    minor: int = PROTOCOL_MINOR

    def encode(self) -> bytes:
        return struct.pack("<BB", self.major, self.minor)

    @classmethod
    def decode(cls, payload: bytes) -> Hello:
        r = _Reader(payload, "HELLO", cls.MIN_LEN)
        return cls(r.u8(), r.u8())


class _Empty:
    """Codec of a message without payload (trailing bytes of a newer minor are ignored)."""

    MIN_LEN: ClassVar[int] = 0

    def encode(self) -> bytes:
        return b""

    @classmethod
    def decode(cls, payload: bytes) -> Self:
        return cls()


@dataclass(frozen=True)
class Heartbeat(_Empty):
    """Host is alive; resets the device watchdog (any valid host frame does too)."""

    TYPE: ClassVar[MsgType] = MsgType.HEARTBEAT


@dataclass(frozen=True)
class EStop(_Empty):
    """Emergency stop: every finger to its safe state, latched until CLEAR_FAULTS."""

    TYPE: ClassVar[MsgType] = MsgType.ESTOP


@dataclass(frozen=True)
class ClearFaults:
    """Clear the latched fault of one finger (or :data:`ALL_FINGERS`)."""

    TYPE: ClassVar[MsgType] = MsgType.CLEAR_FAULTS
    MIN_LEN: ClassVar[int] = 1
    finger: int

    def encode(self) -> bytes:
        return struct.pack("<B", _finger_index(self.finger, allow_all=True))

    @classmethod
    def decode(cls, payload: bytes) -> ClearFaults:
        return cls(_Reader(payload, "CLEAR_FAULTS", cls.MIN_LEN).finger(allow_all=True))


@dataclass(frozen=True)
class Configure:
    """Geometry id, patient phalanges, safety limits, gains and stiffness of one finger.

    Since 1.1 an optional ``i16[FORCE_N]`` load-cell offset (tare) follows the 51 bytes of
    1.0; it is sent only when non-zero, so an untared configuration is the 1.0 frame and a
    1.0 board reads it unchanged (a host must not send a tare to a 1.0 board, which would
    ignore it). Absent, the offset is 0.
    """

    TYPE: ClassVar[MsgType] = MsgType.CONFIGURE
    MIN_LEN: ClassVar[int] = 51
    finger: int
    config: FingerConfig

    def encode(self) -> bytes:
        c = self.config
        if c.finger not in FINGER_IDS:
            raise sc.ScaleRangeError(f"geometry id {c.finger!r} not one of {FINGER_IDS}")
        lim, pos, frc, st = c.limits, c.position, c.force, c.stiffness
        A, M, F, G, X = sc.ANGLE_RAD, sc.MM, sc.FORCE_N, sc.GAIN, sc.FRACTION
        return (
            struct.pack("<BB", _finger_index(self.finger), FINGER_IDS.index(c.finger))
            + _i16(
                (c.proximal_mm, M, "proximal_mm"),
                (c.middle_mm, M, "middle_mm"),
                (lim.stroke_min_mm, M, "stroke_min_mm"),
                (lim.stroke_max_mm, M, "stroke_max_mm"),
                (lim.q1_min, A, "q1_min"),
                (lim.q1_max, A, "q1_max"),
                (lim.q2_min, A, "q2_min"),
                (lim.q2_max, A, "q2_max"),
                (lim.force_max_n, F, "force_max_n"),
                (pos.kp, G, "position.kp"),
                (pos.ki, G, "position.ki"),
                (pos.friction_comp, X, "position.friction_comp"),
                (pos.deadband_mm, M, "position.deadband_mm"),
                (frc.kp, G, "force.kp"),
                (frc.ki, G, "force.ki"),
                (frc.friction_comp, X, "force.friction_comp"),
                (frc.deadband_n, F, "force.deadband_n"),
                (frc.assistance, X, "force.assistance"),
                (st.stroke_limit_mm, M, "stiffness.stroke_limit_mm"),
                (st.k_actuator_n_per_mm, sc.K_ACTUATOR, "stiffness.k_actuator_n_per_mm"),
                (st.q_limit[0], A, "stiffness.q_limit[0]"),
                (st.q_limit[1], A, "stiffness.q_limit[1]"),
                (st.k_joint_nmm_per_rad[0], sc.K_JOINT, "stiffness.k_joint_nmm_per_rad[0]"),
                (st.k_joint_nmm_per_rad[1], sc.K_JOINT, "stiffness.k_joint_nmm_per_rad[1]"),
            )
            + struct.pack("<B", int(st.strategy))
            + (_i16((c.load_offset_n, F, "load_offset_n")) if c.load_offset_n != 0.0 else b"")
        )

    @classmethod
    def decode(cls, payload: bytes) -> Configure:
        r = _Reader(payload, "CONFIGURE", cls.MIN_LEN)
        finger = r.finger()
        geometry = r.u8()
        if geometry >= len(FINGER_IDS):
            raise MessageError(NackReason.BAD_VALUE, f"CONFIGURE: geometry id {geometry}")
        A, M, F, G, X = sc.ANGLE_RAD, sc.MM, sc.FORCE_N, sc.GAIN, sc.FRACTION
        proximal, middle = r.i16(M), r.i16(M)
        limits = FingerLimits(r.i16(M), r.i16(M), r.i16(A), r.i16(A), r.i16(A), r.i16(A), r.i16(F))
        position = PositionGains(r.i16(G), r.i16(G), r.i16(X), r.i16(M))
        force = ForceGains(r.i16(G), r.i16(G), r.i16(X), r.i16(F), r.i16(X))
        stroke_limit, k_ac = r.i16(M), r.i16(sc.K_ACTUATOR)
        q_limit = (r.i16(A), r.i16(A))
        k_joint = (r.i16(sc.K_JOINT), r.i16(sc.K_JOINT))
        strategy = RenderStrategy(r.enum(RenderStrategy, "strategy"))
        load_offset = r.i16(F) if r.remaining() >= 2 else 0.0
        config = FingerConfig(
            finger=FINGER_IDS[geometry],
            proximal_mm=proximal,
            middle_mm=middle,
            limits=limits,
            position=position,
            force=force,
            stiffness=StiffnessParams(stroke_limit, k_ac, q_limit, k_joint, strategy),
            load_offset_n=load_offset,
        )
        return cls(finger, config)


@dataclass(frozen=True)
class Command:
    """Mode and reference for one or more fingers, applied in the same control period."""

    TYPE: ClassVar[MsgType] = MsgType.COMMAND
    MIN_LEN: ClassVar[int] = 5
    entries: tuple[tuple[int, FingerCommand], ...]

    def encode(self) -> bytes:
        if not 1 <= len(self.entries) <= MAX_FINGERS:
            raise sc.ScaleRangeError(f"COMMAND needs 1..{MAX_FINGERS} entries")
        out = [struct.pack("<B", len(self.entries))]
        for finger, cmd in self.entries:
            mode = Mode(cmd.mode)
            ref = sc.to_i16(cmd.reference, reference_lsb(mode), "reference")
            out.append(struct.pack("<BBh", _finger_index(finger), mode, ref))
        return b"".join(out)

    @classmethod
    def decode(cls, payload: bytes) -> Command:
        r = _Reader(payload, "COMMAND", cls.MIN_LEN)
        n = r.u8()
        if not 1 <= n <= MAX_FINGERS:
            raise MessageError(NackReason.BAD_VALUE, f"COMMAND: {n} entries")
        entries = []
        for _ in range(n):
            finger = r.finger()
            mode = Mode(r.enum(Mode, "mode"))
            entries.append((finger, FingerCommand(mode, r.i16(reference_lsb(mode)))))
        return cls(tuple(entries))


@dataclass(frozen=True)
class HelloAck:
    """Device identity and timing, the answer to :class:`Hello`."""

    TYPE: ClassVar[MsgType] = MsgType.HELLO_ACK
    MIN_LEN: ClassVar[int] = 15
    major: int
    minor: int
    n_fingers: int
    configured_mask: int  # bit f set: finger f holds a valid configuration
    control_period_us: int  # 1000 (1 kHz control, sec:board)
    telemetry_period_ms: int  # 50 (host link 0.05 s, sec:board)
    watchdog_ms: int  # host heartbeat timeout
    tick: int  # device control-period counter now
    firmware: str  # free text, e.g. "exohand-emulator 0.1"

    def encode(self) -> bytes:
        return struct.pack(
            "<BBBBHHHI",
            self.major,
            self.minor,
            self.n_fingers,
            self.configured_mask,
            self.control_period_us,
            self.telemetry_period_ms,
            self.watchdog_ms,
            self.tick % (1 << 32),
        ) + _text(self.firmware)

    @classmethod
    def decode(cls, payload: bytes) -> HelloAck:
        r = _Reader(payload, "HELLO_ACK", cls.MIN_LEN)
        fields = (r.u8(), r.u8(), r.u8(), r.u8(), r.u16(), r.u16(), r.u16(), r.u32())
        n_fingers = fields[2]
        if not 1 <= n_fingers <= MAX_FINGERS or fields[4] == 0 or fields[5] == 0:
            raise MessageError(NackReason.BAD_VALUE, f"HELLO_ACK: fields {fields}")
        return cls(*fields, firmware=r.text())


@dataclass(frozen=True)
class Ack:
    """The frame ``(acked_type, acked_seq)`` was accepted and applied."""

    TYPE: ClassVar[MsgType] = MsgType.ACK
    MIN_LEN: ClassVar[int] = 3
    acked_type: int
    acked_seq: int

    def encode(self) -> bytes:
        return struct.pack("<BH", self.acked_type, self.acked_seq)

    @classmethod
    def decode(cls, payload: bytes) -> Ack:
        r = _Reader(payload, "ACK", cls.MIN_LEN)
        return cls(r.u8(), r.u16())


@dataclass(frozen=True)
class Nack:
    """The frame ``(acked_type, acked_seq)`` was refused, with a reason and a text."""

    TYPE: ClassVar[MsgType] = MsgType.NACK
    MIN_LEN: ClassVar[int] = 5
    acked_type: int
    acked_seq: int
    reason: NackReason
    detail: str = ""

    def encode(self) -> bytes:
        return struct.pack("<BHB", self.acked_type, self.acked_seq, self.reason) + _text(
            self.detail
        )

    @classmethod
    def decode(cls, payload: bytes) -> Nack:
        r = _Reader(payload, "NACK", cls.MIN_LEN)
        acked_type, acked_seq = r.u8(), r.u16()
        reason = NackReason(r.enum(NackReason, "reason"))
        return cls(acked_type, acked_seq, reason, r.text())


_TELEMETRY_FINGER = struct.Struct("<BB6h")


@dataclass(frozen=True)
class Telemetry:
    """Raw values of every finger sampled in control period ``tick``."""

    TYPE: ClassVar[MsgType] = MsgType.TELEMETRY
    MIN_LEN: ClassVar[int] = 19
    tick: int
    fingers: tuple[FingerRaw, ...]

    def encode(self) -> bytes:
        s = sc.to_i16_saturating
        out = [struct.pack("<IB", self.tick % (1 << 32), len(self.fingers))]
        for f in self.fingers:
            out.append(
                _TELEMETRY_FINGER.pack(
                    int(f.mode),
                    int(f.fault),
                    s(f.stroke_mm, sc.MM),
                    s(f.q_B, sc.ANGLE_RAD),
                    s(f.force_n, sc.FORCE_N),
                    s(f.pwm, sc.FRACTION),
                    s(f.reference, reference_lsb(f.mode)),
                    s(f.pwm_limit, sc.FRACTION),
                )
            )
        return b"".join(out)

    @classmethod
    def decode(cls, payload: bytes) -> Telemetry:
        r = _Reader(payload, "TELEMETRY", cls.MIN_LEN)
        tick, n = r.u32(), r.u8()
        if not 1 <= n <= MAX_FINGERS:
            raise MessageError(NackReason.BAD_VALUE, f"TELEMETRY: {n} fingers")
        fingers = []
        for _ in range(n):
            mode = Mode(r.enum(Mode, "mode"))
            fault = FaultCode(r.enum(FaultCode, "fault"))
            stroke, q_B, force = r.i16(sc.MM), r.i16(sc.ANGLE_RAD), r.i16(sc.FORCE_N)
            pwm, reference, limit = (
                r.i16(sc.FRACTION),
                r.i16(reference_lsb(mode)),
                r.i16(sc.FRACTION),
            )
            fingers.append(FingerRaw(stroke, q_B, force, pwm, reference, mode, fault, limit))
        return cls(tick, tuple(fingers))


@dataclass(frozen=True)
class Fault:
    """A supervisor trip: finger (or :data:`ALL_FINGERS`), code and an explanation."""

    TYPE: ClassVar[MsgType] = MsgType.FAULT
    MIN_LEN: ClassVar[int] = 7
    tick: int
    finger: int
    code: FaultCode
    detail: str = ""

    def encode(self) -> bytes:
        head = struct.pack(
            "<IBB", self.tick % (1 << 32), _finger_index(self.finger, allow_all=True), self.code
        )
        return head + _text(self.detail)

    @classmethod
    def decode(cls, payload: bytes) -> Fault:
        r = _Reader(payload, "FAULT", cls.MIN_LEN)
        tick, finger = r.u32(), r.finger(allow_all=True)
        code = FaultCode(r.enum(FaultCode, "code"))
        return cls(tick, finger, code, r.text())


Message = (
    Hello
    | Heartbeat
    | Configure
    | Command
    | EStop
    | ClearFaults
    | HelloAck
    | Ack
    | Nack
    | Telemetry
    | Fault
)

MESSAGE_CLASSES: dict[int, type[Message]] = {
    cls.TYPE: cls
    for cls in (
        Hello,
        Heartbeat,
        Configure,
        Command,
        EStop,
        ClearFaults,
        HelloAck,
        Ack,
        Nack,
        Telemetry,
        Fault,
    )
}


def length_ok(msg_type: int, length: int) -> bool:
    """Header check for :class:`~device.protocol.framing.FrameDecoder`: LEN can fit TYPE.

    Unknown types pass (a CRC-valid unknown frame is answered with NACK UNKNOWN_TYPE).
    """
    cls = MESSAGE_CLASSES.get(msg_type)
    return cls is None or length >= cls.MIN_LEN


def encode_message(msg: Message, seq: int) -> bytes:
    """The frame carrying ``msg`` with sender sequence number ``seq``."""
    payload = msg.encode()
    if len(payload) > MAX_PAYLOAD:
        raise sc.ScaleRangeError(f"{type(msg).__name__} payload of {len(payload)} bytes")
    return encode_frame(msg.TYPE, seq, payload)


def decode_message(frame: Frame) -> Message:
    """The message in a CRC-checked ``frame``; raises :class:`MessageError` only."""
    cls = MESSAGE_CLASSES.get(frame.type)
    if cls is None:
        raise MessageError(NackReason.UNKNOWN_TYPE, f"message type 0x{frame.type:02x}")
    return cls.decode(frame.payload)
