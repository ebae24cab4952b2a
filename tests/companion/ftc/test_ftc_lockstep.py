"""The ftc_paper flights over MAVLink in lockstep (companion/experiments/ftc_004/ftc_lockstep.py).

One short flight against a real plant-sitl process checks the wiring end to end: the qball_x4 airframe with the
onboard GS-PID attitude loop (SIM_INNER_LOOP 5), take-off and OFFBOARD, the plant's own timed fault (SIM_FLT_*: an
18 % total thrust loss), the FDD on SERVO_OUTPUT_RAW finding it, its STATUSTEXT, the gain set PARAM_SET and echoed,
the altitude held. The mappings from the scenario's faults to the plant's parameters are pure unit tests.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.experiments.ftc_004.ftc_lockstep import (
    LockstepFlight,
    disturbance_params,
    fdd_statustext,
    fly_lockstep,
    timed_fault_params,
)
from companion.experiments.ftc_004.ftc_metrics import flight_metrics
from companion.experiments.ftc_004.ftc_scenario import load_ftc_bench
from companion.experiments.validate import ScenarioError
from companion.ftc.fdd import FddConfig, FddReport
from companion.ftc.gs_pid import GsPid
from companion.ftc.qball_model import load_qball_airframe
from companion.ftc.references import Hover


def test_scenario_faults_map_to_the_plants_timed_fault_parameters() -> None:
    assert timed_fault_params((0.82,) * 4, "thrust", 12.5) == {
        "SIM_FLT_KIND": 2, "SIM_FLT_MOT": 0, "SIM_FLT_LOSS": pytest.approx(0.18), "SIM_FLT_T": 12.5}  # fmt: skip
    # the chapter's propeller 4 (right) is PX4 motor 0, its actuator 1 (back) PX4 motor 3
    prop = timed_fault_params((1.0, 1.0, 1.0, 0.88), "propeller", 3.0)
    assert (prop["SIM_FLT_KIND"], prop["SIM_FLT_MOT"], prop["SIM_FLT_LOSS"]) == (3, 0, pytest.approx(0.12))
    loe = timed_fault_params((0.5, 1.0, 1.0, 1.0), "loe", 3.0)
    assert (loe["SIM_FLT_KIND"], loe["SIM_FLT_MOT"], loe["SIM_FLT_LOSS"]) == (1, 3, 0.5)
    for alpha, kind in [((1.0,) * 4, "thrust"), ((0.8, 0.9, 1.0, 1.0), "loe"), ((0.9, 1, 1, 1), "thrust"),
                        ((0.9, 1, 1, 1), "wind")]:  # fmt: skip
        with pytest.raises(ValueError, match=r"alpha|loss"):
            timed_fault_params(alpha, kind, 1.0)


def test_every_scenario_flight_picks_its_onboard_loop_and_a_plant_fault() -> None:
    bench = load_ftc_bench()
    loops = {c.kind: dict(c.vehicle_params)["SIM_INNER_LOOP"] for s in bench.scenarios for c in s.controllers}
    assert loops == {"gs_pid": 5, "pid": 5, "mit": 5, "cmrac": 5, "mmrac": 5, "lqr": 5, "ismc": 6, "backstepping": 7}
    for s in bench.scenarios:
        for f in s.faults:
            assert timed_fault_params(f.alpha, f.plant, s.fault_time_s)["SIM_FLT_T"] == s.fault_time_s


def test_a_fault_the_plant_cannot_make_is_a_scenario_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    text = load_ftc_bench().source_file
    src = open(text).read().replace('alpha = [0.5, 1.0, 1.0, 1.0], plant = "loe"', 'alpha = [0.5, 0.9, 1.0, 1.0]')
    bad = tmp_path / "ftc.toml"
    bad.write_text(src)
    with pytest.raises(ScenarioError, match="faults"):
        load_ftc_bench(bad)


def test_the_fdd_announcement_and_the_seed_disturbance() -> None:
    one = FddReport(detected_s=1.0, isolated=(3,), alpha_hat=np.array([1.0, 1.0, 1.0, 0.7]))
    assert fdd_statustext(one) == "FDD: rotor 4 effectiveness 0.70"
    every = FddReport(detected_s=1.0, isolated=(0, 1, 2, 3), alpha_hat=np.full(4, 0.82))
    assert fdd_statustext(every) == "FDD: all rotors effectiveness 0.82" and len(fdd_statustext(every)) <= 50
    assert disturbance_params(3, 0.1) == disturbance_params(3, 0.1) != disturbance_params(4, 0.1)
    assert disturbance_params(3, 0.0) == {}
    d = disturbance_params(3, 0.1)
    assert 0.03 <= d["SIM_DIST_AMP"] <= 0.1 and d["SIM_DIST_F_BND"] == pytest.approx(0.2)


def test_a_short_lockstep_flight_finds_the_plants_timed_fault_and_tells_the_vehicle() -> None:
    params = load_qball_airframe()
    flight = LockstepFlight(params, GsPid(params), Hover(1.0), 6.0, 4.0, (0.82,) * 4, "thrust",
                            FddConfig(report_delay_s=0.0), 3, {"SIM_INNER_LOOP": 5}, send_gain_set=True)  # fmt: skip
    res = fly_lockstep(flight)
    assert res.error is None and not res.crashed and res.fallbacks == 0
    rec = res.record
    assert rec.t_s[0] == pytest.approx(0.0) and rec.t_s[-1] == pytest.approx(5.98, abs=0.03)
    rep = rec.fdd
    assert rep.detected_s is not None and 0.0 < rep.detected_s - 4.0 < 0.5, rep
    assert rep.isolated == (0, 1, 2, 3)
    assert res.statustexts and res.statustexts[0].startswith("FDD: all rotors effectiveness 0.8")
    assert [v for _, v in res.gain_sets] == [pytest.approx(0.8)]  # PARAM_SET FTC_GS_ALPHA, echoed by the vehicle
    m = flight_metrics(rec, True)
    assert not m["diverged"] and m["rms_before_m"] < 0.05 and m["altitude_loss_m"] < 0.2
