"""MANUAL_CONTROL in Position / Altitude mode as PX4 handles it, driven by MAVSDK's ManualControl and pymavlink.

MAVSDK (``set_manual_control_input`` at 20 Hz as its manual_control.py example, then ``start_position_control``)
moves the vehicle with the sticks and holds altitude with the throttle centred. Without a manual-control source
PX4 refuses POSCTL/ALTCTL (DO_SET_MODE from a GCS gets TEMPORARILY_REJECTED), COM_RC_IN_MODE 4 ignores MAVLink
sticks, and losing the source in POSCTL starts the NAV_RCL_ACT failsafe.
"""

from __future__ import annotations

import threading
import time

from conftest import SimRig, start_sitl
from test_mavsdk_acceptance import SPEED, MavsdkPilot, mavsdk_port, sim, wait_for

from mavlink_bridge import commands
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import FlightMode

M = mavlink2
TEMP_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED


def _sticks(x: int = 0, y: int = 0, z: int = 500, r: int = 0):  # type: ignore[no-untyped-def]
    def send(rig: SimRig) -> None:
        rig.api.link.send(M.MAVLink_manual_control_message(1, x, y, z, r, 0))
    return send


def test_posctl_and_altctl_are_refused_without_manual_control(rig: SimRig) -> None:
    assert rig.command(commands.arm()).accepted
    for mode in (FlightMode.POSCTL, FlightMode.ALTCTL):
        ack = rig.command(commands.set_mode(mode, armed=True))
        assert ack.result == TEMP_REJECTED and rig.mode() == FlightMode.HOLD
    assert any("No manual control input" in t for t in rig.statustexts())
    rig.run(0.3, _sticks())
    assert rig.set_mode(FlightMode.POSCTL, _sticks()).accepted


def test_com_rc_in_mode_4_ignores_mavlink_sticks(make_rig) -> None:  # type: ignore[no-untyped-def]
    rig = make_rig({"COM_RC_IN_MODE": 4})
    assert rig.command(commands.arm()).accepted
    rig.run(0.3, _sticks())
    assert rig.command(commands.set_mode(FlightMode.POSCTL, armed=True), _sticks()).result == TEMP_REJECTED


def test_pitch_stick_flies_forward_holding_altitude_and_loss_runs_nav_rcl_act(rig: SimRig) -> None:
    rig.takeoff(3.0)
    rig.run(0.3, _sticks())
    assert rig.set_mode(FlightMode.POSCTL, _sticks()).accepted
    rig.run(2.0, _sticks())  # centred: holds
    assert abs(rig.altitude_m - 3.0) < 0.3 and max(abs(v) for v in rig.truth.velocity_ned_m_s) < 0.3
    rig.run(4.0, _sticks(x=500))  # half forward (yaw 0 = north): (0.5 - 0.1) / 0.9 * MPC_VEL_MANUAL = 4.4 m/s
    v = rig.truth.velocity_ned_m_s
    assert v[0] > 3.0 and abs(v[1]) < 0.5 and abs(rig.altitude_m - 3.0) < 0.5, (v, rig.altitude_m)
    rig.run(4.0, _sticks(z=1000))  # full throttle: climb at MPC_Z_VEL_MAX_UP, braking horizontally
    assert -rig.truth.velocity_ned_m_s[2] > 2.0 and abs(rig.truth.velocity_ned_m_s[0]) < 1.0
    rig.run(3.0)  # the sticks stop: COM_RC_LOSS_T, then NAV_RCL_ACT (Return) after the COM_FAIL_ACT_T hold
    assert any("Manual control lost" in t for t in rig.statustexts())
    assert rig.wait_until(lambda: rig.mode() == FlightMode.RTL, 10.0)


def test_mavsdk_manual_control_example_moves_the_vehicle_in_position_mode() -> None:
    from mavsdk.plugins.manual_control import ManualControl

    port = mavsdk_port()
    with start_sitl("--speed-factor", str(SPEED), "--seed", "22", api_remote_port=port):
        pilot = MavsdkPilot(port)
        manual = ManualControl(pilot.system)
        stick = {"x": 0.0, "z": 0.5}
        stop = threading.Event()

        def stream() -> None:  # MAVSDK's manual_control.py sends the sticks continuously
            while not stop.is_set():
                manual.set_manual_control_input(stick["x"], 0.0, stick["z"], 0.0)
                time.sleep(0.05)

        thread = threading.Thread(target=stream, daemon=True)
        try:
            pilot.wait_healthy()
            pilot.take_off(3.0)
            thread.start()
            time.sleep(0.3)
            manual.start_position_control()
            wait_for(lambda: pilot.mode() == "POSCTL", 3.0, "Position mode")
            north0 = pilot.ned().position.north_m
            stick["x"] = 0.5
            wait_for(lambda: pilot.ned().position.north_m > north0 + 8.0, sim(10.0), "8 m forward on the stick")
            assert abs(-pilot.ned().position.down_m - 3.0) < 0.6
            stick["x"] = 0.0
            wait_for(lambda: abs(pilot.ned().velocity.north_m_s) < 0.3, sim(8.0), "stopped with the sticks centred")
            assert pilot.mode() == "POSCTL"
        finally:
            stop.set()
            if thread.is_alive():
                thread.join(2.0)
            manual.destroy()
            pilot.close()
