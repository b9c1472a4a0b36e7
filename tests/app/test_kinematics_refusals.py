"""Issue 11: every typed refusal of the kinematics layer that reaches the service is a client
error (a 422 problem or a rejected calibration with its reason), never a 500."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.api.problems import ProblemError
from app.api.routes import linkage
from app.calibration.evaluate import evaluate_calibration
from device.geometry import load_finger
from device.kinematics import (
    AssemblyError,
    ConvergenceError,
    InvalidInputError,
    SensorRangeError,
    SingularConfigurationError,
    UnreachablePoseError,
)
from tests.app.conftest import World
from tests.app.factories import calibration_readings

URL = "/api/v1/linkage/index"
TYPED = [
    SensorRangeError,
    AssemblyError,
    UnreachablePoseError,
    InvalidInputError,
    SingularConfigurationError,
    ConvergenceError,
]


def _raise(cls):
    def refuse(*args, **kwargs):
        raise cls("refused for the test: l_x_mm=nan")

    return refuse


@pytest.mark.parametrize("cls", TYPED)
@pytest.mark.parametrize(
    ("pose", "params", "patched"),
    [
        ("extension", {}, "inverse_kinematics"),
        ("readings", {"stroke_mm": 20.0, "q_B_deg": -110.0}, "forward_analytical"),
        ("calibration", {}, "calibrate_proximal"),
    ],
)
def test_a_typed_kinematics_error_in_the_linkage_route_is_a_422(
    world: World, monkeypatch, cls, pose, params, patched
):
    monkeypatch.setattr(linkage, patched, _raise(cls))
    if pose == "calibration":  # past the q_B search, the final solve refuses
        monkeypatch.setattr(linkage, "calibration_q_b", lambda *a: -2.0)
    r = world.client.get(URL, params={"pose": pose, **params}, headers=world.headers("therapist"))
    assert r.status_code == 422, r.text
    assert r.headers["content-type"] == "application/problem+json"
    assert r.json()["errors"][0]["loc"][0] == "query"


@pytest.mark.parametrize("c2_mm", [math.nan, math.inf, -20.25, 45.0])
def test_calibration_search_treats_a_refused_stop_as_unreachable(c2_mm):
    """The q_B scan of the calibration drawing catches the refusal per angle: a 422 naming
    the condition, not a 500 (a stop outside slider 2's 0..40 mm travel is refused now)."""
    geom = load_finger("index")
    with pytest.raises(ProblemError) as info:
        linkage.calibration_q_b(geom, geom.calibration_stroke, c2_mm)
    assert info.value.problem.status == 422
    assert info.value.problem.errors[0].type == "calibration.unreachable"


def _evaluate(c2_stop_mm: float, stroke_mm=None):
    cal = calibration_readings(55.0)
    s = cal["samples"]
    return evaluate_calibration(
        load_finger("index"),
        s["stroke_mm"] if stroke_mm is None else stroke_mm,
        np.radians(s["q_B_deg"]),
        cal["calibration_stroke_mm"],
        c2_stop_mm,
    )


@pytest.mark.parametrize("bad", ["mirror", math.nan, math.inf, 45.0])
def test_an_impossible_stop_rejects_the_calibration_with_the_reason(bad):
    """A negative stop used to be accepted with the mirror image's length (the quadratic
    only saw c2**2); now the calibration is rejected naming c2, as for NaN and a stop beyond
    slider 2's travel."""
    c2 = calibration_readings(55.0)["c2_stop_mm"]
    assert _evaluate(c2).accepted
    r = _evaluate(-c2 if bad == "mirror" else bad)
    assert not r.accepted and r.estimated_proximal_mm is None
    assert "no proximal length fits the readings" in r.rejection_reason
    assert "c2_mm=" in r.rejection_reason


def test_non_finite_readings_reject_the_calibration_naming_the_stroke():
    cal = calibration_readings(55.0)
    strokes = list(cal["samples"]["stroke_mm"])
    strokes[1] = math.nan
    r = _evaluate(cal["c2_stop_mm"], stroke_mm=strokes)
    assert not r.accepted and r.estimated_proximal_mm is None
    assert "non-finite reading" in r.rejection_reason and "l_x_mm=nan" in r.rejection_reason
