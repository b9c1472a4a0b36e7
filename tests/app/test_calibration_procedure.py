"""The calibration condition chosen from the geometry, and the limits from the design fit."""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest

from app.calibration.evaluate import evaluate_calibration
from app.calibration.procedure import (
    DesignFitUnavailableError,
    NoPinError,
    condition_for,
    derived_limits,
)
from device.design.fit import stop_for
from device.geometry import load_finger
from tests.app.factories import calibration_readings


def test_the_condition_is_the_geometrys_unless_the_therapist_names_one():
    geom = replace(load_finger("index"), calibration_stops=())
    c = condition_for(geom, 55.0)
    assert (c.stroke_mm, c.c2_stop_mm) == (geom.calibration_stroke, geom.c2_stop)
    assert c.proximal_range_mm is None
    c = condition_for(geom, 55.0, stroke_mm=30.0, c2_stop_mm=20.0)
    assert (c.stroke_mm, c.c2_stop_mm, c.pin) == (30.0, 20.0, "chosen by the therapist")


@pytest.mark.parametrize("finger", ["index", "middle", "ring", "little"])
def test_the_pin_is_the_one_the_design_fit_names_for_the_measured_length(finger):
    """Every served length (0.1 mm steps): the locked stroke and stop_for's pin, its band."""
    geom = load_finger(finger)
    lo = min(p.proximal_min for p in geom.calibration_stops)
    hi = max(p.proximal_max for p in geom.calibration_stops)
    for k in range(round((hi - lo) * 10) + 1):
        proximal = round(lo + 0.1 * k, 1)
        c = condition_for(geom, proximal)
        pin = stop_for(geom, proximal)
        assert c.stroke_mm == geom.calibration_stroke
        assert (c.c2_stop_mm, c.proximal_range_mm) == (pin.c2, (pin.proximal_min,
                                                                  pin.proximal_max))  # fmt: skip


def test_where_the_nearest_band_centre_and_stop_for_differ_stop_for_wins():
    index = load_finger("index")  # 52 mm: in 47.1..53 and 51..55.7, 1 mm from an end of both
    assert condition_for(index, 52.0).c2_stop_mm == stop_for(index, 52.0).c2 == 20.25


def test_a_length_no_pin_serves_is_refused_with_the_pins_ranges():
    index = load_finger("index")
    with pytest.raises(NoPinError, match=r"no calibration pin of the index finger serves.*70"):
        condition_for(index, 70.0)
    assert condition_for(index, 70.0, c2_stop_mm=12.0).c2_stop_mm == 12.0  # the therapist's


def test_an_estimate_outside_the_pins_band_is_rejected_naming_the_right_pin():
    index = load_finger("index")
    cal = calibration_readings(50.0)  # readings of a 50 mm finger at its own stop
    stroke, q_b = cal["samples"]["stroke_mm"], np.radians(cal["samples"]["q_B_deg"])
    args = (index, stroke, q_b, cal["calibration_stroke_mm"], cal["c2_stop_mm"], 50.0)
    assert evaluate_calibration(*args, pin_range_mm=(47.1, 53.0)).accepted
    wrong = evaluate_calibration(*args, pin_range_mm=(43.8, 49.1))
    assert not wrong.accepted
    assert "outside the 43.8..49.1 mm" in wrong.rejection_reason
    assert f"pin at c2 = {stop_for(index, wrong.estimated_proximal_mm).c2:g} mm" in (
        wrong.rejection_reason
    )


def test_limits_come_from_the_design_fit_with_the_force_limit_kept():
    lim, fit = derived_limits("index", 50.0, 30.0, force_max_n=12.0)
    assert fit["served"] is True and lim.force_max_n == 12.0
    assert lim.stroke_min_mm == 0.0 and 40.0 < lim.stroke_max_mm <= 50.0
    assert fit["limits"]["mcp_max_deg"] == fit["assisted_mcp_deg"]


def test_without_the_design_tools_the_reason_is_a_typed_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "device.design.fit", None)
    with pytest.raises(DesignFitUnavailableError, match="design tools cannot be loaded"):
        derived_limits("index", 50.0, 30.0, force_max_n=12.0)
