"""Hypothesis strategies for protocol messages whose fields are exact int16 multiples."""

from hypothesis import strategies as st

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
from device.protocol import messages as m
from device.protocol import scale as sc


def q(lsb: float) -> st.SearchStrategy[float]:
    """Values that one trip through an int16 field at ``lsb`` returns unchanged."""
    return st.integers(sc.I16_MIN, sc.I16_MAX).map(lambda c: c * lsb)


fingers = st.integers(0, m.MAX_FINGERS - 1)
text = st.text(max_size=40)

configs = st.builds(
    FingerConfig,
    finger=st.sampled_from(FINGER_IDS),
    proximal_mm=q(sc.MM),
    middle_mm=q(sc.MM),
    limits=st.builds(
        FingerLimits,
        q(sc.MM),
        q(sc.MM),
        q(sc.ANGLE_RAD),
        q(sc.ANGLE_RAD),
        q(sc.ANGLE_RAD),
        q(sc.ANGLE_RAD),
        q(sc.FORCE_N),
    ),
    position=st.builds(PositionGains, q(sc.GAIN), q(sc.GAIN), q(sc.FRACTION), q(sc.MM)),
    force=st.builds(
        ForceGains, q(sc.GAIN), q(sc.GAIN), q(sc.FRACTION), q(sc.FORCE_N), q(sc.FRACTION)
    ),
    stiffness=st.builds(
        StiffnessParams,
        q(sc.MM),
        q(sc.K_ACTUATOR),
        st.tuples(q(sc.ANGLE_RAD), q(sc.ANGLE_RAD)),
        st.tuples(q(sc.K_JOINT), q(sc.K_JOINT)),
        st.sampled_from(RenderStrategy),
    ),
    load_offset_n=st.one_of(st.just(0.0), q(sc.FORCE_N)),
)


@st.composite
def commands(draw) -> FingerCommand:
    mode = draw(st.sampled_from(Mode))
    return FingerCommand(mode, draw(q(m.reference_lsb(mode))))


@st.composite
def raws(draw) -> FingerRaw:
    mode = draw(st.sampled_from(Mode))
    return FingerRaw(
        stroke_mm=draw(q(sc.MM)),
        q_B=draw(q(sc.ANGLE_RAD)),
        force_n=draw(q(sc.FORCE_N)),
        pwm=draw(q(sc.FRACTION)),
        reference=draw(q(m.reference_lsb(mode))),
        mode=mode,
        fault=draw(st.sampled_from(FaultCode)),
        pwm_limit=draw(q(sc.FRACTION)),
    )


u8 = st.integers(0, 255)
u16 = st.integers(0, 0xFFFF)
u32 = st.integers(0, 0xFFFFFFFF)

BY_CLASS: dict[type, st.SearchStrategy] = {
    m.Hello: st.builds(m.Hello, u8, u8),
    m.Heartbeat: st.builds(m.Heartbeat),
    m.EStop: st.builds(m.EStop),
    m.ClearFaults: st.builds(m.ClearFaults, st.one_of(fingers, st.just(m.ALL_FINGERS))),
    m.Configure: st.builds(m.Configure, fingers, configs),
    m.Command: st.builds(
        m.Command,
        st.lists(st.tuples(fingers, commands()), min_size=1, max_size=m.MAX_FINGERS).map(tuple),
    ),
    m.HelloAck: st.builds(
        m.HelloAck,
        u8,
        u8,
        st.integers(1, m.MAX_FINGERS),
        st.integers(0, 15),
        st.integers(1, 0xFFFF),
        st.integers(1, 0xFFFF),
        u16,
        u32,
        text,
    ),
    m.Ack: st.builds(m.Ack, u8, u16),
    m.Nack: st.builds(m.Nack, u8, u16, st.sampled_from(m.NackReason), text),
    m.Telemetry: st.builds(
        m.Telemetry, u32, st.lists(raws(), min_size=1, max_size=m.MAX_FINGERS).map(tuple)
    ),
    m.Fault: st.builds(
        m.Fault, u32, st.one_of(fingers, st.just(m.ALL_FINGERS)), st.sampled_from(FaultCode), text
    ),
}

messages = st.one_of(*BY_CLASS.values())
