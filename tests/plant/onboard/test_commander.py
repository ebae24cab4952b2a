"""Commander: arming, modes, offboard signal, offboard-loss failsafe, auto-disarm (facts §1, §3).

Time is simulated: the vehicle calls ``update`` every 4 ms (250 Hz, the SIH step), so a time
assertion is exact to one step.
"""

from __future__ import annotations

import pytest

from mavlink_bridge.types import FlightMode
from plant_sitl.onboard.commander import (
    ACCEPTED,
    DENIED,
    TEMPORARILY_REJECTED,
    Commander,
    Decision,
    Failsafe,
)

DT = 0.004
PX4_DEFAULTS = {
    "COM_OF_LOSS_T": 1.0,
    "COM_OBL_RC_ACT": 0,
    "NAV_RCL_ACT": 2,
    "COM_FAIL_ACT_T": 5.0,
    "COM_DISARM_LAND": 2.0,
    "COM_DISARM_PRFLT": 10.0,
}


class Vehicle:
    """A commander with dict-backed params, a recorded STATUSTEXT and a simulated clock."""

    def __init__(self, **params: float) -> None:
        self.params = dict(PX4_DEFAULTS) | params
        self.texts: list[tuple[int, str]] = []
        self.commander = Commander(self.params.__getitem__, lambda sev, text: self.texts.append((sev, text)))
        self.t = 0.0
        self.landed = True
        self.modes: list[FlightMode] = [self.commander.mode]

    def run(self, duration_s: float, *, setpoints: bool = False) -> None:
        steps = round(duration_s / DT)
        for _ in range(steps):
            self.t += DT
            if setpoints:
                self.commander.offboard_setpoint(self.t)
            self.commander.update(self.t, self.landed)
            if self.commander.mode != self.modes[-1]:
                self.modes.append(self.commander.mode)

    def run_until(self, predicate: object, limit_s: float) -> float:
        """Step until predicate() holds; returns the time (bounded by limit_s)."""
        assert callable(predicate)
        end = self.t + limit_s
        while not predicate():
            assert self.t < end, "condition not reached"
            self.run(DT)
        return self.t

    def mode(self, mode: FlightMode) -> Decision:
        decision = self.commander.request_mode(mode, self.t)
        if self.commander.mode != self.modes[-1]:
            self.modes.append(self.commander.mode)
        return decision

    def start_offboard_flight(self) -> None:
        """Stream setpoints, switch to OFFBOARD, arm, take off and fly a little."""
        self.run(0.5, setpoints=True)
        assert self.mode(FlightMode.OFFBOARD).accepted
        assert self.commander.arm(self.t, self.landed).accepted
        self.landed = False
        self.run(2.0, setpoints=True)

    def texts_with(self, fragment: str) -> list[str]:
        return [text for _, text in self.texts if fragment in text]


def test_boot_state() -> None:
    c = Vehicle().commander
    assert c.mode is FlightMode.HOLD
    assert not c.armed and not c.terminated
    assert c.failsafe is Failsafe.NONE


# Offboard signal ---------------------------------------------------------------------------------


def test_offboard_refused_without_a_signal() -> None:
    v = Vehicle()
    decision = v.mode(FlightMode.OFFBOARD)
    assert decision.result == TEMPORARILY_REJECTED
    assert "No offboard signal" in decision.text
    assert v.commander.mode is FlightMode.HOLD


def test_offboard_accepted_with_a_signal() -> None:
    v = Vehicle()
    v.run(0.2, setpoints=True)
    decision = v.mode(FlightMode.OFFBOARD)
    assert decision == Decision(ACCEPTED)
    assert v.commander.mode is FlightMode.OFFBOARD


@pytest.mark.parametrize(("age_s", "alive"), [(0.0, True), (0.5, True), (0.996, True), (1.0, False), (5.0, False)])
def test_signal_is_alive_while_younger_than_com_of_loss_t(age_s: float, alive: bool) -> None:
    c = Vehicle().commander
    c.offboard_setpoint(10.0)
    assert c.offboard_signal_alive(10.0 + age_s) is alive
    assert c.request_mode(FlightMode.OFFBOARD, 10.0 + age_s).accepted is alive


def test_com_of_loss_t_is_read_live() -> None:
    v = Vehicle(COM_OF_LOSS_T=3.0)
    v.commander.offboard_setpoint(0.0)
    assert v.commander.offboard_signal_alive(2.5)
    v.params["COM_OF_LOSS_T"] = 1.0
    assert not v.commander.offboard_signal_alive(2.5)


def test_arming_in_offboard_refused_without_signal() -> None:
    v = Vehicle()
    v.run(0.2, setpoints=True)
    assert v.mode(FlightMode.OFFBOARD).accepted
    v.run(1.5)  # stream stops while disarmed
    decision = v.commander.arm(v.t, landed=True)
    assert decision.result == TEMPORARILY_REJECTED
    assert "No offboard signal" in decision.text
    assert not v.commander.armed
    v.run(0.1, setpoints=True)
    assert v.commander.arm(v.t, landed=True).accepted


# Offboard loss ----------------------------------------------------------------------------------


def test_offboard_loss_holds_then_returns_after_com_fail_act_t() -> None:
    v = Vehicle()
    v.start_offboard_flight()
    last_setpoint = v.t
    t_hold = v.run_until(lambda: v.commander.mode is FlightMode.HOLD, 2.0)
    assert t_hold == pytest.approx(last_setpoint + 1.0, abs=DT + 1e-9)
    assert v.commander.failsafe is Failsafe.OFFBOARD_LOSS
    assert v.texts_with("offboard control lost")
    t_rtl = v.run_until(lambda: v.commander.mode is FlightMode.RTL, 10.0)
    assert t_rtl == pytest.approx(t_hold + 5.0, abs=DT + 1e-9)  # NAV_RCL_ACT 2 = Return
    assert v.modes == [FlightMode.HOLD, FlightMode.OFFBOARD, FlightMode.HOLD, FlightMode.RTL]
    assert v.commander.armed


def test_com_obl_rc_act_land_without_delay_lands_directly() -> None:
    v = Vehicle(COM_OBL_RC_ACT=4, COM_FAIL_ACT_T=0.0)
    v.start_offboard_flight()
    last_setpoint = v.t
    t_land = v.run_until(lambda: v.commander.mode is not FlightMode.OFFBOARD, 2.0)
    assert v.commander.mode is FlightMode.LAND
    assert t_land == pytest.approx(last_setpoint + 1.0, abs=DT + 1e-9)
    assert v.modes == [FlightMode.HOLD, FlightMode.OFFBOARD, FlightMode.LAND]  # no Hold in between


@pytest.mark.parametrize(
    ("params", "final_mode", "armed", "terminated"),
    [
        ({"COM_OBL_RC_ACT": 0, "NAV_RCL_ACT": 2}, FlightMode.RTL, True, False),  # Position needs RC -> NAV_RCL_ACT
        ({"COM_OBL_RC_ACT": 1, "NAV_RCL_ACT": 3}, FlightMode.LAND, True, False),
        ({"COM_OBL_RC_ACT": 2, "NAV_RCL_ACT": 1}, FlightMode.HOLD, True, False),
        ({"COM_OBL_RC_ACT": 0, "NAV_RCL_ACT": 6}, FlightMode.HOLD, False, False),  # disarm (in the air!)
        ({"COM_OBL_RC_ACT": 0, "NAV_RCL_ACT": 5}, None, False, True),  # terminate
        ({"COM_OBL_RC_ACT": 3}, FlightMode.RTL, True, False),
        ({"COM_OBL_RC_ACT": 4}, FlightMode.LAND, True, False),
        ({"COM_OBL_RC_ACT": 5}, FlightMode.HOLD, True, False),
        ({"COM_OBL_RC_ACT": 7}, FlightMode.HOLD, False, False),
        ({"COM_OBL_RC_ACT": 6}, None, False, True),
    ],
)
def test_offboard_loss_actions(
    params: dict[str, float], final_mode: FlightMode | None, armed: bool, terminated: bool
) -> None:
    v = Vehicle(**params)
    v.start_offboard_flight()
    v.run(1.0 + 5.0 + 0.5)  # loss + COM_FAIL_ACT_T + margin
    if final_mode is not None:  # after termination the mode is not specified here
        assert v.commander.mode is final_mode
    assert v.commander.armed is armed
    assert v.commander.terminated is terminated


def test_user_mode_change_during_the_hold_cancels_the_action() -> None:
    v = Vehicle()
    v.start_offboard_flight()
    v.run_until(lambda: v.commander.mode is FlightMode.HOLD, 2.0)
    assert v.mode(FlightMode.POSCTL).accepted
    assert v.commander.failsafe is Failsafe.NONE
    v.run(10.0)
    assert v.commander.mode is FlightMode.POSCTL


def test_offboard_again_after_the_stream_resumes() -> None:
    v = Vehicle()
    v.start_offboard_flight()
    v.run_until(lambda: v.commander.mode is FlightMode.HOLD, 2.0)
    v.run(0.2, setpoints=True)
    assert v.mode(FlightMode.OFFBOARD).accepted
    assert v.commander.failsafe is Failsafe.NONE
    v.run(10.0, setpoints=True)
    assert v.commander.mode is FlightMode.OFFBOARD


def test_signal_loss_outside_offboard_does_nothing() -> None:
    v = Vehicle()
    v.run(0.2, setpoints=True)
    assert v.commander.arm(v.t, True).accepted
    v.landed = False
    v.run(10.0)
    assert v.commander.mode is FlightMode.HOLD and v.commander.failsafe is Failsafe.NONE


# Auto-disarm -----------------------------------------------------------------------------------


def test_auto_disarm_after_com_disarm_land_when_landed_after_flight() -> None:
    v = Vehicle()
    assert v.commander.arm(v.t, True).accepted
    v.landed = False
    v.run(3.0)
    v.landed = True
    t_landed = v.t + DT
    t_disarm = v.run_until(lambda: not v.commander.armed, 5.0)
    assert t_disarm == pytest.approx(t_landed + 2.0, abs=DT + 1e-9)
    assert v.commander.mode is FlightMode.HOLD
    assert v.texts_with("auto disarm on land")


def test_auto_disarm_after_com_disarm_prflt_without_takeoff() -> None:
    v = Vehicle()
    v.run(1.0)
    assert v.commander.arm(v.t, True).accepted
    t_armed = v.t
    t_disarm = v.run_until(lambda: not v.commander.armed, 15.0)
    assert t_disarm == pytest.approx(t_armed + 10.0, abs=2 * DT + 1e-9)
    assert v.texts_with("no takeoff")


def test_a_bounce_restarts_the_landed_timer() -> None:
    v = Vehicle()
    assert v.commander.arm(v.t, True).accepted
    v.landed = False
    v.run(1.0)
    v.landed = True
    v.run(1.5)
    v.landed = False
    v.run(0.1)
    v.landed = True
    v.run(1.5)
    assert v.commander.armed  # 1.5 s + 1.5 s on the ground, but never 2 s in a row
    v.run(0.6)
    assert not v.commander.armed


@pytest.mark.parametrize("delay", [0.0, -1.0])
def test_auto_disarm_disabled_by_non_positive_delay(delay: float) -> None:
    v = Vehicle(COM_DISARM_PRFLT=delay, COM_DISARM_LAND=delay)
    assert v.commander.arm(v.t, True).accepted
    v.run(20.0)
    assert v.commander.armed
    v.landed = False
    v.run(1.0)
    v.landed = True
    v.run(20.0)
    assert v.commander.armed


# Arming / disarming ---------------------------------------------------------------------------------


def test_disarm_in_air_refused_without_force() -> None:
    v = Vehicle()
    v.start_offboard_flight()
    decision = v.commander.disarm(v.t, landed=False, forced=False)
    assert decision.result == TEMPORARILY_REJECTED and "not landed" in decision.text
    assert v.commander.armed and v.commander.mode is FlightMode.OFFBOARD


def test_forced_disarm_in_air() -> None:
    v = Vehicle()
    v.start_offboard_flight()
    assert v.commander.disarm(v.t, landed=False, forced=True).accepted
    assert not v.commander.armed
    assert v.commander.mode is FlightMode.HOLD


@pytest.mark.parametrize("mode", [FlightMode.POSCTL, FlightMode.ALTCTL, FlightMode.MISSION])
def test_mode_returns_to_hold_after_disarm(mode: FlightMode) -> None:
    v = Vehicle()
    assert v.commander.arm(v.t, True).accepted
    assert v.mode(mode).accepted
    assert v.commander.disarm(v.t, landed=True, forced=False).accepted
    assert v.commander.mode is FlightMode.HOLD


def test_arm_and_disarm_are_idempotent() -> None:
    c = Vehicle().commander
    assert c.disarm(0.0, True, forced=False).accepted  # already disarmed
    assert c.arm(0.0, True).accepted
    assert c.arm(0.1, True).accepted
    assert c.armed


def test_arming_refusals() -> None:
    c = Vehicle().commander
    assert c.arm(0.0, landed=False).result == TEMPORARILY_REJECTED
    c.preflight_ok, c.preflight_reason = False, "gyro not calibrated"
    decision = c.arm(0.0, landed=True)
    assert decision.result == TEMPORARILY_REJECTED and "gyro not calibrated" in decision.text
    c.preflight_ok = True
    for mode in (FlightMode.LAND, FlightMode.RTL):
        assert c.request_mode(mode, 0.0).accepted
        assert c.arm(0.0, landed=True).result == TEMPORARILY_REJECTED
    assert not c.armed


def test_mode_requests() -> None:
    c = Vehicle().commander
    assert c.request_mode(FlightMode.TAKEOFF, 0.0).result == TEMPORARILY_REJECTED  # disarmed
    for unsupported in (
        FlightMode.READY,
        FlightMode.UNKNOWN,
    ):
        assert c.request_mode(unsupported, 0.0).result == TEMPORARILY_REJECTED
    assert c.mode is FlightMode.HOLD
    assert c.arm(0.0, True).accepted
    assert c.request_mode(FlightMode.TAKEOFF, 0.0).accepted
    c.auto_mode_done(FlightMode.TAKEOFF)
    assert c.mode is FlightMode.HOLD  # COM_TAKEOFF_ACT 0


def test_auto_mode_done_ignores_other_modes() -> None:
    c = Vehicle().commander
    assert c.arm(0.0, True).accepted
    assert c.request_mode(FlightMode.MISSION, 0.0).accepted
    c.auto_mode_done(FlightMode.TAKEOFF)
    c.auto_mode_done(FlightMode.MISSION)
    assert c.mode is FlightMode.MISSION


def test_termination() -> None:
    c = Vehicle().commander
    assert c.terminate().result == DENIED  # needs an armed vehicle
    assert c.arm(0.0, True).accepted
    assert c.terminate().accepted
    assert c.terminated and not c.armed
    decision = c.arm(1.0, True)
    assert decision.result == TEMPORARILY_REJECTED and "termination" in decision.text


def test_mode_change_counter_counts_real_changes() -> None:
    c = Vehicle().commander
    c.request_mode(FlightMode.HOLD, 0.0)
    assert c.mode_changes == 0
    c.request_mode(FlightMode.POSCTL, 0.0)
    c.request_mode(FlightMode.POSCTL, 0.0)
    assert c.mode_changes == 1
