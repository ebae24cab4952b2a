"""mavlink_bridge.resources: where configs/ is found (override, environment, checkout, installed data files)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from mavlink_bridge import resources

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _clean(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.delenv(resources.ENV_VAR, raising=False)
    resources.set_config_dir(None)
    yield
    resources.set_config_dir(None)


def test_a_checkout_finds_its_own_configs() -> None:
    assert resources.configs_dir() == REPO / "configs"
    assert (resources.config_folder("airframes") / "px4_sih_quad.toml").is_file()


def test_the_environment_variable_overrides_the_checkout(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(resources.ENV_VAR, str(tmp_path))
    assert resources.configs_dir() == tmp_path


def test_set_config_dir_wins_over_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    monkeypatch.setenv(resources.ENV_VAR, str(tmp_path / "a"))
    resources.set_config_dir(tmp_path / "b")
    assert resources.configs_dir() == tmp_path / "b"
    resources.set_config_dir(None)
    assert resources.configs_dir() == tmp_path / "a"


def test_a_missing_override_is_a_named_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(resources.ConfigDirError, match=r"--config-dir .*nope: no such folder"):
        resources.set_config_dir(tmp_path / "nope")
    monkeypatch.setenv(resources.ENV_VAR, str(tmp_path / "gone"))
    with pytest.raises(resources.ConfigDirError, match=r"\$MPC_COMPANION_CONFIG_DIR = .*gone: no such folder"):
        resources.configs_dir()


def test_an_unknown_kind_is_a_value_error() -> None:
    with pytest.raises(ValueError, match=r"unknown config kind 'airframe'; known: airframes"):
        resources.config_folder("airframe")


def test_an_installed_wheel_uses_its_data_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Outside a checkout (no configs/ beside the packages) the data files under the prefix are used."""
    installed = tmp_path / "prefix" / resources.DATA_SUBDIR
    (installed / "controllers").mkdir(parents=True)
    monkeypatch.setattr(resources, "__file__", str(tmp_path / "site-packages" / "mavlink_bridge" / "resources.py"))
    monkeypatch.setattr(resources, "_installed_candidates", lambda: [tmp_path / "elsewhere", installed])
    assert resources.configs_dir() == installed


def test_nothing_found_names_every_place_tried(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(resources, "__file__", str(tmp_path / "site-packages" / "mavlink_bridge" / "resources.py"))
    monkeypatch.setattr(resources, "_installed_candidates", lambda: [tmp_path / "share"])
    with pytest.raises(resources.ConfigDirError, match=r"source checkout: .*configs; installed data files: .*share"):
        resources.configs_dir()


def test_the_wheel_maps_every_config_folder() -> None:
    """pyproject's data-files lists each folder of configs/ (a new folder would silently miss the wheel)."""
    text = (REPO / "pyproject.toml").read_text(encoding="utf-8")
    # configs/results/ holds committed bench result files (the README's tables), not configuration: not shipped.
    folders = sorted(p.name for p in (REPO / "configs").iterdir() if p.is_dir() and p.name != "results")
    assert folders == sorted(resources.KINDS)
    for kind in folders:
        ext = "json" if kind == "tuning" else "toml"  # configs/tuning: the tuner's records (strict JSON)
        assert f'"share/mpc-companion/configs/{kind}" = ["configs/{kind}/*.{ext}"]' in text, kind


def test_read_toml_names_the_file_in_the_callers_error(tmp_path: Path) -> None:
    class MyError(ValueError):
        pass

    good = tmp_path / "good.toml"
    good.write_text("a = 1\n[t]\nb = 'x'\n")
    assert resources.read_toml(good, MyError) == {"a": 1, "t": {"b": "x"}}
    with pytest.raises(MyError, match=r"nowhere\.toml: airframe file not found"):
        resources.read_toml(tmp_path / "nowhere.toml", MyError, "airframe")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = = 1")
    with pytest.raises(MyError, match=r"bad\.toml: not valid TOML"):
        resources.read_toml(bad, MyError)
