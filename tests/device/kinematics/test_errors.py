"""Every error path raises a typed, explained exception; no NaN escapes."""

import dataclasses
import math

import numpy as np
import pytest

from device.kinematics import (
    AssemblyError,
    SensorRangeError,
    SingularConfigurationError,
    UnreachablePoseError,
    calibrate_proximal,
    forward_analytical,
    inverse_kinematics,
    tick_pose,
)
from device.kinematics.differential import jacobian


def test_stroke_outside_sensor_range(index):
    with pytest.raises(SensorRangeError, match="l_x_mm=51"):
        forward_analytical(index, 51.0, -2.0)
    with pytest.raises(SensorRangeError):
        forward_analytical(index, [1.0, -0.5], -2.0)
    with pytest.raises(SensorRangeError):
        tick_pose(index, 60.0, -2.0)


def test_non_finite_measurement(index):
    with pytest.raises(SensorRangeError):
        forward_analytical(index, math.nan, -2.0)


def test_linkage_cannot_assemble(index):
    # A joint-B angle far from the working range puts the actuator triangle out of reach.
    with pytest.raises(AssemblyError, match="cannot close"):
        forward_analytical(index, 10.0, 1.0)
    with pytest.raises(AssemblyError):
        tick_pose(index, 10.0, 1.0)


def test_pose_outside_reachable_set(index):
    with pytest.raises(UnreachablePoseError, match="q1_deg"):
        inverse_kinematics(index, np.radians(120.0), np.radians(120.0))
    with pytest.raises(UnreachablePoseError):
        inverse_kinematics(index, math.inf, 0.0)


def test_singular_configuration_is_reported(index, index_grid_state):
    """Slider pin I on the phalanx axis with zero travel: dq1 is undetermined."""
    s = index_grid_state
    state = dataclasses.replace(
        type(s)(**{f: getattr(s, f)[40, 40] for f in s.__dataclass_fields__}), c1=np.float64(0.0)
    )
    with pytest.raises(SingularConfigurationError, match="singular"):
        jacobian(dataclasses.replace(index, h1=0.0), state)


def test_calibration_refuses_impossible_stop(index, index_grid_state):
    s = index_grid_state
    with pytest.raises(AssemblyError, match="slider 2"):
        calibrate_proximal(index, s.l_x[40, 40], s.q_B[40, 40], c2=500.0)


def test_a_large_batch_is_computed_in_blocks_with_the_same_result_and_whole_batch_errors(
    index, index_grid_state
):
    """Blocks of the batch give the one-pass answer exactly; an assembly failure in a later
    block names the sample's index in the whole batch and the count over the whole batch."""
    s = index_grid_state  # 81 x 91 = 7371 samples, two blocks of 4096
    one_pass = forward_analytical(index, s.l_x, s.q_B, block=s.l_x.size)
    blocked = forward_analytical(index, s.l_x, s.q_B, block=4096)
    for name in one_pass.__dataclass_fields__:
        assert getattr(blocked, name).shape == (81, 91)
        np.testing.assert_array_equal(getattr(blocked, name), getattr(one_pass, name))
    np.testing.assert_allclose(blocked.q1, np.radians(np.arange(81.0))[:, None] + 0 * s.q1,
                               atol=1e-9)  # fmt: skip
    q_B = s.q_B.ravel().copy()
    q_B[[5000, 6000]] = 1.0  # out of the working range: the actuator triangle cannot close
    with pytest.raises(AssemblyError, match=r"sample 5000 \(.*2 of 7371 samples affected"):
        forward_analytical(index, s.l_x.ravel(), q_B, block=4096)
