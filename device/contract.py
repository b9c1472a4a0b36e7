"""Shared vocabulary of the device layer: modes, faults, per-finger configuration, commands
and raw telemetry values.

Used by the control stack (:mod:`device.control`), the DSP twin (:mod:`device.emulator`),
the wire codec (:mod:`device.protocol`) and the host driver (:mod:`device.driver`), so the
four agree on meaning; the codec owns the int16 scaling on the wire.

Where the loops run (decision, see ``docs/protocol.md``): the 1 kHz inner loops (position PI
with friction compensation and the temperature filter, force control, actuator-level and
joint-level stiffness rendering, the safety supervisor) run on the DSP with parameters sent
by the host in :class:`FingerConfig`. Their reference implementation is the project's Python
code in :mod:`device.control`; the emulator's DSP twin runs exactly that code, and the DSP
firmware implements the same step functions (conformance vectors generated from the Python
code: ``docs/firmware-vectors.json``, :mod:`device.control.vectors`). The host runs the
outer loops at the host rate (trajectories, EMG mapping, sessions).
Units: mm, rad, N, N*mm, s; PWM duty as a fraction in [-1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

FINGER_IDS: tuple[str, ...] = ("index", "middle", "ring", "little")

# Load-cell tare (docs/safety.md "Load-cell tare"): the largest zero offset the DSP accepts.
# The S215 measures +/-18 N (sec:sensors); a cell reading more than 10 N with no load has lost
# over a quarter of its span (overloaded, damaged or mounted under preload) and is refused.
LOAD_OFFSET_MAX_N = 10.0


class Mode(IntEnum):
    """Control mode of one finger."""

    IDLE = 0  # PWM 0: actuator holds by its gearbox (not backdriveable when off)
    POSITION = 1  # reference: stroke in mm (sec:position)
    FORCE = 2  # reference: interaction force in N; 0 = backdriveable (eq:backdriveability)
    STIFFNESS_ACTUATOR = 3  # virtual wall on the stroke (alg:des_disp, eq:stiffness_rend)
    STIFFNESS_JOINT = 4  # virtual object on the joints (alg:des_joint) with a strategy
    RETREAT = 5  # supervisor-driven slow return to the open pose


class RenderStrategy(IntEnum):
    """Joint-level stiffness rendering strategy (chapter "Haptic Rendering")."""

    JACOBIAN_TRANSPOSE = 0  # F_a = J_a^T tau (eq:joint_stiffness, jac_tr_general)
    PROXY_TORQUE = 1  # eq:force_opt_math_cl
    PROXY_POSE = 2  # eq:disp_opt_math_cl
    SUBSPACE = 3  # eq:hapt6


class FaultCode(IntEnum):
    """Why the supervisor tripped (0 = no fault)."""

    NONE = 0
    ESTOP = 1
    WATCHDOG = 2  # host heartbeat missing
    STROKE_LIMIT = 3
    JOINT_LIMIT = 4
    FORCE_LIMIT = 5
    STALL = 6  # saturated PWM without motion (a strap caught, sec:temp)
    SENSOR_IMPLAUSIBLE = 7  # pose from FK inconsistent with the sensors
    SENSOR_RANGE = 8  # reading outside its sensor's range (disconnected or broken)
    CONFIG = 9  # command refused: finger not configured or parameters invalid
    LINK_LOST = 10  # host side: no telemetry from the board


@dataclass(frozen=True)
class FingerLimits:
    """Patient-specific safe limits of one finger (from calibration and the design fit)."""

    stroke_min_mm: float = 0.0
    stroke_max_mm: float = 50.0
    q1_min: float = 0.0  # rad
    q1_max: float = 1.3962634015954636  # 80 deg (tab:properties)
    q2_min: float = 0.0
    q2_max: float = 1.5707963267948966  # 90 deg
    force_max_n: float = 18.0  # load-cell range (sec:sensors)


@dataclass(frozen=True)
class PositionGains:
    """Position PI with friction compensation (sec:position, fig:pos_alg)."""

    kp: float = 0.08  # PWM per mm of error
    ki: float = 0.05  # PWM per mm*s
    friction_comp: float = 0.40  # +/-40 % by the sign of the error
    deadband_mm: float = 0.15  # no compensation kick inside this error band


@dataclass(frozen=True)
class ForceGains:
    """Force PI with friction compensation (sec:force_cont, eq:backdriveability)."""

    kp: float = 0.02  # PWM per N
    ki: float = 0.2  # PWM per N*s
    friction_comp: float = 0.40
    deadband_n: float = 0.3
    assistance: float = 0.0  # 0..1 share of the patient's force added by the device


@dataclass(frozen=True)
class StiffnessParams:
    """Virtual object for the stiffness modes (chapter "Haptic Rendering")."""

    stroke_limit_mm: float = 50.0  # actuator-level contact (alg:des_disp)
    k_actuator_n_per_mm: float = 0.5  # K_ac (eq:actuator_stiffness)
    q_limit: tuple[float, float] = (0.5235987755982988, 0.5235987755982988)  # 30 deg each
    k_joint_nmm_per_rad: tuple[float, float] = (100.0, 100.0)  # K_cont diagonal
    strategy: RenderStrategy = RenderStrategy.PROXY_TORQUE


@dataclass(frozen=True)
class FingerConfig:
    """Everything the DSP needs to run one finger (sent by the host's configure message)."""

    finger: str
    proximal_mm: float
    middle_mm: float
    limits: FingerLimits = field(default_factory=FingerLimits)
    position: PositionGains = field(default_factory=PositionGains)
    force: ForceGains = field(default_factory=ForceGains)
    stiffness: StiffnessParams = field(default_factory=StiffnessParams)
    # Load-cell reading at zero force (N), measured by the host's tare with the finger at
    # rest; the DSP subtracts it from every reading before the supervisor and the force
    # loops use it (|offset| <= LOAD_OFFSET_MAX_N).
    load_offset_n: float = 0.0


@dataclass(frozen=True)
class FingerCommand:
    """Mode and reference of one finger: stroke mm (POSITION) or force N (FORCE)."""

    mode: Mode
    reference: float = 0.0


@dataclass(frozen=True)
class FingerRaw:
    """One finger's telemetry values as the DSP reports them (before pose estimation)."""

    stroke_mm: float
    q_B: float  # rad, joint-B angle from its potentiometer
    force_n: float  # load cell, + pushes toward flexion
    pwm: float  # applied duty, [-1, 1]
    reference: float
    mode: Mode
    fault: FaultCode
    pwm_limit: float  # current temperature-filter limit (sec:temp), fraction
