"""Per-channel EMG signal quality over the last window, for the live view.

Fed with every raw chunk a :class:`~device.emg.session.MirroredSession` reads (it is the
session's ``publisher``), it keeps the last ``window_s`` of samples and, every
``period_s`` of source time (2 Hz by default), reports per channel, in the source's units
(counts for the Myo armband):

* ``rms``: RMS about the window mean (the signal's AC part), and ``offset``: the mean;
* ``clipped_share``: share of samples piled up on the window's extreme values (a
  saturated amplifier or ADC holds its rail, so over twice as many samples sit on the extreme as in
  the tenth of the range next to it; a clean, even coarsely quantised, signal thins out
  toward its extremes); with ``full_scale`` known, samples at or beyond it count;
* ``line_share``: share of the AC power within +/- 2 Hz of 50 Hz and of 60 Hz (mains
  pick-up of a loose electrode), where the sampling rate resolves it;
* ``flags``: ``flat`` (constant, or RMS under ``flat_ratio`` x the median channel's: a dead
  or unplugged electrode), ``saturated`` (``clipped_share`` above ``clip_limit``),
  ``line_noise`` (``line_share`` above ``line_limit``). Thresholds are assumptions
  (docs/emg.md).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from device.emg.stream import EmgChunk

LINE_HZ = (50.0, 60.0)
LINE_BAND_HZ = 2.0


@dataclass(frozen=True)
class ChannelQuality:
    """One channel's figures over the window (source units; shares in 0..1)."""

    channel: int
    rms: float
    offset: float
    clipped_share: float
    line_share: float | None  # None: the sampling rate cannot resolve mains frequencies
    flags: tuple[str, ...]

    def to_dict(self) -> dict[str, object]:
        return {
            "channel": self.channel,
            "rms": round(self.rms, 3),
            "offset": round(self.offset, 3),
            "clipped_share": round(self.clipped_share, 4),
            "line_share": None if self.line_share is None else round(self.line_share, 4),
            "flags": list(self.flags),
            "ok": not self.flags,
        }


def _clipped(x: np.ndarray, full_scale: float | None) -> np.ndarray:
    """Share of samples on a rail, per channel (module doc)."""
    n = x.shape[0]
    if full_scale is not None:
        return (np.abs(x) >= full_scale).mean(axis=0)
    hi, lo = x.max(axis=0), x.min(axis=0)
    # the band next to the extreme: a tenth of the range, and at least the next level of a
    # quantised signal (its smallest step between distinct values)
    steps = [np.diff(np.unique(x[:, ch])) for ch in range(x.shape[1])]
    quantum = np.array([d.min() if d.size else 0.0 for d in steps])
    band = np.maximum(0.1 * (hi - lo), 1.5 * quantum)
    at_hi, at_lo = (x == hi).sum(axis=0), (x == lo).sum(axis=0)
    near_hi = ((x < hi) & (x >= hi - band)).sum(axis=0)
    near_lo = ((x > lo) & (x <= lo + band)).sum(axis=0)
    # a rail piles samples up on the extreme, over twice as many as in the band next to it;
    # a clean (even coarsely quantised) signal thins out toward its extremes
    on_rail = np.where(at_hi > 2 * near_hi + 1, at_hi, 0)
    on_rail = on_rail + np.where(at_lo > 2 * near_lo + 1, at_lo, 0)
    return np.minimum(on_rail, n) / n


def _line_share(ac: np.ndarray, rate_hz: float) -> np.ndarray | None:
    """Share of the AC power near 50 and 60 Hz per channel (None if unresolvable)."""
    n = ac.shape[0]
    if rate_hz / 2.0 <= max(LINE_HZ) + LINE_BAND_HZ or n < 8:
        return None
    power = np.abs(np.fft.rfft(ac * np.hanning(n)[:, None], axis=0)) ** 2
    freqs = np.fft.rfftfreq(n, 1.0 / rate_hz)
    band = np.zeros(freqs.shape, dtype=bool)
    for f in LINE_HZ:
        band |= np.abs(freqs - f) <= LINE_BAND_HZ
    total = power[1:].sum(axis=0)
    return np.where(total > 0, power[band].sum(axis=0) / np.maximum(total, 1e-300), 0.0)


def channel_quality(
    samples: np.ndarray,
    rate_hz: float,
    full_scale: float | None = None,
    flat_ratio: float = 0.1,
    clip_limit: float = 0.05,
    line_limit: float = 0.5,
) -> list[ChannelQuality]:
    """The figures and flags of every channel of ``samples`` (n, channels)."""
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError("samples must be a non-empty (n, channels) array")
    offset = x.mean(axis=0)
    ac = x - offset
    rms = np.sqrt((ac**2).mean(axis=0))
    constant = np.ptp(x, axis=0) == 0
    median = float(np.median(rms))
    clipped = _clipped(x, full_scale)
    line = _line_share(ac, rate_hz)
    out = []
    for ch in range(x.shape[1]):
        flags = []
        if constant[ch] or rms[ch] < flat_ratio * median:
            flags.append("flat")
        elif clipped[ch] > clip_limit:
            flags.append("saturated")
        if line is not None and not constant[ch] and line[ch] > line_limit:
            flags.append("line_noise")
        out.append(ChannelQuality(
            ch, float(rms[ch]), float(offset[ch]), float(clipped[ch]),
            None if line is None else float(line[ch]), tuple(flags),
        ))  # fmt: skip
    return out


class QualityMonitor:
    """A :class:`~device.emg.session.Publisher` that reports :func:`channel_quality` of the
    last ``window_s`` every ``period_s`` of source time to ``emit`` (a JSON-ready dict)."""

    def __init__(
        self,
        emit: Callable[[dict[str, object]], None] | None = None,
        window_s: float = 1.0,
        period_s: float = 0.5,
        full_scale: float | None = None,
    ) -> None:
        self.emit = emit
        self.window_s, self.period_s, self.full_scale = window_s, period_s, full_scale
        self._chunks: deque[EmgChunk] = deque()
        self._next_t: float | None = None
        self.last: dict[str, object] | None = None

    def publish(self, raw: EmgChunk, processed: object = None) -> None:
        """Take one raw chunk; report when a period of source time has passed."""
        if len(raw) == 0:
            return
        self._chunks.append(raw)
        t_end = float(raw.timestamps[-1])
        while self._chunks and float(self._chunks[0].timestamps[-1]) < t_end - self.window_s:
            self._chunks.popleft()
        if self._next_t is None:
            self._next_t = float(self._chunks[0].timestamps[0]) + self.period_s
        if t_end < self._next_t - 1e-9:
            return
        self._next_t += self.period_s  # on a fixed schedule; after a gap, from now
        if self._next_t <= t_end:
            self._next_t = t_end + self.period_s
        t = np.concatenate([c.timestamps for c in self._chunks])
        rate = raw.nominal_rate_hz
        x = np.concatenate([c.samples for c in self._chunks])[
            t > t_end - self.window_s + 0.5 / rate  # half a period: clear of rounding
        ]
        report = {
            "type": "emg_quality",
            "source_t_s": round(t_end, 3),
            "window_s": self.window_s,
            "rate_hz": rate,
            "samples": int(x.shape[0]),
            "channels": [q.to_dict() for q in channel_quality(x, rate, self.full_scale)],
        }
        self.last = report
        if self.emit is not None:
            self.emit(report)
