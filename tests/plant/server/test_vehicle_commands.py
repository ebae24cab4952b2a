"""Commands against the whole SitlVehicle in simulated time: arming, modes, takeoff/land/RTL,
reposition, retransmissions and failure injection.

PX4 behaviour from px4_mavlink_facts.md §3 (arming, COM_DISARM_LAND), §5 (command path,
DO_SET_MODE, NAV_TAKEOFF with NaN altitude -> MIS_TAKEOFF_ALT, MAVSDK's parameter sequence) and
ecosystem_reliability.md §C.7 (a retransmission is not executed twice).
"""

from __future__ import annotations

import math

import pytest
from conftest import SimRig

from mavlink_bridge import commands
from mavlink_bridge.geo import ned_to_geo
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.mavlink import new_codec
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, LandedState

HOVER = AttitudeSetpoint(attitude_wxyz=(1.0, 0.0, 0.0, 0.0), thrust_normalized=0.5)
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = (
    M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED,
)  # fmt: skip


def raw_command_long(rig: SimRig, command: int, params: list[float], confirmation: int = 0) -> None:
    p = [*params, *[math.nan] * (7 - len(params))]
    rig.api_link.send(M.MAVLink_command_long_message(1, 1, command, confirmation, *p))


def drop_acks(rig: SimRig) -> None:
    """Lose every COMMAND_ACK waiting in the API client's inbox (datagrams may batch several frames)."""
    codec = new_codec(255, 0)
    inbox = rig.api_link._inbox
    kept = [bytes(m.get_msgbuf()) for d in inbox for m in codec.parse_buffer(d) or () if m.get_type() != "COMMAND_ACK"]
    inbox.clear()
    inbox.extend(kept)


def acks(rig: SimRig, command: int, since_s: float) -> list[int]:
    return [int(m.result) for m in rig.api_messages("COMMAND_ACK", since_s) if m.command == command]


# Arming --------------------------------------------------------------------------------------
def test_arm_and_disarm_acks(rig: SimRig) -> None:
    rig.run(0.5)
    assert rig.command(commands.arm()).result == ACCEPTED
    assert rig.wait_until(lambda: rig.api.status is not None and rig.api.status.armed, 1.5)
    assert rig.command(commands.disarm()).result == ACCEPTED
    assert rig.wait_until(lambda: not rig.api.status.armed, 1.5)  # type: ignore[union-attr]
    bad = rig.command(commands.make_command(M.MAV_CMD_COMPONENT_ARM_DISARM, [2.0]))
    assert bad.result == UNSUPPORTED and not rig.vehicle.commander.armed


def test_arming_in_offboard_without_a_signal_is_refused_with_a_statustext(rig: SimRig) -> None:
    rig.run(0.5, HOVER)
    assert rig.set_mode(FlightMode.OFFBOARD, HOVER).accepted  # disarmed, stream alive
    rig.run(1.5)  # stream stops; disarmed, so no failsafe: still OFFBOARD
    assert rig.mode() == FlightMode.OFFBOARD
    start = rig.now
    acks = [rig.command(commands.arm(force=force)) for force in (False, True)]  # forced still checks (facts §3)
    assert all(a.result == TEMP_REJECTED for a in acks) and not rig.vehicle.commander.armed
    assert "No offboard signal" in acks[0].text
    # The same refusal again within a second: ACKed, its STATUSTEXT held back (<= 1/s per category, issue 12).
    assert [t for t in rig.statustexts(start) if "No offboard signal" in t] == ["Arming denied: No offboard signal"]
    rig.run(0.3, HOVER)  # the stream is back: arming works
    assert rig.command(commands.arm(), HOVER).accepted


def test_disarm_in_flight_needs_force(rig: SimRig) -> None:
    rig.takeoff(3.0)
    start = rig.now
    assert rig.command(commands.disarm()).result == TEMP_REJECTED
    assert rig.vehicle.commander.armed and any("not landed" in t for t in rig.statustexts(start))
    assert rig.command(commands.disarm(force=True)).accepted  # kill
    rig.run(0.4)
    assert not rig.vehicle.commander.armed and rig.truth.velocity_ned_m_s[2] > 2.0  # falling
    rig.run(1.5)
    assert rig.altitude_m < 0.05


def test_auto_disarm_without_takeoff_after_com_disarm_prflt(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"COM_DISARM_PRFLT": 3.0})
    assert rig.command(commands.arm()).accepted
    armed_at = rig.now
    assert rig.wait_until(lambda: not rig.vehicle.commander.armed, 10.0)
    assert rig.now - armed_at == pytest.approx(3.0, abs=0.1)


# Modes ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("main", "sub", "result", "mode"),
    [
        (1, 0, TEMP_REJECTED, None),  # MANUAL: no manual control input (test_px4_manual_control)
        (2, 0, TEMP_REJECTED, None),  # ALTCTL: no manual control input (test_px4_manual_control)
        (3, 0, TEMP_REJECTED, None),  # POSCTL: likewise
        (4, 0, TEMP_REJECTED, None),  # AUTO with sub 0 -> Mission (PX4 commander), but no mission uploaded
        (4, 1, TEMP_REJECTED, None),  # READY is not selectable
        (4, 2, ACCEPTED, FlightMode.TAKEOFF),
        (4, 3, ACCEPTED, FlightMode.HOLD),
        (4, 4, TEMP_REJECTED, None),  # Mission without a valid mission (PX4 auto_mission_missing)
        (4, 5, ACCEPTED, FlightMode.RTL),
        (4, 6, ACCEPTED, FlightMode.LAND),
        (4, 8, TEMP_REJECTED, None),  # FOLLOW_TARGET: not simulated
        (5, 0, TEMP_REJECTED, None),  # ACRO: likewise
        (6, 0, TEMP_REJECTED, None),  # OFFBOARD without a stream
        (7, 0, TEMP_REJECTED, None),  # STABILIZED: likewise
        (8, 0, TEMP_REJECTED, None),  # RATTITUDE (legacy)
        (99, 0, TEMP_REJECTED, None),
    ],
)
def test_do_set_mode_px4_values_when_armed_on_the_ground(
    rig: SimRig, main: int, sub: int, result: int, mode: FlightMode | None
) -> None:
    assert rig.command(commands.arm()).accepted
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED
    ack = rig.command(commands.make_command(M.MAV_CMD_DO_SET_MODE, [base, main, sub]))
    assert ack.result == result
    assert rig.mode() == (mode if mode is not None else FlightMode.HOLD)
    if mode is not None:
        assert rig.wait_until(lambda: rig.api.status is not None and rig.api.status.mode == mode, 1.5)


def test_do_set_mode_one_ack_per_command_and_nan_mode_denied(rig: SimRig) -> None:
    start = rig.now
    assert rig.set_mode(FlightMode.HOLD).accepted
    ack = rig.command(commands.make_command(M.MAV_CMD_DO_SET_MODE, [1.0, math.nan, math.nan]))
    assert ack.result == DENIED
    rig.run(1.0)
    assert acks(rig, M.MAV_CMD_DO_SET_MODE, start) == [ACCEPTED, DENIED]


def test_takeoff_refused_when_disarmed(rig: SimRig) -> None:
    assert rig.command(commands.takeoff()).result == TEMP_REJECTED
    assert rig.mode() == FlightMode.HOLD and rig.altitude_m < 0.05


# Takeoff, land, return -----------------------------------------------------------------------
def test_takeoff_with_nan_altitude_climbs_to_mis_takeoff_alt_then_holds(rig: SimRig) -> None:
    assert rig.set_param("MIS_TAKEOFF_ALT", 4.0) == pytest.approx(4.0)  # MAVSDK set_takeoff_altitude
    assert rig.command(commands.arm()).accepted
    assert rig.command(commands.takeoff()).accepted
    assert rig.mode() == FlightMode.TAKEOFF
    assert rig.wait_until(
        lambda: rig.api_messages("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_TAKEOFF, 2.0
    )
    assert rig.wait_mode(FlightMode.HOLD, 15.0)
    assert rig.altitude_m == pytest.approx(4.0, abs=0.85)  # NAV_MC_ALT_RAD (0.8 m) acceptance
    rig.run(3.0)
    assert rig.mode() == FlightMode.HOLD
    assert rig.altitude_m == pytest.approx(4.0, abs=0.15)
    n, e, _ = rig.truth.position_ned_m
    assert math.hypot(n, e) < 0.3
    assert rig.api_messages("EXTENDED_SYS_STATE")[-1].landed_state == M.MAV_LANDED_STATE_IN_AIR


def test_takeoff_to_an_amsl_altitude(rig: SimRig) -> None:
    assert rig.command(commands.arm()).accepted
    assert rig.command(commands.takeoff(rig.config.home.altitude_amsl_m + 3.0)).accepted
    assert rig.wait_mode(FlightMode.HOLD, 15.0)
    rig.run(2.0)
    assert rig.altitude_m == pytest.approx(3.0, abs=0.15)


def test_land_then_auto_disarm_after_com_disarm_land(rig: SimRig) -> None:
    rig.takeoff(3.0)
    assert rig.command(commands.land()).accepted
    assert rig.mode() == FlightMode.LAND
    landed_at: list[float] = []

    def landed_then_disarmed() -> bool:
        if not landed_at and rig.vehicle.control.landed:
            landed_at.append(rig.now)
        return not rig.vehicle.commander.armed

    assert rig.wait_until(landed_then_disarmed, 20.0)
    assert landed_at, "disarmed before the land detector said landed"
    assert rig.now - landed_at[0] == pytest.approx(2.0, abs=0.1)  # COM_DISARM_LAND
    assert rig.altitude_m < 0.05 and rig.mode() == FlightMode.HOLD  # back to Hold after disarm
    assert rig.wait_until(
        lambda: (
            rig.api.status is not None
            and not rig.api.status.armed
            and rig.api.status.landed_state == LandedState.ON_GROUND
        ),
        1.5,
    )


def test_reposition_with_command_int_then_return_to_launch(rig: SimRig) -> None:
    rig.takeoff(3.0)
    assert rig.set_param("RTL_RETURN_ALT", 6.0) == pytest.approx(6.0)
    target = ned_to_geo((12.0, -5.0, 0.0), rig.config.home)
    reposition = commands.make_command(
        M.MAV_CMD_DO_REPOSITION,
        [-1.0, 1.0, 0.0, math.nan, target.latitude_deg * 1e7, target.longitude_deg * 1e7,
         rig.config.home.altitude_amsl_m + 4.0],
        use_int=True, frame=M.MAV_FRAME_GLOBAL_INT,
    )  # fmt: skip
    assert rig.command(reposition).accepted
    assert rig.mode() == FlightMode.HOLD

    def near(n: float, e: float, alt: float, tol: float) -> bool:
        p = rig.truth.position_ned_m
        return math.dist((p[0], p[1], -p[2]), (n, e, alt)) < tol

    # PX4's goto lands within a few decimetres; this vehicle overshoots ~0.7 m on a 13 m move (reported).
    assert rig.wait_until(lambda: near(12.0, -5.0, 4.0, 1.0), 15.0)
    rig.run(5.0)
    assert near(12.0, -5.0, 4.0, 0.6)
    ack = rig.command(commands.make_command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    assert ack.accepted and rig.mode() == FlightMode.RTL
    peak = [0.0]

    def home_and_disarmed() -> bool:
        peak[0] = max(peak[0], rig.altitude_m)
        return not rig.vehicle.commander.armed

    assert rig.wait_until(home_and_disarmed, 60.0)
    assert peak[0] == pytest.approx(6.0, abs=0.5)  # climbed to RTL_RETURN_ALT first
    n, e, _ = rig.truth.position_ned_m
    assert math.hypot(n, e) < 0.5 and rig.altitude_m < 0.05


def test_reposition_with_command_long_altitude_only(rig: SimRig) -> None:
    rig.takeoff(2.5)
    cmd = commands.make_command(
        M.MAV_CMD_DO_REPOSITION, [-1.0, 1.0, 0.0, math.nan, math.nan, math.nan, rig.config.home.altitude_amsl_m + 5.0]
    )
    assert rig.command(cmd).accepted
    rig.run(6.0)
    assert rig.altitude_m == pytest.approx(5.0, abs=0.2)
    n, e, _ = rig.truth.position_ned_m
    assert math.hypot(n, e) < 0.3


def test_reposition_refused_when_disarmed(rig: SimRig) -> None:
    cmd = commands.make_command(M.MAV_CMD_DO_REPOSITION, [-1.0, 1.0, 0.0, math.nan, 47.4, 8.5, 500.0])
    assert rig.command(cmd).result == TEMP_REJECTED


# Retransmissions -----------------------------------------------------------------------------
def test_retransmission_after_a_lost_ack_is_acked_again_but_not_executed_twice(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    start = rig.now
    executed = rig.vehicle.commands.executed
    restore = commands.inject_failure(commands.FailureUnit.SYSTEM_MOTOR, commands.FailureType.OK, 0)
    pending = rig.api.send_command(restore)  # VehicleLink: 0.5 s ACK timeout, then confirmation 1
    rig.step(0.02)  # executed and ACKed ...
    drop_acks(rig)  # ... but the ACK is lost on the way back
    assert rig.wait_until(lambda: pending.done, 2.0)
    assert pending.accepted and pending.attempts == 2
    assert acks(rig, M.MAV_CMD_INJECT_FAILURE, start) == [ACCEPTED]  # the one that got through
    assert rig.vehicle.commands.executed == executed + 1 and rig.vehicle.commands.duplicates == 1
    assert len([t for t in rig.statustexts(start) if "Injected motor failure" in t]) == 1


def test_retransmitted_takeoff_does_not_restart_the_takeoff(rig: SimRig) -> None:
    assert rig.set_param("MIS_TAKEOFF_ALT", 2.5) == pytest.approx(2.5)
    assert rig.command(commands.arm()).accepted
    start = rig.now
    raw_command_long(rig, M.MAV_CMD_NAV_TAKEOFF, [])
    rig.run(0.5)
    raw_command_long(rig, M.MAV_CMD_NAV_TAKEOFF, [], confirmation=1)
    raw_command_long(rig, M.MAV_CMD_NAV_TAKEOFF, [], confirmation=2)
    rig.run(0.2)
    assert acks(rig, M.MAV_CMD_NAV_TAKEOFF, start) == [ACCEPTED] * 3
    assert rig.vehicle.commands.duplicates == 2
    assert rig.wait_mode(FlightMode.HOLD, 15.0)
    assert rig.now - start < 8.0
    rig.run(2.0)
    assert rig.altitude_m == pytest.approx(2.5, abs=0.15)


def test_a_new_transmission_with_confirmation_zero_is_executed_again(rig: SimRig) -> None:
    executed = rig.vehicle.commands.executed
    for _ in range(2):
        raw_command_long(rig, M.MAV_CMD_DO_SET_MODE, [1.0, 4.0, 3.0])
        rig.run(0.1)
    assert rig.vehicle.commands.executed == executed + 2 and rig.vehicle.commands.duplicates == 0


def test_commands_for_another_system_get_no_ack(rig: SimRig) -> None:
    start = rig.now
    rig.api_link.send(M.MAVLink_command_long_message(2, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    rig.api_link.send(M.MAVLink_command_long_message(1, 5, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    rig.run(0.5)
    assert acks(rig, M.MAV_CMD_COMPONENT_ARM_DISARM, start) == [] and not rig.vehicle.commander.armed
    rig.api_link.send(M.MAVLink_command_long_message(0, 0, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    rig.run(0.2)
    assert acks(rig, M.MAV_CMD_COMPONENT_ARM_DISARM, start) == [ACCEPTED] and rig.vehicle.commander.armed


def test_unknown_command_is_unsupported(rig: SimRig) -> None:
    assert rig.command(commands.make_command(31999, [1.0])).result == UNSUPPORTED


# Failures ------------------------------------------------------------------------------------
def _hover_then(rig: SimRig, seconds: float) -> tuple[float, float]:
    """Run, returning (altitude lost, peak |yaw rate|)."""
    alt0 = rig.altitude_m
    peak = [0.0]

    def track() -> bool:
        peak[0] = max(peak[0], abs(rig.truth.body_rates_frd_rad_s[2]))
        return False

    rig.run(seconds, until=track)
    return alt0 - rig.altitude_m, peak[0]


def test_inject_failure_needs_sys_failure_en_then_a_motor_fails(rig: SimRig) -> None:
    rig.takeoff(5.0)
    motor_off = commands.inject_failure(commands.FailureUnit.SYSTEM_MOTOR, commands.FailureType.OFF, 1)
    start = rig.now
    assert rig.command(motor_off).result == DENIED
    assert any("SYS_FAILURE_EN" in t for t in rig.statustexts(start))
    lost, spin = _hover_then(rig, 1.0)
    assert abs(lost) < 0.1 and spin < 0.2  # nothing happened
    assert rig.set_param("SYS_FAILURE_EN", 1) == 1
    assert rig.command(motor_off).accepted
    assert rig.vehicle.params.get("SIM_MOT0_EFF") == 0.0  # instance 1 = motor 0
    lost, spin = _hover_then(rig, 1.5)
    assert lost > 1.0 or spin > 3.0, (lost, spin)  # a quad cannot hold on three motors


def test_inject_failure_unsupported_units_and_types(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"SYS_FAILURE_EN": 1})
    flow = commands.inject_failure(commands.FailureUnit.SENSOR_OPTICAL_FLOW, commands.FailureType.OFF)
    assert rig.command(flow).result == UNSUPPORTED  # no such sensor (the sensors: test_px4_failure_injection)
    stuck = commands.inject_failure(commands.FailureUnit.SYSTEM_MOTOR, commands.FailureType.STUCK, 1)
    assert rig.command(stuck).result == UNSUPPORTED
    bad_instance = commands.inject_failure(commands.FailureUnit.SYSTEM_MOTOR, commands.FailureType.OFF, 9)
    assert rig.command(bad_instance).result == DENIED
    assert all(rig.vehicle.params.get(f"SIM_MOT{i}_EFF") == 1.0 for i in range(4))


def test_scheduled_motor_failure_from_parameters(rig: SimRig) -> None:
    rig.takeoff(5.0)
    fail_at = round(rig.now + 1.0, 3)
    assert rig.set_param("SIM_MOT_FAIL_IDX", 2) == 2  # INT32, bytewise
    assert rig.set_param("SIM_MOT_FAIL_T", fail_at) == pytest.approx(fail_at)
    lost, spin = _hover_then(rig, 0.9)
    assert abs(lost) < 0.1 and spin < 0.2
    text_since = rig.now
    lost, spin = _hover_then(rig, 1.6)
    assert any("Motor 2 failure" in t for t in rig.statustexts(text_since))
    assert rig.vehicle.params.get("SIM_MOT2_EFF") == 0.0
    assert lost > 1.0 or spin > 3.0, (lost, spin)
