"""Mission TOML files (companion/runtime/mission_config.py): the shipped ones parse, every bad one is refused
with a MissionError naming the file and the key, before anything flies."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.controller_configs import configs_dir
from companion.runtime.mission_config import Mission, MissionError, load_mission, parse_mission

MISSIONS = sorted((configs_dir() / "missions").glob("*.toml"))

GOOD = """
[mission]
name = "unit"
takeoff = "px4"
takeoff_altitude_m = 1.2
prime_s = 1.0
hold_s = 0.5
land = true
params = { SIM_WIND_N = 0.0 }

[[segment]]
controller = "mpc"
duration_s = 4.0
[segment.trajectory]
name = "hover"

[[segment]]
controller = "pid"
duration_s = 3.0
origin = "home"
[segment.controller_config]
position_p = [1.0, 1.0, 1.0]
[segment.trajectory]
name = "circle"
radius_m = 0.5

[[event]]
time_s = 5.0
param = "SIM_WIND_E"
value = 2.0

[[event]]
time_s = 1.0
param = "SIM_WIND_N"
value = 1.0

[metrics]
step_windows = [[0.0, 4.0]]
wind_window = [5.0, 7.0]
"""


def write(tmp_path: Path, text: str, name: str = "mission_under_test.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_missions_exist() -> None:
    assert {p.stem for p in MISSIONS} >= {"figure_eight", "tube_mpc_paper"}


@pytest.mark.parametrize("path", MISSIONS, ids=lambda p: p.stem)
def test_shipped_missions_parse(path: Path) -> None:
    m = load_mission(path)
    assert isinstance(m, Mission)
    assert m.name == path.stem
    assert m.segments and m.tracking_duration_s > 0
    assert m.source == str(path)
    assert m.prime_s >= 1.0  # PX4 wants proof of life before OFFBOARD


def test_good_mission_fields(tmp_path: Path) -> None:
    m = load_mission(write(tmp_path, GOOD))
    assert m.name == "unit" and m.takeoff == "px4" and m.land is True
    assert m.takeoff_altitude_m == 1.2 and m.prime_s == 1.0 and m.hold_s == 0.5
    assert dict(m.params) == {"SIM_WIND_N": 0.0}
    assert [s.controller for s in m.segments] == ["mpc", "pid"]
    assert m.segments[1].origin == "home" and m.segments[0].origin == "start"
    assert dict(m.segments[1].controller_config) == {"position_p": [1.0, 1.0, 1.0]}
    assert m.tracking_duration_s == pytest.approx(7.0)
    # events come sorted by time whatever the file order
    assert [(e.time_s, e.param, e.value) for e in m.events] == [(1.0, "SIM_WIND_N", 1.0), (5.0, "SIM_WIND_E", 2.0)]
    assert [(w.start_s, w.end_s) for w in m.step_windows] == [(0.0, 4.0)]
    assert m.wind_window is not None and (m.wind_window.start_s, m.wind_window.end_s) == (5.0, 7.0)


def test_defaults_and_name_from_file(tmp_path: Path) -> None:
    m = load_mission(
        write(
            tmp_path,
            '[[segment]]\ncontroller = "lqr"\nduration_s = 2\ntrajectory = {name = "hover"}\n',
            "from_stem.toml",
        )
    )
    assert m.name == "from_stem"
    assert (m.takeoff, m.takeoff_altitude_m, m.prime_s, m.hold_s, m.land) == ("px4", 1.5, 1.2, 2.0, True)
    assert m.events == () and m.step_windows == () and m.wind_window is None


# (replace this, with that) in GOOD -> the key the message must name
BAD_EDITS = [
    ('name = "unit"', 'name = "unit"\ncolour = "red"', "mission.colour"),
    ("wind_window = [5.0, 7.0]", "wind_window = [5.0, 7.0]\n[extra]\nx = 1", "extra"),
    ('takeoff = "px4"', 'takeoff = "catapult"', "mission.takeoff"),
    ("takeoff_altitude_m = 1.2", 'takeoff_altitude_m = "high"', "mission.takeoff_altitude_m"),
    ("takeoff_altitude_m = 1.2", "takeoff_altitude_m = -1.0", "mission.takeoff_altitude_m"),
    ("prime_s = 1.0", "prime_s = 0.5", "mission.prime_s"),  # PX4 needs >= 1 s of stream
    ("hold_s = 0.5", "hold_s = true", "mission.hold_s"),
    ("hold_s = 0.5", "hold_s = nan", "mission.hold_s"),
    ("land = true", 'land = "false"', "mission.land"),
    ("land = true", "land = 0", "mission.land"),
    ('name = "unit"', "name = 3", "mission.name"),
    ('name = "unit"', 'name = "unit"\ndescription = 7', "mission.description"),
    ("params = { SIM_WIND_N = 0.0 }", 'params = { SIM_WIND_N = "calm" }', "mission.params.SIM_WIND_N"),
    ("params = { SIM_WIND_N = 0.0 }", "params = 3", "mission.params"),
    ('controller = "mpc"\nduration_s = 4.0', 'controller = "mpc"\nduration_s = 4.0\nspeed = 2', "segment[0].speed"),
    ('controller = "mpc"\nduration_s = 4.0', "controller = 5\nduration_s = 4.0", "segment[0].controller"),
    ('controller = "mpc"\nduration_s = 4.0', 'controller = "mpc"', "segment[0].duration_s"),
    ('controller = "mpc"\nduration_s = 4.0', "duration_s = 4.0", "segment[0].controller"),
    ('controller = "mpc"\nduration_s = 4.0', 'controller = "mpc"\nduration_s = 0', "segment[0].duration_s"),
    ('controller = "mpc"\nduration_s = 4.0', 'controller = "mpc"\nduration_s = "4"', "segment[0].duration_s"),
    ('origin = "home"', 'origin = "moon"', "segment[1].origin"),
    (
        "[segment.controller_config]\nposition_p = [1.0, 1.0, 1.0]\n",
        "controller_config = 1\n",
        "segment[1].controller_config",
    ),
    ("radius_m = 0.5", "radius = 0.5", "segment[1].trajectory"),  # typo inside the trajectory
    ("radius_m = 0.5", "radius_m = -0.5", "segment[1].trajectory"),
    ('[segment.trajectory]\nname = "hover"', '[segment.trajectory]\nshape = "hover"', "segment[0].trajectory"),
    ('name = "hover"', 'name = "spiral_of_doom"', "segment[0].trajectory"),
    ("time_s = 1.0", 'time_s = "soon"', "event[1].time_s"),  # file order: the second [[event]]
    ("time_s = 1.0", "time_s = -1.0", "event[1].time_s"),
    ('param = "SIM_WIND_E"', 'param = "A_PARAMETER_NAME_TOO_LONG"', "event[0].param"),
    ('param = "SIM_WIND_E"', "", "event[0].param"),
    ("value = 2.0", 'value = "strong"', "event[0].value"),
    ("value = 2.0", "value = 2.0\nwhen = 1", "event[0].when"),
    ("step_windows = [[0.0, 4.0]]", "step_windows = [[4.0, 1.0]]", "metrics.step_windows"),
    ("step_windows = [[0.0, 4.0]]", "step_windows = [[0.0]]", "metrics.step_windows"),
    ("step_windows = [[0.0, 4.0]]", "step_windows = 4.0", "metrics.step_windows"),
    ("step_windows = [[0.0, 4.0]]", 'step_windows = [["a", 4.0]]', "metrics.step_windows"),
    ("wind_window = [5.0, 7.0]", "wind_window = 5.0", "metrics.wind_window"),
    ("wind_window = [5.0, 7.0]", "wind_window = [5.0, 7.0]\nrise = 1", "metrics.rise"),
]


@pytest.mark.parametrize(("old", "new", "key"), BAD_EDITS, ids=[k for _, _, k in BAD_EDITS])
def test_bad_mission_names_file_and_key(tmp_path: Path, old: str, new: str, key: str) -> None:
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(MissionError) as err:
        load_mission(path)
    message = str(err.value)
    assert str(path) in message, message
    assert key in message, message


def test_no_segment(tmp_path: Path) -> None:
    path = write(tmp_path, '[mission]\nname = "empty"\n')
    with pytest.raises(MissionError, match=r"mission_under_test\.toml.*\[\[segment\]\]"):
        load_mission(path)


def test_segment_as_single_table(tmp_path: Path) -> None:
    path = write(tmp_path, '[segment]\ncontroller = "mpc"\nduration_s = 1\ntrajectory = {name = "hover"}\n')
    with pytest.raises(MissionError, match=r"mission_under_test\.toml.*segment"):
        load_mission(path)


def test_event_as_single_table(tmp_path: Path) -> None:
    text = GOOD.split("[[event]]")[0] + '[event]\ntime_s = 1.0\nparam = "SIM_WIND_N"\nvalue = 1.0\n'
    with pytest.raises(MissionError, match=r"mission_under_test\.toml.*event"):
        load_mission(write(tmp_path, text))


def test_missing_file_named(tmp_path: Path) -> None:
    path = tmp_path / "nowhere.toml"
    with pytest.raises(MissionError, match=r"nowhere\.toml.*not found"):
        load_mission(path)


def test_invalid_toml_named(tmp_path: Path) -> None:
    path = write(tmp_path, "[mission\nname = ")
    with pytest.raises(MissionError, match=r"mission_under_test\.toml.*not valid TOML"):
        load_mission(path)


def test_parse_mission_source_in_message() -> None:
    with pytest.raises(MissionError, match=r"^<inline>: unknown key"):
        parse_mission({"bogus": 1}, "<inline>")


@given(st.one_of(st.text(max_size=5), st.booleans(), st.lists(st.integers(), max_size=2), st.none()))
def test_non_numeric_duration_is_refused(value: object) -> None:
    data = {"segment": [{"controller": "mpc", "duration_s": value, "trajectory": {"name": "hover"}}]}
    with pytest.raises(MissionError, match=r"<prop>: segment\[0\]\.duration_s"):
        parse_mission(data, "<prop>")


@given(st.floats(min_value=1e-3, max_value=1e4), st.floats(min_value=1.0, max_value=10.0))
def test_numbers_round_trip(duration_s: float, prime_s: float) -> None:
    data = {
        "mission": {"prime_s": prime_s},
        "segment": [{"controller": "mpc", "duration_s": duration_s, "trajectory": {"name": "hover"}}],
    }
    m = parse_mission(data, "<prop>")
    assert m.segments[0].duration_s == duration_s and m.prime_s == prime_s
