"""COM_DLL_EXCEPT of the GCS link-loss failsafe (plant_sitl.onboard.link_loss), in-process with PX4's commander.

PX4 ``failsafe.cpp``: with the mode's DatalinkLossExceptionBits bit set (0 Mission, 1 Hold, 2 Offboard) the loss
is reported but NAV_DLL_ACT does not run; in every other mode, and with the bit clear, it does.
"""

from __future__ import annotations

import pytest

from mavlink_bridge.types import FlightMode
from plant_sitl.onboard.commander import Commander, Failsafe
from plant_sitl.onboard.link_loss import DLL_EXCEPTION_BITS, DataLinkMonitor
from plant_sitl.parameters.param_defaults import default_table

GCS = 6  # MAV_TYPE_GCS


def _run(mode: FlightMode, exceptions: int) -> tuple[Commander, list[str]]:
    table = default_table()
    table.set("NAV_DLL_ACT", 3)
    table.set("COM_DLL_EXCEPT", exceptions)
    texts: list[str] = []
    announce = lambda _severity, text: texts.append(text)  # noqa: E731
    commander = Commander(table.get, announce)
    commander.armed, commander.mode = True, mode
    monitor = DataLinkMonitor(table.get, announce)
    monitor.heartbeat(0.0, GCS)
    monitor.update(table.get("COM_DL_LOSS_T") + 0.1, commander)
    return commander, texts


@pytest.mark.parametrize("mode", sorted(DLL_EXCEPTION_BITS, key=str))
def test_an_excepted_mode_reports_the_loss_and_keeps_flying(mode: FlightMode) -> None:
    commander, texts = _run(mode, DLL_EXCEPTION_BITS[mode])
    assert "Connection to ground station lost" in texts
    assert commander.failsafe == Failsafe.NONE and commander.mode == mode


@pytest.mark.parametrize("mode", sorted(DLL_EXCEPTION_BITS, key=str))
def test_without_its_bit_the_mode_runs_nav_dll_act(mode: FlightMode) -> None:
    commander, _ = _run(mode, 0b111 & ~DLL_EXCEPTION_BITS[mode])
    assert commander.failsafe == Failsafe.DATA_LINK_LOSS


def test_a_mode_with_no_exception_bit_always_runs_it() -> None:
    commander, _ = _run(FlightMode.POSCTL, 0b111)
    assert commander.failsafe == Failsafe.DATA_LINK_LOSS
