"""Seed 004's Qball-X4 in the SITL vehicle with the actuator faults of plant_sitl/physics/actuator_faults.py.

The rig advances the vehicle in simulated time only (the test is the vehicle's clock, as a lockstep companion is);
the process-level lockstep flight is in test_qball_lockstep_sitl.py. Each faulty flight is compared with the
fault-free flight of the same script, and the steady state with what the plant's physics predicts: with thrust
linear in the command (eq 9) a motor of effectiveness alpha needs the command u_hover / alpha (eq 65), a damaged
propeller (thrust coefficient 1 - d) needs its rotor spun sqrt(1 / (1 - d)) times faster.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest
from conftest import SimRig

from mavlink_bridge import commands
from mavlink_bridge.flight_log import read_log
from mavlink_bridge.mavlink import mavlink2 as M
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.server.vehicle_counters import VehicleFault

QBALL = load_airframe("qball_x4")
U_HOVER = QBALL.hover_thrust_normalized
HOVER_M = 2.0


def _qball(make_rig, **params: float):  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1, "SIM_NOISE_EN": 0, **params}, airframe="qball_x4")
    rig.takeoff(HOVER_M)
    return rig


def _watch(rig: SimRig, seconds: float) -> dict[str, float]:
    """Fly on in Hold; the worst altitude loss, tilt and yaw rate on the way."""
    start_alt = HOVER_M
    worst = {"alt_loss_m": 0.0, "tilt_deg": 0.0, "yaw_rate_rad_s": 0.0}

    def track() -> bool:
        s = rig.truth
        _, x, y, _ = s.attitude_wxyz
        worst["alt_loss_m"] = max(worst["alt_loss_m"], start_alt - rig.altitude_m)
        worst["tilt_deg"] = max(worst["tilt_deg"], math.degrees(math.acos(min(1.0, 1 - 2 * (x * x + y * y)))))
        worst["yaw_rate_rad_s"] = max(worst["yaw_rate_rad_s"], abs(s.body_rates_frd_rad_s[2]))
        return False

    rig.run(seconds, until=track)
    return worst


def _raw_inject(rig: SimRig, unit: float, failure_type: float, instance: float) -> int:
    """A standard pymavlink COMMAND_LONG MAV_CMD_INJECT_FAILURE (MAVSDK's encoding), its ACK result."""
    start = rig.now
    rig.api_link.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_INJECT_FAILURE, 0, unit, failure_type,
                                                     instance, 0, 0, 0, 0))  # fmt: skip
    rig.run(0.1)
    (ack,) = [m for m in rig.api_messages("COMMAND_ACK", start) if m.command == M.MAV_CMD_INJECT_FAILURE]
    return int(ack.result)


def test_qball_hovers_in_hold_with_px4s_default_inner_loop_at_200_hz(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = _qball(make_rig)
    assert rig.vehicle.plant.inner_loop_divider == 5  # 200 Hz at the 1 ms physics step
    assert rig.vehicle.params.get("MC_ROLLRATE_P") == pytest.approx(0.15)  # PX4 default, no [inner_loop] table
    worst = _watch(rig, 5.0)
    assert abs(rig.altitude_m - HOVER_M) < 0.05 and worst["tilt_deg"] < 1.0
    assert rig.truth.motor_commands == pytest.approx((U_HOVER,) * 4, abs=0.01)


def test_a_half_effective_motor_is_compensated_as_eq_65_predicts(make_rig) -> None:  # type: ignore[no-untyped-def]
    healthy, faulty = _qball(make_rig), _qball(make_rig)
    onset = round(faulty.now + 0.5, 3)
    for name, value in (("SIM_FLT_KIND", 1), ("SIM_FLT_MOT", 0), ("SIM_FLT_LOSS", 0.5), ("SIM_FLT_T", onset)):
        assert faulty.set_param(name, value) == pytest.approx(value)
    text_since = faulty.now
    calm, hit = _watch(healthy, 6.0), _watch(faulty, 6.0)
    print(f"\nQball hover, motor 0 at alpha 0.5: {hit} vs fault-free {calm}")
    assert hit["alt_loss_m"] > calm["alt_loss_m"] + 0.02 and hit["tilt_deg"] > calm["tilt_deg"] + 1.0
    assert abs(faulty.altitude_m - HOVER_M) < 0.1  # recovered: 0.86 of full command is still available
    u = faulty.truth.motor_commands
    assert u[0] == pytest.approx(U_HOVER / 0.5, rel=0.03)  # eq 65: the command doubles for the same thrust
    assert u[1:] == pytest.approx((U_HOVER,) * 3, rel=0.03)
    texts = [t for t in faulty.statustexts(text_since) if t.startswith("Fault: motor 0 effectiveness 0.500")]
    assert len(texts) == 1 and texts[0].endswith(" s (SIM_FLT_T)")
    logged_onset = float(texts[0].split("t=")[1].split(" s")[0])
    assert onset <= logged_onset <= onset + 0.004 + 1e-9  # the first 4 ms control period starting at or after SIM_FLT_T
    assert faulty.vehicle.plant.motor_effectiveness == (0.5, 1.0, 1.0, 1.0)


def test_pymavlink_inject_failure_motor_off_brings_the_plus_quad_down(make_rig) -> None:  # type: ignore[no-untyped-def]
    healthy, faulty = _qball(make_rig), _qball(make_rig)
    assert _raw_inject(faulty, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 3) == M.MAV_RESULT_ACCEPTED
    assert faulty.vehicle.params.get("SIM_MOT2_EFF") == 0.0  # instance 3 = motor 2 (front)
    calm, hit = _watch(healthy, 2.0), _watch(faulty, 2.0)
    print(f"\nQball hover, motor 2 off by INJECT_FAILURE: {hit} vs fault-free {calm}")
    assert calm["alt_loss_m"] < 0.05 and calm["yaw_rate_rad_s"] < 0.1
    assert hit["alt_loss_m"] > 1.0 or hit["yaw_rate_rad_s"] > 3.0  # a quad cannot hover on three rotors
    assert faulty.truth.rotor_speeds_rad_s[2] < 1.0  # the failed rotor spun down
    assert faulty.vehicle.counters.rejection_reasons.get(VehicleFault.HANDLER_ERROR, 0) == 0


def test_propeller_damage_spins_the_rotor_faster_where_a_loss_of_effectiveness_does_not(make_rig) -> None:  # type: ignore[no-untyped-def]
    damaged, weak = _qball(make_rig), _qball(make_rig)
    assert damaged.set_param("SIM_PROP0_DMG", 0.16) == pytest.approx(0.16)
    assert weak.set_param("SIM_MOT0_EFF", 0.84) == pytest.approx(0.84)
    _watch(damaged, 5.0), _watch(weak, 5.0)
    w_hover = QBALL.hover_rotor_speed_rad_s
    for rig in (damaged, weak):
        assert abs(rig.altitude_m - HOVER_M) < 0.05
    # Same lift from both rotors 0; the damaged one needs (1 - d)^-1/2 = 1.091 times the speed (seed 004 4.2).
    assert damaged.truth.rotor_speeds_rad_s[0] / w_hover == pytest.approx(1 / math.sqrt(0.84), rel=0.01)
    assert weak.truth.rotor_speeds_rad_s[0] / w_hover == pytest.approx(1.0, rel=0.01)
    assert weak.truth.motor_commands[0] == pytest.approx(U_HOVER / 0.84, rel=0.03)
    assert any("propeller 0 damage 0.160" in t for t in damaged.statustexts())


def test_total_thrust_loss_acts_on_every_motor(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = _qball(make_rig)
    assert rig.set_param("SIM_THR_EFF", 0.7) == pytest.approx(0.7)
    worst = _watch(rig, 6.0)
    assert rig.vehicle.plant.motor_effectiveness == pytest.approx((0.7,) * 4)
    assert worst["alt_loss_m"] > 0.05 and abs(rig.altitude_m - HOVER_M) < 0.1  # dips, then the integrator holds
    assert rig.truth.motor_commands == pytest.approx((U_HOVER / 0.7,) * 4, rel=0.03)
    assert rig.set_param("SIM_THR_EFF", 1.0) == 1.0
    assert any(t.startswith("Fault cleared: thrust healthy") for t in rig.statustexts())


def test_faults_are_logged_with_their_onset_time(make_rig, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    log_path = tmp_path / "vehicle.mcap"
    rig = make_rig({"SYS_FAILURE_EN": 1, "SIM_PROP3_DMG": 0.12}, airframe="qball_x4", log_path=log_path)
    rig.run(0.2)
    onset = round(rig.now + 0.3, 3)
    for name, value in (("SIM_FLT_KIND", 2), ("SIM_FLT_LOSS", 0.3), ("SIM_FLT_T", onset)):
        rig.set_param(name, value)
    rig.run(0.5)
    assert _raw_inject(rig, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 1) == M.MAV_RESULT_ACCEPTED
    rig.close()
    faults = [(t, r) for topic, t, r in read_log(log_path) if topic == "/vehicle/fault"]
    assert [(r["kind"], r["motor"], r["source"]) for _, r in faults] == [
        ("PROPELLER_DAMAGE", 3, "start-up"), ("THRUST_LOSS", -1, "SIM_FLT_T"), ("MOTOR_FAILURE", 0, "INJECT_FAILURE")]
    assert faults[0][0] == 0.0 and faults[1][0] == pytest.approx(onset, abs=0.004)  # one 4 ms control period
    assert faults[1][1]["value"] == pytest.approx(0.7) and faults[2][1]["motor_effectiveness"] == [0.0, 1, 1, 1]


def test_bad_fault_values_are_refused_with_a_reason_and_change_nothing(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1}, airframe="qball_x4")
    for name, value in (("SIM_MOT0_EFF", 1.5), ("SIM_MOT1_EFF", math.nan), ("SIM_PROP2_DMG", -0.1),
                        ("SIM_FLT_MOT", 4), ("SIM_THR_EFF", math.inf)):  # fmt: skip
        since = rig.now
        is_int = name == "SIM_FLT_MOT"  # INT32 travels bytewise in param_value (PX4, MAVSDK)
        raw = struct.unpack("<f", struct.pack("<i", int(value)))[0] if is_int else value
        kind = M.MAV_PARAM_TYPE_INT32 if is_int else M.MAV_PARAM_TYPE_REAL32
        rig.api_link.send(M.MAVLink_param_set_message(1, 1, name.encode(), raw, kind))
        rig.run(0.1)
        assert any(t.startswith("Fault parameter refused") and name in t for t in rig.statustexts(since)), name
    assert rig.vehicle.faults.state.healthy
    # INJECT_FAILURE: NaN or infinite unit, a motor that does not exist, a type PX4 has no motor model for.
    bad = [(math.nan, 1, 1, M.MAV_RESULT_DENIED), (M.FAILURE_UNIT_SYSTEM_MOTOR, 1, 9, M.MAV_RESULT_DENIED),
           (M.FAILURE_UNIT_SYSTEM_MOTOR, 1, -1, M.MAV_RESULT_DENIED),
           (M.FAILURE_UNIT_SYSTEM_MOTOR, 1, math.inf, M.MAV_RESULT_DENIED),
           (M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_SLOW, 1, M.MAV_RESULT_UNSUPPORTED)]  # fmt: skip
    for unit, failure_type, instance, result in bad:
        rig.run(1.05)  # refusal texts are limited to 1/s per MAV_RESULT (issue 12): one refusal per second here
        since = rig.now
        assert _raw_inject(rig, unit, failure_type, instance) == result, (unit, failure_type, instance)
        assert rig.statustexts(since), "refused without a reason"
    assert any("SIM_MOT<i>_EFF" in t for t in rig.statustexts())  # SLOW points at the parameters
    assert rig.vehicle.faults.state.healthy
    assert rig.vehicle.counters.rejection_reasons.get(VehicleFault.HANDLER_ERROR, 0) == 0
    motor_ok = commands.inject_failure(commands.FailureUnit.SYSTEM_MOTOR, commands.FailureType.OK, 0)
    assert rig.command(motor_ok).accepted  # still answering
