"""The LBMPC nominal model (companion/controllers/lbmpc/lbmpc_model.py): seed 002's printed matrices, exact ZOH,
NED signs, the model files and their fit on the plant kernel."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate
from hypothesis import given, settings
from hypothesis import strategies as st
from lbmpc_plant_fit import fit_plant

from companion.controllers.lbmpc.lbmpc_model import (
    PAPER_ATTITUDE,
    AttitudeResponse,
    LbmpcModelError,
    LbmpcModelParams,
    build_model,
    continuous_matrices,
    load_model_params,
    paper_form_lateral,
    paper_lateral_matrices,
    paper_vertical_matrices,
)
from companion.physics import GRAVITY_M_S2

PAPER = load_model_params("asctec_pelican_paper")
PLANT = load_model_params("asctec_pelican")


def test_model_files_load_with_their_sources() -> None:
    assert PAPER.source == "paper" and PLANT.source == "identified"
    assert PAPER.airframe == PLANT.airframe == "asctec_pelican"
    assert PAPER.dt_s == PLANT.dt_s == 0.025
    assert PAPER.pitch == PAPER.roll == PAPER_ATTITUDE
    # K_T * hover = g: the affine term is the gravity the hover thrust balances (identified: within 1 %)
    assert PAPER.gravity_offset_m_s2 == pytest.approx(GRAVITY_M_S2, rel=5e-4)
    assert PLANT.gravity_offset_m_s2 == pytest.approx(GRAVITY_M_S2, rel=1e-2)


def test_paper_matrices_are_reproduced_from_n0_d1_d0() -> None:
    """n0 = 40, d1 = 8, d0 = 80 in the seed's realisation give its printed [A_l | B_l] (4 digits; B_r[0]: 2)."""
    printed = paper_lateral_matrices()
    rebuilt = paper_form_lateral(PAPER_ATTITUDE, 0.025)
    tol = np.full(printed.shape, 5e-5)
    tol[2, 4] = 5e-3  # printed as 0.01
    assert np.all(np.abs(rebuilt - printed) <= tol), rebuilt - printed


def test_exact_model_has_the_papers_attitude_response() -> None:
    """Same G(s): our [angle, rate] realisation and the seed's have equal Markov parameters and poles."""
    model = build_model(PAPER)
    a, b = model.A[2:4, 2:4], model.B[2:4, 0]
    paper = paper_form_lateral(PAPER_ATTITUDE)
    ar, br = paper[2:, 2:4], paper[2:, 4]
    for j in range(20):
        ours = (np.linalg.matrix_power(a, j) @ b)[0]
        theirs = (np.linalg.matrix_power(ar, j) @ br)[0]
        assert ours == pytest.approx(theirs, abs=1e-12)
    assert np.sort_complex(np.linalg.eigvals(a)) == pytest.approx(np.sort_complex(np.linalg.eigvals(ar)), abs=1e-12)
    # the printed A_r has the same poles to its 4 digits
    printed = paper_lateral_matrices()[2:, 2:4]
    assert np.sort_complex(np.linalg.eigvals(printed)) == pytest.approx(np.sort_complex(np.linalg.eigvals(a)), abs=2e-4)


def test_vertical_block_is_the_papers() -> None:
    model = build_model(PAPER)
    a_t, b_z, k_z = paper_vertical_matrices(PAPER.k_t_m_s2)
    assert model.A[8:10, 8:10] == pytest.approx(a_t, abs=1e-15)
    assert model.B[8:10, 2] == pytest.approx(b_z, rel=1e-12)
    assert model.k[8:10] == pytest.approx(k_z, rel=5e-4)  # K_T * hover vs g = 9.81


def test_zoh_matches_integrating_the_continuous_model() -> None:
    model = build_model(PLANT)
    ac, bc, kc = continuous_matrices(PLANT)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x0, u = rng.normal(size=10) * 0.1, rng.normal(size=3) * 0.1
        drift = bc @ u + kc
        sol = scipy.integrate.solve_ivp(lambda t, x, c=drift: ac @ x + c, (0.0, model.dt_s), x0, rtol=1e-12, atol=1e-14)
        assert model.step(x0, u) == pytest.approx(sol.y[:, -1], abs=1e-10)


def test_ned_signs() -> None:
    """Positive pitch accelerates −north, positive roll +east, thrust above hover climbs (−down)."""
    model = build_model(PLANT)
    hover = model.hover_input

    def after(u: np.ndarray, steps: int = 20) -> np.ndarray:
        x = model.equilibrium((0.0, 0.0, -1.0))
        for _ in range(steps):
            x = model.step(x, u)
        return x

    pitch, roll, thrust = hover + [0.1, 0.0, 0.0], hover + [0.0, 0.1, 0.0], hover + [0.0, 0.0, 0.05]  # noqa: RUF005
    assert after(pitch)[1] < -0.1
    assert after(roll)[5] > 0.1
    assert after(thrust)[9] < -0.1
    assert after(hover) == pytest.approx(model.equilibrium((0.0, 0.0, -1.0)), abs=1e-12)
    # small-angle gain: d v_N / dt -> -g * pitch once the attitude has settled (DC gain n0/d0)
    x = after(pitch, steps=200)
    accel = (model.step(x, pitch)[1] - x[1]) / model.dt_s
    assert accel == pytest.approx(-GRAVITY_M_S2 * 0.1 * PLANT.pitch.dc_gain, rel=1e-3)


@settings(max_examples=40, deadline=None)
@given(
    n0=st.floats(1.0, 500.0),
    d1=st.floats(0.5, 60.0),
    d0=st.floats(1.0, 500.0),
    k_t=st.floats(5.0, 40.0),
    hover=st.floats(0.2, 0.8),
    dt=st.floats(0.005, 0.05),
)
def test_hover_is_an_equilibrium_and_axes_decouple(
    n0: float, d1: float, d0: float, k_t: float, hover: float, dt: float
) -> None:
    g = AttitudeResponse(n0, d1, d0)
    params = LbmpcModelParams("x", "identified", dt, g, g, k_t, hover)
    model = build_model(params, dt)
    x = model.equilibrium((1.0, -2.0, -3.0))
    assert model.step(x, model.hover_input) == pytest.approx(x, abs=1e-9)
    blocks = np.zeros((10, 10), dtype=bool)
    for s in ((0, 1, 2, 3), (4, 5, 6, 7), (8, 9)):
        blocks[np.ix_(s, s)] = True
    assert np.all(model.A[~blocks] == 0.0)


def test_model_file_errors_name_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text('[model]\nairframe = "a"\nsource = "paper"\ndt_s = 0.025\n[model.roll]\nn0 = 1.0\nd1 = 1.0\n')
    with pytest.raises(LbmpcModelError, match=r"bad\.toml.*model\.roll\.d0"):
        load_model_params(path)
    path.write_text(path.read_text().replace("d1 = 1.0", "d1 = 1.0\nd0 = -2.0"))
    with pytest.raises(LbmpcModelError, match=r"bad\.toml.*d0"):
        load_model_params(path)
    with pytest.raises(LbmpcModelError, match="no model file"):
        load_model_params("no_such_airframe")
    with pytest.raises(LbmpcModelError, match="source"):
        dataclasses.replace(PLANT, source="guessed")


def test_plant_model_file_agrees_with_a_step_test_on_the_kernel() -> None:
    """configs/models/asctec_pelican.toml (first fitted by tests/lbmpc_plant_fit.py, now regenerated by
    ``companion identify`` over MAVLink) agrees with a fresh step test on the kernel: G(s) within 6 %, K_T 1 %.

    The kernel fit (1 kHz, from a trimmed hover, no noise) gave n0 = 55.49, d1 = 12.92, d0 = 56.10 for both
    axes and K_T = 21.578 m/s^2, hover 0.45447.
    """
    fit = fit_plant("asctec_pelican")
    assert fit.pitch == pytest.approx((55.49, 12.92, 56.10), rel=1e-3)
    assert fit.roll == pytest.approx(fit.pitch, rel=1e-6)  # symmetric airframe
    assert fit.k_t_m_s2 == pytest.approx(21.578, rel=1e-3)
    assert fit.attitude_rms_rad < math.radians(0.1)  # the second-order model fits the inner loop
    for name, values in (("pitch", fit.pitch), ("roll", fit.roll)):
        g = getattr(PLANT, name)
        assert (g.n0, g.d1, g.d0) == pytest.approx(values, rel=6e-2)
        assert g.dc_gain == pytest.approx(values[0] / values[2], rel=1e-2)
    assert PLANT.k_t_m_s2 == pytest.approx(fit.k_t_m_s2, rel=1e-2)
    assert PLANT.hover_thrust_normalized == pytest.approx(fit.hover_thrust_normalized, rel=1e-2)
