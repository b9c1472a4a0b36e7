"""Issue 11: the geometry layer refuses impossible lengths and names with its typed errors,
naming the input (mm); valid values still give the fitted geometry."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from device.geometry import (
    GeometryError,
    LinkLengthError,
    PhalanxLengthError,
    UnknownFingerError,
    load_finger,
)

INDEX = load_finger("index")
NOT_A_LENGTH = st.one_of(
    st.sampled_from([math.inf, -math.inf, math.nan, 0.0, -0.0]),
    st.floats(max_value=0.0, allow_nan=False),
)
SETTINGS = settings(deadline=None, max_examples=50)  # timing is not the property


@SETTINGS
@given(bad=NOT_A_LENGTH)
def test_with_phalanges_refuses_a_proximal_length_that_is_not_finite_and_positive(bad):
    """Today an infinite proximal length gives a geometry (and NaN poses downstream)."""
    with pytest.raises(PhalanxLengthError, match=r"proximal phalanx length .*finite and posit"):
        INDEX.with_phalanges(bad, 30.0)


@SETTINGS
@given(bad=NOT_A_LENGTH)
def test_with_phalanges_refuses_a_middle_length_that_is_not_finite_and_positive(bad):
    with pytest.raises(PhalanxLengthError, match=r"middle phalanx length .*finite and positive"):
        INDEX.with_phalanges(50.0, bad)


@pytest.mark.parametrize("bad", ["50", b"50", True, None, [50.0]])
def test_with_phalanges_refuses_what_is_not_a_number(bad):
    with pytest.raises(PhalanxLengthError, match=r"proximal phalanx length must be a number"):
        INDEX.with_phalanges(bad, 30.0)


@SETTINGS
@given(
    proximal=st.floats(min_value=1e-3, max_value=1e3),
    middle=st.floats(min_value=1e-3, max_value=1e3),
)
def test_with_phalanges_keeps_valid_lengths(proximal, middle):
    g = INDEX.with_phalanges(proximal, middle)
    assert (g.l_proximal, g.l_middle) == (proximal, middle)
    assert g.l_EJ == INDEX.l_EJ and g.K == INDEX.K  # same hardware


@pytest.mark.parametrize("bad", [math.inf, math.nan, 0.0, -1.0, "39"])
def test_with_links_refuses_impossible_link_lengths(bad):
    """Today ``with_links(l_EJ=inf)`` or ``l_EJ=-1`` gives a geometry."""
    with pytest.raises(LinkLengthError, match=r"link length l_EJ"):
        INDEX.with_links(l_EJ=bad)


def test_with_links_refuses_fields_that_are_not_link_lengths():
    """Today ``with_links(finger=3)`` silently replaces the finger name with 3.0."""
    with pytest.raises(LinkLengthError, match=r"not link lengths: finger, l_proximal"):
        INDEX.with_links(finger=3, l_proximal=40.0)
    assert INDEX.with_links(l_EJ=40.0).l_EJ == 40.0


def test_unknown_finger_is_a_typed_error():
    with pytest.raises(UnknownFingerError, match="unknown finger 'thumb'"):
        load_finger("thumb")


def test_geometry_errors_stay_value_errors():
    """Callers that caught the plain ValueError (driver, emulator, design tools) still do."""
    for cls in (PhalanxLengthError, LinkLengthError, UnknownFingerError):
        assert issubclass(cls, GeometryError) and issubclass(cls, ValueError)


def test_population_lengths_refuse_unknown_fingers_and_non_finite_sds():
    from device.geometry.anatomy import model_proximal_mm

    assert model_proximal_mm("index") == pytest.approx(15.52 + 39.78)  # tab:fingersize
    with pytest.raises(UnknownFingerError, match="unknown finger 'thumb'"):
        model_proximal_mm("thumb")
    for bad in (math.nan, math.inf, "2"):
        with pytest.raises(GeometryError, match="sds must be a finite number"):
            model_proximal_mm("index", bad)
