"""What the SITL vehicle dropped, refused or did, keyed by closed categories (bounded memory).

Issue 12: counters keyed by reason texts with values in them ("thrust 1.7 outside [0, 1]") grew
with every distinct bad input, and a STATUSTEXT limit keyed the same way let 30 000 bad setpoints
produce 39 242 texts. Every key here is an Enum member; PX4 likewise reports by fixed event ids
(``events.h``) and rate-limits its ``mavlink_log_*`` STATUSTEXTs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from mavlink_bridge.codec import SetpointFault


class VehicleFault(StrEnum):
    """Vehicle-side faults that are counted, never raised."""

    HANDLER_ERROR = "handler_error"  # a message handler raised (a bug; caught so the loop goes on)
    TELEMETRY_BUILD = "telemetry_build"  # a telemetry message could not be built (non-finite estimate)


Reason = VehicleFault | SetpointFault


@dataclass(slots=True)
class VehicleCounters:
    """What the vehicle dropped, refused or did."""

    setpoints_accepted: int = 0
    setpoints_rejected: int = 0
    setpoints_ignored_not_offboard: int = 0
    foreign_target: int = 0
    lockstep_grants: int = 0
    rejection_reasons: dict[Reason, int] = field(default_factory=dict)

    def count(self, reason: Reason) -> None:
        """Count one dropped input or fault by category."""
        self.rejection_reasons[reason] = self.rejection_reasons.get(reason, 0) + 1


__all__ = ["Reason", "VehicleCounters", "VehicleFault"]
