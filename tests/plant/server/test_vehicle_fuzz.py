"""Bad input against the whole SitlVehicle: a bounded, seeded fuzz and decoder properties.

Following ecosystem_reliability.md §C.5 (fuzz with *valid CRCs* as well as raw garbage, or almost
nothing gets past the parser) and §C.7 (drop and count, never act on invalid input):

* corrupted input — random datagrams, 1-3 bit flips of valid frames of every message type the
  vehicle handles, truncated frames — must never produce a message;
* valid-CRC frames of those types with garbage payloads (fields packed from random bit patterns,
  NaN, Inf, huge, negative, non-integral values; random targets) must be refused or harmless;
* through all of it the vehicle never raises (no handler error is even caught), keeps its physics
  rate (simulated time advanced == steps x control period, checked every step), stays disarmed in
  Hold on the ground (or keeps hovering, in the airborne phase), and its parameters are unchanged.

Inputs go straight into the vehicle's link ingest path (the bytes a UDP datagram would carry), and a
smaller share over real UDP loopback. N is sized for >= 100 000 inputs in ~10 s on this machine;
the test prints the counts and timings. Commands whose payload does not matter (NAV_LAND, RTL) are
left out of the garbage pool: any payload of them is a valid command.
"""

from __future__ import annotations

import math
import random
import struct
import time
from collections.abc import Iterator
from typing import Any

from conftest import SimRig, free_udp_port
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.codec import decode_attitude_target, decode_position_target
from mavlink_bridge.link import PeerPolicy, UdpLink
from mavlink_bridge.mavlink import MAV_CMD_REQUEST_PROTOCOL_VERSION, new_codec
from mavlink_bridge.mavlink import mavlink2 as M
from mavlink_bridge.types import AttitudeSetpoint, FlightMode, PositionTarget
from plant_sitl.server.streams import Profile
from plant_sitl.server.vehicle import SitlVehicle, VehicleConfig

SEED = 20260315
STEP_S = 0.004  # one control period
INPUTS_PER_STEP = 250
CLIENT = new_codec(1, 191)

# Message types the vehicle acts on (plant_sitl.server.vehicle._handle), plus HEARTBEAT.
HANDLED = [
    M.MAVLink_set_attitude_target_message, M.MAVLink_set_position_target_local_ned_message,
    M.MAVLink_command_long_message, M.MAVLink_command_int_message, M.MAVLink_timesync_message,
    M.MAVLink_param_request_read_message, M.MAVLink_param_request_list_message, M.MAVLink_param_set_message,
    M.MAVLink_mission_count_message, M.MAVLink_mission_item_int_message, M.MAVLink_mission_item_message,
    M.MAVLink_mission_request_list_message, M.MAVLink_mission_request_int_message,
    M.MAVLink_mission_request_message, M.MAVLink_mission_ack_message, M.MAVLink_mission_clear_all_message,
    M.MAVLink_mission_set_current_message, M.MAVLink_ping_message, M.MAVLink_heartbeat_message,
]  # fmt: skip
GROUND_COMMANDS = [
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_DO_REPOSITION,
    M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_FLIGHTTERMINATION, M.MAV_CMD_INJECT_FAILURE,
    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
    MAV_CMD_REQUEST_PROTOCOL_VERSION, M.MAV_CMD_GET_HOME_POSITION, M.MAV_CMD_DO_SET_HOME, 31000, 0, 65535,
]  # fmt: skip
# Armed in the air, takeoff/reposition/termination with a finite payload are valid commands: leave them out.
AIR_COMMANDS = [
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_MISSION_START, M.MAV_CMD_INJECT_FAILURE,
    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_DO_SET_HOME, 31000,
]  # fmt: skip
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e30, -1e30, 1e-45, -2.5, 0.5, 1.5, 7.25,
                  -1e6, 65536.5, 1e9 + 0.5, -0.75]  # fmt: skip
_INT_RANGES = {
    "uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}  # fmt: skip


def garbage_float(rng: random.Random) -> float:
    if rng.random() < 0.5:
        return rng.choice(SPECIAL_FLOATS)
    return float(struct.unpack("<f", rng.randbytes(4))[0])  # any bit pattern, NaNs with payloads included


def garbage_message(rng: random.Random, cls: Any, commands: list[int], param_names: list[str]) -> Any:
    """An instance of `cls` with random field values (targets mostly ours, so they get past routing)."""
    values: list[Any] = []
    real_name = False
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # wire order, unlike fieldtypes
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        alen = lengths[name]
        if ftype == "char":
            values.append(rng.randbytes(alen or 1))
        elif ftype in ("float", "double"):
            vals = [garbage_float(rng) for _ in range(alen or 1)]
            values.append(vals if alen else vals[0])
        else:
            lo, hi = _INT_RANGES[ftype]
            vals = [rng.randint(lo, hi) for _ in range(alen or 1)]
            values.append(vals if alen else vals[0])
        if name in ("target_system", "target_component"):
            values[-1] = rng.choice([1, 1, 1, 0, rng.randint(0, 255)])
        elif name == "command":
            values[-1] = rng.choice(commands)
        elif name == "param_id" and rng.random() < 0.5:
            values[-1] = rng.choice(param_names).encode()  # a real name ...
            real_name = True
    if cls is M.MAVLink_param_set_message and real_name:
        # ... with a type PX4 never uses (not INT32 6 / REAL32 9), or REAL32 with a value outside every
        # parameter's range: a random in-range value of the right type would be a valid PARAM_SET.
        i_value, i_type = cls.fieldnames.index("param_value"), cls.fieldnames.index("param_type")
        if rng.random() < 0.5:
            values[i_type] = rng.choice([t for t in range(256) if t not in (6, 9)])
        else:
            values[i_type] = 9
            values[i_value] = rng.choice([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38])
    return cls(*values)


def base_frames(rng: random.Random) -> list[bytes]:
    """Valid frames of every handled type, with ordinary values, to bit-flip."""
    frames = []
    for cls in HANDLED:
        for _ in range(4):
            msg = garbage_message(rng, cls, GROUND_COMMANDS, ["MIS_TAKEOFF_ALT"])
            try:
                frames.append(bytes(msg.pack(CLIENT)))
            except (struct.error, OverflowError, ValueError, TypeError):
                continue
    frames.append(bytes(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5).pack(CLIENT)))
    frames.append(bytes(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(CLIENT)))  # arm
    frames.append(bytes(M.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0).pack(CLIENT)))
    return frames


def corrupted(rng: random.Random, frames: list[bytes]) -> bytes:
    """Random bytes, a frame with 1-3 flipped bits, or a truncated frame."""
    kind = rng.random()
    if kind < 0.45:
        data = bytearray(rng.randbytes(rng.randint(1, 280)))
        if rng.random() < 0.3:
            data[0] = rng.choice([0xFD, 0xFE])  # make the parser try a header
        return bytes(data)
    frame = bytearray(rng.choice(frames))
    if kind < 0.9:
        for bit in rng.sample(range(len(frame) * 8), rng.randint(1, 3)):
            frame[bit // 8] ^= 1 << (bit % 8)
        return bytes(frame)
    return bytes(frame[: rng.randint(1, len(frame) - 1)])


def valid_garbage(rng: random.Random, commands: list[int], param_names: list[str]) -> bytes:
    """A frame with a correct CRC and a garbage payload."""
    while True:
        msg = garbage_message(rng, rng.choice(HANDLED), commands, param_names)
        try:
            return bytes(msg.pack(CLIENT))
        except (struct.error, OverflowError, ValueError, TypeError):
            continue  # a value the wire cannot carry: draw again


FLUSH = bytes(300)  # completes any partial frame left in the parser (zeros are never a start byte)


class Guard:
    """Steps the vehicle in control periods and checks the invariants after every step."""

    def __init__(self, vehicle: SitlVehicle, *, armed: bool) -> None:
        self.vehicle = vehicle
        self.t0 = vehicle.time_s
        self.chunks0 = vehicle._chunks
        self.steps = 0
        self.armed = armed
        self.hover_point = vehicle.plant.snapshot().position_ned_m
        self.max_offset_m = 0.0

    def step(self) -> None:
        v = self.vehicle
        v.poll()
        v.advance_to(self.t0 + (self.steps + 1) * STEP_S)
        self.steps += 1
        assert abs(v.time_s - (self.t0 + self.steps * STEP_S)) < 1e-9  # physics rate kept
        assert v.commander.mode == FlightMode.HOLD, v.commander.mode
        assert v.commander.armed is self.armed and not v.commander.terminated
        p = v.plant.snapshot().position_ned_m
        self.max_offset_m = max(self.max_offset_m, math.dist(p, self.hover_point))

    def check_chunks(self) -> None:
        assert self.vehicle._chunks - self.chunks0 == self.steps  # one control period per step, none skipped


def feed(rig: SimRig, guard: Guard, inputs: Iterator[bytes], per_step: int = INPUTS_PER_STEP) -> int:
    n = 0
    for data in inputs:
        rig.api_link.send_bytes(data)
        n += 1
        if n % per_step == 0:
            guard.step()
            rig.api_link._inbox.clear()  # the client end does not read the replies
            rig.gcs_link._inbox.clear()
    guard.step()
    return n


def snapshot_params(rig: SimRig) -> dict[str, bytes]:
    return {name: struct.pack("<d", float(value)) for name, value in rig.vehicle.params.items()}


def test_fuzz_100k_inputs_on_the_ground() -> None:
    rng = random.Random(SEED)
    rig = SimRig()
    rig.api_link.recording = False
    rig.gcs_link.recording = False
    rig.step(0.5)
    params0 = snapshot_params(rig)
    names = list(rig.vehicle.params.names())
    frames = base_frames(rng)
    link = rig.vehicle_links[0]
    guard = Guard(rig.vehicle, armed=False)
    t_wall = time.perf_counter()

    # A: corrupted input only: nothing may parse.
    msgs0, bad0 = link.stats.rx_messages, link.stats.rx_bad
    n_corrupt = feed(rig, guard, (corrupted(rng, frames) for _ in range(60_000)))
    n_corrupt += feed(rig, guard, iter([FLUSH]))
    assert link.stats.rx_messages == msgs0, "a corrupted frame was parsed as a message"
    bad_a = link.stats.rx_bad - bad0
    assert bad_a >= 0.5 * n_corrupt  # most inputs are reported, the rest are skipped noise bytes

    # B: valid CRC, garbage payload: every frame parses, none is acted on.
    msgs0 = link.stats.rx_messages
    n_garbage = feed(rig, guard, (valid_garbage(rng, GROUND_COMMANDS, names) for _ in range(25_000)))
    assert link.stats.rx_messages - msgs0 == n_garbage

    # C: everything interleaved.
    def mixed() -> Iterator[bytes]:
        for _ in range(20_000):
            yield corrupted(rng, frames) if rng.random() < 0.6 else valid_garbage(rng, GROUND_COMMANDS, names)

    n_mixed = feed(rig, guard, mixed())
    elapsed = time.perf_counter() - t_wall
    total = n_corrupt + n_garbage + n_mixed
    guard.check_chunks()
    c = rig.vehicle.counters
    assert c.rejection_reasons.get("handler_error", 0) == 0  # no handler raised, not even caught
    assert snapshot_params(rig) == params0
    assert rig.vehicle.mission_server.count() == 0
    assert total >= 100_000
    print(
        f"\nfuzz (ground): {total} inputs ({n_corrupt} corrupted, {n_garbage} valid-CRC garbage, {n_mixed} mixed) "
        f"in {elapsed:.1f} s ({elapsed / total * 1e6:.0f} us/input), {guard.steps} steps = "
        f"{rig.vehicle.time_s - guard.t0:.3f} s simulated; link rx_bad {link.stats.rx_bad}, "
        f"rx_messages {link.stats.rx_messages}; setpoints rejected {c.setpoints_rejected}, accepted "
        f"{c.setpoints_accepted}, foreign {c.foreign_target}; commands executed {rig.vehicle.commands.executed}, "
        f"ignored {rig.vehicle.commands.ignored}; params {rig.vehicle.param_server.stats}; "
        f"top drop reasons {sorted(link.stats.bad_reasons.items(), key=lambda kv: -kv[1])[:4]}"
    )
    # Still a working vehicle afterwards.
    rig.api_link.recording = True
    from mavlink_bridge import commands

    assert rig.command(commands.arm()).accepted and rig.vehicle.commander.armed
    rig.close()


def test_fuzz_while_hovering_keeps_it_hovering() -> None:
    rng = random.Random(SEED + 1)
    rig = SimRig()
    rig.takeoff(4.0)
    rig.api_link.recording = False
    rig.gcs_link.recording = False
    names = list(rig.vehicle.params.names())
    params0 = snapshot_params(rig)
    frames = base_frames(rng)
    guard = Guard(rig.vehicle, armed=True)

    def mixed() -> Iterator[bytes]:
        for _ in range(15_000):
            yield corrupted(rng, frames) if rng.random() < 0.5 else valid_garbage(rng, AIR_COMMANDS, names)

    n = feed(rig, guard, mixed(), per_step=25)  # 600 control periods: 2.4 s of flight under fire
    guard.check_chunks()
    assert rig.vehicle.counters.rejection_reasons.get("handler_error", 0) == 0
    assert guard.max_offset_m < 0.2, guard.max_offset_m  # garbage never moved it
    assert snapshot_params(rig) == params0
    print(f"\nfuzz (hovering): {n} inputs over {guard.steps * STEP_S:.2f} s, max offset {guard.max_offset_m:.3f} m")
    rig.close()


def test_fuzz_over_udp_loopback() -> None:
    rng = random.Random(SEED + 2)
    port = free_udp_port()
    vehicle_link = UdpLink(system_id=1, component_id=1, bind=("127.0.0.1", port), peer_policy=PeerPolicy.FIRST_SENDER)
    vehicle = SitlVehicle(VehicleConfig(), [(vehicle_link, Profile.ONBOARD)])
    sender = UdpLink(system_id=1, component_id=191, remote=("127.0.0.1", port), peer_policy=PeerPolicy.FIXED)
    try:
        frames = base_frames(rng)
        names = list(vehicle.params.names())
        guard = Guard(vehicle, armed=False)
        sent = 0
        for _ in range(40):  # batches small enough for the socket buffer
            for _ in range(INPUTS_PER_STEP):
                data = corrupted(rng, frames) if rng.random() < 0.7 else valid_garbage(rng, GROUND_COMMANDS, names)
                sender.send_bytes(data)
                sent += 1
            guard.step()
            sender.recv_all()  # the vehicle answers the first sender; keep our socket drained
        guard.check_chunks()
        stats = vehicle_link.stats
        assert stats.rx_bytes > 0 and stats.rx_bad > 0 and stats.rx_messages > 0
        assert vehicle.counters.rejection_reasons.get("handler_error", 0) == 0
        print(f"\nfuzz (UDP): {sent} datagrams, rx_bad {stats.rx_bad}, rx_messages {stats.rx_messages}")
    finally:
        vehicle.close()
        sender.close()


# Properties of the setpoint decoders, through the wire ----------------------------------------
wire_floats = st.one_of(st.floats(width=32), st.sampled_from([math.nan, math.inf, -math.inf, 3.4e38, -3.4e38]))
unit_range = st.floats(min_value=-1.0, max_value=1.0)


def through_wire(msg: Any) -> Any:
    (decoded,) = new_codec(1, 1).parse_buffer(bytes(msg.pack(new_codec(1, 191))))
    return decoded


@settings(max_examples=400, deadline=None)
@given(
    mask=st.integers(0, 255),
    q=st.lists(wire_floats, min_size=4, max_size=4),
    rates=st.lists(wire_floats, min_size=3, max_size=3),
    thrust=wire_floats,
)
def test_attitude_decoder_never_raises_and_only_passes_sane_values(
    mask: int, q: list[float], rates: list[float], thrust: float
) -> None:
    msg = through_wire(M.MAVLink_set_attitude_target_message(7, 1, 1, mask, q, *rates, thrust))
    result = decode_attitude_target(msg)
    if isinstance(result, AttitudeSetpoint):
        assert 0.0 <= result.thrust_normalized <= 1.0
        assert not mask & 64  # THROTTLE_IGNORE is never proof of life
        if result.attitude_wxyz is not None:
            assert math.isclose(math.hypot(*result.attitude_wxyz), 1.0, abs_tol=1e-9)
        if result.body_rates_frd_rad_s is not None:
            assert all(math.isfinite(r) for r in result.body_rates_frd_rad_s)


@settings(max_examples=400, deadline=None)
@given(
    mask=st.integers(0, 0xFFFF),
    frame=st.sampled_from([1, 8, 0, 7, 9, 255]),
    values=st.lists(wire_floats, min_size=11, max_size=11),
    attitude=st.tuples(unit_range, unit_range, unit_range, unit_range).filter(lambda q: math.hypot(*q) > 0.1),
)
def test_position_decoder_never_raises_and_passes_no_infinite_values(
    mask: int, frame: int, values: list[float], attitude: tuple[float, ...]
) -> None:
    norm = math.hypot(*attitude)
    q = tuple(c / norm for c in attitude)
    msg = through_wire(M.MAVLink_set_position_target_local_ned_message(7, 1, 1, frame, mask, *values))
    result = decode_position_target(msg, q)  # type: ignore[arg-type]
    if isinstance(result, PositionTarget):
        assert frame in (1, 8)
        for vec in (result.position_ned_m, result.velocity_ned_m_s, result.acceleration_ned_m_s2):
            assert vec is None or all(math.isfinite(c) or math.isnan(c) for c in vec)  # NaN = ignored axis (PX4)
        assert result.yaw_rad is None or math.isfinite(result.yaw_rad)
        assert frame == 1 or result.position_ned_m is None  # BODY_NED positions are dropped


@settings(max_examples=60, deadline=None)
@given(mask=st.integers(0, 255), q=st.lists(wire_floats, min_size=4, max_size=4), thrust=wire_floats)
def test_one_setpoint_never_changes_mode_or_arming(mask: int, q: list[float], thrust: float) -> None:
    rig = SimRig()
    rig.api_link.send(M.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0.0, 0.0, 0.0, thrust))
    rig.step(0.02)
    assert rig.mode() == FlightMode.HOLD and not rig.vehicle.commander.armed
    assert rig.vehicle.counters.setpoints_accepted + rig.vehicle.counters.setpoints_rejected == 1
    rig.close()
