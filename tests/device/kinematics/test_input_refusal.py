"""Issue 11: the public kinematics functions refuse bad input with the layer's typed error,
naming the input and, for a range, the valid range (mm, rad, N, N*mm); no NaN, no pose for an
impossible stroke, no length for an impossible stop, no torque for an unknown force."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from device.kinematics import (
    AssemblyError,
    InvalidInputError,
    KinematicsError,
    SensorRangeError,
    SingularConfigurationError,
    UnreachablePoseError,
    calibrate_numerical,
    calibrate_proximal,
    forward_analytical,
    forward_numerical,
    forward_numerical_scipy,
    grasp_stability,
    inverse_kinematics,
    jacobian,
    joint_torques,
    loop_residuals,
    split_jacobian,
)
from device.kinematics.loops import loop_jacobians
from device.kinematics.workspace import solve_grid, workspace_coverage

NON_FINITE = (math.nan, math.inf, -math.inf)
# Strokes outside the L16's 0..50 mm travel (eq:opt), well clear of the 1e-9 mm tolerance.
OUT_OF_TRAVEL = st.one_of(
    st.floats(min_value=50.001, max_value=1e6), st.floats(min_value=-1e6, max_value=-0.001)
)
NEGATIVE_MM = st.floats(max_value=-0.001, min_value=-1e6)
SETTINGS = settings(deadline=None, max_examples=40)  # timing is not the property


@pytest.fixture(scope="module")
def reading(index_grid_state):
    """Stroke (mm), joint-B angle (rad), slider 2 (mm) at MCP 40 / PIP 40 deg."""
    s = index_grid_state
    return float(s.l_x[40, 40]), float(s.q_B[40, 40]), float(s.c2[40, 40])


@pytest.fixture(scope="module")
def J_A(index, index_grid_state):
    s = index_grid_state
    one = type(s)(**{f: getattr(s, f)[40, 40] for f in s.__dataclass_fields__})
    return jacobian(index, one)


# --- numerical FK: non-finite and out-of-travel strokes -----------------------------------


@pytest.mark.parametrize("bad", NON_FINITE)
@pytest.mark.parametrize("which", ["l_x", "q_B"])
def test_numerical_fk_refuses_non_finite_readings(index, reading, bad, which):
    l_x, q_B, _ = reading
    args = (bad, q_B) if which == "l_x" else (l_x, bad)
    name = "l_x_mm" if which == "l_x" else "q_B_rad"
    with pytest.raises(SensorRangeError, match=rf"non-finite reading.*{name}={bad}"):
        forward_numerical(index, *args)
    with pytest.raises(SensorRangeError, match=rf"non-finite reading.*{name}={bad}"):
        forward_numerical_scipy(index, *args)


@SETTINGS
@given(stroke=OUT_OF_TRAVEL)
def test_numerical_fk_refuses_strokes_outside_the_travel(index, reading, stroke):
    """Today a stroke of e.g. -5 mm silently returns a pose (of a linkage that cannot be)."""
    _, q_B, _ = reading
    for fk in (forward_numerical, forward_numerical_scipy):
        with pytest.raises(SensorRangeError, match=r"stroke l_x outside .*0\.\.50 mm.*l_x_mm="):
            fk(index, stroke, q_B)


def test_numerical_fk_names_the_first_bad_sample_of_a_batch(index, reading):
    l_x, q_B, _ = reading
    with pytest.raises(SensorRangeError, match=r"sample 1 \(l_x_mm=-5,.*2 of 3 samples"):
        forward_numerical(index, [l_x, -5.0, 60.0], q_B)


def test_numerical_fk_range_check_can_be_lifted_like_the_analytical_one(index, reading):
    """``check_range=False`` lets a stroke slightly past an end through to the solver, as
    ``forward_analytical(check_range=False)`` does for finite differences."""
    l_x, q_B, _ = reading
    got = forward_numerical(index, l_x, q_B, check_range=False)
    assert float(got.q1) == pytest.approx(math.radians(40.0), abs=1e-9)
    with pytest.raises(SensorRangeError, match="non-finite"):
        forward_numerical(index, math.nan, q_B, check_range=False)


def test_scipy_fk_refuses_arrays_and_a_bad_guess(index, reading):
    l_x, q_B, _ = reading
    with pytest.raises(InvalidInputError, match="one reading"):
        forward_numerical_scipy(index, [l_x, l_x], q_B)
    guess = forward_analytical(index, l_x, q_B)
    with pytest.raises(InvalidInputError, match="guess.*q_D=nan"):
        forward_numerical_scipy(index, l_x, q_B, dataclasses.replace(guess, q_D=np.nan))


# --- calibration: the slider-2 stop c2 -----------------------------------------------------


@pytest.mark.parametrize("bad", NON_FINITE)
def test_calibration_refuses_a_non_finite_stop(index, reading, bad):
    """Today NaN gives a NaN length."""
    l_x, q_B, _ = reading
    for calibrate in (calibrate_proximal, calibrate_numerical):
        with pytest.raises(AssemblyError, match=rf"slider 2 .*non-finite stop c2.*c2_mm={bad}"):
            calibrate(index, l_x, q_B, bad)


@SETTINGS
@given(c2=NEGATIVE_MM)
def test_calibration_refuses_a_negative_stop(index, reading, c2):
    """Today ``calibrate_proximal`` answers a negative stop with its mirror image's length
    (the quadratic sees ``c2**2`` only)."""
    l_x, q_B, _ = reading
    with pytest.raises(AssemblyError, match=r"c2 outside its travel 0\.\.40 mm.*c2_mm=-"):
        calibrate_proximal(index, l_x, q_B, c2)
    with pytest.raises(AssemblyError, match=r"c2 >= 0 mm.*c2_mm=-"):
        calibrate_proximal(index, l_x, q_B, c2, check_range=False)


def test_the_mirror_stop_is_refused_not_answered(index, reading):
    l_x, q_B, c2 = reading
    length, _ = calibrate_proximal(index, l_x, q_B, c2)
    assert float(length) == pytest.approx(index.l_proximal, abs=1e-9)
    with pytest.raises(AssemblyError, match="c2_mm="):
        calibrate_proximal(index, l_x, q_B, -c2)
    with pytest.raises(AssemblyError, match="c2_mm="):
        calibrate_numerical(index, l_x, q_B, -c2)


@pytest.mark.parametrize("c2", [40.5, 45.0, 99.0])
def test_calibration_refuses_a_stop_beyond_the_travel(index, reading, c2):
    l_x, q_B, _ = reading
    with pytest.raises(AssemblyError, match=rf"0\.\.40 mm.*c2_mm={c2:g}"):
        calibrate_proximal(index, l_x, q_B, c2)
    with pytest.raises(AssemblyError, match=rf"0\.\.40 mm.*c2_mm={c2:g}"):
        calibrate_numerical(index, l_x, q_B, c2)


@pytest.mark.parametrize("c2", [0.0, 1e-7, 20.0, 40.0])
def test_calibration_accepts_the_travel_and_returns_no_nan(index, c2):
    """The checks do not eat valid stops (0 and c2_max are inside the travel), and a stop at
    the PIP joint (c2 = 0) no longer gives a NaN PIP angle (a rounded sqrt of |J-M|^2-h2^2):
    the answer closes all four loops (eq:loop1..eq:loop4) with slider 2 at c2."""
    pose = inverse_kinematics(index, math.radians(40.0), math.radians(40.0))
    length, state = calibrate_proximal(index, pose.l_x, pose.q_B, c2)
    assert all(np.isfinite(getattr(state, f)).all() for f in state.__dataclass_fields__)
    assert float(state.c2) == c2
    assert np.max(np.abs(loop_residuals(index, state.x, state.q, length))) < 1e-9


@SETTINGS
@given(stroke=OUT_OF_TRAVEL)
def test_calibration_refuses_strokes_outside_the_travel(index, reading, stroke):
    _, q_B, c2 = reading
    for calibrate in (calibrate_proximal, calibrate_numerical):
        with pytest.raises(SensorRangeError, match=r"0\.\.50 mm.*l_x_mm="):
            calibrate(index, stroke, q_B, c2)


# --- statics -------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", NON_FINITE)
def test_joint_torques_refuse_a_non_finite_force(index, J_A, bad):
    """Today NaN or inf forces give NaN or inf torques (N*mm)."""
    with pytest.raises(InvalidInputError, match=rf"actuator force F_A .*F_A_N={bad}"):
        joint_torques(J_A, F_A=bad)
    with pytest.raises(InvalidInputError, match=rf"joint-B torque tau_B .*tau_B_Nmm={bad}"):
        joint_torques(J_A, F_A=1.0, tau_B=bad)
    with pytest.raises(InvalidInputError, match="F_A"):
        joint_torques(J_A, F_A=[1.0, bad, 2.0])
    with pytest.raises(InvalidInputError, match="F_A"):
        grasp_stability(index, J_A, F_A=bad)


@SETTINGS
@given(force=st.floats(min_value=-1e4, max_value=1e4))
def test_joint_torques_of_finite_forces_are_linear_in_the_force(J_A, force):
    """Valid forces still pass (no over-eager check): tau(F) = F tau(1)."""
    np.testing.assert_allclose(
        joint_torques(J_A, force), force * joint_torques(J_A, 1.0), rtol=1e-12, atol=1e-9
    )


def test_joint_torques_refuse_a_bad_jacobian(J_A):
    with pytest.raises(InvalidInputError, match=r"J_A must have shape \(\.\.\., 2, 2\)"):
        joint_torques(np.eye(3))
    with pytest.raises(InvalidInputError, match=r"J_A .*j21=nan"):
        joint_torques(np.array([[1.0, 0.0], [np.nan, 1.0]]))
    with pytest.raises(SingularConfigurationError, match="singular"):
        joint_torques(np.zeros((2, 2)))
    with pytest.raises(InvalidInputError, match="do not broadcast"):
        joint_torques(np.stack([J_A, J_A]), F_A=[1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="J_A must have shape"):
        split_jacobian(np.zeros(3))


def test_jacobian_refuses_a_non_finite_state(index, index_grid_state):
    s = index_grid_state
    one = type(s)(**{f: getattr(s, f)[40, 40] for f in s.__dataclass_fields__})
    with pytest.raises(InvalidInputError, match="non-finite joint state.*q_K=nan"):
        jacobian(index, dataclasses.replace(one, q_K=np.float64(np.nan)))
    with pytest.raises(InvalidInputError, match="do not share one shape"):
        jacobian(index, dataclasses.replace(one, q_K=np.zeros(3)))


# --- shapes and loop residuals ------------------------------------------------------------


def test_inputs_that_do_not_broadcast_are_named(index, reading):
    l_x, q_B, c2 = reading
    calls = [
        (forward_analytical, ([l_x] * 3, [q_B] * 2)),
        (forward_numerical, ([l_x] * 3, [q_B] * 2)),
        (inverse_kinematics, ([0.1] * 3, [0.1] * 2)),
        (calibrate_proximal, ([l_x] * 2, [q_B] * 2, [c2] * 3)),
        (calibrate_numerical, ([l_x] * 2, [q_B] * 2, [c2] * 3)),
    ]
    for fn, args in calls:
        with pytest.raises(InvalidInputError, match=r"do not broadcast.*\(3,\)"):
            fn(index, *args)
    with pytest.raises(InvalidInputError, match="l_x is not a real number"):
        forward_analytical(index, "ten", q_B)


def test_loop_residuals_refuse_bad_states(index, index_grid_state):
    s = index_grid_state
    x, q = s.x[40, 40], s.q[40, 40]
    assert np.max(np.abs(loop_residuals(index, x, q))) < 1e-9
    for fn in (loop_residuals, loop_jacobians):
        with pytest.raises(InvalidInputError, match=r"joint state x must have shape \(\.\.\., 8\)"):
            fn(index, x[:7], q)
        with pytest.raises(InvalidInputError, match=r"pose q must have shape \(\.\.\., 2\)"):
            fn(index, x, q[:1])
        with pytest.raises(InvalidInputError, match="non-finite joint state.*c1=inf"):
            fn(index, np.where(np.arange(8) == 1, np.inf, x), q)
        with pytest.raises(InvalidInputError, match="non-finite pose q.*q2=nan"):
            fn(index, x, [q[0], np.nan])
        with pytest.raises(InvalidInputError, match="l_LM must be finite and positive"):
            fn(index, x, q, -50.0)
        with pytest.raises(InvalidInputError, match="batch shapes do not broadcast"):
            fn(index, s.x[:3, 0], s.q[:2, 0])


# --- workspace grid ------------------------------------------------------------------------


def test_grid_solve_refuses_bad_axes_and_steps(index):
    with pytest.raises(UnreachablePoseError, match="non-finite grid angle q2_deg"):
        solve_grid(index, np.arange(3.0), np.array([0.0, np.nan]))
    with pytest.raises(InvalidInputError, match="q1_deg must be a non-empty 1-D"):
        solve_grid(index, np.zeros((2, 2)), np.arange(3.0))
    for step in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(InvalidInputError, match="step_deg must be finite and positive"):
            solve_grid(index, np.arange(3.0), np.arange(3.0), step_deg=step)
        with pytest.raises(InvalidInputError, match="step_deg"):
            workspace_coverage(index, step_deg=step)


def test_every_refusal_is_a_kinematics_error_and_a_value_error():
    """What the callers catch (app, driver, design tools)."""
    for cls in (InvalidInputError, SensorRangeError, AssemblyError, UnreachablePoseError):
        assert issubclass(cls, KinematicsError) and issubclass(cls, ValueError)


@pytest.mark.parametrize("block", [0, -4096, 2.5, "4096"])
def test_analytical_fk_refuses_a_block_that_is_not_a_positive_count(index, reading, block):
    """Today ``block=0`` on a batch larger than a block fails inside ``range`` (ValueError)."""
    l_x, q_B, _ = reading
    with pytest.raises(InvalidInputError, match="block must be"):
        forward_analytical(index, np.full(3, l_x), np.full(3, q_B), block=block)
