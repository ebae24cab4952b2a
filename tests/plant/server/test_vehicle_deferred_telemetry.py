"""Lockstep's deferred secondary-link telemetry (SitlVehicle.advance_to(defer_secondary=True) + flush_deferred).

The GCS link's telemetry of a step waits until the step reply to the lockstep client is out, then leaves with the
same messages, the same vehicle times and the same order as without deferral; the API link is not delayed.
"""

from __future__ import annotations

from conftest import SimRig


def _gcs_stream(rig: SimRig) -> list[tuple[str, bytes]]:
    return [(m.get_type(), bytes(m.get_msgbuf()[10:])) for m in rig.drain_gcs() if m.get_type() != "HEARTBEAT"]


def test_deferred_gcs_telemetry_is_the_same_and_leaves_only_on_flush() -> None:
    plain, deferred = SimRig({"SIM_SEED": 3}), SimRig({"SIM_SEED": 3})
    try:
        for rig in (plain, deferred):
            rig.drain_gcs()
        sent_plain: list[tuple[str, bytes]] = []
        sent_deferred: list[tuple[str, bytes]] = []
        for step in range(1, 6):
            t = step * 0.02
            plain.vehicle.advance_to(t)
            sent_plain += _gcs_stream(plain)
            deferred.vehicle.advance_to(t, defer_secondary=True)
            assert _gcs_stream(deferred) == []  # held back
            deferred.vehicle.flush_deferred()
            sent_deferred += _gcs_stream(deferred)
        assert sent_plain and sent_deferred == sent_plain
    finally:
        plain.close()
        deferred.close()
