"""Bad signing-key input on both command lines: a clear error naming what is wrong, exit 2, nothing started."""

from __future__ import annotations

import argparse
import stat
from pathlib import Path

import pytest
from conftest import free_udp_port, run_plant_sitl

from companion.cli import EXIT_CONFIG, build_parser, main
from companion.runtime.signing import signing_from_args
from mavlink_bridge.signing import read_key_file, write_key_file

KEY = bytes(range(32))


@pytest.fixture
def mission(tmp_path: Path) -> Path:
    path = tmp_path / "m.toml"
    path.write_text('[mission]\nname = "m"\n[[segment]]\ncontroller = "mpc"\nduration_s = 1.0\n'
                    '[segment.trajectory]\nname = "hover"\n')  # fmt: skip
    return path


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--signing-key", "zz" * 32, "--signing-key is not hexadecimal"),
        ("--signing-key", "ab" * 16, "--signing-key must be 64 hex digits"),
        ("--signing-key-file", "/nonexistent/key", "/nonexistent/key does not exist"),
        ("--signing-key", "00" * 32, "--signing-key is all zero, which means signing off"),
    ],
)
def test_companion_fly_bad_key_exit_2(
    mission: Path, capsys: pytest.CaptureFixture[str], option: str, value: str, message: str
) -> None:
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert main(["fly", "--mission", str(mission), "--connect", url, option, value]) == EXIT_CONFIG
    assert message in capsys.readouterr().err


def test_companion_run_takes_the_signing_options(tmp_path: Path) -> None:
    key_file = tmp_path / "k"
    write_key_file(key_file, KEY, 99)
    args = build_parser().parse_args(["run", "s.py", "--signing-key-file", str(key_file)])
    state = signing_from_args(args)
    assert state is not None and state.key == KEY and state.restart_floor == 99
    assert signing_from_args(argparse.Namespace(signing_key=None, signing_key_file=None)) is None


def test_companion_fly_key_options_are_exclusive(mission: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["fly", "--mission", str(mission), "--signing-key", KEY.hex(), "--signing-key-file", "k"])
    assert exc.value.code == 2 and "not allowed with" in capsys.readouterr().err


def test_sign_setup_bad_key_file_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad"
    bad.write_bytes(b"\x00" * 16)
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert main(["sign-setup", "--connect", url, "--key-file", str(bad)]) == EXIT_CONFIG
    assert f"{bad} has 16 bytes" in capsys.readouterr().err


def test_sign_setup_generate_refuses_to_overwrite_and_needs_the_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    existing = tmp_path / "existing"
    existing.write_bytes(KEY)
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert main(["sign-setup", "--connect", url, "--generate", str(existing)]) == EXIT_CONFIG
    assert "the file exists" in capsys.readouterr().err and existing.read_bytes() == KEY
    assert main(["sign-setup", "--connect", url, "--generate", str(tmp_path / "no" / "k")]) == EXIT_CONFIG
    assert "does not exist" in capsys.readouterr().err


def test_sign_setup_generate_writes_a_0600_key_even_if_no_vehicle_answers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "new.key"
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert main(["sign-setup", "--connect", url, "--generate", str(target), "--vehicle-timeout", "0.5"]) == 3
    assert stat.S_IMODE(target.stat().st_mode) == 0o600 and len(read_key_file(target)[0]) == 32
    assert "heard no heartbeat" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--signing-key", "12"], "--signing-key must be 64 hex digits"),
        (["--signing-key", KEY.hex(), "--signing-key-file", "/tmp/x"], "not allowed with"),
        (["--signing-key-file", "/nonexistent/dir/key"], "directory /nonexistent/dir does not exist"),
    ],
)
def test_plant_sitl_bad_signing_options_exit_2(args: list[str], message: str) -> None:
    r = run_plant_sitl(*args, "--duration", "0.1", "--no-gcs", "--api-bind", "127.0.0.1:0")
    assert r.returncode == 2 and message in r.stderr, r.stderr


def test_plant_sitl_bad_key_file_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.secret"
    bad.write_bytes(b"\x01" * 41)
    r = run_plant_sitl("--signing-key-file", str(bad), "--duration", "0.1", "--no-gcs", "--api-bind", "127.0.0.1:0")
    assert r.returncode == 2 and f"{bad} has 41 bytes" in r.stderr, r.stderr
