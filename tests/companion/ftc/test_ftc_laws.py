"""Seed 004 §3.1-3.4 controllers on the §2 model (companion/ftc/gs_pid.py, mrac.py, smc_bsc.py, ftc_flight.py):
each flies its §4 mission fault-free, and reacts to its §4 fault as the chapter's claims and the physics say."""

from __future__ import annotations

import numpy as np
import pytest

from companion.ftc.fdd import FddConfig
from companion.ftc.ftc_flight import FlightRecord, FlightSetup, fly
from companion.ftc.gs_pid import GsPid, gain_set
from companion.ftc.mrac import AltitudeMrac
from companion.ftc.qball_model import load_qball_airframe
from companion.ftc.references import Circle, Hover, ReferenceError, Square
from companion.ftc.smc_bsc import Backstepping, IntegralSmc


@pytest.fixture(scope="module")
def params():  # type: ignore[no-untyped-def]
    return load_qball_airframe()


def _err(rec: FlightRecord, t0: float, t1: float) -> np.ndarray:
    k = (rec.t_s >= t0) & (rec.t_s < t1)
    return np.asarray(np.linalg.norm(rec.position_m[k] - rec.reference_m[k], axis=1))


def test_gain_sets_are_piecewise_constant_on_the_health_estimate() -> None:
    assert gain_set(np.ones(4)) == 1.0
    assert gain_set(np.full(4, 0.82)) == 0.8
    assert gain_set(np.full(4, 0.5)) == 0.6


def test_gs_pid_switching_at_once_loses_less_altitude_than_after_the_fdd_delay(params) -> None:  # type: ignore[no-untyped-def]
    losses = {}
    for delay in (0.0, 0.5):
        ctl = GsPid(params)
        setup = FlightSetup(12.0, 6.0, (0.82, 0.82, 0.82, 0.82), fdd=FddConfig(report_delay_s=delay))
        rec = fly(params, ctl, Square(1.0, 5.0), setup, seed=2)
        k = rec.t_s >= 6.0
        losses[delay] = float(np.max(rec.reference_m[k, 2] - rec.position_m[k, 2]))
        assert ctl.switch_times and ctl.switch_times[0][1] == 0.8
        assert ctl.switch_times[0][0] - rec.fdd.detected_s == pytest.approx(delay, abs=0.03)  # type: ignore[operator]
    assert losses[0.0] < losses[0.5]


@pytest.mark.parametrize("variant", ["mit", "cmrac", "mmrac", "lqr"])
def test_altitude_laws_hold_hover_and_recover_from_a_30_percent_thrust_loss(params, variant: str) -> None:  # type: ignore[no-untyped-def]
    rec = fly(params, AltitudeMrac(params, variant), Hover(1.0), FlightSetup(16.0, 4.0, (0.7,) * 4), seed=1)
    assert not rec.diverged
    assert float(np.max(_err(rec, 2.0, 4.0))) < 0.05
    assert float(np.max(_err(rec, 4.0, 16.0))) > 0.1  # the fault is felt ...
    assert abs(rec.reference_m[-1, 2] - rec.position_m[-1, 2]) < 0.08  # ... and the altitude comes back


def test_cmrac_learns_the_lift_offset_m_g_over_alpha(params) -> None:  # type: ignore[no-untyped-def]
    ctl = AltitudeMrac(params, "cmrac")
    fly(params, ctl, Hover(1.0), FlightSetup(20.0, 2.0, (0.7,) * 4), seed=1)
    mg = params.mass_kg * params.gravity_m_s2
    assert ctl.f > mg * 1.1  # moved from m g toward m g / 0.7 (the σ-modification keeps it short of it)


def test_smc_is_passive_and_keeps_the_altitude_on_a_propeller_4_damage(params) -> None:  # type: ignore[no-untyped-def]
    rec = fly(params, IntegralSmc(params), Square(1.5, 6.0), FlightSetup(14.0, 8.0, (1.0, 1.0, 1.0, 0.85)), seed=1)
    assert float(np.sqrt(np.mean(_err(rec, 3.0, 8.0) ** 2))) < 0.03
    k = rec.t_s >= 8.0
    assert float(np.max(np.abs(rec.reference_m[k, 2] - rec.position_m[k, 2]))) < 0.1


def test_higher_backstepping_gains_reduce_the_effect_of_a_50_percent_loss_of_actuator_1(params) -> None:  # type: ignore[no-untyped-def]
    post = {}
    for pair in ((1.0, 3.0), (5.0, 30.0)):
        rec = fly(
            params, Backstepping(params, *pair), Circle(1.0, 10.0), FlightSetup(12.0, 5.0, (0.5, 1, 1, 1)), seed=1
        )
        assert float(np.sqrt(np.mean(_err(rec, 1.0, 5.0) ** 2))) < 0.03
        post[pair] = float(np.sqrt(np.mean(_err(rec, 5.0, 12.0) ** 2)))
    assert post[(5.0, 30.0)] < 0.5 * post[(1.0, 3.0)]


def test_bad_gains_and_references_are_refused_by_name(params) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="k2"):
        Backstepping(params, 1.0, -3.0)
    with pytest.raises(ValueError, match="variant"):
        AltitudeMrac(params, "l1")
    with pytest.raises(ReferenceError, match="side_m"):
        Square(0.0)
