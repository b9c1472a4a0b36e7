"""EMG-mirrored exercise: :class:`device.emg.session.MirroredSession` inside a session runner.

The patient's stored EMG calibration (``device.emg`` format) and the protocol's gain, fingers
and stroke cap build the pipeline; the session's EMG source is the configured one (the
synthetic armband by default, :func:`synthetic_source_for`). The mirrored session sends its
position references through :class:`CollectingPort`, which hands them to the runner instead
of a device, so the runner stays the only writer to the device.

Signal quality: every raw chunk also goes to a :class:`device.emg.quality.QualityMonitor`
(the mirrored session's publisher), which reports each channel's RMS, offset, clipped and
mains share and its flags (flat, saturated, line noise) over the last second, twice a
second; :meth:`EmgProgram.attach_stream` sends those reports to the session's viewers
(``{"type": "emg_quality", ...}`` on the WebSocket stream, droppable like telemetry).

Gain (assumption, ``docs/service-design.md``): it scales the finger activations, realised
through the mapper's dead zone and full-activation points (both divided by the gain; full
activation is capped at 1, so a gain below 1 cannot slow the finger beyond that).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import replace

from app.db.enums import Finger
from app.protocols.params import EmgMirroredProtocol
from app.sessions.programs import Excursions, Observation, Program, Repetition, Step
from device.contract import FINGER_IDS, FaultCode, FingerCommand, FingerLimits, FingerRaw, Mode
from device.emg.calibration import Calibration
from device.emg.mapping import ACTIVATION_SOURCE, MappingSettings
from device.emg.pipeline import EmgPipeline
from device.emg.quality import QualityMonitor
from device.emg.session import MirroredSession, SessionState
from device.emg.sources.synthetic import (
    CALIBRATED_FINGERS,
    Flexion,
    SyntheticConfig,
    generate,
    synthetic_source,
)
from device.emg.stream import EmgSource

HOLD_S, REST_S = 3.0, 3.0  # the synthetic healthy hand: each followed finger flexed in turn


class CollectingPort:
    """A :class:`device.emg.session.FingerPort` that keeps the commands for the runner."""

    def __init__(self, fingers: tuple[Finger, ...]) -> None:
        self.fingers = fingers
        self.raw: dict[str, FingerRaw] = {}
        self.commands: dict[Finger, FingerCommand] = {}

    def command(self, commands: Mapping[str, FingerCommand]) -> None:
        for name, cmd in commands.items():
            if name in self.fingers:
                self.commands[Finger(name)] = cmd

    def telemetry(self) -> Mapping[str, FingerRaw]:
        return self.raw

    def observe(self, obs: Mapping[Finger, Observation]) -> None:
        self.raw = {
            f.value: FingerRaw(o.stroke_mm, 0.0, o.force_n, 0.0, o.stroke_mm, Mode.POSITION,
                               FaultCode.NONE, 1.0)
            for f, o in obs.items()
        }  # fmt: skip

    def take(self) -> dict[Finger, FingerCommand]:
        out, self.commands = self.commands, {}
        return out


def mapping_for_gain(gain: float) -> MappingSettings:
    """Mapper settings equivalent to multiplying the activations by ``gain`` (module doc)."""
    base = MappingSettings()
    full = min(1.0, base.full_activation / gain)
    return replace(
        base, full_activation=full, rest_dead_zone=min(base.rest_dead_zone / gain, 0.9 * full)
    )


def synthetic_source_for(
    fingers: tuple[Finger, ...],
    duration_s: float,
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    seed: int = 0,
) -> EmgSource:
    """A synthetic armband whose healthy hand flexes each followed finger in turn."""
    calibrated = []
    for f in fingers:
        name = CALIBRATED_FINGERS[ACTIVATION_SOURCE[f.value]]
        if name not in calibrated:
            calibrated.append(name)
    flexions, t = [], 1.0
    while t < duration_s:
        for name in calibrated:
            fx = Flexion(name, t, HOLD_S)
            flexions.append(fx)
            t = fx.end_s + REST_S
    signal = generate(SyntheticConfig(seed=seed), flexions, duration_s + 1.0)
    return synthetic_source(signal, clock=clock, sleep=sleep)


def emg_source(
    spec: str,
    fingers: tuple[Finger, ...],
    duration_s: float,
    channels: int,
    clock: Callable[[], float],
    sleep: Callable[[float], None],
    seed: int = 0,
) -> EmgSource:
    """The EMG source named by the service setting ``spec``: ``synthetic`` (default),
    ``myo`` or ``myo:MAC``, ``lsl:STREAM_NAME``, ``replay:PATH`` (a recording file)."""
    kind, _, arg = spec.partition(":")
    if kind == "synthetic":
        return synthetic_source_for(fingers, duration_s, clock, sleep, seed)
    if kind == "myo":
        from device.emg.sources.myo import MyoSource

        return MyoSource(arg or None, clock=clock)
    if kind == "lsl" and arg:
        from device.emg.sources.lsl import LslSource

        return LslSource(name=arg, clock=clock)
    if kind == "replay" and arg:
        from device.emg.sources.replay import ReplaySource

        return ReplaySource(arg, channels=channels, clock=clock, sleep=sleep)
    raise ValueError(f"EMG source {spec!r}: expected synthetic, myo[:MAC], lsl:NAME or replay:PATH")


class EmgProgram(Program):
    """The mirrored session for ``duration_s``; every flexion past mid-range is counted."""

    kind = "emg_mirrored"

    def __init__(
        self,
        p: EmgMirroredProtocol,
        limits: Mapping[Finger, FingerLimits],
        calibration: Calibration,
        source: EmgSource,
        clock: Callable[[], float],
    ) -> None:
        fingers = tuple(f for f in Finger if f in p.fingers)
        super().__init__(fingers, limits)
        self.phase = "exercise"
        self.duration_s = p.duration_s
        self.elapsed_s = 0.0
        capped = {
            f: lim if p.max_stroke_mm is None else replace(
                lim, stroke_max_mm=min(lim.stroke_max_mm, p.max_stroke_mm))
            for f, lim in limits.items()
        }  # fmt: skip
        mapper_limits = {name: capped.get(Finger(name), FingerLimits()) for name in FINGER_IDS}
        self.mapper_limits = capped
        self.port = CollectingPort(fingers)
        self.quality = QualityMonitor()
        self.session = MirroredSession(
            source,
            EmgPipeline(calibration, mapper_limits, mapping=mapping_for_gain(p.gain)),
            self.port,
            clock=clock,
            publisher=self.quality,
        )
        self.counters = {f: Excursions() for f in fingers}
        self.movements = 0

    def attach_stream(self, publish: Callable[[str], None]) -> None:
        """Send the per-channel quality reports (2 Hz) to ``publish`` as JSON text, with
        the session time ``t_s`` (s) of the report."""

        def emit(report: dict[str, object]) -> None:
            publish(json.dumps({**report, "t_s": round(self.elapsed_s, 3)}))

        self.quality.emit = emit

    @property
    def prescribed_repetitions(self) -> None:
        return None

    @property
    def completed_repetitions(self) -> int:
        return self.movements

    @property
    def failure(self) -> str | None:
        fault = self.session.fault
        return None if fault is None else f"EMG: {type(fault).__name__}: {fault}"

    def step(self, dt: float, obs: Mapping[Finger, Observation]) -> Step:
        self.port.observe(obs)
        if self.session.state is SessionState.READY:
            self.session.start()
        elif self.session.state is not SessionState.STOPPED:
            self.elapsed_s += dt
            if self.elapsed_s >= self.duration_s:
                self.session.stop()
            else:
                self.session.step(0.0)
        out = Step(self.port.take(), self.phase)
        for f in self.fingers:
            lim = self.mapper_limits[f]
            span = lim.stroke_max_mm - lim.stroke_min_mm
            s = obs[f].stroke_mm - lim.stroke_min_mm
            if self.counters[f].update(s >= 0.5 * span, s <= 0.25 * span):
                self.movements += 1
                out.repetitions.append(Repetition(self.movements, 1, f))
        if self.session.state is SessionState.STOPPED:
            self.phase = out.phase = "done"
            out.done = True
            if self.failure:
                out.notes.append(self.failure)
        return out

    def hold(self, obs: Mapping[Finger, Observation]) -> dict[Finger, FingerCommand]:
        self.port.observe(obs)
        if self.session.state in (SessionState.RUNNING, SessionState.HOLDING):
            self.session.pause()
        held = self.port.take()
        return held or super().hold(obs)

    def resume(self, obs: Mapping[Finger, Observation]) -> None:
        self.port.observe(obs)
        if self.session.state is SessionState.PAUSED:
            self.session.resume()

    def close(self) -> None:
        self.session.stop()
