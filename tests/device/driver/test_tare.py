"""Load-cell tare at session start (docs/safety.md "Load-cell tare"), over the emulated board.

The plant's load cell reads the true interaction force plus an injected offset; the tare
must measure that offset at rest, hand it to the DSP, and the DSP's force loop must then
render the commanded force. Without a working tare the same force command squeezes the
finger by the offset (3 N and 8 N are the offsets the supervisor cannot detect on the index).
"""

import statistics

import pytest

from device.contract import FaultCode, FingerRaw, Mode
from device.driver import tare
from device.emulator import UserIntent
from device.interface import DeviceConfigError, TareError
from tests.device.driver.conftest import config, wait_for

# The load-cell chain resolves 36 N / 4095 = 0.009 N per ADC code with about 0.02 N of
# noise; a tare over ten frames and a one-second average are good to this (N).
CELL_ACCURACY_N = 0.05


def _plant(endpoint):
    return endpoint.link.twin.plant


def _pass(dev, seconds):
    """Let ``seconds`` of the driver's clock pass while the driver keeps the link (heartbeats):
    over sim:// a single long ``dev.sleep`` would run the twin past the board's watchdog."""
    t_end = dev.now() + seconds
    wait_for(dev, lambda: dev.now() >= t_end, sim_s=seconds + 1.0)


def _hold_force(dev, endpoint, reference_n, settle_s=4.0, average_s=1.0):
    """Command FORCE ``reference_n``; mean (true, measured) force over ``average_s``."""
    dev.set_mode(0, Mode.FORCE, reference_n).result(timeout=10)
    _pass(dev, settle_s)
    true, measured = [], []
    t_end = dev.now() + average_s
    while dev.now() < t_end:
        _pass(dev, 0.05)
        true.append(_plant(endpoint).state(0).force_n)
        measured.append(dev.latest().fingers[0].raw.force_n)
    dev.set_mode(0, Mode.IDLE).result(timeout=10)
    return statistics.fmean(true), statistics.fmean(measured)


@pytest.mark.parametrize("offset_n", [3.0, 8.0])
def test_tared_board_renders_the_commanded_force(sim, offset_n):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    _plant(endpoint).inject(0, load_offset_n=offset_n)
    dev.sleep(0.2)
    results = dev.tare()
    r = results[0]
    assert r.offset_n == pytest.approx(offset_n, abs=CELL_ACCURACY_N)
    assert r.samples >= 8 and r.std_n < 0.1
    assert dev.configured()[0].load_offset_n == pytest.approx(offset_n, abs=CELL_ACCURACY_N)
    # At rest the tared telemetry reads zero.
    dev.sleep(0.2)
    assert abs(dev.latest().fingers[0].raw.force_n) < 0.1
    # The device pushes the relaxed finger into flexion with 2 N (the finger resists: F_m < 0).
    reference = -2.0
    true, measured = _hold_force(dev, endpoint, reference)
    assert measured == pytest.approx(true, abs=CELL_ACCURACY_N)  # tared reading is the truth
    deadband = config().force.deadband_n  # the force PI's steady error band
    assert abs(true - reference) <= deadband + CELL_ACCURACY_N
    assert [f for f in dev.faults() if f.code is not FaultCode.LINK_LOST] == []


def test_untared_board_squeezes_by_the_offset(sim):
    """The failure the tare removes: the same command without it is off by the offset."""
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    _plant(endpoint).inject(0, load_offset_n=8.0)
    true, measured = _hold_force(dev, endpoint, -2.0)
    assert true == pytest.approx(measured - 8.0, abs=CELL_ACCURACY_N)  # the reading lies
    assert true < -2.0 - 5.0  # and the loop squeezes the finger by about the offset


def test_retare_adds_to_the_configured_offset(sim):
    endpoint, dev = sim
    dev.configure(0, config(load_offset_n=1.0)).result(timeout=10)
    _plant(endpoint).inject(0, load_offset_n=-4.0)
    r = dev.tare()[0]
    assert r.change_n == pytest.approx(-5.0, abs=CELL_ACCURACY_N)
    assert r.offset_n == pytest.approx(-4.0, abs=CELL_ACCURACY_N)


def _refused(dev, endpoint, words):
    with pytest.raises(TareError, match=words) as err:
        dev.tare()
    assert err.value.finger == 0
    # Nothing applied, the finger safe: IDLE, no drive, the old offset still configured.
    assert dev.configured()[0].load_offset_n == 0.0
    dev.sleep(0.1)
    raw = dev.latest().fingers[0].raw
    assert raw.mode is Mode.IDLE and raw.pwm == 0.0
    return err.value


def test_offset_beyond_the_bound_is_refused(sim):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    _plant(endpoint).inject(0, load_offset_n=12.0)
    err = _refused(dev, endpoint, "beyond the")
    assert "reads +1" in err.reason and "+/-10 N" in err.reason


def test_unstable_reading_is_refused(sim):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    dev.set_mode(0, Mode.POSITION, 15.0).result(timeout=10)  # away from the open stop
    _pass(dev, 2.0)
    t0 = endpoint.link.twin.time_s
    # The patient is not relaxed: pushes of +/-1 N on the proximal phalanx, 5 per second.
    zigzag = [(t0 + 0.1 * k, 1.0 if k % 2 else -1.0, 0.0) for k in range(60)]
    _plant(endpoint).set_intent(0, UserIntent.forces(zigzag))
    err = _refused(dev, endpoint, "unstable")
    assert "spread" in err.reason


def test_latched_fault_is_refused(sim):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    dev.estop().result(timeout=10)
    dev.sleep(0.1)
    _refused(dev, endpoint, "ESTOP latched")


def test_unconfigured_finger_and_bad_parameters_are_refused(sim):
    _, dev = sim
    with pytest.raises(TareError, match="no configured finger"):
        dev.tare()
    with pytest.raises(TareError, match="not configured"):
        dev.tare([0])
    dev.configure(0, config()).result(timeout=10)
    with pytest.raises(DeviceConfigError, match="offset bound"):
        dev.tare(max_offset_n=15.0)  # the board refuses more than 10 N
    with pytest.raises(DeviceConfigError, match="duration"):
        dev.tare(duration_s=0.0)


def test_too_few_frames_are_refused():
    raw = FingerRaw(0.0, -2.0, 0.5, 0.0, 0.0, Mode.IDLE, FaultCode.NONE, 0.9)
    with pytest.raises(TareError, match="only 5 telemetry frames"):
        tare.evaluate(0, [raw] * 5, 0.0, 10, 0.1, 10.0)
    assert tare.evaluate(0, [raw] * 10, 0.25, 10, 0.1, 10.0).offset_n == pytest.approx(0.75)
    driven = raw.__class__(**{**raw.__dict__, "mode": Mode.POSITION, "pwm": 0.2})
    with pytest.raises(TareError, match="not at rest"):
        tare.evaluate(0, [raw] * 9 + [driven], 0.0, 10, 0.1, 10.0)


def test_first_tare_waits_for_telemetry(sim):
    """The tare never averages frames sampled before its IDLE command took effect."""
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    dev.set_mode(0, Mode.POSITION, 10.0).result(timeout=10)
    wait_for(dev, lambda: dev.latest().fingers[0].raw.mode is Mode.POSITION)
    r = dev.tare()[0]  # sets IDLE itself, then measures
    assert abs(r.offset_n) < 0.5


def test_emergency_stop_during_the_tare_is_never_cleared_by_it(sim, monkeypatch):
    """Configuring resets a finger; the tare must not send its offset across an e-stop."""
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    real = tare.evaluate

    def estop_then_evaluate(*args, **kw):
        dev.estop()  # another thread presses the e-stop after the window was measured
        return real(*args, **kw)

    monkeypatch.setattr(tare, "evaluate", estop_then_evaluate)
    with pytest.raises(TareError, match="emergency stop during the tare"):
        dev.tare()
    wait_for(dev, lambda: dev.latest().fingers[0].raw.fault is FaultCode.ESTOP)
    _pass(dev, 0.3)
    assert dev.latest().fingers[0].raw.fault is FaultCode.ESTOP  # still latched
    assert dev.configured()[0].load_offset_n == 0.0
