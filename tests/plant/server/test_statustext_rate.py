"""STATUSTEXT stays at <= 1 per second per category whatever is refused (issue 12 acceptance).

The reliability bench counts texts per category (numbers replaced by ``#``) per second; the
vehicle must hold every refusal path to that: bad setpoints (keyed by SetpointFault), refused
commands of any id and value (keyed by MAV_RESULT), infeasible mission uploads (keyed by
MAV_MISSION_RESULT). Each test sends a burst inside one second of vehicle time and counts texts
in vehicle time, so nothing here depends on the wall clock.
"""

from __future__ import annotations

import math
from collections import Counter

from conftest import SimRig

from companion.benches.reliability_listener import statustext_category
from mavlink_bridge.mavlink import mavlink2 as M

STEP_S = 0.004


def step(rig: SimRig, dt_s: float = STEP_S) -> None:
    """Advance the vehicle and read (record) what it sent to the API client."""
    rig.step(dt_s)
    rig.api_link.recv_all()


def per_second(rig: SimRig, since_s: float) -> Counter[tuple[int, str]]:
    """(whole second of vehicle time, category) -> texts, on the API link."""
    out: Counter[tuple[int, str]] = Counter()
    for t, msg in rig.api_log:
        if t >= since_s and msg.get_type() == "STATUSTEXT" and int(getattr(msg, "chunk_seq", 0) or 0) == 0:
            out[(int(t), statustext_category(str(msg.text)))] += 1
    return out


def test_a_burst_of_refused_commands_gives_one_text_per_result_per_second(rig: SimRig) -> None:
    start = rig.now
    bad = [
        (M.MAV_CMD_DO_SET_HOME, [0.0, math.nan, math.nan, math.nan, 47.0, 8.0, 400.0]),  # DENIED, text
        (M.MAV_CMD_COMPONENT_ARM_DISARM, [2.0]),  # UNSUPPORTED: param1 must be 0 or 1
        (M.MAV_CMD_COMPONENT_ARM_DISARM, [7.5]),
        (M.MAV_CMD_MISSION_START, [math.inf]),  # DENIED: invalid parameter
        (M.MAV_CMD_INJECT_FAILURE, [math.nan, 1.0]),
    ]
    for _ in range(60):  # 0.24 s of vehicle time, 300 refused commands
        for command, params in bad:
            p = [*params, *[math.nan] * (7 - len(params))]
            rig.api_link.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        step(rig)
    step(rig)
    counts = per_second(rig, start)
    assert counts, "a refused command must still say why (once)"
    assert max(counts.values()) == 1, counts
    assert rig.vehicle.commands.texts_suppressed > 200
    assert rig.vehicle.commands.executed >= 300  # every one was handled and ACKed, only the texts are limited


def test_texts_come_back_after_a_second(rig: SimRig) -> None:
    sent = 0
    start = rig.now
    while rig.now < start + 2.5:
        rig.api_link.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 2.0,
                                                         *[math.nan] * 6))  # fmt: skip
        sent += 1
        step(rig, 0.05)
    texts = [t for t in rig.statustexts(start) if "param1" in t]
    assert 2 <= len(texts) <= 3, (sent, texts)  # one per second of vehicle time, not one per command


def test_a_stream_of_infeasible_missions_gives_one_text_per_second(rig: SimRig) -> None:
    start = rig.now
    acks = 0
    for i in range(12):
        rig.api_link.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
        step(rig)
        item = M.MAVLink_mission_item_int_message(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT,
                                                  0, 1, 0, 0, 0, 0, int((200.0 + i) * 1e7), 0, 5.0, 0)  # fmt: skip
        rig.api_link.send(item)
        step(rig)
    step(rig)
    for _t, msg in rig.api_log:
        if msg.get_type() == "MISSION_ACK" and int(msg.type) != M.MAV_MISSION_ACCEPTED:
            acks += 1
    assert acks == 12  # every upload refused with a MISSION_ACK error
    counts = per_second(rig, start)
    mission = {k: n for k, n in counts.items() if k[1].startswith("Mission")}
    assert mission and max(mission.values()) == 1, counts
