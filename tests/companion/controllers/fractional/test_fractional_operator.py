"""s^α against its closed forms (seed 001, eq. 17): the band and the errors are printed (pytest -s)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.controllers.fractional.operator import (
    VALIDATED_BAND_RAD_S,
    FractionalOperatorError,
    GrunwaldLetnikovOperator,
    OustaloupOperator,
    oustaloup_zeros_poles,
)
from companion.controllers.fractional.validation import (
    closed_form_step,
    step_response,
    validate_grunwald_letnikov,
    validate_oustaloup,
    validation_table,
)


def test_oustaloup_meets_the_closed_forms_over_the_stated_band() -> None:
    print(f"\nOustaloup s^a, 5 ms Tustin, fitted [1e-5, 1e3] rad/s N=8, validated over {VALIDATED_BAND_RAD_S} rad/s")
    for err in validation_table():
        print("  " + err.line())
        assert err.gain_error_db < 0.05
        assert err.phase_error_deg < 2.0
        if math.isfinite(err.step_relative_error):
            assert err.step_relative_error < 0.03


def test_the_error_grows_outside_the_stated_band() -> None:
    # The check is able to fail: a band reaching the fit's edges is visibly worse.
    wide = validate_oustaloup(0.5, band_rad_s=(1e-5, 1e3))
    inside = validate_oustaloup(0.5)
    assert wide.phase_error_deg > 10.0 * inside.phase_error_deg


def test_grunwald_letnikov_cross_check() -> None:
    for alpha in (0.124, 0.5):
        err = validate_grunwald_letnikov(alpha)
        print("\nGrunwald-Letnikov (memory 24000 samples = 120 s): " + err.line())
        assert err.step_relative_error < 0.01
        assert err.phase_error_deg < 3.0
    ou = step_response(OustaloupOperator(-0.3), 20.0, 0.005)
    gl = step_response(GrunwaldLetnikovOperator(-0.3, memory=4001), 20.0, 0.005)
    t = np.arange(ou.size) * 0.005
    mask = t > 0.5
    assert np.max(np.abs(ou[mask] / gl[mask] - 1.0)) < 0.02
    assert np.max(np.abs(gl[mask] / closed_form_step(-0.3, t[mask]) - 1.0)) < 0.02


def test_zero_pole_interlacing() -> None:
    zeros, poles, gain = oustaloup_zeros_poles(0.5)
    assert np.all(np.diff(zeros) > 0) and np.all(zeros < poles)
    assert np.all(poles[:-1] < zeros[1:])
    assert gain == pytest.approx(1e3**0.5)


def test_reset_repeats_and_varying_dt_stays_close() -> None:
    op = OustaloupOperator(-0.5)
    first = [op.step(math.sin(0.1 * k)) for k in range(400)]
    op.reset()
    again = [op.step(math.sin(0.1 * k)) for k in range(400)]
    assert first == again
    fine = OustaloupOperator(-0.5)
    coarse = OustaloupOperator(-0.5)
    y_fine = [fine.step(1.0, 0.0025) for _ in range(800)][-1]
    y_coarse = [coarse.step(1.0, 0.005) for _ in range(400)][-1]
    assert y_fine == pytest.approx(y_coarse, rel=1e-3)
    assert y_coarse == pytest.approx(2.0**0.5 / math.gamma(1.5), rel=0.01)


def test_state_space_equals_the_sections() -> None:
    for alpha in (-0.124, 0.7, -1.5, 1.5):
        op = OustaloupOperator(alpha)
        a, b, c, d = op.state_space()
        s = 1j * np.logspace(-3, 2, 30)
        ss = np.array([c @ np.linalg.solve(si * np.eye(b.size) - a, b) + d for si in s])
        assert np.allclose(ss, op.continuous_response(s), rtol=1e-6)


@pytest.mark.parametrize("alpha", [0.0, 2.0, -2.0, math.nan, math.inf])
def test_bad_order_is_a_named_error(alpha: float) -> None:
    with pytest.raises(FractionalOperatorError, match="order"):
        OustaloupOperator(alpha)
    with pytest.raises(FractionalOperatorError, match="order"):
        GrunwaldLetnikovOperator(alpha)


def test_bad_dt_band_and_input_are_named_errors() -> None:
    with pytest.raises(FractionalOperatorError, match="dt"):
        OustaloupOperator(0.5, dt=0.0)
    with pytest.raises(FractionalOperatorError, match="band"):
        OustaloupOperator(0.5, band_rad_s=(10.0, 1.0))
    op = OustaloupOperator(0.5)
    with pytest.raises(FractionalOperatorError, match="dt"):
        op.step(1.0, dt=-0.005)
    with pytest.raises(FractionalOperatorError, match="finite"):
        op.step(math.nan)
    gl = GrunwaldLetnikovOperator(0.5, memory=10)
    with pytest.raises(FractionalOperatorError, match="dt"):
        gl.step(1.0, dt=0.01)


@settings(max_examples=25, deadline=None)
@given(
    alpha=st.floats(min_value=-1.9, max_value=1.9).filter(lambda a: abs(a) > 0.01),
    a=st.floats(min_value=-10.0, max_value=10.0),
    b=st.floats(min_value=-10.0, max_value=10.0),
)
def test_the_filter_is_linear(alpha: float, a: float, b: float) -> None:
    x1 = [math.sin(0.05 * k) for k in range(120)]
    x2 = [1.0 if k > 30 else 0.0 for k in range(120)]

    def run(xs: list[float]) -> np.ndarray:
        op = OustaloupOperator(alpha)
        return np.array([op.step(x) for x in xs])

    combined = run([a * p + b * q for p, q in zip(x1, x2, strict=True)])
    expected = a * run(x1) + b * run(x2)
    assert np.allclose(combined, expected, rtol=1e-9, atol=1e-9 * (1.0 + np.max(np.abs(expected))))
