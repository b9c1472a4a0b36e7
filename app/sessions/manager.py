"""The live sessions of this service process: starting runners, control, e-stop, fan-out.

One :class:`SessionManager` lives on ``app.state.sessions``. Starting a session
(:meth:`SessionManager.start`) re-checks the prescription against today's limits, leases
the device from the :class:`~app.sessions.devices.DeviceHub` (one session per device),
configures every finger of the protocol (patient geometry, limits and the exercise's gains
or virtual object, :class:`~device.contract.FingerConfig`), checks that no finger tripped,
commits ``scheduled -> running`` and starts the :class:`~app.sessions.runner.SessionRunner`.
Errors are problem documents: 422 for what the request or the records lack, 409 for a state
or a device that does not allow it now, 503 for a device that cannot be reached.

An EMG-mirrored session's source (the Myo armband's dongle, an LSL stream, a recording) is
opened here, after the device is configured and before the session is committed running
(:class:`OpenedSource`): a missing dongle, an absent stream, an unreadable file or a
source whose channels or rate do not match the patient's EMG calibration refuses the start
with a 503 problem naming the source and the error type (``errors[0].type`` is
``emg.<ErrorClass>``); the fingers are set IDLE and the session stays scheduled.

The load cells of the session's fingers are tared here too (``Device.tare``, docs/safety.md
"Load-cell tare"), after the configuration and before the session is committed running: a
refused tare (a finger not at rest, a reading spreading or an offset beyond the board's
bound, a latched fault) is a 409 problem ``tare-refused`` whose ``errors[0]`` names the
finger (``device.load_cell.<finger>``, type ``device.tare``) and the reason; a board that
does not answer during the tare is a 503 ``device-unavailable``. Either way the fingers are
set IDLE, the device is released and the session stays scheduled, so a start after the
cause is fixed (the hand at rest, the strap loosened) runs it.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from concurrent.futures import Future
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, replace

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from app.api.problems import FieldError, ProblemError, conflict, field_error, invalid
from app.config import Settings
from app.db.enums import CalibrationStatus, EventKind, Finger, SessionState
from app.db.models import (
    Device,
    EmgCalibration,
    FingerCalibration,
    FingerMeasurement,
    PatientFingerLimits,
    TherapySession,
)
from app.metrics.outcomes import summarize
from app.protocols.checks import check_for_patient
from app.protocols.params import EmgMirroredProtocol, ProtocolDoc, protocol_fingers
from app.schemas.protocols import protocol_adapter
from app.sessions.chunk_writer import ChunkWriter
from app.sessions.devices import (
    Connection,
    DeviceBusyError,
    DeviceHub,
    DeviceUnavailableError,
    DeviceUrlError,
    relinked,
)
from app.sessions.emg_program import EmgProgram, emg_source
from app.sessions.fanout import Broadcaster
from app.sessions.liveness import ControlGuard, LoopMonitor
from app.sessions.persistence import EventRecord, SessionRecorder
from app.sessions.programs import Program, build_program
from app.sessions.runner import Request, SessionRunner
from app.sessions.states import TransitionError
from device.contract import FINGER_IDS, FaultCode, FingerConfig, FingerLimits, Mode
from device.emg.calibration import Calibration
from device.emg.errors import CalibrationError, EmgError, EmgSourceError
from device.emg.stream import EmgChunk, EmgSource
from device.geometry import load_finger
from device.interface import Device as DeviceApi
from device.interface import (
    DeviceError,
    DeviceTimeoutError,
    LinkLostError,
    NotConnectedError,
    TareError,
)

ACK_TIMEOUT_S = 3.0
REQUEST_TIMEOUT_S = 10.0
SETTLE_S = 0.2  # telemetry after configuring, to see whether a finger tripped at once
ENTRY_SPEED_MM_S = 10.0
ENTRY_STEP_S = 0.05
ENTRY_TOLERANCE_MM = 0.5
ENTRY_TIMEOUT_S = 8.0
TELEMETRY_WAIT_S = 2.0  # for a first telemetry frame after configuring (20 Hz nominal)
CONFIGURE_RELINK_RETRIES = 1  # configurations sent again after a link loss while configuring
RATE_TOLERANCE = 0.02  # a source's nominal rate may differ this much from the calibration's


def unavailable(detail: str) -> ProblemError:
    return ProblemError(503, "Service Unavailable", detail, slug="device-unavailable")


def tare_refused(err: TareError, channels: dict[Finger, int]) -> ProblemError:
    """The load-cell tare before the session refused ``err.finger`` (a board channel)."""
    names = {ch: f.value for f, ch in channels.items()}
    where = "board" if err.finger is None else names.get(err.finger, f"channel {err.finger}")
    return ProblemError(
        409, "Conflict", f"the load-cell tare before the session was refused on the {where}: "
        f"{err.reason}; bring the hand to rest and start again", slug="tare-refused",
        errors=[field_error(("device", "load_cell", where), err.reason, "device.tare")],
    )  # fmt: skip


def emg_unavailable(spec: str, err: EmgError) -> ProblemError:
    """The EMG source ``spec`` (service setting) cannot serve this session."""
    kind = type(err).__name__
    return ProblemError(
        503, "Service Unavailable", f"the EMG source {spec!r} cannot be used: {kind}: {err}",
        slug="emg-source-unavailable",
        errors=[field_error(("service", "emg_source"), str(err), f"emg.{kind}")],
    )  # fmt: skip


class OpenedSource(EmgSource):
    """An EMG source the manager opens before the session starts (see the module doc);
    the mirrored session's own ``open`` is then a no-op. Checks the opened source against
    the calibration: same channel count, nominal rate within :data:`RATE_TOLERANCE`."""

    def __init__(self, inner: EmgSource, calibration: Calibration) -> None:
        self.inner = inner
        self.calibration = calibration
        self.opened = False

    @property
    def channels(self) -> int:  # type: ignore[override]
        return self.inner.channels

    @property
    def nominal_rate_hz(self) -> float:  # type: ignore[override]
        return self.inner.nominal_rate_hz

    @property
    def sample_clock(self) -> bool:  # type: ignore[override]
        return self.inner.sample_clock

    def open(self) -> None:
        if self.opened:
            return
        self.inner.open()
        self.opened = True
        cal = self.calibration
        try:
            if self.inner.channels != cal.channels:
                raise EmgSourceError(
                    f"the source delivers {self.inner.channels} channels, the patient's EMG "
                    f"calibration was made with {cal.channels}"
                )
            rate = self.inner.nominal_rate_hz
            if not abs(rate - cal.rate_hz) <= RATE_TOLERANCE * cal.rate_hz:
                raise EmgSourceError(
                    f"the source samples at {rate:g} Hz, the patient's EMG calibration at "
                    f"{cal.rate_hz:g} Hz"
                )
        except EmgSourceError:
            self.close()
            raise

    def read(self, timeout_s: float = 0.0) -> EmgChunk | None:
        return self.inner.read(timeout_s)

    def close(self) -> None:
        if self.opened:
            self.opened = False
            self.inner.close()


@dataclass(frozen=True)
class FingerPlan:
    """What a finger is configured with for a session."""

    finger: Finger
    proximal_mm: float
    middle_mm: float
    limits: FingerLimits
    lengths_source: str


def finger_lengths(db: Session, patient_id: int, finger: Finger) -> tuple[float, float, str] | None:
    """(proximal, middle, source) of a finger: the latest accepted device calibration's
    estimate with its measurement's middle phalanx, else the latest manual measurement."""
    cal = db.scalars(
        select(FingerCalibration)
        .where(
            FingerCalibration.patient_id == patient_id,
            FingerCalibration.finger == finger,
            FingerCalibration.status == CalibrationStatus.ACCEPTED,
        )
        .order_by(FingerCalibration.performed_at.desc(), FingerCalibration.id.desc())
    ).first()
    meas = db.scalars(
        select(FingerMeasurement)
        .where(FingerMeasurement.patient_id == patient_id, FingerMeasurement.finger == finger)
        .order_by(FingerMeasurement.measured_at.desc(), FingerMeasurement.id.desc())
    ).first()
    if cal is not None and cal.estimated_proximal_mm is not None:
        middle = (
            cal.measurement.middle_mm if cal.measurement else (meas.middle_mm if meas else None)
        )
        if middle is not None:
            return cal.estimated_proximal_mm, middle, f"calibration {cal.id}"
    if meas is not None:
        return meas.proximal_mm, meas.middle_mm, f"measurement {meas.id}"
    return None


def _geometry_available(finger: Finger) -> bool:
    try:
        load_finger(finger.value)
    except (FileNotFoundError, ValueError):
        return False
    return True


class SessionManager:
    """Starts, controls and tracks this process's live sessions (see the module doc)."""

    def __init__(
        self,
        session_factory: sessionmaker[Session],
        settings: Settings,
        hub: DeviceHub | None = None,
        record_factory: sessionmaker[Session] | None = None,
    ) -> None:
        self.session_factory = session_factory
        # Telemetry, events and e-stop records: their own connections, never the requests'
        # pool (a burst of requests must not hold up what a session stores).
        self.record_factory = record_factory or session_factory
        self.settings = settings
        self.hub = hub or DeviceHub()
        self.chunk_writer = ChunkWriter(self.record_factory)
        self.loop: asyncio.AbstractEventLoop | None = None
        self.loop_monitor = LoopMonitor()
        self._lock = threading.Lock()
        self._runners: dict[int, SessionRunner] = {}
        self._broadcasters: dict[int, Broadcaster] = {}
        self._devices: dict[int, int] = {}  # session id -> leased device id
        self._patients: dict[int, int] = {}  # session id -> patient id

    # --- lookup ---------------------------------------------------------------------------------

    def bind_loop(self, loop: asyncio.AbstractEventLoop) -> None:
        """The event loop that serves the viewers (set at application start-up)."""
        self.loop = loop

    def guard(self, what: str, *, own_progress: bool = True) -> ControlGuard:
        """The stall guard of a motor path (``docs/safety.md`` "Host stall guard"): its own
        progress and, once the loop monitor runs, the event loop's."""
        loop = self.loop_monitor if self.loop_monitor.running else None
        return ControlGuard(what, loop, self.settings.control_stall_s,
                            loop_stall_s=self.settings.loop_stall_s,
                            own_progress=own_progress)  # fmt: skip

    def runner(self, session_id: int) -> SessionRunner | None:
        with self._lock:
            return self._runners.get(session_id)

    def broadcaster(self, session_id: int) -> Broadcaster:
        """The session's broadcaster (created for viewers that connect before the start)."""
        with self._lock:
            b = self._broadcasters.get(session_id)
            if b is None:
                if self.loop is None:
                    raise RuntimeError("the session manager has no event loop bound")
                b = Broadcaster(self.loop, capacity=self.settings.viewer_queue)
                self._broadcasters[session_id] = b
            return b

    def end_stream(self, session_id: int, message: str) -> None:
        """A session that never ran has ended: tell its waiting viewers and close them."""
        with self._lock:
            b = self._broadcasters.pop(session_id, None)
        if b is not None:
            b.publish_event(message)
            b.close()

    def patient_of(self, session_id: int) -> int | None:
        """The patient of live session ``session_id`` (None: not live here)."""
        with self._lock:
            return self._patients.get(session_id)

    def live_ids(self) -> list[int]:
        with self._lock:
            return sorted(self._runners)

    # --- start ----------------------------------------------------------------------------------

    def plan(
        self, db: Session, s: TherapySession, device: Device, protocol: ProtocolDoc
    ) -> list[FingerPlan]:
        """Check that the session can run on ``device``; the configuration of each finger."""
        errors: list[FieldError] = check_for_patient(
            db, s.patient_id, protocol, prefix=("session", "protocol")
        )
        fingers = protocol_fingers(protocol)
        missing = [f.value for f in fingers if f.value not in device.fingers_fitted]
        if missing:
            errors.append(
                field_error(("body", "device_id"),
                            f"device lacks finger components: {', '.join(missing)}",
                            "device.finger")
            )  # fmt: skip
        limits = {
            r.finger: r.to_contract()
            for r in db.scalars(
                select(PatientFingerLimits).where(PatientFingerLimits.patient_id == s.patient_id)
            )
        }
        plans = []
        for f in fingers:
            loc = ("session", "fingers", f.value)
            if not _geometry_available(f):
                errors.append(field_error(loc, f"no linkage geometry for the {f} finger yet",
                                          "geometry.missing"))  # fmt: skip
                continue
            lengths = finger_lengths(db, s.patient_id, f)
            if lengths is None:
                errors.append(
                    field_error(
                        loc,
                        f"no phalanx lengths for the {f} finger: measure or calibrate it first",
                        "lengths.missing",
                    )
                )
                continue  # fmt: skip
            if f in limits:
                plans.append(FingerPlan(f, lengths[0], lengths[1], limits[f], lengths[2]))
        if errors:
            raise invalid(errors, "the session cannot start")
        return plans

    def _program(self, db: Session, s: TherapySession, protocol: ProtocolDoc,
                 plans: list[FingerPlan], device: DeviceApi,
                 ) -> tuple[Program, OpenedSource | None]:  # fmt: skip
        """The session's program and, for an EMG-mirrored one, its (not yet opened) source."""
        limits = {p.finger: p.limits for p in plans}
        if not isinstance(protocol, EmgMirroredProtocol):
            return build_program(protocol, limits), None
        row = db.get(EmgCalibration, protocol.emg_calibration_id)
        try:
            cal = Calibration.from_dict(row.data if row is not None else {})
        except CalibrationError as err:
            raise invalid(
                [field_error(("session", "protocol", "emg_calibration_id"), str(err),
                             "emg.calibration")]
            ) from err  # fmt: skip
        fingers = tuple(p.finger for p in plans)
        try:
            source = OpenedSource(emg_source(
                self.settings.emg_source, fingers, protocol.duration_s, cal.channels,
                device.now, device.sleep, self.settings.emg_synthetic_seed,
            ), cal)  # fmt: skip
        except ValueError as err:
            raise conflict(f"the service's EMG source is misconfigured: {err}") from err
        return EmgProgram(protocol, limits, cal, source, device.now), source

    def start(
        self, db: Session, s: TherapySession, actor_user_id: int, device_id: int | None
    ) -> None:
        """Start session ``s`` (scheduled) on its device (see the module doc)."""
        if s.state is not SessionState.SCHEDULED:
            raise conflict(f"session {s.id} is {s.state}; only a scheduled session can start")
        device = db.get(Device, device_id or s.device_id) if (device_id or s.device_id) else None
        if device is None or not device.is_active:
            raise invalid([field_error(("body", "device_id"),
                                       "choose an active device to run the session on",
                                       "device.missing")])  # fmt: skip
        protocol = protocol_adapter.validate_python(s.protocol)
        plans = self.plan(db, s, device, protocol)
        holder = f"session {s.id}"
        try:
            conn = self.hub.acquire(device.id, device.connection_url, device.baudrate, holder)
        except DeviceUrlError as err:
            loc = ("device", "connection_url")
            raise invalid([field_error(loc, str(err), "device.url")]) from err
        except DeviceBusyError as err:
            raise conflict(str(err)) from err
        except DeviceUnavailableError as err:
            raise unavailable(str(err)) from err
        source: OpenedSource | None = None
        try:
            program, source = self._program(db, s, protocol, plans, conn.device)
            channels = self._configure(conn, program, plans)
            self._tare(conn, channels)
            if source is not None:
                try:
                    source.open()
                except EmgError as err:
                    raise emg_unavailable(self.settings.emg_source, err) from err
            s.device_id = device.id
            db.commit()
            self._launch(s, conn, program, channels, actor_user_id)
        except BaseException:
            if source is not None:
                with contextlib.suppress(EmgError):
                    source.close()
            self._safe_stop(conn, plans)
            self.hub.release(device.id, holder)
            raise

    def _configure(
        self, conn: Connection, program: Program, plans: list[FingerPlan]
    ) -> dict[Finger, int]:
        dev = conn.device
        info = dev.info
        if info is None:
            raise unavailable("the device has not completed its handshake")
        channels = {p.finger: FINGER_IDS.index(p.finger.value) for p in plans}
        absent = [f.value for f, ch in channels.items() if ch >= info.n_fingers]
        if absent:
            raise conflict(f"the board drives {info.n_fingers} fingers; no channel for "
                           f"{', '.join(absent)}")  # fmt: skip
        for attempt in range(1 + CONFIGURE_RELINK_RETRIES):
            try:
                dev.clear_faults().result(ACK_TIMEOUT_S)  # every finger IDLE, faults gone
                dev.faults()
                for p in plans:
                    base = FingerConfig(p.finger.value, p.proximal_mm, p.middle_mm, p.limits)
                    enter_range(dev, channels[p.finger], program.configure(p.finger, base))
                break
            except (LinkLostError, NotConnectedError) as err:
                # The link dropped before any session motion; the board's watchdog has
                # stopped the motors. Configure again from the start once it is back.
                if attempt == CONFIGURE_RELINK_RETRIES or not relinked(dev):
                    raise conflict(f"the device refused the configuration: {err}") from err
            except (DeviceError, FutureTimeout) as err:
                raise conflict(f"the device refused the configuration: {err}") from err
        dev.sleep(SETTLE_S)
        names = {ch: f.value for f, ch in channels.items()}
        tripped = {
            names.get(t.finger, "board") if t.finger is not None else "board": (
                f"{t.code.name}: {t.detail}"
            )
            for t in dev.faults()
            if t.code not in (FaultCode.NONE, FaultCode.LINK_LOST)
        }
        latest = dev.latest()
        for f, ch in channels.items():
            code = latest.fingers[ch].raw.fault if latest is not None else FaultCode.NONE
            if code is not FaultCode.NONE:
                tripped.setdefault(f.value, f"{code.name} (latched)")
        if tripped:
            detail = "; ".join(f"{k}: {v}" for k, v in tripped.items())
            raise conflict(
                f"a finger tripped right after configuration ({detail}); bring it inside "
                "its safe limits and start again"
            )
        return channels

    @staticmethod
    def _tare(conn: Connection, channels: dict[Finger, int]) -> None:
        """Zero the load cells of the session's fingers at rest (module doc); refusals are
        problems, the fingers are left IDLE by the tare itself."""
        try:
            conn.device.tare(sorted(channels.values()))
        except TareError as err:
            raise tare_refused(err, channels) from err
        except DeviceError as err:
            raise unavailable(f"the device did not complete the load-cell tare: {err}") from err

    def _launch(
        self,
        s: TherapySession,
        conn: Connection,
        program: Program,
        channels: dict[Finger, int],
        actor_user_id: int,
    ) -> None:
        broadcaster = self.broadcaster(s.id)
        if isinstance(program, EmgProgram):  # per-channel EMG quality to the viewers, 2 Hz
            program.attach_stream(broadcaster.publish_telemetry)
        session_id = s.id
        recorder = SessionRecorder(
            self.record_factory,
            session_id,
            tuple(f.value for f in Finger if f in channels),
            broadcaster.publish_event,
            summarize,
            self.chunk_writer,
        )
        runner = SessionRunner(
            session_id, conn.device, channels, program, recorder, broadcaster,
            flush_s=self.settings.telemetry_flush_s, on_end=self._ended,
            guard=self.guard(f"session {session_id} runner"),
        )  # fmt: skip
        started = recorder.event(
            EventRecord(EventKind.STATE, "started", t_s=0.0, actor_user_id=actor_user_id,
                        data={"device_id": s.device_id, "fingers": [f.value for f in channels],
                              "prescribed_repetitions": program.prescribed_repetitions},
                        to_state=SessionState.RUNNING)
        )  # fmt: skip
        try:
            started.result(REQUEST_TIMEOUT_S)
        except (FutureTimeout, TransitionError) as err:
            recorder.close()
            raise conflict(f"session {session_id} could not be started: {err}") from err
        with self._lock:
            self._runners[session_id] = runner
            self._devices[session_id] = s.device_id  # type: ignore[assignment]
            self._patients[session_id] = s.patient_id
        runner.start()

    def _ended(self, runner: SessionRunner) -> None:
        """The runner's thread has ended (the fingers at rest in its last frames): write
        what is queued, then end the viewers' streams and free the device."""
        runner.recorder.close()
        runner.broadcaster.close()
        sid = runner.session_id
        with self._lock:
            self._runners.pop(sid, None)
            self._broadcasters.pop(sid, None)
            device_id = self._devices.pop(sid, None)
            self._patients.pop(sid, None)
        if device_id is not None:
            self.hub.release(device_id, f"session {sid}")

    @staticmethod
    def _safe_stop(conn: Connection, plans: list[FingerPlan]) -> None:
        """Every finger of the plan to IDLE (one command each: some may be unconfigured)."""
        for p in plans:
            with contextlib.suppress(DeviceError):
                conn.device.set_mode(FINGER_IDS.index(p.finger.value), Mode.IDLE)

    # --- control --------------------------------------------------------------------------------

    def _live(self, session_id: int) -> SessionRunner:
        runner = self.runner(session_id)
        if runner is None:
            raise conflict(f"session {session_id} is not running in this service")
        return runner

    def request(self, session_id: int, req: Request) -> SessionState:
        """Pause, resume, stop or abort a live session; the committed state."""
        fut = self._live(session_id).request(req)
        try:
            return fut.result(REQUEST_TIMEOUT_S)
        except TransitionError as err:
            raise conflict(str(err)) from err
        except FutureTimeout as err:
            raise unavailable(f"session {session_id} did not answer in time") from err

    def estop_device(self, device_id: int, actor_user_id: int | None, who: str) -> tuple[
        bool, Future[None] | None, str | None, int | None
    ]:  # fmt: skip
        """Emergency stop of a device, whatever it is doing, without waiting: (connected,
        the device's answer, the error of a refused send, the session it aborts). A session
        on it is aborted through its runner. Touches no database."""
        with self._lock:
            sid = next((s for s, d in self._devices.items() if d == device_id), None)
        runner = self.runner(sid) if sid is not None else None
        if runner is not None:
            answer, _ = runner.estop(actor_user_id, who)
            return True, answer, None, sid
        conn = self.hub.connection(device_id)
        if conn is None:
            return False, None, None, None
        try:
            return True, conn.device.estop(), None, None
        except DeviceError as err:
            return True, None, str(err), None

    def shutdown(self) -> None:
        """Abort every live session (fingers IDLE), then disconnect the devices."""
        runners = [r for r in (self.runner(i) for i in self.live_ids()) if r is not None]
        for r in runners:
            r.request(Request("abort", None, "the service was shut down"))
        for r in runners:
            r.ended.wait(REQUEST_TIMEOUT_S)
        self.hub.close()
        self.chunk_writer.close()


def latest_stroke(dev: DeviceApi, channel: int) -> float | None:
    """The stroke of ``channel`` in the newest telemetry frame, mm."""
    sample = dev.latest()
    return None if sample is None else sample.fingers[channel].raw.stroke_mm


def fresh_stroke(dev: DeviceApi, channel: int, since: float) -> float:
    """The stroke of ``channel`` (mm) in a telemetry frame decoded at or after ``since``
    (device clock, s); waits up to :data:`TELEMETRY_WAIT_S` for one (a loaded host decodes
    late), else raises :class:`DeviceTimeoutError`."""
    deadline = since + TELEMETRY_WAIT_S
    while (sample := dev.latest()) is None or sample.host_time_s < since:
        if dev.now() >= deadline:
            raise DeviceTimeoutError(
                f"no telemetry from the device within {TELEMETRY_WAIT_S:g} s of configuring"
            )
        dev.sleep(ENTRY_STEP_S)
    return sample.fingers[channel].raw.stroke_mm


def enter_range(dev: DeviceApi, channel: int, config: FingerConfig) -> None:
    """Configure a finger with ``config``; a finger resting more open than its safe minimum
    stroke is first brought into range (configured with the open end at 0 mm, moved at
    :data:`ENTRY_SPEED_MM_S`, set IDLE), since the DSP supervisor trips a finger outside
    its limits even when idle (``docs/service-design.md``)."""
    lim = config.limits
    if lim.stroke_min_mm <= 0.0:
        dev.configure(channel, config).result(ACK_TIMEOUT_S)
        return
    dev.configure(channel, replace(config, limits=replace(lim, stroke_min_mm=0.0))).result(
        ACK_TIMEOUT_S
    )
    configured_at = dev.now()
    dev.sleep(SETTLE_S)
    stroke = fresh_stroke(dev, channel, configured_at)
    if stroke < lim.stroke_min_mm - ENTRY_TOLERANCE_MM:
        target = min(lim.stroke_min_mm + ENTRY_TOLERANCE_MM, lim.stroke_max_mm)
        ref = max(stroke, 0.0)
        deadline = dev.now() + ENTRY_TIMEOUT_S
        while dev.now() < deadline:
            ref = min(ref + ENTRY_SPEED_MM_S * ENTRY_STEP_S, target)
            dev.set_mode(channel, Mode.POSITION, ref)
            dev.sleep(ENTRY_STEP_S)
            now = latest_stroke(dev, channel)
            # A margin inside the range: the finger settles back a little when set IDLE, and
            # the supervisor trips on one noisy sample under the minimum.
            if ref >= target and now is not None and now >= target - ENTRY_TOLERANCE_MM / 2:
                break
        dev.set_mode(channel, Mode.IDLE).result(ACK_TIMEOUT_S)
    dev.configure(channel, config).result(ACK_TIMEOUT_S)
