"""The DSP applies the configured load-cell offset (tare) before its supervisor and loops."""

import dataclasses

import pytest

from device.contract import LOAD_OFFSET_MAX_N, FaultCode, FingerConfig, Mode
from device.emulator import UserIntent
from device.emulator.firmware import ConfigError

from .conftest import make_twin, run_host

CFG = FingerConfig(finger="index", proximal_mm=50.0, middle_mm=30.0)


def test_configured_offset_is_subtracted_from_the_reading():
    plant, twin = make_twin(config=dataclasses.replace(CFG, load_offset_n=3.0))
    plant.inject(0, load_offset_n=3.0)
    run_host(twin, 0.5)
    assert twin.raw(0).force_n == pytest.approx(plant.state(0).force_n, abs=0.05)
    plant2, twin2 = make_twin(config=CFG)
    plant2.inject(0, load_offset_n=3.0)
    run_host(twin2, 0.5)
    assert twin2.raw(0).force_n == pytest.approx(plant2.state(0).force_n + 3.0, abs=0.05)


@pytest.mark.parametrize("offset", [LOAD_OFFSET_MAX_N + 0.01, -11.0, float("nan")])
def test_implausible_offset_is_refused_and_nothing_changes(offset):
    plant, twin = make_twin(config=CFG)
    with pytest.raises(ConfigError):
        twin.configure(0, dataclasses.replace(CFG, load_offset_n=offset))
    assert twin.configured(0)
    run_host(twin, 0.1)
    assert twin.raw(0).mode is Mode.IDLE and twin.drain_faults() == []


def _push_until_rail(offset_n):
    """The patient clenches (toward flexion) on a cell reading ``offset_n`` more than the truth."""
    plant, twin = make_twin(config=dataclasses.replace(CFG, load_offset_n=offset_n))
    plant.inject(0, load_offset_n=offset_n)
    run_host(twin, 0.3)
    plant.set_intent(0, UserIntent.forces([(0.3, 0.0, 0.0), (3.3, 30.0, 30.0)]))
    trace = []  # (fault, true force) each host period
    run_host(twin, 3.0, every=lambda tw: trace.append((tw.raw(0).fault, plant.state(0).force_n)))
    at_trip = next(f for code, f in trace if code is not FaultCode.NONE)
    return twin, at_trip


def test_saturated_cell_trips_the_force_limit_even_when_tared():
    """With +8 N tared, the reading saturates at 18 N read = 10 N true: the tared value never
    reaches the 18 N limit, so the DSP treats a reading at the rail as at the limit."""
    twin, true_at_trip = _push_until_rail(8.0)
    reports = twin.drain_faults()
    assert [r.code for r in reports] == [FaultCode.FORCE_LIMIT]
    assert "+18.00 N" in reports[0].detail
    assert twin.raw(0).mode is Mode.IDLE and twin.raw(0).pwm == 0.0
    # Tripped near 10 N true (the rail), long before the true force reached the 18 N limit.
    assert 9.0 < true_at_trip < 12.0
