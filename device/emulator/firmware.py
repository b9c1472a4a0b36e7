"""The DSP twin: the firmware of the control board run against the plant in simulated time.

Each control period, per finger: read the three ADC codes, estimate the pose with the
analytical FK (`sec:pose_estimation`), run the safety supervisor, run the controller of the
finger's mode, apply the temperature filter, write the PWM, and let the plant advance
(`sec:board`: control at 1 kHz; the PWM is held for the period). The loop over ticks is
compiled (numba) and runs in chunks; host events (configure, command, heartbeat, e-stop,
clear) take effect between ticks. Everything the loop does is the control stack of
:mod:`device.control`; this module only sequences it and keeps the per-finger state.

API used by the serial/TCP emulator server (names are stable)::

    twin = DspTwin(plant, control_period_s=0.001)
    twin.configure(finger, FingerConfig(...))   # ConfigError on bad config or active finger
    twin.command(finger, FingerCommand(mode, reference))  # CommandError / FingerFaultedError
    twin.heartbeat()          # host message received: resets the watchdog
    twin.estop()              # every finger: PWM 0, fault ESTOP (latched)
    twin.clear_faults(finger) # back to IDLE, fault NONE (re-trips if the cause persists)
    twin.tick()               # one control period
    twin.run_for(seconds)     # many periods (use this in simulated time: ~100x faster)
    twin.time_s               # simulated time, s
    twin.raw(finger)          # FingerRaw: the readings and outputs the DSP reports
    twin.drain_faults()       # [FaultReport(time_s, finger, FaultCode, detail)]
    twin.rendering(finger)    # RenderingSample of the stiffness modes (F_a, impedances)

``configure``, ``command`` and ``heartbeat`` all count as host messages for the watchdog.
Safe states after a trip are documented in ``docs/safety.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from device.contract import (
    FINGER_IDS,
    LOAD_OFFSET_MAX_N,
    FaultCode,
    FingerCommand,
    FingerConfig,
    FingerRaw,
    Mode,
    RenderStrategy,
)
from device.control._jit import DirectCall, kernel
from device.control.estimation import (
    StiffnessEstimate,
    StiffnessEstimator,
    estimate_step,
    estimated_stiffness,
)
from device.control.force import (
    STIFFNESS_FEEDFORWARD_PWM_PER_N,
    desired_stroke,
    force_step,
    stiffness_rendering_step,
    wall_force,
)
from device.control.pi import PIGains
from device.control.position import position_step
from device.control.rendering import (
    Rendered,
    desired_joint_pose,
    jacobian_transpose,
    proxy_pose_rendering,
    proxy_torque_rendering,
    subspace_rendering,
)
from device.control.sensing import (
    FORCE_RANGE_N,
    at_rail,
    force_from_code,
    qb_from_code,
    stroke_from_code,
)
from device.control.supervisor import (
    FAULT_IMPLAUSIBLE,
    FAULT_NONE,
    FAULT_RANGE,
    FAULT_STALL,
    MODE_IDLE,
    MODE_RETREAT,
    R_ESTOP,
    SupervisorLimits,
    SupervisorState,
    describe,
    safe_mode,
    supervise,
    supervisor_limits,
)
from device.control.temperature import TemperatureFilter, temperature_filter_step
from device.emulator.linkage import FK_OK, Linkage, pack_linkage, pose_jacobian
from device.emulator.plant import (
    ActuatorConst,
    Cylinder,
    FingerParams,
    FingerPlantState,
    Plant,
    PlantFaults,
    SensorNoise,
    finger_geometry,
    plant_step,
    sense,
)

MODE_POSITION = int(Mode.POSITION)
MODE_FORCE = int(Mode.FORCE)
MODE_STIFF_ACT = int(Mode.STIFFNESS_ACTUATOR)
MODE_STIFF_JOINT = int(Mode.STIFFNESS_JOINT)
STRAT_JT = int(RenderStrategy.JACOBIAN_TRANSPOSE)
STRAT_TORQUE = int(RenderStrategy.PROXY_TORQUE)
STRAT_POSE = int(RenderStrategy.PROXY_POSE)
STRAT_SUBSPACE = int(RenderStrategy.SUBSPACE)

RETREAT_PWM = 0.5  # slow opening: ~6 mm/s unloaded (docs/safety.md)
RETREAT_DONE_MM = 0.5  # retreat ends this close to the minimum stroke
FD_MIN_STEP_MM = 0.05  # finite-difference impedance updated after this much stroke motion
EVENT_ROWS = 64
CHUNK_TICKS = 1000


class ConfigError(ValueError):
    """A configure message the DSP refuses; nothing was changed."""


class CommandError(ValueError):
    """A command the DSP refuses (unconfigured finger, bad mode or reference); nothing changed."""


class FingerFaultedError(CommandError):
    """A finger with a latched fault only accepts IDLE until its faults are cleared."""


class FaultReport(NamedTuple):
    """One supervisor trip: when, which finger, why."""

    time_s: float
    finger: int
    code: FaultCode
    detail: str


class RenderingSample(NamedTuple):
    """Latest output of the stiffness modes: F_a (N), impedances (N/mm), pose estimate (rad)."""

    f_a: float
    z_theory: float  # displayed impedance dtau_a/dq_a of the strategy (eq:hapt2/4/7)
    z_fd: float  # finite-difference Delta F_a / Delta l_x (NaN until the stroke has moved)
    q1: float
    q2: float


class DspConfig(NamedTuple):
    """One finger's configuration as the compiled loop uses it."""

    configured: int
    position: PIGains
    force: PIGains
    assistance: float
    temperature: TemperatureFilter
    limits: SupervisorLimits
    estimator: StiffnessEstimator
    stroke_limit: float
    k_actuator: float
    k_w: float
    q_lim1: float
    q_lim2: float
    k_joint1: float
    k_joint2: float
    strategy: int
    retreat_pwm: float
    retreat_done_mm: float
    fd_min_step_mm: float
    load_offset: float  # N, subtracted from the load-cell reading (tare)


class DspState(NamedTuple):
    """One finger's firmware state."""

    mode: int
    reference: float
    fault: int
    reason: int
    fault_value: float
    event: int  # 1 on the tick a trip happened
    integral: float
    pwm_limit: float
    pwm: float
    stroke: float
    q_B: float
    force: float
    fk_status: int
    q1: float
    q2: float
    supervisor: SupervisorState
    estimate: StiffnessEstimate
    f_a: float
    z_theory: float
    z_fd: float
    fd_f: float
    fd_l: float


def initial_dsp_state(limit_max: float) -> DspState:
    """Firmware state after reset: IDLE, no fault, full PWM limit."""
    nan = math.nan
    return DspState(
        MODE_IDLE, 0.0, FAULT_NONE, 0, 0.0, 0, 0.0, limit_max, 0.0, 0.0, 0.0, 0.0, -1,
        nan, nan, SupervisorState(), StiffnessEstimate(), 0.0, 0.0, nan, 0.0, nan,
    )  # fmt: skip


def dsp_config(config: FingerConfig, linkage: Linkage, *, configured: bool = True) -> DspConfig:
    """Validate ``config`` and convert it for the compiled loop; raises :class:`ConfigError`."""
    _validate(config)
    pg, fg, st = config.position, config.force, config.stiffness
    return DspConfig(
        configured=1 if configured else 0,
        position=PIGains(pg.kp, pg.ki, pg.friction_comp, pg.deadband_mm),
        force=PIGains(fg.kp, fg.ki, fg.friction_comp, fg.deadband_n),
        assistance=float(fg.assistance),
        temperature=TemperatureFilter(),
        limits=supervisor_limits(config.limits, linkage.c1_max, linkage.c2_max),
        estimator=StiffnessEstimator(time_constant_s=0.2),
        stroke_limit=float(st.stroke_limit_mm),
        k_actuator=float(st.k_actuator_n_per_mm),
        k_w=STIFFNESS_FEEDFORWARD_PWM_PER_N,
        q_lim1=float(st.q_limit[0]),
        q_lim2=float(st.q_limit[1]),
        k_joint1=float(st.k_joint_nmm_per_rad[0]),
        k_joint2=float(st.k_joint_nmm_per_rad[1]),
        strategy=int(st.strategy),
        retreat_pwm=RETREAT_PWM,
        retreat_done_mm=RETREAT_DONE_MM,
        fd_min_step_mm=FD_MIN_STEP_MM,
        load_offset=float(config.load_offset_n),
    )  # fmt: skip


def _validate(config: FingerConfig) -> None:
    def bad(what: str) -> ConfigError:
        return ConfigError(f"finger {config.finger!r}: {what}")

    if config.finger not in FINGER_IDS:
        raise bad(f"unknown finger id; expected one of {', '.join(FINGER_IDS)}")
    if not (config.proximal_mm > 0 and config.middle_mm > 0):
        raise bad(f"phalanx lengths must be positive, got {config.proximal_mm}, {config.middle_mm}")
    lim = config.limits
    numbers = [
        lim.stroke_min_mm, lim.stroke_max_mm, lim.q1_min, lim.q1_max, lim.q2_min, lim.q2_max,
        lim.force_max_n, *config.position.__dict__.values(),
        *(v for k, v in config.force.__dict__.items()),
        config.stiffness.stroke_limit_mm, config.stiffness.k_actuator_n_per_mm,
        *config.stiffness.q_limit, *config.stiffness.k_joint_nmm_per_rad,
        config.load_offset_n,
    ]  # fmt: skip
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in numbers):
        raise bad("every limit, gain and stiffness must be a finite number")
    if not 0.0 <= lim.stroke_min_mm < lim.stroke_max_mm <= 50.0:
        raise bad(f"stroke limits {lim.stroke_min_mm}..{lim.stroke_max_mm} mm not inside 0..50")
    if not (lim.q1_min < lim.q1_max and lim.q2_min < lim.q2_max):
        raise bad("joint limits must have min < max")
    if not 0.0 < lim.force_max_n <= FORCE_RANGE_N:
        raise bad(f"force limit {lim.force_max_n} N not in (0, {FORCE_RANGE_N}] (load-cell range)")
    for name, g in (("position", config.position), ("force", config.force)):
        values = list(g.__dict__.values())
        if any(v < 0 for v in values):
            raise bad(f"{name} gains must be non-negative")
        if not g.friction_comp < 1.0:
            raise bad(f"{name} friction compensation must be below 1 (PWM fraction)")
    if not 0.0 <= config.force.assistance <= 1.0:
        raise bad(f"assistance {config.force.assistance} not in 0..1")
    st = config.stiffness
    if st.k_actuator_n_per_mm < 0 or min(st.k_joint_nmm_per_rad) < 0:
        raise bad("stiffness values must be non-negative")
    if int(st.strategy) not in [int(s) for s in RenderStrategy]:
        raise bad(f"unknown rendering strategy {st.strategy!r}")
    if not abs(config.load_offset_n) <= LOAD_OFFSET_MAX_N:
        raise bad(
            f"load-cell offset {config.load_offset_n} N beyond +/-{LOAD_OFFSET_MAX_N} N "
            "(a cell that far off zero is damaged or preloaded)"
        )


@kernel
def _render(
    c: DspConfig,
    s: DspState,
    pose_j: tuple[float, float, float, float],
    q1: float,
    q2: float,
    force: float,
    dt: float,
) -> tuple[Rendered, StiffnessEstimate]:
    j11, j12, j21, j22 = pose_j
    qd1, qd2 = desired_joint_pose(q1, q2, c.q_lim1, c.q_lim2)
    dx1, dx2 = qd1 - q1, qd2 - q2
    est = s.estimate
    if c.strategy == STRAT_JT:
        r = jacobian_transpose(j11, j21, c.k_joint1, c.k_joint2, dx1, dx2)
    elif c.strategy == STRAT_TORQUE:
        r = proxy_torque_rendering(j11, j21, j12, j22, c.k_joint1, c.k_joint2, dx1, dx2)
    elif c.strategy == STRAT_POSE:
        # Torque the device transmits, J_A^-T [-F_m, 0], and the joint rates (eq:disp_stiff).
        det = j11 * j22 - j12 * j21
        f_dev = -force
        tau1, tau2 = f_dev * j22 / det, -f_dev * j12 / det
        rate1 = (q1 - s.q1) / dt if math.isfinite(s.q1) else 0.0
        rate2 = (q2 - s.q2) / dt if math.isfinite(s.q2) else 0.0
        est = estimate_step(c.estimator, est, tau1, tau2, rate1, rate2, dt)
        ks1, ks2 = estimated_stiffness(c.estimator, est)
        r = proxy_pose_rendering(j11, j21, j12, j22, c.k_joint1, c.k_joint2, ks1, ks2, dx1, dx2)
    else:
        r = subspace_rendering(j11, j12, j21, j22, c.k_actuator, dx1, dx2)
    return r, est


@kernel
def dsp_step(
    c: DspConfig,
    lk: Linkage,
    s: DspState,
    code_l: float,
    code_b: float,
    code_f: float,
    heartbeat_age_s: float,
    dt: float,
) -> DspState:
    """One control period of one finger: sensors, supervisor, controller, PWM (see module)."""
    if c.configured == 0:
        return s
    stroke = stroke_from_code(code_l)
    q_B = qb_from_code(code_b, lk.qb_pot_zero)
    force_read = force_from_code(code_f)
    force = force_read - c.load_offset  # tared: what the finger exerts (docs/safety.md)
    # A load cell at its rail only says "at least this much": the supervisor then sees the
    # rail value (|F| = range >= any force limit), so a tare never hides a saturated cell.
    f_check = math.copysign(FORCE_RANGE_N, force_read) if at_rail(code_f) else force
    pose = pose_jacobian(lk, min(max(stroke, 0.0), lk.l_max), q_B)
    mode = s.mode
    driven = mode in (MODE_POSITION, MODE_FORCE, MODE_STIFF_ACT, MODE_STIFF_JOINT)
    force_mode = mode in (MODE_FORCE, MODE_STIFF_ACT, MODE_STIFF_JOINT)
    verdict, sup = supervise(
        c.limits, s.supervisor, code_l, code_b, stroke, q_B, f_check, pose.status,
        pose.q1, pose.q2, pose.c1, pose.c2, s.pwm, driven or mode == MODE_RETREAT,
        force_mode, heartbeat_age_s if driven else 0.0, dt,
    )  # fmt: skip
    fault, reason, value, event = s.fault, s.reason, s.fault_value, 0
    integral = s.integral
    if fault == FAULT_NONE and verdict.fault != FAULT_NONE:
        fault, reason, value, event = verdict.fault, verdict.reason, verdict.value, 1
        mode = safe_mode(reason, f_check)
        integral = 0.0
    elif mode == MODE_RETREAT and verdict.fault in (FAULT_RANGE, FAULT_IMPLAUSIBLE, FAULT_STALL):
        fault, reason, value, event = verdict.fault, verdict.reason, verdict.value, 1
        mode = MODE_IDLE

    limit = s.pwm_limit
    u = 0.0
    f_a, z_th, z_fd, fd_f, fd_l = s.f_a, s.z_theory, s.z_fd, s.fd_f, s.fd_l
    est = s.estimate
    if mode == MODE_POSITION:
        u, integral = position_step(c.position, integral, s.reference, stroke, dt, limit)
    elif mode == MODE_FORCE:
        u, integral = force_step(c.force, integral, s.reference, force, c.assistance, dt, limit)
    elif mode == MODE_STIFF_ACT:
        f_a = wall_force(c.k_actuator, desired_stroke(stroke, c.stroke_limit), stroke)
        z_th = -c.k_actuator if stroke > c.stroke_limit else 0.0
        u, integral = stiffness_rendering_step(c.force, c.k_w, integral, f_a, force, dt, limit)
    elif mode == MODE_STIFF_JOINT and pose.status == FK_OK:
        r, est = _render(c, s, (pose.j11, pose.j12, pose.j21, pose.j22), pose.q1, pose.q2,
                         force, dt)  # fmt: skip
        # Resistive only: no assistance toward the virtual object (alg:des_joint's intent).
        f_a, z_th = (r.f_a, r.z_aa) if r.f_a < 0.0 else (0.0, 0.0)
        u, integral = stiffness_rendering_step(c.force, c.k_w, integral, f_a, force, dt, limit)
    elif mode == MODE_RETREAT:
        target = c.limits.stroke_min
        if stroke - target <= c.retreat_done_mm:
            mode, integral = MODE_IDLE, 0.0
        else:
            u, integral = position_step(c.position, integral, target, stroke, dt, c.retreat_pwm)
            u = max(u, -c.retreat_pwm)
    moved = not math.isfinite(fd_l) or abs(stroke - fd_l) >= c.fd_min_step_mm
    if mode in (MODE_STIFF_ACT, MODE_STIFF_JOINT) and moved:
        z_fd = (f_a - fd_f) / (stroke - fd_l) if math.isfinite(fd_l) else math.nan
        fd_f, fd_l = f_a, stroke
    if force_mode and (
        (stroke >= c.limits.stroke_max and u > 0.0) or (stroke <= c.limits.stroke_min and u < 0.0)
    ):
        u, integral = 0.0, s.integral
    pwm, limit = temperature_filter_step(c.temperature, limit, u, dt)
    if mode == MODE_IDLE:
        pwm = 0.0
    return DspState(
        mode, s.reference, fault, reason, value, event, integral, limit, pwm, stroke, q_B,
        force, pose.status, pose.q1, pose.q2, sup, est, f_a, z_th, z_fd, fd_f, fd_l,
    )  # fmt: skip


@kernel
def run_finger(
    n: int,
    k0: int,
    dt: float,
    lk: Linkage,
    fp: FingerParams,
    ac: ActuatorConst,
    cyl: Cylinder,
    intent: NDArray[np.float64],
    faults: PlantFaults,
    noise: SensorNoise,
    ps: FingerPlantState,
    cfg: DspConfig,
    lk_dsp: Linkage,
    ds: DspState,
    heartbeat_t: float,
    events: NDArray[np.float64],
) -> tuple[FingerPlantState, DspState, int]:
    """``n`` control periods of one finger from tick ``k0``: returns the new plant and DSP
    states and the number of trips written to ``events`` rows ``(t, fault, reason, value)``.
    Fingers do not interact within a period, so each runs its whole chunk in one call."""
    n_ev = 0
    for k in range(n):
        t = (k0 + k) * dt
        c_l, c_b, c_f = sense(lk, noise, faults, ps)
        ds = dsp_step(cfg, lk_dsp, ds, c_l, c_b, c_f, t - heartbeat_t, dt)
        if ds.event == 1 and n_ev < events.shape[0]:
            events[n_ev, 0] = t
            events[n_ev, 1] = ds.fault
            events[n_ev, 2] = ds.reason
            events[n_ev, 3] = ds.fault_value
            n_ev += 1
        ps = plant_step(lk, fp, ac, cyl, intent, faults, ps, ds.pwm, t, dt)
    return ps, ds, n_ev


class DspTwin:
    """The control board's firmware running the plant in simulated time (see module doc)."""

    def __init__(self, plant: Plant, control_period_s: float = 0.001) -> None:
        if not (math.isfinite(control_period_s) and 0.0 < control_period_s <= 0.01):
            raise ValueError(f"control period must be in (0, 0.01] s, got {control_period_s!r}")
        self.plant = plant
        self.dt = float(control_period_s)
        self._tick = 0
        self._heartbeat_t = 0.0
        self._reports: list[FaultReport] = []
        self._events = np.zeros((EVENT_ROWS, 4))
        limit_max = TemperatureFilter().limit_max
        cfgs, linkages, states = [], [], []  # per finger
        for i in range(plant.n_fingers):
            name = plant.model(i).finger
            default = FingerConfig(
                finger=name if name in FINGER_IDS else FINGER_IDS[0], proximal_mm=50.0,
                middle_mm=30.0,
            )  # fmt: skip
            lk = pack_linkage(finger_geometry(default.finger, 50.0, 30.0))
            linkages.append(lk)
            cfgs.append(dsp_config(default, lk, configured=False))
            states.append(initial_dsp_state(limit_max))
        self._run_finger = DirectCall(run_finger)
        self._cfg: list[DspConfig] = cfgs
        self._lk: list[Linkage] = linkages
        self._ds: list[DspState] = states

    @property
    def time_s(self) -> float:
        """Simulated time, s."""
        return self._tick * self.dt

    @property
    def n_fingers(self) -> int:
        """Number of finger channels."""
        return len(self._ds)

    def configure(self, finger: int, config: FingerConfig) -> None:
        """Configure one finger (geometry, limits, gains); leaves it IDLE without faults."""
        i = self._index(finger, ConfigError)
        if self._ds[i].mode != MODE_IDLE:
            raise ConfigError(
                f"finger {finger} is in {Mode(self._ds[i].mode).name}: set IDLE first"
            )
        _validate(config)
        lk = pack_linkage(finger_geometry(config.finger, config.proximal_mm, config.middle_mm))
        cfg = dsp_config(config, lk)
        self._lk[i], self._cfg[i] = lk, cfg
        self._ds[i] = initial_dsp_state(cfg.temperature.limit_max)
        self.heartbeat()

    def configured(self, finger: int) -> bool:
        """Whether ``finger`` has received a valid configuration."""
        return self._cfg[self._index(finger, CommandError)].configured == 1

    def command(self, finger: int, cmd: FingerCommand) -> None:
        """Set the mode and reference of one finger; refused commands change nothing."""
        i = self._index(finger, CommandError)
        cfg, ds = self._cfg[i], self._ds[i]
        mode = _mode(cmd.mode)
        if cfg.configured == 0:
            raise CommandError(f"finger {finger} is not configured")
        if mode == Mode.RETREAT:
            raise CommandError("RETREAT is entered by the supervisor only")
        if ds.fault != FAULT_NONE and mode != Mode.IDLE:
            raise FingerFaultedError(
                f"finger {finger} has fault {FaultCode(ds.fault).name}: clear it first"
            )
        ref = float(cmd.reference)
        lim = cfg.limits
        if not math.isfinite(ref):
            raise CommandError(f"reference must be finite, got {cmd.reference!r}")
        if mode == Mode.POSITION and not lim.stroke_min <= ref <= lim.stroke_max:
            raise CommandError(
                f"stroke reference {ref} mm outside the patient's limits "
                f"{lim.stroke_min}..{lim.stroke_max} mm"
            )
        if mode == Mode.FORCE and not abs(ref) < lim.force_max:
            raise CommandError(f"force reference {ref} N not within +/-{lim.force_max} N")
        integral = ds.integral if int(mode) == ds.mode else 0.0
        if ds.mode == MODE_RETREAT and mode == Mode.IDLE:
            integral = 0.0
        self._ds[i] = ds._replace(mode=int(mode), reference=ref, integral=integral)
        self.heartbeat()

    def heartbeat(self) -> None:
        """A host message arrived: restart the watchdog."""
        self._heartbeat_t = self.time_s

    def estop(self) -> None:
        """Emergency stop: every configured finger to PWM 0 with fault ESTOP (latched)."""
        for i, ds in enumerate(self._ds):
            if self._cfg[i].configured == 0:
                continue
            self._ds[i] = ds._replace(
                mode=MODE_IDLE, pwm=0.0, integral=0.0, fault=int(FaultCode.ESTOP),
                reason=R_ESTOP, fault_value=0.0,
            )  # fmt: skip
            self._reports.append(
                FaultReport(self.time_s, i, FaultCode.ESTOP, describe(R_ESTOP, 0.0))
            )

    def clear_faults(self, finger: int) -> None:
        """Clear the latched fault of ``finger``: IDLE, supervisor restarted."""
        i = self._index(finger, CommandError)
        self._ds[i] = self._ds[i]._replace(
            mode=MODE_IDLE, fault=FAULT_NONE, reason=0, fault_value=0.0, integral=0.0,
            pwm=0.0, supervisor=SupervisorState(),
        )  # fmt: skip

    def tick(self) -> None:
        """Run one control period."""
        self._run(1)

    def run_for(self, seconds: float) -> None:
        """Run ``round(seconds / period)`` control periods."""
        if not (math.isfinite(seconds) and seconds >= 0.0):
            raise ValueError(f"duration must be a finite non-negative number, got {seconds!r}")
        n = int(round(seconds / self.dt))
        while n > 0:
            m = min(n, CHUNK_TICKS)
            self._run(m)
            n -= m

    def raw(self, finger: int) -> FingerRaw:
        """The DSP's telemetry values of one finger."""
        ds = self._ds[self._index(finger, CommandError)]
        return FingerRaw(
            stroke_mm=ds.stroke, q_B=ds.q_B, force_n=ds.force, pwm=ds.pwm,
            reference=ds.reference, mode=Mode(ds.mode), fault=FaultCode(ds.fault),
            pwm_limit=ds.pwm_limit,
        )  # fmt: skip

    def rendering(self, finger: int) -> RenderingSample:
        """Latest rendering output and pose estimate of one finger."""
        ds = self._ds[self._index(finger, CommandError)]
        return RenderingSample(ds.f_a, ds.z_theory, ds.z_fd, ds.q1, ds.q2)

    def drain_faults(self) -> list[FaultReport]:
        """Fault reports since the last call, oldest first."""
        out, self._reports = self._reports, []
        return out

    def _run(self, n: int) -> None:
        p, r = self.plant, self.plant.records
        for i in range(self.n_fingers):
            r.states[i], self._ds[i], n_ev = self._run_finger(
                n, self._tick, self.dt, r.linkages[i], r.params[i], p.actuator_const,
                r.cylinders[i], r.intents[i], r.faults[i], p.noise, r.states[i], self._cfg[i],
                self._lk[i], self._ds[i], self._heartbeat_t, self._events,
            )  # fmt: skip
            for t, code, reason, value in self._events[:n_ev].tolist():
                detail = describe(int(reason), value)
                self._reports.append(FaultReport(t, i, FaultCode(int(code)), detail))
        self._tick += n

    def _index(self, finger: int, error: type[ValueError]) -> int:
        if not (isinstance(finger, int) and 0 <= finger < len(self._ds)):
            raise error(f"finger {finger!r} not in 0..{len(self._ds) - 1}")
        return finger


def _mode(mode: Mode | int) -> Mode:
    try:
        return Mode(int(mode))
    except ValueError as exc:
        raise CommandError(f"unknown mode {mode!r}") from exc
