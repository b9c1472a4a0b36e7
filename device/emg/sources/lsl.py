"""Lab Streaming Layer: an EMG inlet (any amplifier) and outlets that re-publish a session.

``pylsl`` loads the liblsl binary shipped in its wheel (or ``PYLSL_LIB``); if that fails the
source raises :class:`LslUnavailableError` with pylsl's reason. Inlet choices:

* the stream is resolved by ``name``, ``type`` or ``source_id`` within ``resolve_timeout_s``
  (none: :class:`StreamNotFoundError`);
* ``recover=False``: liblsl's silent recovery would hide a vanished outlet behind an empty
  stream forever; instead ``pull_chunk`` raises pylsl's ``LostError``, which becomes
  :class:`StreamLostError` and a safe stop;
* ``proc_clocksync``: liblsl maps the sender's stamps onto this machine's ``local_clock``
  (its clock-offset estimate follows drift between the machines); the remaining jitter and
  rate drift are removed by :mod:`device.emg.resample`. The offset between ``local_clock``
  and the session clock is measured at open, so stamps are on the session's clock.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from device.emg.errors import (
    EmgSourceError,
    LslUnavailableError,
    StreamLostError,
    StreamNotFoundError,
)
from device.emg.pipeline import Processed
from device.emg.stream import Clock, EmgChunk, EmgSource


def _pylsl() -> Any:
    try:
        import pylsl
    except (ImportError, RuntimeError, OSError) as exc:
        raise LslUnavailableError(f"pylsl cannot load liblsl here: {exc}") from exc
    return pylsl


class LslSource(EmgSource):
    """EMG from an LSL stream; give one of ``name``, ``stream_type`` or ``source_id``."""

    sample_clock = True

    def __init__(
        self,
        *,
        name: str | None = None,
        stream_type: str | None = None,
        source_id: str | None = None,
        resolve_timeout_s: float = 5.0,
        max_chunk: int = 1024,
        clock: Clock = time.monotonic,
    ) -> None:
        given = [(k, v) for k, v in (("name", name), ("type", stream_type),
                                     ("source_id", source_id)) if v is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of name, stream_type, source_id")
        self.prop, self.value = given[0]
        self.resolve_timeout_s = resolve_timeout_s
        self.max_chunk = max_chunk
        self._clock = clock
        self._inlet: Any = None
        self._offset = 0.0
        self._lost: type[Exception] = RuntimeError
        self.channels = 0
        self.nominal_rate_hz = 0.0

    def open(self) -> None:
        pylsl = _pylsl()
        found = pylsl.resolve_byprop(self.prop, self.value, 1, self.resolve_timeout_s)
        if not found:
            raise StreamNotFoundError(
                f"no LSL stream with {self.prop}={self.value!r} within "
                f"{self.resolve_timeout_s} s"
            )
        info = found[0]
        self.channels = int(info.channel_count())
        self.nominal_rate_hz = float(info.nominal_srate())
        if not self.nominal_rate_hz > 0:
            raise StreamNotFoundError(
                f"LSL stream {info.name()!r} has an irregular rate; EMG needs a nominal rate"
            )
        self._lost = pylsl.util.LostError
        self._inlet = pylsl.StreamInlet(
            info, max_buflen=30, recover=False, processing_flags=pylsl.proc_clocksync
        )
        try:
            self._inlet.open_stream(timeout=self.resolve_timeout_s)
            # The clock-sync post-processing needs a first offset estimate: without it the
            # first pull_chunk waits for one (0.64 s here), on the reader's control path.
            self._inlet.time_correction(timeout=self.resolve_timeout_s)
        except Exception as exc:  # noqa: BLE001 - pylsl TimeoutError / LostError
            raise StreamLostError(f"LSL stream {info.name()!r} did not open: {exc}") from exc
        self._offset = self._clock() - pylsl.local_clock()

    def read(self, timeout_s: float = 0.0) -> EmgChunk:
        if self._inlet is None:
            raise EmgSourceError("LSL source read before open()")
        try:
            data, stamps = self._inlet.pull_chunk(
                timeout=timeout_s, max_samples=self.max_chunk, min_samples=1, as_numpy=True
            )
        except self._lost as exc:
            raise StreamLostError(f"LSL stream {self.prop}={self.value!r} was lost") from exc
        if len(stamps) == 0:
            return EmgChunk.empty(self.channels, self.nominal_rate_hz)
        return EmgChunk(
            np.asarray(data, dtype=np.float64),
            np.asarray(stamps) + self._offset,
            self.channels,
            self.nominal_rate_hz,
        )

    def close(self) -> None:
        if self._inlet is not None:
            self._inlet.close_stream()
            self._inlet = None


class LslPublisher:
    """Re-publishes a session live: raw EMG, activations and references as LSL outlets.

    Stream names: ``{prefix}-emg`` (type ``EMG``, counts), ``{prefix}-activation`` (type
    ``Activation``, 0..1 index/middle/ring) and ``{prefix}-reference`` (type ``Position``,
    mm index/middle/ring/little). Stamps are converted back to ``local_clock``.
    """

    def __init__(
        self,
        channels: int,
        rate_hz: float,
        *,
        prefix: str = "exohand",
        clock: Clock = time.monotonic,
    ) -> None:
        pylsl = _pylsl()
        self._offset = clock() - pylsl.local_clock()

        def outlet(kind: str, stype: str, n: int) -> Any:
            info = pylsl.StreamInfo(
                f"{prefix}-{kind}", stype, n, rate_hz, pylsl.cf_float32, f"{prefix}-{kind}"
            )
            return pylsl.StreamOutlet(info)

        self.emg = outlet("emg", "EMG", channels)
        self.activation = outlet("activation", "Activation", 3)
        self.reference = outlet("reference", "Position", 4)

    def publish(self, raw: EmgChunk, processed: Processed) -> None:
        """Push a raw chunk and the steady-clock outputs it produced."""
        if len(raw):
            for x, t in zip(raw.samples, raw.timestamps - self._offset, strict=True):
                self.emg.push_sample(x.astype(np.float32), float(t))
        for a, r, t in zip(processed.activations, processed.references,
                           processed.times - self._offset, strict=True):
            self.activation.push_sample(a.astype(np.float32), float(t))
            self.reference.push_sample(r.astype(np.float32), float(t))
