"""Controller config files (companion/controller_configs.py): every shipped one loads and builds its
controller, overrides merge key by key (nested tables too), unknown names and bad files are errors that
name the file, and a mission's controller_config reaches the controller."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion.controller_configs import configs_dir, controller_config
from companion.controllers import CONTROLLERS, ControllerConfigError, make_controller
from companion.runtime.flight import Flight
from companion.runtime.mission_config import parse_mission
from mavlink_bridge.link import MemoryLink
from mavlink_bridge.vehicle_link import VehicleLink

SHIPPED = sorted(p.stem for p in (configs_dir() / "controllers").glob("*.toml"))


def test_configs_dir_is_the_repository_one() -> None:
    assert configs_dir() == Path(__file__).resolve().parents[2] / "configs"


def test_every_registered_controller_has_a_config() -> None:
    assert set(CONTROLLERS) <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_config_builds(name: str) -> None:
    cfg = controller_config(name)
    assert cfg["controller"] == name
    controller = make_controller(cfg)
    assert controller.fallback_count == 0


def test_override_merges_nested_tables() -> None:
    base = controller_config("mpc")
    cfg = controller_config("mpc", {"horizon_steps": 10, "weights": {"position": [1.0, 2.0, 3.0]}})
    assert cfg["horizon_steps"] == 10
    assert cfg["weights"]["position"] == [1.0, 2.0, 3.0]
    # sibling keys of an overridden nested table survive
    assert cfg["weights"]["velocity"] == base["weights"]["velocity"]
    assert cfg["limits"] == base["limits"]
    assert make_controller(cfg).config.horizon_steps == 10  # type: ignore[attr-defined]


def test_override_does_not_leak_into_later_loads() -> None:
    overrides = {"weights": {"position": [0.5, 0.5, 0.5]}}
    controller_config("mpc", overrides)
    assert controller_config("mpc")["weights"]["position"] != [0.5, 0.5, 0.5]
    assert overrides == {"weights": {"position": [0.5, 0.5, 0.5]}}


def test_override_replaces_a_table_with_a_scalar_and_back() -> None:
    assert controller_config("pid", {"limits": 3})["limits"] == 3
    assert controller_config("pid", {"nominal_dt_s": {"a": 1}})["nominal_dt_s"] == {"a": 1}


def test_unknown_name_lists_the_known_ones() -> None:
    with pytest.raises(ControllerConfigError) as err:
        controller_config("nonlinear_dream")
    message = str(err.value)
    assert "nonlinear_dream.toml" in message
    for name in SHIPPED:
        assert name in message


def test_config_by_path(tmp_path: Path) -> None:
    path = tmp_path / "my_pid.toml"
    path.write_text('controller = "pid"\nposition_p = [0.5, 0.5, 0.5]\n')
    cfg = controller_config(str(path))
    assert cfg["controller"] == "pid" and cfg["position_p"] == [0.5, 0.5, 0.5]
    make_controller(cfg)


def test_config_by_path_defaults_controller_to_the_stem(tmp_path: Path) -> None:
    path = tmp_path / "lqr.toml"
    path.write_text("dt_s = 0.02\n")
    assert controller_config(str(path))["controller"] == "lqr"


def test_missing_path_is_named(tmp_path: Path) -> None:
    with pytest.raises(ControllerConfigError, match=r"absent\.toml"):
        controller_config(str(tmp_path / "absent.toml"))


def test_invalid_toml_is_named(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("controller = \n")
    with pytest.raises(ControllerConfigError, match=r"broken\.toml.*not valid TOML"):
        controller_config(str(path))


def test_unknown_key_is_named() -> None:
    with pytest.raises(ControllerConfigError, match="horizon_stepz"):
        make_controller(controller_config("mpc", {"horizon_stepz": 5}))


def test_unknown_registry_name() -> None:
    with pytest.raises(ControllerConfigError, match=r"unknown controller 'magic'"):
        make_controller({"controller": "magic"})
    with pytest.raises(ControllerConfigError, match="needs a 'controller' key"):
        make_controller({"dt_s": 0.02})


def _vehicle() -> VehicleLink:
    ours, _ = MemoryLink.pair((1, 191), (1, 1))
    return VehicleLink(ours, url="memory://cfg")


def _mission(controller: str, cc: dict[str, object]) -> object:
    return parse_mission(
        {
            "segment": [
                {"controller": controller, "duration_s": 1.0, "trajectory": {"name": "hover"}, "controller_config": cc}
            ]
        },
        "missions/unit.toml",
    )


def test_mission_controller_config_reaches_the_controller() -> None:
    with _vehicle() as v:
        f = Flight(v, _mission("mpc", {"horizon_steps": 7}))  # type: ignore[arg-type]
        assert f.controllers[0].config.horizon_steps == 7  # type: ignore[attr-defined]
        g = Flight(v, _mission("mpc", {"horizon_steps": 7}), controller_config_overrides={"horizon_steps": 9})  # type: ignore[arg-type]
        assert g.controllers[0].config.horizon_steps == 9  # type: ignore[attr-defined]


def test_mission_controller_errors_name_the_mission_and_segment() -> None:
    with _vehicle() as v:
        with pytest.raises(ControllerConfigError, match=r"missions/unit\.toml: segment\[0\].*horizon_stepz"):
            Flight(v, _mission("mpc", {"horizon_stepz": 7}))  # type: ignore[arg-type]
        with pytest.raises(ControllerConfigError, match=r"missions/unit\.toml: segment\[0\] controller 'warp'"):
            Flight(v, _mission("warp", {}))  # type: ignore[arg-type]


def test_override_controller_ignores_the_segment_config() -> None:
    """``companion fly --controller pid`` on a mission tuned for the MPC: the MPC keys are not the PID's."""
    with _vehicle() as v:
        f = Flight(v, _mission("mpc", {"horizon_steps": 7}), controller_override="pid")  # type: ignore[arg-type]
        assert type(f.controllers[0]).__name__ == "PidController"
