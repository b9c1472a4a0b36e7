"""The session runner: one thread per live session, driving one device.

State machine (:mod:`app.sessions.states`): the manager commits ``scheduled -> running``
before the runner starts; the runner then moves it ``running <-> paused -> completed |
aborted`` (with the reason). Every telemetry sample of the device (the 20 Hz host link of
`sec:board`) is one step of the control path, on the runner's thread:

1. apply pending requests (pause, resume, stop, abort, e-stop) in arrival order;
2. turn the device's fault reports into alarm events; a supervisor trip of one of the
   session's fingers aborts the session with the fault as reason (``LINK_LOST`` is an alarm:
   the driver reconnects; no telemetry for ``link_silence_s`` aborts);
3. step the exercise program (:mod:`app.sessions.programs`) and send its commands (the
   driver only encodes and queues them);
4. append the sample to the chunk being filled, hand a full chunk (``flush_s``) to the
   recorder, and publish the sample to the viewers.

The thread wakes at least every :data:`WAKE_S` without telemetry too: it stamps its guard
(:class:`~app.sessions.liveness.ControlGuard`, which the driver asks before every heartbeat:
a runner or an event loop stalled for ``stall_s`` has the board emergency-stopped, see
``docs/safety.md`` "Host stall guard"), serves requests, and turns fault reports into alarms
at once: a lost link is an alarm on every viewer when the driver detects it, not when the
link returns. The driver's fault callback wakes it at once for that.

Nothing on this path waits for the database or a viewer: chunks and events go to the
:class:`~app.sessions.persistence.SessionRecorder` thread, live messages to the
:class:`~app.sessions.fanout.Broadcaster`. Pause holds the fingers where they are
(``POSITION`` at the measured stroke); stop, abort and the end of the program set them
``IDLE`` (PWM 0; the self-locking gearbox holds the pose). The emergency stop does not wait
for this thread: :meth:`SessionRunner.estop` calls the device's ``estop`` from the caller's
thread at once, then the runner records it and aborts.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Mapping
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

from app.db.enums import EventKind, EventPriority, Finger, SessionState
from app.sessions.fanout import Broadcaster
from app.sessions.liveness import ControlGuard
from app.sessions.persistence import POSE_MISSING_RAD, ChunkBuffer, EventRecord, Row
from app.sessions.persistence import SessionRecorder as Recorder
from app.sessions.programs import Observation, Program, Step
from app.sessions.states import TERMINAL, TransitionError, check_transition
from device.contract import FaultCode, FingerCommand, Mode
from device.interface import Device, DeviceFault, HostSample, LinkLostError, NackError

log = logging.getLogger(__name__)

MAX_STEP_S = 0.1  # a stalled runner slows the program instead of jumping its references
WAKE_S = 0.05  # the runner's longest sleep without telemetry (guard stamp, requests, faults)
SETTLE_MAX_S = 0.5  # at the end, how long frames are recorded until the fingers rest
LINK_SILENCE_S = 3.0
HOST_FAULTS = frozenset({FaultCode.NONE, FaultCode.LINK_LOST})


@dataclass(frozen=True)
class Request:
    """A state change asked for by a user (through the API or a viewer)."""

    action: str  # pause | resume | stop | abort | estop
    actor_user_id: int | None
    reason: str | None = None


@dataclass
class LiveStatus:
    """What the runner knows now (for the API's live view)."""

    state: SessionState
    phase: str
    t_s: float
    repetitions_completed: int
    repetitions_prescribed: int | None
    samples: int
    chunks_written: int
    write_failures: int


class SessionRunner:
    """Runs one session's program on ``device`` (see the module doc)."""

    def __init__(
        self,
        session_id: int,
        device: Device,
        channels: Mapping[Finger, int],
        program: Program,
        recorder: Recorder,
        broadcaster: Broadcaster,
        *,
        flush_s: float = 0.5,
        link_silence_s: float = LINK_SILENCE_S,
        on_end: Callable[[SessionRunner], None] = lambda r: None,
        guard: ControlGuard | None = None,
    ) -> None:
        self.session_id = session_id
        self.device = device
        self.channels = dict(channels)
        self.fingers = tuple(f for f in Finger if f in self.channels)
        self.program = program
        self.recorder = recorder
        self.broadcaster = broadcaster
        self.flush_s = flush_s
        self.link_silence_s = link_silence_s
        self.on_end = on_end
        self.guard = guard or ControlGuard(f"session {session_id} runner", None)
        self.state = SessionState.RUNNING
        self.phase = program.phase
        self.t_s = 0.0
        self.samples = 0
        self.estopped = False
        self._alarms = 0  # fault reports announced live (their alarm_id)
        self._t0: float | None = None
        self._dt = 0.0  # session time since the program last stepped
        self._last_obs: dict[Finger, Observation] = {}
        self._buffer = ChunkBuffer(tuple(f.value for f in self.fingers))
        # telemetry as (wall time, sample); (wall time, None) wakes the thread for a fault
        self._samples: queue.SimpleQueue[tuple[float, HostSample | None]] = queue.SimpleQueue()
        self._requests: queue.SimpleQueue[tuple[Request, Future[SessionState]]] = (
            queue.SimpleQueue()
        )
        self._pending_cmds: list[Future[None]] = []
        self._unsubscribe: list[Callable[[], None]] = []
        self._thread = threading.Thread(
            target=self._run, name=f"session-{session_id}-runner", daemon=True
        )
        self.ended = threading.Event()

    # --- control from other threads ------------------------------------------------------------

    def start(self) -> None:
        """Begin consuming telemetry (the running state is already committed)."""
        self.device.faults()  # reports from before this session are not its own
        put = self._samples.put
        self._unsubscribe = [
            self.device.subscribe(lambda s: put((time.time(), s))),
            self.device.subscribe_faults(lambda _f: put((time.time(), None))),
        ]
        self.guard.progress()
        self.device.guard(self.guard)
        self._thread.start()

    def request(self, req: Request) -> Future[SessionState]:
        """Ask for a state change; the future gives the committed state (or the refusal)."""
        fut: Future[SessionState] = Future()
        self._requests.put((req, fut))
        return fut

    def estop(self, actor_user_id: int | None, who: str) -> tuple[Future[None], Future[Any]]:
        """Emergency stop now (device first), then abort; returns the device's answer and
        the committed abort."""
        self.estopped = True
        committed = self.request(Request("estop", actor_user_id, f"emergency stop by {who}"))
        return self.device.estop(), committed

    def status(self) -> LiveStatus:
        return LiveStatus(
            state=self.state,
            phase=self.phase,
            t_s=self.t_s,
            repetitions_completed=self.program.completed_repetitions,
            repetitions_prescribed=self.program.prescribed_repetitions,
            samples=self.samples,
            chunks_written=self.recorder.chunks_written,
            write_failures=self.recorder.write_failures,
        )

    def join(self, timeout_s: float | None = None) -> None:
        self._thread.join(timeout_s)

    # --- the control path (runner thread) ------------------------------------------------------

    def _run(self) -> None:
        try:
            last_sample = time.monotonic()
            while self.state not in TERMINAL:
                self.guard.progress()
                batch = []
                try:
                    batch.append(self._samples.get(timeout=WAKE_S))
                    while True:
                        batch.append(self._samples.get_nowait())
                except queue.Empty:
                    pass
                samples = [(w, s) for w, s in batch if s is not None]
                now = time.monotonic()
                if samples:
                    last_sample = now
                elif now - last_sample > self.link_silence_s:
                    self._finish(
                        SessionState.ABORTED,
                        f"no telemetry from the device for {self.link_silence_s:g} s",
                        None,
                        priority=EventPriority.ALARM,
                    )
                    break
                self._tick(samples)
        except Exception as err:  # a bug must still leave the device safe and the session ended
            log.exception("session %s runner failed", self.session_id)
            if self.state not in TERMINAL:
                self._finish(SessionState.ABORTED, f"service error: {err!r}", None,
                             priority=EventPriority.ALARM)  # fmt: skip
        finally:
            self.device.guard(None)
            for unsubscribe in self._unsubscribe:
                unsubscribe()
            self.program.close()
            self.ended.set()
            self.on_end(self)

    def _settle(self) -> None:
        """Before the end is recorded: keep recording (and showing) telemetry until a frame
        shows every finger of the session at PWM 0, at most :data:`SETTLE_MAX_S`, so the
        stored session and every viewer see the stop (an e-stop is handled before the
        board's next frame). A session that lost its link waits the whole bound."""
        deadline = time.monotonic() + SETTLE_MAX_S
        while time.monotonic() < deadline:
            self.guard.progress()
            try:
                wall, sample = self._samples.get(timeout=WAKE_S)
            except queue.Empty:
                continue
            if sample is None:
                continue
            try:
                self._record(wall, sample)
            except Exception:  # a failing recorder must not keep the end from being stored
                log.exception("session %s: a frame at the end was not recorded", self.session_id)
                return
            if all(sample.fingers[ch].raw.pwm == 0.0 for ch in self.channels.values()):
                return

    def _tick(self, batch: list[tuple[float, HostSample]]) -> None:
        """One wake-up: record ``batch`` (maybe empty), serve requests and faults, and step
        the program if telemetry arrived."""
        for wall, sample in batch:
            self._record(wall, sample)
        obs = self._last_obs
        self._handle_requests(obs)
        if self.state in TERMINAL:
            return
        self._handle_faults()
        if self.state in TERMINAL:
            return
        self._check_commands()
        if self.state in TERMINAL:
            return
        if batch and self.state is SessionState.RUNNING and len(obs) == len(self.fingers):
            self._apply(self.program.step(min(MAX_STEP_S, self._dt), obs))

    def _record(self, wall: float, sample: HostSample) -> None:
        """Store ``sample`` in the chunk being filled and publish it to the viewers."""
        if self._t0 is None:
            self._t0 = sample.host_time_s
        t = sample.host_time_s - self._t0
        self._dt, self.t_s = self._dt + max(0.0, t - self.t_s), t
        rows: list[Row] = []
        fingers: dict[str, Any] = {}
        for f in self.fingers:
            fs = sample.fingers[self.channels[f]]
            raw, pose = fs.raw, fs.pose
            q1 = pose.q1 if pose is not None else None
            q2 = pose.q2 if pose is not None else None
            self._last_obs[f] = Observation(raw.stroke_mm, raw.force_n, q1, q2)
            mcp = POSE_MISSING_RAD if q1 is None else q1
            pip = POSE_MISSING_RAD if q2 is None else q2
            rows.append((raw.stroke_mm, raw.q_B, raw.force_n, raw.pwm, raw.pwm_limit, mcp, pip,
                         raw.reference, float(raw.mode), float(raw.fault)))  # fmt: skip
            fingers[f.value] = {
                "stroke_mm": round(raw.stroke_mm, 3),
                "q_B_deg": round(math.degrees(raw.q_B), 3),
                "force_n": round(raw.force_n, 3),
                "pwm": round(raw.pwm, 4),
                "mcp_deg": None if q1 is None else round(math.degrees(q1), 3),
                "pip_deg": None if q2 is None else round(math.degrees(q2), 3),
                "reference": round(raw.reference, 3),
                "mode": raw.mode.name,
                "fault": raw.fault.name,
            }
        self.samples += 1
        self._buffer.add(t, rows)
        if self._buffer.span_s >= self.flush_s - 1e-9:
            self.recorder.chunk(*self._buffer.take())
        self.broadcaster.publish_telemetry(
            json.dumps(
                {
                    "type": "telemetry",
                    "t_s": round(t, 4),
                    "tick": sample.tick,
                    "wall_s": wall,
                    "state": self.state.value,
                    "phase": self.phase,
                    "repetitions": self.program.completed_repetitions,
                    "fingers": fingers,
                }
            )
        )

    def _apply(self, step: Step) -> None:
        self._dt = 0.0
        self.phase = step.phase
        if step.commands:
            self._send({self.channels[f]: c for f, c in step.commands.items()})
        for rep in step.repetitions:
            self._event(
                EventRecord(
                    EventKind.REPETITION,
                    f"repetition {rep.number} (set {rep.set_number})"
                    + (f" of the {rep.finger} finger" if rep.finger else ""),
                    t_s=self.t_s,
                    finger=rep.finger,
                    data={"number": rep.number, "set": rep.set_number},
                )
            )
        for note in step.notes:
            self._event(EventRecord(EventKind.ALARM, note, EventPriority.WARNING, self.t_s))
        if step.done:
            failure = self.program.failure
            if failure:
                self._finish(SessionState.ABORTED, failure, None, priority=EventPriority.ALARM)
            else:
                self._finish(SessionState.COMPLETED, "protocol completed", None)

    def _send(self, commands: Mapping[int, FingerCommand]) -> None:
        try:
            self._pending_cmds.append(self.device.command(commands))
        except Exception as err:  # not connected, or a value the wire cannot carry
            self._event(
                EventRecord(
                    EventKind.ALARM, f"command not sent: {err}", EventPriority.ALARM, self.t_s
                )  # fmt: skip
            )

    def _check_commands(self) -> None:
        still = []
        for fut in self._pending_cmds:
            if not fut.done():
                still.append(fut)
                continue
            err = fut.exception()
            if err is None:
                continue
            if isinstance(err, NackError) and err.reason != "REFUSED":
                self._finish(SessionState.ABORTED, f"the device refused a command: {err}", None,
                             priority=EventPriority.ALARM)  # fmt: skip
                return
            if not isinstance(err, NackError | LinkLostError):
                self._event(
                    EventRecord(
                        EventKind.ALARM,
                        f"command not acknowledged: {err}",
                        EventPriority.WARNING,
                        self.t_s,
                    )  # fmt: skip
                )
        self._pending_cmds = still

    def _handle_faults(self) -> None:
        for fault in self.device.faults():
            self._fault_event(fault)
            finger = self._finger_of(fault)
            trip = fault.code not in HOST_FAULTS and (fault.finger is None or finger is not None)
            if trip and self.state not in TERMINAL:
                where = f"the {finger} finger" if finger else "the board"
                self._finish(
                    SessionState.ABORTED,
                    f"device fault on {where}: {fault.code.name}: {fault.detail}",
                    None,
                    priority=EventPriority.ALARM,
                    idle=fault.code is not FaultCode.ESTOP,
                )

    def _finger_of(self, fault: DeviceFault) -> Finger | None:
        for f, ch in self.channels.items():
            if fault.finger == ch:
                return f
        return None

    def _fault_event(self, fault: DeviceFault) -> None:
        """A fault report as an alarm: on every viewer's stream at once (``alarm``, before
        the database has it), then stored as an event carrying the same ``alarm_id``."""
        finger = self._finger_of(fault)
        kind = EventKind.ALARM if fault.code is FaultCode.LINK_LOST else EventKind.FAULT
        self._alarms += 1
        record = EventRecord(
            kind,
            f"{fault.code.name}: {fault.detail}",
            EventPriority.ALARM,
            self.t_s,
            finger,
            {"code": fault.code.name, "from_device": fault.from_device,
             "board_channel": fault.finger, "alarm_id": self._alarms},
        )  # fmt: skip
        self.broadcaster.publish_event(
            json.dumps({"type": "alarm", "kind": kind.value, "priority": record.priority.value,
                        "finger": finger.value if finger else None, "t_s": self.t_s,
                        "message": record.message, "data": record.data,
                        "state": self.state.value})
        )  # fmt: skip
        self._event(record)

    def _handle_requests(self, obs: Mapping[Finger, Observation]) -> None:
        while True:
            try:
                req, fut = self._requests.get_nowait()
            except queue.Empty:
                return
            if self.state in TERMINAL:
                fut.set_exception(TransitionError(f"the session has already {self.state}"))
                continue
            try:
                self._serve(req, obs, fut)
            except TransitionError as err:
                fut.set_exception(err)

    def _serve(self, req: Request, obs: Mapping[Finger, Observation], fut: Future[Any]) -> None:
        s = SessionState
        if req.action == "pause":
            check_transition(self.state, s.PAUSED)
            self._send({self.channels[f]: c for f, c in self.program.hold(obs).items()})
            self.state = s.PAUSED
            self._chain(fut, self._state_event(s.PAUSED, "paused", req.actor_user_id))
        elif req.action == "resume":
            check_transition(self.state, s.RUNNING)
            self.program.resume(obs)
            self._dt = 0.0
            self.state = s.RUNNING
            self._chain(fut, self._state_event(s.RUNNING, "resumed", req.actor_user_id))
        elif req.action == "stop":
            check_transition(self.state, s.COMPLETED)
            note = req.reason or "stopped early"
            self._chain(fut, self._finish(s.COMPLETED, note, req.actor_user_id))
        elif req.action == "estop":
            self._event(
                EventRecord(EventKind.ESTOP, req.reason or "emergency stop",
                            EventPriority.ALARM, self.t_s, actor_user_id=req.actor_user_id)
            )  # fmt: skip
            self._chain(
                fut,
                self._finish(s.ABORTED, req.reason or "emergency stop", req.actor_user_id,
                             priority=EventPriority.ALARM, idle=False),
            )  # fmt: skip
        elif req.action == "abort":
            check_transition(self.state, s.ABORTED)
            self._chain(fut, self._finish(s.ABORTED, req.reason or "aborted", req.actor_user_id))
        else:
            raise TransitionError(f"unknown action {req.action!r}")

    def _finish(
        self,
        state: SessionState,
        reason: str,
        actor: int | None,
        *,
        priority: EventPriority = EventPriority.INFO,
        idle: bool = True,
    ) -> Future[Any]:
        """End the session: fingers IDLE (unless e-stopped), last chunk, terminal event."""
        if idle and not self.estopped:
            self._send({ch: FingerCommand(Mode.IDLE) for ch in self.channels.values()})
        self._settle()
        self.recorder.chunk(*self._buffer.take())
        self.state = state
        self.phase = "done"
        return self._state_event(state, reason, actor, priority=priority, reason=reason)

    def _state_event(
        self,
        state: SessionState,
        message: str,
        actor: int | None,
        *,
        priority: EventPriority = EventPriority.INFO,
        reason: str | None = None,
    ) -> Future[Any]:
        return self._event(
            EventRecord(EventKind.STATE, message, priority, self.t_s, None,
                        {"phase": self.phase, "repetitions": self.program.completed_repetitions},
                        actor, state, reason)
        )  # fmt: skip

    def _event(self, record: EventRecord) -> Future[Any]:
        return self.recorder.event(record)

    @staticmethod
    def _chain(target: Future[Any], source: Future[Any]) -> None:
        def done(f: Future[Any]) -> None:
            err = f.exception()
            if err is None:
                target.set_result(f.result())
            else:
                target.set_exception(err)

        source.add_done_callback(done)
