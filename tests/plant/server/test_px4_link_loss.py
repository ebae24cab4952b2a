"""GCS data-link loss (NAV_DLL_ACT, COM_DL_LOSS_T) as PX4's commander runs it, driven as a GCS would.

A raw GCS client (pymavlink through mavlink_bridge, HEARTBEAT type GCS at 1 Hz, as QGC/MAVProxy send it) arms
and takes off ``plant-sitl`` over UDP, then goes silent but keeps listening. PX4 reports "Connection to ground
station lost" COM_DL_LOSS_T after the last GCS heartbeat and runs NAV_DLL_ACT (here Return, after the
COM_FAIL_ACT_T hold); with NAV_DLL_ACT = 0 it only reports. When the heartbeat comes back: "Data link regained".
"""

from __future__ import annotations

import math
import time

from conftest import start_sitl
from px4_clients import RawGcs

from mavlink_bridge.mavlink import mavlink2

M = mavlink2
SPEED = 2.0
HOLD_MODE, RTL_MODE = 0x03040000, 0x05040000


def _vehicle_beats(gcs: RawGcs, since: float = 0.0) -> list[object]:
    return [m for m in gcs.of_type("HEARTBEAT", since) if m.get_srcSystem() == 1 and m.get_srcComponent() == 1]


def _mode(gcs: RawGcs) -> int | None:
    beats = _vehicle_beats(gcs)
    return int(beats[-1].custom_mode) if beats else None  # type: ignore[attr-defined]


def _fly_up(gcs: RawGcs) -> None:
    gcs.wait(lambda: _mode(gcs) is not None, 5.0, "the vehicle's HEARTBEAT")
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
    assert gcs.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan) == 0
    gcs.wait(lambda: _mode(gcs) == HOLD_MODE and bool(gcs.of_type("GLOBAL_POSITION_INT"))
             and gcs.of_type("GLOBAL_POSITION_INT")[-1].relative_alt > 2000, 15.0 / SPEED + 5.0, "Hold at 2.5 m")


def _vehicle_time_after(gcs: RawGcs, wall_s: float) -> float:
    """The vehicle's boot time (s) in the first ATTITUDE received at or after wall time ``wall_s``."""
    gcs.wait(lambda: bool(gcs.of_type("ATTITUDE", wall_s)), 2.0, f"an ATTITUDE after wall time {wall_s}")
    attitudes = gcs.of_type("ATTITUDE", wall_s)
    return float(attitudes[0].time_boot_ms) / 1000.0  # type: ignore[attr-defined]


def _text_time(gcs: RawGcs, text: str) -> float | None:
    return gcs.first_time("STATUSTEXT", lambda m: text in str(m.text))


def test_gcs_heartbeat_loss_runs_nav_dll_act_return_after_com_dl_loss_t() -> None:
    args = ("--speed-factor", str(SPEED), "--seed", "18", "--param", "NAV_DLL_ACT=2", "--param", "COM_DL_LOSS_T=5",
            "--param", "COM_FAIL_ACT_T=1", "--param", "RTL_RETURN_ALT=6")
    with start_sitl(*args) as sitl:
        gcs = RawGcs(sitl)
        try:
            _fly_up(gcs)
            gcs.heartbeat = False
            time.sleep(0.05)  # let a heartbeat already being sent go out, so last_heartbeat_sent is the last one
            last_beat = gcs.last_heartbeat_sent
            assert last_beat is not None
            gcs.wait(lambda: _text_time(gcs, "Connection to ground station lost") is not None, 5.0 / SPEED + 3.0,
                     "'Connection to ground station lost'")
            lost_wall = _text_time(gcs, "Connection to ground station lost") or 0.0
            # In vehicle time (ATTITUDE time_boot_ms), which a loaded machine cannot stretch as it does wall time.
            lost_after_s = _vehicle_time_after(gcs, lost_wall) - _vehicle_time_after(gcs, last_beat)
            assert 4.8 < lost_after_s < 5.5, lost_after_s  # COM_DL_LOSS_T = 5 s after the last GCS heartbeat
            gcs.wait(lambda: _mode(gcs) == RTL_MODE, 2.0 / SPEED + 2.0, "Return (NAV_DLL_ACT 2)")
            assert any("GCS connection lost" in t for t in gcs.texts())
            gcs.heartbeat = True
            gcs.wait(lambda: "Data link regained" in gcs.texts(), 3.0, "'Data link regained'")
            assert _mode(gcs) == RTL_MODE  # PX4 keeps the action until the user changes mode
        finally:
            gcs.close()


def test_with_nav_dll_act_disabled_the_loss_is_only_reported() -> None:
    with start_sitl("--speed-factor", str(SPEED), "--seed", "19", "--param", "COM_DL_LOSS_T=5") as sitl:
        gcs = RawGcs(sitl)
        try:
            _fly_up(gcs)
            gcs.heartbeat = False
            gcs.wait(lambda: _text_time(gcs, "Connection to ground station lost") is not None, 5.0 / SPEED + 3.0,
                     "'Connection to ground station lost'")
            after = time.monotonic()
            gcs.wait(lambda: len(_vehicle_beats(gcs, after)) >= 3, 5.0, "3 more vehicle heartbeats")
            assert _mode(gcs) == HOLD_MODE and not any("Failsafe" in t for t in gcs.texts())
        finally:
            gcs.close()
