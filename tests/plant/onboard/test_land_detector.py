"""LandDetector: stage timing, PX4 conditions, and a closed-loop touchdown of a point mass (model written here)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.frames import quat_rotate
from mavlink_bridge.types import LandedState
from plant_sitl.onboard.land_detector import LandDetector, LandDetectorParams
from plant_sitl.onboard.navigator import Land
from plant_sitl.onboard.position_control import GRAVITY_M_S2, NavState, PositionController

DT = 0.02
REST = (0.0, 0.0, 0.0)
LOW = 0.12  # MPC_THR_MIN: below the 0.158 maybe-landed level (MPC_THR_MIN + 0.1 (hover - min))


def in_air() -> LandDetector:
    det = LandDetector()
    det.reset(landed=False)
    return det


def run(det: LandDetector, seconds: float, t0: float = 0.0, **kw: object) -> list[tuple[float, bool, bool, bool]]:
    """Feed constant inputs; returns (t, ground_contact, maybe_landed, landed) per step."""
    log = []
    for k in range(1, round(seconds / DT) + 1):
        t = t0 + k * DT
        det.update(t, kw.get("vel", REST), kw.get("thrust", LOW), velocity_setpoint_down_m_s=kw.get("vz_sp", 0.7),  # type: ignore[arg-type]
                   **{k2: v for k2, v in kw.items() if k2 not in ("vel", "thrust", "vz_sp")})  # type: ignore[arg-type]
        log.append((t, det.ground_contact, det.maybe_landed, det.landed))
    return log


def first(log: list[tuple[float, bool, bool, bool]], index: int) -> float:
    return next(row[0] for row in log if row[index])


def test_three_stages_each_take_a_third_of_lndmc_trig_time() -> None:
    det = in_air()
    log = run(det, 2.0)
    t_gc, t_ml, t_l = first(log, 1), first(log, 2), first(log, 3)
    assert t_gc - DT == pytest.approx(1.0 / 3.0, abs=DT)  # first step at t = DT starts the clock
    assert t_ml - t_gc == pytest.approx(1.0 / 3.0, abs=DT)
    assert t_l - t_ml == pytest.approx(1.0 / 3.0, abs=DT)
    assert det.landed_state is LandedState.ON_GROUND


def test_just_landed_fires_once_and_thrust_up_leaves_landed_at_once() -> None:
    det, events = in_air(), 0
    for k in range(1, 150):
        det.update(k * DT, REST, LOW, velocity_setpoint_down_m_s=0.7)
        events += det.just_landed
    assert events == 1 and det.landed
    det.update(3.0, REST, 0.3)  # above MPC_THR_MIN + 0.1 (hover - min)
    assert not det.landed and det.just_took_off and det.landed_state is LandedState.IN_AIR


@pytest.mark.parametrize("vel", [(0.0, 0.0, 0.6), (1.2, 1.2, 0.0)])
def test_moving_vehicle_never_lands(vel: tuple[float, float, float]) -> None:
    det = in_air()
    run(det, 3.0, vel=vel)
    assert not det.ground_contact and not det.landed


def test_hover_thrust_never_lands() -> None:
    det = in_air()
    run(det, 3.0, thrust=0.5)
    assert not det.ground_contact and not det.landed


def test_climb_rate_modes_need_a_commanded_descent_attitude_modes_need_manthr_min() -> None:
    det = in_air()
    run(det, 3.0, vz_sp=0.0)  # holding altitude at low thrust is not a landing
    assert not det.ground_contact
    det = in_air()
    run(det, 3.0, climb_rate_control=False, thrust=0.12)  # MPC_MANTHR_MIN + 0.01 = 0.09 not reached
    assert det.ground_contact and not det.maybe_landed
    run(det, 1.0, t0=3.0, climb_rate_control=False, thrust=0.05)
    assert det.landed


def test_contact_sensor_stands_in_for_ground_contact_but_thrust_must_still_drop() -> None:
    det = in_air()
    run(det, 2.0, thrust=0.5, vel=(0.0, 0.0, 1.0), ground_contact_sensor=True)
    assert det.ground_contact and not det.maybe_landed
    run(det, 1.0, t0=2.0, thrust=LOW, ground_contact_sensor=True)
    assert det.landed


def test_disarmed_counts_as_landed() -> None:
    det = in_air()
    log = run(det, 1.2, thrust=0.5, vel=(0.0, 0.0, 2.0), armed=False)
    # every stage is true on its own while disarmed (PX4), so landed follows after one stage time
    assert det.landed and first(log, 3) - DT == pytest.approx(1.0 / 3.0, abs=DT)


def test_rotation_blocks_maybe_landed() -> None:
    det = in_air()
    run(det, 2.0, body_rates_frd_rad_s=(math.radians(30.0), 0.0, 0.0))
    assert det.ground_contact and not det.maybe_landed


def test_without_vertical_velocity_minimum_thrust_must_last_8_s() -> None:
    det = in_air()
    run(det, 8.0, vel=(0.0, 0.0, math.nan))
    assert not det.landed
    run(det, 1.0, t0=8.0, vel=(0.0, 0.0, math.nan))
    assert det.landed


any_float = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=200, deadline=None)
@given(any_float, st.tuples(any_float, any_float, any_float), any_float, st.booleans(), st.booleans(),
       st.booleans(), any_float, any_float)
def test_arbitrary_inputs_never_raise(t: float, vel: tuple, thrust: float, armed: bool, contact: bool,
                                      climb: bool, vz_sp: float, hte: float) -> None:
    det = LandDetector()
    state = det.update(t, vel, thrust, armed=armed, ground_contact_sensor=contact, climb_rate_control=climb,
                       velocity_setpoint_down_m_s=vz_sp, body_rates_frd_rad_s=vel, hover_thrust=hte)
    assert state in (LandedState.ON_GROUND, LandedState.IN_AIR)


def test_params_from_px4_names() -> None:
    p = LandDetectorParams.from_params(lambda name: {"LNDMC_ROT_MAX": 30.0, "LNDMC_TRIG_TIME": 0.6}[name])
    assert p.rot_max_rad_s == pytest.approx(math.radians(30.0)) and p.trigger_time_s == 0.6
    assert p.z_vel_max_m_s == 0.5 and LandDetectorParams.px4_defaults()["LNDMC_XY_VEL_MAX"] == 1.5
    with pytest.raises(ValueError, match="LNDMC_Z_VEL_MAX"):
        LandDetectorParams(z_vel_max_m_s=-1.0)


def test_closed_loop_touchdown_is_detected_within_3_s() -> None:
    """Land mode + position controller + point mass with a ground: thrust winds down, detector reports landed."""
    g, hover = GRAVITY_M_S2, 0.5
    p, v, bz, thrust, t = [0.0, 0.0, -3.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], hover, 0.0
    pc, det, land = PositionController(), in_air(), Land()
    land.start(NavState(t, (p[0], p[1], p[2]), (0.0, 0.0, 0.0), 0.0), t)
    touchdown = None
    while t < 20.0 and not det.landed:
        nav = NavState(t, (p[0], p[1], p[2]), (v[0], v[1], v[2]), 0.0, det.landed)
        sp = land.update(nav, t)
        out = pc.update(sp, nav, DT, ground_contact=det.ground_contact)
        det.update(t, (v[0], v[1], v[2]), out.thrust_normalized, velocity_setpoint_down_m_s=sp.velocity_ned_m_s[2])
        q = out.attitude_setpoint.attitude_wxyz
        assert q is not None
        bzd = quat_rotate(q, (0.0, 0.0, 1.0))
        bz = [bz[i] + 0.2 * (bzd[i] - bz[i]) for i in range(3)]
        thrust += 0.5 * (out.thrust_normalized - thrust)
        acc = [-bz[i] * thrust / hover * g for i in range(3)]
        acc[2] += g
        v = [v[i] + acc[i] * DT for i in range(3)]
        p = [p[i] + v[i] * DT for i in range(3)]
        if p[2] >= 0.0:
            p[2], v = 0.0, [0.0, 0.0, 0.0]
            touchdown = t if touchdown is None else touchdown
        t += DT
    assert touchdown is not None and det.landed and det.landed_state is LandedState.ON_GROUND
    assert 1.0 <= t - touchdown < 3.0  # LNDMC_TRIG_TIME after thrust has wound down to the low-thrust level
