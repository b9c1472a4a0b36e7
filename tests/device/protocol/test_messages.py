"""Every message survives encode -> frame -> decode; field ranges are enforced."""

import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from device.contract import FingerCommand, FingerConfig, FingerRaw, Mode
from device.protocol import framing, new_decoder
from device.protocol import messages as m
from device.protocol import scale as sc
from tests.device.protocol.strategies import BY_CLASS


def roundtrip(msg: m.Message, seq: int = 7) -> m.Message:
    frames = new_decoder().feed(m.encode_message(msg, seq))
    assert len(frames) == 1
    assert frames[0].seq == seq and frames[0].type == msg.TYPE
    return m.decode_message(frames[0])


def test_every_message_type_has_a_strategy():
    assert set(BY_CLASS) == set(m.MESSAGE_CLASSES.values())


@pytest.mark.parametrize("cls", list(BY_CLASS), ids=lambda c: c.__name__)
@settings(deadline=None)  # timing is not the property; the machine is shared
@given(data=st.data(), seq=st.integers(0, 0xFFFF))
def test_every_message_round_trips_exactly(cls, data, seq):
    msg = data.draw(BY_CLASS[cls])
    assert roundtrip(msg, seq) == msg


SMALLEST = {
    m.Hello: m.Hello(1, 0),
    m.Heartbeat: m.Heartbeat(),
    m.EStop: m.EStop(),
    m.ClearFaults: m.ClearFaults(0),
    m.Configure: m.Configure(0, FingerConfig("index", 50.0, 30.0)),
    m.Command: m.Command(((0, FingerCommand(Mode.IDLE)),)),
    m.HelloAck: m.HelloAck(1, 0, 1, 0, 1000, 50, 500, 0, ""),
    m.Ack: m.Ack(1, 0),
    m.Nack: m.Nack(1, 0, m.NackReason.BAD_VALUE),
    m.Telemetry: m.Telemetry(0, (FingerRaw(0, 0, 0, 0, 0, Mode.IDLE, 0, 0),)),
    m.Fault: m.Fault(0, 0, 1),
}


@pytest.mark.parametrize("cls", list(BY_CLASS), ids=lambda c: c.__name__)
def test_min_len_is_the_smallest_encoding(cls):
    assert len(SMALLEST[cls].encode()) == cls.MIN_LEN


@pytest.mark.parametrize("cls", list(m.MESSAGE_CLASSES.values()), ids=lambda c: c.__name__)
def test_payload_one_byte_shorter_than_minimum_is_bad_length(cls):
    if cls.MIN_LEN == 0:
        assert cls.decode(b"") == cls()
        return
    with pytest.raises(m.MessageError) as err:
        cls.decode(bytes(cls.MIN_LEN - 1))
    assert err.value.reason == m.NackReason.BAD_LENGTH


def test_default_configuration_survives_with_quantisation_below_half_an_lsb():
    cfg = FingerConfig(finger="index", proximal_mm=48.32, middle_mm=28.7)
    got = roundtrip(m.Configure(2, cfg))
    assert isinstance(got, m.Configure) and got.finger == 2
    assert got.config.finger == "index"
    for a, b in zip(_floats(cfg), _floats(got.config), strict=True):
        assert abs(a - b) <= 0.5 * sc.K_JOINT


def _floats(obj) -> list[float]:
    """Every float leaf of a nested dataclass, in field order."""
    out: list[float] = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out += _floats(v)
        elif isinstance(v, tuple):
            out += [float(x) for x in v]
        elif isinstance(v, float):
            out.append(v)
    return out


def test_configure_carries_every_float_of_the_contract():
    """A field added to FingerConfig without a wire field would be lost: catch it here."""
    cfg = FingerConfig(finger="index", proximal_mm=50.0, middle_mm=30.0, load_offset_n=3.1)
    n_floats = len(_floats(cfg))
    payload = m.Configure(0, cfg).encode()
    # finger byte + geometry byte + one int16 per float + strategy byte (+ 1.1's offset)
    assert len(payload) == 2 + 2 * n_floats + 1 == m.Configure.MIN_LEN + 2
    assert roundtrip(m.Configure(0, cfg)).config.load_offset_n == 3.1


def test_load_cell_offset_is_appended_after_the_1_0_fields_only_when_tared():
    untared = FingerConfig(finger="index", proximal_mm=50.0, middle_mm=30.0)
    tared = dataclasses.replace(untared, load_offset_n=-7.5)
    plain = m.Configure(1, untared).encode()
    payload = m.Configure(1, tared).encode()
    assert len(plain) == m.Configure.MIN_LEN  # the 1.0 frame, unchanged
    assert payload[: m.Configure.MIN_LEN] == plain
    assert int.from_bytes(payload[51:53], "little", signed=True) == round(-7.5 / sc.FORCE_N)
    # A 1.0 host's 51-byte CONFIGURE decodes with no offset; a 1.1 one with it.
    assert m.Configure.decode(plain).config.load_offset_n == 0.0
    assert m.Configure.decode(payload).config.load_offset_n == -7.5
    with pytest.raises(sc.ScaleRangeError, match="load_offset_n"):
        m.Configure(1, dataclasses.replace(untared, load_offset_n=math.inf)).encode()


def test_out_of_range_command_is_refused_not_clipped():
    with pytest.raises(sc.ScaleRangeError, match="reference"):
        m.Command(((0, FingerCommand(Mode.POSITION, 400.0)),)).encode()
    with pytest.raises(sc.ScaleRangeError, match="finite"):
        m.Command(((0, FingerCommand(Mode.FORCE, math.nan)),)).encode()
    with pytest.raises(sc.ScaleRangeError, match="finger index"):
        m.Command(((4, FingerCommand(Mode.IDLE)),)).encode()


def test_unknown_geometry_id_is_refused():
    cfg = FingerConfig(finger="thumb", proximal_mm=40.0, middle_mm=25.0)
    with pytest.raises(sc.ScaleRangeError, match="geometry"):
        m.Configure(0, cfg).encode()


def test_telemetry_saturates_readings_outside_the_field():
    raw = FingerRaw(500.0, -9.0, 80.0, 1.0, 12.5, Mode.POSITION, 0, 0.9)
    got = roundtrip(m.Telemetry(5, (raw,)))
    f = got.fingers[0]
    assert f.stroke_mm == pytest.approx(sc.I16_MAX * sc.MM)
    assert f.q_B == pytest.approx(sc.I16_MIN * sc.ANGLE_RAD)
    assert f.force_n == pytest.approx(sc.I16_MAX * sc.FORCE_N)
    assert f.reference == pytest.approx(12.5)


def test_force_reference_uses_the_force_lsb():
    cmd = m.Command(((1, FingerCommand(Mode.FORCE, 12.346)),))
    payload = cmd.encode()
    assert int.from_bytes(payload[3:5], "little", signed=True) == round(12.346 / sc.FORCE_N)


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (bytes([1, 0, 9, 0, 0]), m.NackReason.BAD_VALUE),  # mode 9
        (bytes([1, 7, 1, 0, 0]), m.NackReason.BAD_VALUE),  # finger 7
        (bytes([0, 0, 1, 0, 0]), m.NackReason.BAD_VALUE),  # zero entries
        (bytes([2, 0, 1, 0, 0]), m.NackReason.BAD_LENGTH),  # second entry missing
    ],
)
def test_bad_command_payloads_give_typed_errors(payload, reason):
    with pytest.raises(m.MessageError) as err:
        m.Command.decode(payload)
    assert err.value.reason == reason


def test_unknown_type_is_a_typed_error():
    with pytest.raises(m.MessageError) as err:
        m.decode_message(framing.Frame(0x42, 0, b""))
    assert err.value.reason == m.NackReason.UNKNOWN_TYPE


def test_trailing_bytes_from_a_newer_minor_are_ignored():
    msg = m.Ack(0x04, 513)
    assert m.Ack.decode(msg.encode() + b"\x01\x02") == msg


def test_long_detail_text_is_cut_on_a_character_boundary():
    detail = "é" * 200
    got = roundtrip(m.Fault(1, 0, 5, detail))
    assert got.detail == "é" * (m.MAX_TEXT // 2)
