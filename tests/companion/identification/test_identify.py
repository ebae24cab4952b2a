"""``companion identify`` (companion/identification/identify.py) against plant-sitl over UDP, in lockstep.

The identified model is checked against what the plant is: K_T = 4 k_f w_max^2 / m and the hover
thrust from the airframe file; G(s)'s natural frequency against the cascaded-P estimate of the
inner loop, omega_n ~ sqrt(MC_ROLL_P * omega_rate) with omega_rate = MC_ROLLRATE_P * torque per
unit / I_xx (the rate loop's D/I terms, gyro filters and motor lag lower it and its damping).
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import pytest

from companion.cli import EXIT_ABORTED, EXIT_CONFIG, EXIT_LINK, EXIT_OK, build_parser, main
from companion.identification.identify import identify
from companion.identification.identify_flight import IdentifyPlan
from companion.identification.identify_model import load_model_toml
from companion.runtime.sitl_process import free_udp_port, start_sitl
from plant_sitl.physics.airframe import load_airframe
from plant_sitl.physics.kernel import mixer_torque_per_unit


def cascade_natural_frequency_rad_s(airframe: str) -> float:
    a = load_airframe(airframe)
    rate_bandwidth = a.inner_loop.mc_rollrate_p * mixer_torque_per_unit(a)[0] / a.inertia_kg_m2[0]
    return math.sqrt(a.inner_loop.mc_roll_p * rate_bandwidth)


@pytest.mark.sitl
def test_lockstep_identification_of_the_pelican(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, log = tmp_path / "models" / "pelican_test.toml", tmp_path / "identify.csv"
    start = time.perf_counter()
    with start_sitl(lockstep=True, airframe="asctec_pelican", params={"SIM_SEED": 2}) as sitl:
        rc = main(
            ["identify", "--connect", sitl.companion_url, "--lockstep", "--airframe-name", "pelican_test",
             "--out", str(out), "--log", str(log), "--vehicle-timeout", "20"]
        )  # fmt: skip
    wall = time.perf_counter() - start
    printed = capsys.readouterr().out
    assert rc == EXIT_OK, printed
    assert f"wrote {out}" in printed
    model = load_model_toml(out)
    assert (model.airframe, model.source, model.dt_s) == ("pelican_test", "identified", 0.025)
    text = out.read_text()
    r2 = [float(x) for x in re.findall(r"R\^2 ([0-9.]+)", text)]
    validation_deg = [float(x) for x in re.findall(r"validation step RMS ([0-9.]+) deg", text)]
    assert len(r2) == 3 and min(r2) > 0.95, text
    assert len(validation_deg) == 2 and max(validation_deg) < 0.5, text  # noise is 0.11 deg
    assert "lockstep" in text and sitl.companion_url in text and "airframe: pelican_test" in text

    truth = load_airframe("asctec_pelican")
    assert model.k_t_m_s2 == pytest.approx(truth.max_collective_thrust_n / truth.mass_kg, rel=0.03)
    assert model.hover_thrust_normalized == pytest.approx(truth.hover_thrust_normalized, abs=0.005)
    assert model.k_t_m_s2 * model.hover_thrust_normalized == pytest.approx(9.81, rel=0.03)
    expected_wn = cascade_natural_frequency_rad_s("asctec_pelican")
    for g in (model.roll, model.pitch):
        assert g.dc_gain == pytest.approx(1.0, abs=0.05)
        assert g.natural_frequency_rad_s == pytest.approx(expected_wn, rel=0.2)
        assert 0.6 < g.damping_ratio < 1.1
    # Seed 002: "the pitch and roll dynamics are decoupled and identical" (a symmetric vehicle).
    assert model.roll.natural_frequency_rad_s == pytest.approx(model.pitch.natural_frequency_rad_s, rel=0.1)
    # The LBMPC's own loader reads it to the same numbers.
    lbmpc_model = pytest.importorskip("companion.controllers.lbmpc.lbmpc_model")
    theirs = lbmpc_model.load_model_params(out)
    assert (theirs.k_t_m_s2, theirs.hover_thrust_normalized) == (model.k_t_m_s2, model.hover_thrust_normalized)
    assert (theirs.roll.n0, theirs.roll.d1, theirs.roll.d0) == (model.roll.n0, model.roll.d1, model.roll.d0)
    header = log.read_text().splitlines()[0]
    assert header.startswith("time_s,measured_time_s,maneuver,roll_cmd_deg,roll_deg") and "a_down_m_s2" in header
    print(f"\nidentification flight: {wall:.1f} s wall\n{printed}")


@pytest.mark.sitl
def test_safety_limit_aborts_and_lands() -> None:
    """A 0.5 m horizontal box: the first 5 deg roll step leaves it; the vehicle is landed, nothing fitted."""
    plan = IdentifyPlan(max_horizontal_m=0.5, settle_s=1.0)
    with start_sitl(lockstep=True, airframe="px4_sih_quad", params={"SIM_SEED": 3}) as sitl:
        result, error = identify(sitl.companion_url, airframe="x", plan=plan, lockstep=True, vehicle_timeout_s=20)
    assert result is None and error is not None
    assert "identify safety limit" in error and "from the start point > 0.5 m" in error
    assert "landed and disarmed after the abort" in error


def test_no_vehicle_exits_3(capsys: pytest.CaptureFixture[str]) -> None:
    url = f"udpin://127.0.0.1:{free_udp_port()}"
    assert main(["identify", "--connect", url, "--vehicle-timeout", "0.5", "--out", "/nonexistent/x.toml"]) == EXIT_LINK
    assert url in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--connect", "udp:/127.0.0.1:1"], "udp:/127.0.0.1:1"),
        (["--step-deg", "30"], "angle_step_deg must be in [1, 10]"),
        (["--thrust-step", "0.5"], "thrust_step must be in"),
        (["--rate-hz", "2"], "--rate-hz"),
        (["--airframe-name", "../escape"], "--airframe-name"),
        (["--sitl", "--airframe", "warp_drive"], "unknown airframe 'warp_drive'"),
    ],
)
def test_bad_arguments_exit_2(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["identify", *argv, "--vehicle-timeout", "0.5"]) == EXIT_CONFIG
    assert message in capsys.readouterr().err


def test_argparse_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["identify", "--step-deg", "five"])
    assert exc.value.code == EXIT_CONFIG
    assert "usage: companion identify" in capsys.readouterr().err


def test_parser_defaults() -> None:
    a = build_parser().parse_args(["identify"])
    assert (a.connect, a.lockstep, a.sitl, a.airframe, a.airframe_name, a.out, a.rate_hz) == (
        "udpin://0.0.0.0:14540",
        False,
        False,
        "px4_sih_quad",
        None,
        None,
        40.0,
    )
    assert EXIT_ABORTED == 1
