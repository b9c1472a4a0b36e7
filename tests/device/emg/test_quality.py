"""Per-channel EMG quality: a dead, a saturated and a mains-polluted channel are flagged as
such; clean synthetic forearm EMG (quantised Myo counts, at rest and flexing) is not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from device.emg.quality import QualityMonitor, channel_quality
from device.emg.sources.synthetic import Flexion, SyntheticConfig, generate
from device.emg.stream import EmgChunk

RATE = 200.0


def forearm(seed: int = 7, seconds: float = 14.0) -> np.ndarray:
    """8-channel Myo-like EMG (counts): rest, the index and middle fingers flexed."""
    schedule = [Flexion("index", 1.0, 2.5), Flexion("middle", 7.5, 2.5)]
    return generate(SyntheticConfig(seed=seed), schedule, seconds).recording.samples


def windows(x: np.ndarray):  # noqa: ANN201 - generator of per-channel reports
    for i in range(0, len(x) - 200, 100):
        yield channel_quality(x[i : i + 200], RATE)


@pytest.mark.parametrize("seed", [1, 4, 7, 10])
def test_clean_emg_raises_no_flag(seed):
    for report in windows(forearm(seed)):
        assert [q.flags for q in report] == [()] * 8
        assert all(q.rms > 0.5 and q.clipped_share < 0.05 for q in report)


def test_a_dead_a_saturated_and_a_mains_polluted_channel_are_named():
    x = forearm()
    x[:, 2] = 0.0  # electrode off: the amplifier reads a constant
    x[:, 5] = np.clip(50.0 * x[:, 5] + 60.0, -128.0, 127.0)  # gain far too high: on the rail
    t = np.arange(len(x)) / RATE
    x[:, 6] += np.round(40.0 * np.sin(2 * math.pi * 50.0 * t))  # mains pick-up
    for report in windows(x):
        flags = {q.channel: q.flags for q in report}
        assert flags == {0: (), 1: (), 2: ("flat",), 3: (), 4: (), 5: ("saturated",),
                         6: ("line_noise",), 7: ()}  # fmt: skip
        assert report[2].rms == 0.0 and report[5].clipped_share > 0.05
        assert report[6].line_share > 0.5


def test_with_the_full_scale_known_samples_at_it_count_as_clipped():
    x = np.array([[127.0, 3.0], [127.0, -2.0], [0.0, 1.0], [-128.0, 0.0]])
    q = channel_quality(x, RATE, full_scale=127.0)
    assert q[0].clipped_share == pytest.approx(0.75) and q[1].clipped_share == 0.0
    assert q[0].line_share is None  # 4 samples resolve no mains frequency


def test_below_125_hz_sampling_no_mains_share_is_claimed():
    x = forearm()[:100]
    assert all(q.line_share is None for q in channel_quality(x, 100.0))


def test_the_monitor_reports_the_last_second_twice_a_second_of_source_time():
    x = forearm(seconds=5.0)
    x[:, 3] = 7.0
    reports = []
    mon = QualityMonitor(reports.append)
    for i in range(0, 1000, 20):  # 4.95 s of 0.1 s chunks, as a 200 Hz source delivers
        mon.publish(EmgChunk(x[i : i + 20], np.arange(i, i + 20) / RATE, 8, RATE))
    assert 9 <= len(reports) <= 10
    times = [r["source_t_s"] for r in reports]
    assert all(0.45 <= b - a <= 0.55 for a, b in zip(times, times[1:], strict=False))
    last = reports[-1]
    assert last["type"] == "emg_quality" and last["samples"] == 200 and last["rate_hz"] == RATE
    assert last["channels"][3]["flags"] == ["flat"] and last["channels"][3]["ok"] is False
    assert all(c["ok"] for k, c in enumerate(last["channels"]) if k != 3)
    mon.publish(EmgChunk.empty(8, RATE))  # nothing arrived: no report
    assert len(reports) == len(times)
