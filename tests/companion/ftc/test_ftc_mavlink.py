"""Seed 004 §4.1 over MAVLink in the in-memory lockstep rig: GS-PID's position part on the companion side
(companion/ftc/ftc_mavlink.py, SET_ATTITUDE_TARGET at 50 Hz in OFFBOARD), its attitude part onboard
(SIM_INNER_LOOP 5), the FDD on telemetry; an 18 % loss of all motors' power (SIM_THR_EFF) is detected, the gain set
switches and reaches the vehicle by PARAM_SET FTC_GS_ALPHA, and the vehicle recovers its altitude."""

from __future__ import annotations

from typing import Any

import numpy as np
from conftest import SimRig

from companion.ftc.fdd import FddConfig
from companion.ftc.fdd_telemetry import TelemetryFdd
from companion.ftc.ftc_mavlink import MavlinkOuterLoop
from companion.ftc.gs_pid import GsPid
from companion.ftc.qball_model import load_qball_airframe
from companion.ftc.references import Hover
from mavlink_bridge.telemetry import Telemetry


def test_gs_pid_over_mavlink_switches_its_gain_set_on_the_fdd_report_and_recovers() -> None:
    params = load_qball_airframe()
    rig = SimRig({"SIM_INNER_LOOP": 5, "SYS_FAILURE_EN": 1}, airframe="qball_x4")
    try:
        rig.takeoff(2.0, timeout_s=30.0)
        telemetry, fdd = Telemetry(), TelemetryFdd(params, FddConfig(report_delay_s=0.0))
        loop = MavlinkOuterLoop(params, GsPid(params))
        ref = Hover(2.0)

        def setpoint(r: SimRig) -> Any:
            for msg in r.drain_gcs():
                telemetry.handle(msg, r.now)
                fdd.handle(msg, telemetry.state)
            return loop.setpoint(r.now, telemetry.state, ref(r.now), fdd.fdd.alpha_reported())

        rig.start_offboard(setpoint)
        rig.run(3.0, setpoint)
        assert abs(rig.altitude_m - 2.0) < 0.05 and fdd.report.detected_s is None
        onset = rig.now
        rig.set_param("SIM_THR_EFF", 0.82)
        lowest = rig.altitude_m
        for _ in range(60):  # 6 s in 0.1 s pieces; the gain set goes out as soon as it changes
            rig.run(0.1, setpoint)
            lowest = min(lowest, rig.altitude_m)
            alpha_c = loop.take_gain_set()
            if alpha_c is not None:
                rig.set_param("FTC_GS_ALPHA", alpha_c)
        rep = fdd.report
        assert rep.detected_s is not None and rep.detected_s - onset < 0.5 and rep.isolated == (0, 1, 2, 3)
        assert rig.vehicle.plant.external_loop.gains.ftc_gs_alpha == np.float32(0.8)  # type: ignore[union-attr]
        print(f"\nGS-PID over MAVLink, 18 % thrust loss: detected after {rep.detected_s - onset:.2f} s, "
              f"lowest {lowest:.3f} m, end {rig.altitude_m:.3f} m, {loop.fallbacks} fallbacks")  # fmt: skip
        assert 2.0 - lowest < 0.3 and abs(rig.altitude_m - 2.0) < 0.05
        assert loop.fallbacks == 0
    finally:
        rig.close()
