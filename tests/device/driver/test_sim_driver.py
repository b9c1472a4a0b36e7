"""Driver behaviour over the simulated-time emulator: the same driver and codec as on a port."""

import math
import threading

import pytest

from device.contract import FaultCode, FingerCommand, Mode
from device.driver import SerialDevice
from device.emulator import protocol_sim
from device.emulator.assembly import build_link
from device.interface import (
    ConnectError,
    DeviceConfigError,
    LinkState,
    NackError,
    NotConnectedError,
)
from device.kinematics import tick_pose
from tests.device.driver.conftest import config, wait_for


def finger0(dev):
    sample = dev.latest()
    return None if sample is None else sample.fingers[0]


def test_handshake_reports_the_board(sim):
    _, dev = sim
    info = dev.info
    assert info.protocol == (1, 1)
    assert info.n_fingers == 1
    assert info.control_period_s == pytest.approx(0.001)
    assert info.telemetry_period_s == pytest.approx(0.05)
    assert info.watchdog_s == pytest.approx(0.25)
    assert dev.state is LinkState.CONNECTED


def test_position_command_moves_the_finger_and_pose_follows(sim):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    wait_for(dev, lambda: finger0(dev) is not None and finger0(dev).pose is not None)
    q1_open = finger0(dev).pose.q1
    dev.set_mode(0, Mode.POSITION, 30.0).result(timeout=10)
    wait_for(dev, lambda: abs(finger0(dev).raw.stroke_mm - 30.0) < 0.5, sim_s=5.0)
    f = finger0(dev)
    assert f.raw.mode is Mode.POSITION and f.raw.fault is FaultCode.NONE
    assert f.raw.reference == pytest.approx(30.0)
    # The host pose is the analytical FK of exactly the readings it received ...
    geom = dev._estimators[0].geometry
    expect = tick_pose(geom, f.raw.stroke_mm, f.raw.q_B)
    assert (f.pose.q1, f.pose.q2) == pytest.approx((expect.q1, expect.q2), abs=1e-12)
    # ... it flexed the finger, and it matches the plant's true pose within sensor noise.
    assert f.pose.q1 > q1_open + 0.3
    true = endpoint.link.twin.plant.state(0)
    assert f.pose.q1 == pytest.approx(true.q1, abs=0.05)
    assert f.pose.q2 == pytest.approx(true.q2, abs=0.1)


def test_samples_carry_device_time_in_telemetry_periods(sim):
    _, dev = sim
    dev.samples()
    wait_for(dev, lambda: len(dev._samples) >= 5)
    samples = dev.samples()
    ticks = [s.tick for s in samples]
    assert all(b - a == 50 for a, b in zip(ticks, ticks[1:], strict=False))
    assert samples[-1].device_time_s == pytest.approx(ticks[-1] * 0.001)
    assert samples[0].fingers[0].pose is None  # not configured yet
    assert samples[0].fingers[0].pose_error == "finger not configured"


def test_unencodable_values_are_refused_before_sending(sim):
    endpoint, dev = sim
    sent, t0 = dev.stats.frames_tx, dev.now()
    with pytest.raises(DeviceConfigError, match="stroke_max_mm"):
        from device.contract import FingerLimits

        dev.configure(0, config(limits=FingerLimits(stroke_max_mm=400.0)))
    with pytest.raises(DeviceConfigError, match="reference"):
        dev.set_mode(0, Mode.POSITION, 1e6)
    with pytest.raises(DeviceConfigError, match="finger index 3"):
        dev.set_mode(3, Mode.IDLE)
    # Only heartbeats (one per 0.05 s of the driver's clock) went out meanwhile.
    assert dev.stats.frames_tx - sent <= (dev.now() - t0) / 0.05 + 2
    assert not endpoint.link.twin.configured(0)


def test_board_refusals_come_back_as_nack_errors(sim):
    _, dev = sim
    from device.contract import FingerLimits

    with pytest.raises(NackError) as err:
        dev.set_mode(0, Mode.POSITION, 10.0).result(timeout=10)
    assert err.value.reason == "NOT_CONFIGURED"
    with pytest.raises(NackError) as err:  # encodable, but over the 18 N load-cell range
        dev.configure(0, config(limits=FingerLimits(force_max_n=30.0))).result(timeout=10)
    assert err.value.reason == "CONFIG_REJECTED"
    assert "force limit" in err.value.detail
    assert dev.configured() == {}  # a refused configuration is not used for the pose
    dev.configure(0, config()).result(timeout=10)
    with pytest.raises(NackError) as err:
        dev.set_mode(0, Mode.POSITION, 49.9 + 5).result(timeout=10)
    assert err.value.reason == "BAD_VALUE"
    assert dev.stats.nacks == 3


def test_estop_stops_the_moving_finger_and_latches(sim):
    _, dev = sim
    dev.configure(0, config()).result(timeout=10)
    dev.set_mode(0, Mode.POSITION, 45.0).result(timeout=10)
    wait_for(dev, lambda: finger0(dev).raw.stroke_mm > 10.0)
    assert finger0(dev).raw.pwm > 0.3  # moving
    dev.estop().result(timeout=10)
    wait_for(dev, lambda: finger0(dev).raw.fault is FaultCode.ESTOP)
    stopped = finger0(dev).raw
    assert stopped.pwm == 0.0 and stopped.mode is Mode.IDLE
    dev.sleep(1.0)
    after = finger0(dev).raw
    assert after.stroke_mm == pytest.approx(stopped.stroke_mm, abs=0.3)  # gearbox holds
    assert any(f.code is FaultCode.ESTOP and f.finger == 0 for f in dev.faults())
    with pytest.raises(NackError) as err:
        dev.set_mode(0, Mode.POSITION, 10.0).result(timeout=10)
    assert err.value.reason == "REFUSED"
    dev.clear_faults().result(timeout=10)
    dev.set_mode(0, Mode.POSITION, 10.0).result(timeout=10)
    wait_for(dev, lambda: abs(finger0(dev).raw.stroke_mm - 10.0) < 0.5)


def test_corrupt_and_dropped_board_frames_are_counted(sim):
    endpoint, dev = sim
    wait_for(dev, lambda: dev.stats.telemetry_rx >= 3)
    before = dev.stats
    endpoint.link.faults.tx.corrupt_next(5)
    endpoint.link.faults.tx.drop_next(4)
    wait_for(dev, lambda: endpoint.link.faults.tx.dropped == 4)
    wait_for(dev, lambda: dev.stats.telemetry_rx >= before.telemetry_rx + 3)
    after = dev.stats
    assert endpoint.link.faults.tx.corrupted == 5
    # Every damaged or dropped frame is a gap in the board's sequence numbers ...
    assert after.lost_frames - before.lost_frames == 9
    # ... a corrupted one is rejected by its CRC (or its header, if the flip hit it).
    rejected = (after.crc_errors - before.crc_errors) + (after.bad_headers - before.bad_headers)
    assert rejected >= 1
    assert after.malformed == 0
    assert dev.state is LinkState.CONNECTED  # nine frames are not a lost link


def test_corrupted_request_is_retransmitted_and_applied(sim):
    endpoint, dev = sim
    rx = endpoint.link.faults.rx
    rx.corrupt_rate = 1.0  # every host frame damaged, the CONFIGURE's first copy included
    pending = dev.configure(0, config())
    wait_for(dev, lambda: dev.stats.retransmits >= 1)
    assert not pending.done() and not endpoint.link.twin.configured(0)
    rx.corrupt_rate = 0.0
    pending.result(timeout=10)
    assert endpoint.link.twin.configured(0)
    board = endpoint.link.decoder.stats
    assert board.crc_errors + board.bad_headers >= 1 and rx.corrupted >= 1


def test_unplug_reports_link_lost_and_replug_recovers_in_process(sim):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    dev.set_mode(0, Mode.POSITION, 30.0).result(timeout=10)
    wait_for(dev, lambda: finger0(dev).raw.stroke_mm > 5.0)
    states, faults = [], []
    dev.subscribe_state(states.append)
    dev.subscribe_faults(faults.append)
    endpoint.unplug()
    wait_for(dev, lambda: dev.state is LinkState.LOST, sim_s=2.0)
    with pytest.raises(NotConnectedError):
        dev.set_mode(0, Mode.IDLE)
    dev.sleep(1.0)  # the cable stays out for a simulated second
    endpoint.replug()
    wait_for(dev, lambda: dev.state is LinkState.CONNECTED, sim_s=5.0)
    assert states[:2] == [LinkState.LOST, LinkState.CONNECTED]
    s = dev.stats
    assert (s.link_losses, s.reconnects) == (1, 1)
    assert any(f.code is FaultCode.LINK_LOST and not f.from_device for f in faults)
    # The board's watchdog stopped the finger while the host was away; its fault report was
    # sent into the pulled cable, so the driver reports the latched fault from telemetry.
    wait_for(dev, lambda: any(f.code is FaultCode.WATCHDOG for f in faults), sim_s=1.0)
    assert finger0(dev).raw.fault is FaultCode.WATCHDOG and finger0(dev).raw.pwm == 0.0
    # The configuration was re-sent; after clearing, commands work again: same process.
    assert 0 in dev.configured() and endpoint.link.twin.configured(0)
    dev.clear_faults(0).result(timeout=10)
    dev.set_mode(0, Mode.POSITION, 12.0).result(timeout=10)
    wait_for(dev, lambda: abs(finger0(dev).raw.stroke_mm - 12.0) < 0.5)


def test_a_board_reset_while_unplugged_gets_its_configuration_again(sim):
    endpoint, dev = sim
    dev.configure(0, config()).result(timeout=10)
    first_twin = endpoint.link.twin
    endpoint.unplug()
    endpoint.power_cycle(build_link(n_fingers=1, seed=4))
    assert not endpoint.link.twin.configured(0)
    endpoint.replug()
    wait_for(dev, lambda: dev.stats.reconnects == 1, sim_s=5.0)
    wait_for(dev, lambda: endpoint.link.twin.configured(0), sim_s=2.0)
    assert endpoint.link.twin is not first_twin
    dev.set_mode(0, Mode.POSITION, 8.0).result(timeout=10)
    wait_for(dev, lambda: abs(finger0(dev).raw.stroke_mm - 8.0) < 0.5)


def test_callbacks_get_every_frame_and_a_failing_callback_is_contained(sim):
    _, dev = sim
    got = []
    unsubscribe = dev.subscribe(got.append)
    dev.subscribe(lambda s: 1 / 0)
    wait_for(dev, lambda: len(got) >= 5)
    unsubscribe()
    dev.sleep(0.1)  # a delivery already under way when unsubscribing may still land
    n = len(got)
    dev.sleep(0.5)
    assert len(got) == n
    assert dev.stats.callback_errors >= 5
    assert dev.state is LinkState.CONNECTED


def test_bounded_buffer_drops_the_oldest_and_counts():
    endpoint = protocol_sim.SimEndpoint(build_link(n_fingers=1))
    url = protocol_sim.register("test-driver-buffer", endpoint)
    with SerialDevice(url, buffer_size=4) as dev:
        dev.connect(timeout_s=10)
        wait_for(dev, lambda: dev.stats.samples_dropped >= 3)
        samples = dev.samples()
        # The newest four (a fifth may arrive while draining), consecutive frames.
        assert 4 <= len(samples) <= 5
        assert all(b.tick - a.tick == 50 for a, b in zip(samples, samples[1:], strict=False))
    protocol_sim.unregister("test-driver-buffer")


def test_calls_before_connect_raise_not_connected():
    dev = SerialDevice("sim://never-opened")
    with pytest.raises(NotConnectedError):
        dev.set_mode(0, Mode.IDLE)
    with pytest.raises(NotConnectedError):
        dev.estop()


def test_a_port_without_a_board_is_a_connect_error(tmp_path):
    import os

    master, slave = os.openpty()  # a serial port nobody answers on
    try:
        dev = SerialDevice(os.ttyname(slave))
        with pytest.raises(ConnectError, match="no exohand board answered"):
            dev.connect(timeout_s=0.5)
        assert dev.state is LinkState.CLOSED
    finally:
        os.close(master)
        os.close(slave)
    with pytest.raises(ConnectError, match="cannot open"):
        SerialDevice(str(tmp_path / "no-such-port")).connect(timeout_s=0.5)


def test_connect_from_many_threads_never_blocks_on_io(sim):
    """Commands from several threads return futures at once; all are answered."""
    _, dev = sim
    dev.configure(0, config()).result(timeout=10)
    futures = []

    def worker(ref):
        futures.append(dev.command({0: FingerCommand(Mode.POSITION, ref)}))

    threads = [threading.Thread(target=worker, args=(5.0 + i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=5)
    for f in futures:
        f.result(timeout=10)
    assert len(futures) == 8
    assert not math.isnan(finger0(dev).raw.reference)
