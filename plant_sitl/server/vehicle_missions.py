"""Uploaded mission items (MISSION_ITEM_INT encoding) to local-NED navigator items.

Frames as PX4's navigator reads them: GLOBAL / GLOBAL_INT altitudes are AMSL,
GLOBAL_RELATIVE_ALT(_INT) are above home, LOCAL_NED is metres from home. lat = lon = 0 (or
NaN) means "no horizontal target" (keep the previous one), as for NAV_TAKEOFF from QGC.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from mavlink_bridge.geo import geo_to_ned
from mavlink_bridge.mavlink import mavlink2
from mavlink_bridge.types import GeoPoint
from plant_sitl.onboard import navigator
from plant_sitl.server import mission_protocol

M = mavlink2
_GLOBAL_AMSL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
_GLOBAL_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


def local_mission(items: Sequence[mission_protocol.MissionItem], home: GeoPoint) -> list[navigator.MissionItem]:
    """Convert stored items; commands the navigator does not fly are kept (it skips them)."""
    out: list[navigator.MissionItem] = []
    for item in items:
        a, b, z = item.coordinates
        nan = math.nan
        if item.frame in _GLOBAL_AMSL or item.frame in _GLOBAL_RELATIVE:
            down = -(z - home.altitude_amsl_m) if item.frame in _GLOBAL_AMSL else -z
            if not math.isfinite(down):
                down = nan
            if (a == 0.0 and b == 0.0) or not (math.isfinite(a) and math.isfinite(b)):
                position = (nan, nan, down)
            else:
                n, e, _ = geo_to_ned(GeoPoint(a, b, home.altitude_amsl_m), home)
                position = (n, e, down)
        elif item.frame == M.MAV_FRAME_LOCAL_NED:
            position = (a, b, z)
        else:
            position = (nan, nan, nan)
        out.append(
            navigator.MissionItem(
                seq=item.seq,
                command=item.command,
                position_ned_m=position,
                param1=item.param1,
                param2=item.param2,
                param3=item.param3,
                param4=item.param4,
                autocontinue=bool(item.autocontinue),
            )
        )
    return out


__all__ = ["local_mission"]
