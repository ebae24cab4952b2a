"""Seed 004 part 2 over MAVLink: frames, the flatness trajectory type, the FT-MPC tracking cap, one lockstep flight.

The math is in-process; one short lockstep flight (plant-sitl as its own process, SET_ACTUATOR_CONTROL_TARGET in
OFFBOARD) checks the wiring: the vehicle flies the companion's rotor commands, the fault event reaches it, and the
MHE fed by SERVO_OUTPUT_RAW finds the fault. The paper scenarios are the bench (companion bench ftmpc_paper).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.experiments.ftmpc_004.qball_frames import (
    chapter_alpha_from_px4,
    chapter_state,
    px4_alpha_params,
    px4_motor_commands,
)
from companion.experiments.ftmpc_004.rotor_controllers import HoverController
from companion.experiments.ftmpc_004.rotor_flight import ParamEvent, fly_rotors
from companion.ftc.flatness_reference import FTC_TRAJECTORIES
from companion.ftc.ft_mpc import FtMpc
from companion.ftc.qball_model import load_qball_airframe
from companion.references import TrajectoryConfigError, from_config
from companion.runtime.flight_types import place_trajectory
from companion.runtime.mission_config import Segment
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import VehicleState

P = load_qball_airframe()


def test_ned_frd_state_maps_to_the_chapters_z_up_frame() -> None:
    q = euler_to_quat(0.1, 0.2, 0.3)
    s = VehicleState(0.0, (1.0, 2.0, -3.0), (0.5, -0.5, -1.0), q, (0.0, 0.0, 0.0))
    y = chapter_state(s)
    assert y[0:3] == pytest.approx([1.0, -2.0, 3.0]) and y[6:9] == pytest.approx([0.5, 0.5, 1.0])
    assert y[3:6] == pytest.approx([-0.2, 0.1, -0.3])  # θ = −pitch, φ = roll, ψ = −yaw
    # pitch nose down (negative FRD pitch) is the chapter's θ > 0, which eq. 4 turns into +x acceleration
    assert chapter_state(VehicleState(0.0, (0, 0, 0), (0, 0, 0), euler_to_quat(0.0, -0.1, 0.0)))[3] > 0


def test_rotor_numbering_is_the_airframe_files() -> None:
    # chapter 1 back, 2 front, 3 left, 4 right = PX4 motors 3, 2, 1, 0
    assert px4_motor_commands(np.array([0.01, 0.02, 0.03, 0.04]), 0.1) == pytest.approx([0.4, 0.3, 0.2, 0.1])
    assert px4_alpha_params((0.9, 0.7, 0.8, 1.0)) == {
        "SIM_MOT3_EFF": 0.9, "SIM_MOT2_EFF": 0.7, "SIM_MOT1_EFF": 0.8, "SIM_MOT0_EFF": 1.0,
    }  # fmt: skip
    assert chapter_alpha_from_px4((1.0, 0.8, 0.7, 0.9)) == pytest.approx([0.9, 0.7, 0.8, 1.0])


def test_flatness_trajectory_type_goes_rest_to_rest_in_ned_and_replans_continuously() -> None:
    cfg = {"name": "flatness_004", "start_ned_m": [0, 0, -2], "goal_ned_m": [20, -30, -2]}
    ref = from_config(cfg, FTC_TRAJECTORIES)
    assert ref.duration_s == pytest.approx(7.05, abs=0.01)  # the tilt_margin reading (results table)
    end = ref.sample(ref.duration_s)
    assert end.position_ned_m == pytest.approx((20.0, -30.0, -2.0), abs=1e-6)
    assert np.linalg.norm(end.velocity_ned_m_s) < 1e-6
    mid = ref.sample(0.5 * ref.duration_s)
    assert mid.velocity_ned_m_s[0] > 0 and mid.velocity_ned_m_s[1] < 0  # (x, y) = (20, 30) m is north and west
    new = ref.replanned(2.5, (1.0, 1.0, 1.0, 0.75))  # type: ignore[attr-defined]
    a, b = ref.sample(2.5), new.sample(2.5)
    assert b.position_ned_m == pytest.approx(a.position_ned_m, abs=1e-9)
    assert b.velocity_ned_m_s == pytest.approx(a.velocity_ned_m_s, abs=1e-9)
    assert new.duration_s > ref.duration_s
    with pytest.raises(TrajectoryConfigError, match="reading"):
        from_config({"name": "flatness_004", "reading": "nonsense"}, FTC_TRAJECTORIES)
    with pytest.raises(TrajectoryConfigError, match="literal"):
        from_config({"name": "flatness_004", "reading": "literal"}, FTC_TRAJECTORIES)  # ρ T_max < hover: named


def test_a_mission_segment_flies_the_flatness_type_from_where_the_vehicle_is() -> None:
    seg = Segment("mpc", 10.0, {"name": "flatness_004", "goal_ned_m": [5.0, 5.0, 0.0]})
    traj = place_trajectory(seg, (1.0, 2.0, -3.0))  # origin "start": the plan begins at the vehicle
    assert traj.sample(0.0).position_ned_m == pytest.approx((1.0, 2.0, -3.0))
    assert traj.sample(traj.duration_s).position_ned_m == pytest.approx((6.0, 7.0, -3.0), abs=1e-6)
    with pytest.raises(TrajectoryConfigError, match="flatness_004"):
        from_config({"name": "flatness_004"})  # the references layer alone does not know it: the mission loader does


def test_tracking_ft_mpc_never_commands_above_the_cap() -> None:
    mpc = FtMpc(P)
    rng = np.random.default_rng(3)
    cap = np.full(4, 0.6 * P.max_pwm)
    for _ in range(30):
        y = np.concatenate([rng.normal(0, 1, 3), rng.normal(0, 0.2, 3), rng.normal(0, 1, 6)])
        ref = np.zeros(12)
        ff = rng.uniform(0.2, 0.9, 4) * P.max_pwm
        u = mpc.step(y, np.zeros(4), reference_state=ref, feedforward_pwm=ff, pwm_max=cap)
        assert np.all(u <= cap + 1e-12) and np.all(u >= 0)


def test_one_lockstep_flight_with_rotor_commands_and_the_mhe_on_servo_outputs() -> None:
    alpha = np.array([1.0, 0.7, 1.0, 1.0])
    ctl = HoverController(P, "ft_mpc_mhe", np.array([0.0, 0.0, 1.0, 0.0]), fault_time_s=2.5, alpha_after=alpha)
    rec = fly_rotors(ctl, max_pwm=P.max_pwm, duration_s=4.0, vehicle_params={"SIM_SEED": 7},
                     events=[ParamEvent(2.5, px4_alpha_params(tuple(alpha)))])  # fmt: skip
    assert rec.error is None
    a = rec.arrays()
    assert a["t_s"].size == pytest.approx(200, abs=2)  # 50 Hz for 4 s of vehicle time
    assert rec.events_sent and rec.events_sent[0][0] == pytest.approx(2.5, abs=0.021)
    assert 0.7 < a["y"][-1, 2] < 1.3 and math.hypot(*a["y"][-1, 0:2]) < 0.3  # flying near (0, 0, 1 m)
    assert np.max(np.abs(a["alpha_hat"][-1] - alpha)) < 0.05  # the MHE found rotor 2's loss within 1.5 s
