"""A §3 law's position part flown over MAVLink: telemetry in, SET_ATTITUDE_TARGET out (the attitude part onboard).

:class:`MavlinkOuterLoop` wraps the ``outer`` of a :class:`companion.ftc.ftc_flight.FtcController` (GS-PID, MRAC,
ISMC, backstepping): the vehicle state from telemetry (NED, FRD) goes to the chapter's frame
(:func:`companion.ftc.fdd_telemetry.measurement_from_state`), the law's lift u_z and Euler angles come back as an
:class:`mavlink_bridge.types.AttitudeSetpoint`: attitude = ZYX(roll φ, pitch −θ, yaw −ψ), thrust
u_z / (4 T_max) (the plant's collective at u = 1 is 4 T_max, §4.6's T_max = 8 N a rotor), clipped to [0, 1].
The attitude part is the vehicle's SIM_INNER_LOOP 5 / 6 / 7 (plant_sitl/onboard/inner_loops/ftc_attitude.py).
With GS-PID, :attr:`MavlinkOuterLoop.pending_gain_set` is the gain set the onboard loop must be told by PARAM_SET
FTC_GS_ALPHA (None when nothing changed since the last :meth:`take_gain_set`). A non-finite state or law output
gives a level hover setpoint instead (never an exception in flight).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from companion.ftc.fdd_telemetry import measurement_from_state
from companion.ftc.ftc_flight import FtcController
from companion.ftc.gs_pid import GsPid
from companion.ftc.qball_model import QballParams
from companion.ftc.references import Sample
from mavlink_bridge.frames import euler_to_quat
from mavlink_bridge.types import AttitudeSetpoint, VehicleState

log = logging.getLogger(__name__)


class MavlinkOuterLoop:
    """``law.outer`` at the companion's rate on telemetry; the setpoint to stream."""

    def __init__(self, params: QballParams, law: FtcController, rate_hz: float = 50.0) -> None:
        self.p, self.law, self.dt = params, law, 1.0 / rate_hz
        self._sent_set = 1.0
        self.fallbacks = 0

    def _hover(self) -> AttitudeSetpoint:
        self.fallbacks += 1
        hover = self.p.mass_kg * self.p.gravity_m_s2 / (4.0 * self.p.max_thrust_n)
        return AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), float(min(max(hover, 0.0), 1.0)))

    def setpoint(self, t: float, state: VehicleState | None, ref: Sample, alpha_hat: np.ndarray) -> AttitudeSetpoint:
        """The SET_ATTITUDE_TARGET for this tick."""
        if state is None:
            return self._hover()
        y = measurement_from_state(state)
        if not np.all(np.isfinite(y)):
            return self._hover()
        try:
            sp = self.law.outer(t, y, ref, alpha_hat, self.dt)
        except (ValueError, ArithmeticError) as exc:  # a law that cannot answer: hover, and say so
            log.warning("FTC position law failed (%s): level hover", exc)
            return self._hover()
        th, ph, ps = (float(v) for v in sp.angles_rad)
        thrust = sp.thrust_n / (4.0 * self.p.max_thrust_n)
        if not all(math.isfinite(v) for v in (th, ph, ps, thrust)):
            return self._hover()
        return AttitudeSetpoint(euler_to_quat(ph, -th, -ps), float(min(max(thrust, 0.0), 1.0)))

    @property
    def pending_gain_set(self) -> float | None:
        """GS-PID: the gain set α_c to send as FTC_GS_ALPHA, if it changed."""
        if isinstance(self.law, GsPid) and self.law.switch_times and self.law.switch_times[-1][1] != self._sent_set:
            return self.law.switch_times[-1][1]
        return None

    def take_gain_set(self) -> float | None:
        """:attr:`pending_gain_set`, marked as sent."""
        value = self.pending_gain_set
        if value is not None:
            self._sent_set = value
        return value


__all__ = ["MavlinkOuterLoop"]
