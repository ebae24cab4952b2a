"""Battery of the SITL plant: LiPo voltage from consumed charge, current from rotor aerodynamic power.

Open-circuit voltage is linear in the state of charge between the airframe's empty and full cell voltages and
sags by ``I R``; the propulsion current solves ``P = (V_oc - I R) I`` for the rotor power ``sum k_m w^3 / eta``,
plus a constant avionics current. BATTERY_STATUS and SYS_STATUS report :class:`BatteryStatus`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from plant_sitl.physics.airframe import Airframe, BatteryParams


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """What BATTERY_STATUS / SYS_STATUS report."""

    voltage_v: float
    current_a: float
    remaining_fraction: float
    consumed_mah: float


class Battery:
    """LiPo: open-circuit voltage linear in charge, sag ``I R``; current from rotor power ``sum k_m w^3 / eta``."""

    def __init__(self, params: BatteryParams, torque_coefficient_n_m_s2: float) -> None:
        self.params = params
        self._k_m = torque_coefficient_n_m_s2
        self._consumed_mah = 0.0
        self._current_a = 0.0
        self._status_cache: BatteryStatus | None = None  # built when read (telemetry), not every 4 ms draw

    @classmethod
    def for_airframe(cls, airframe: Airframe) -> Battery:
        """The airframe's battery, fed by its rotors."""
        return cls(airframe.battery, airframe.rotor.torque_coefficient_n_m_s2)

    def _soc_ocv(self) -> tuple[float, float]:
        p = self.params
        soc = max(0.0, 1.0 - self._consumed_mah / p.capacity_mah)
        return soc, p.cells * (p.empty_cell_voltage_v + (p.full_cell_voltage_v - p.empty_cell_voltage_v) * soc)

    def _status(self, current_a: float) -> BatteryStatus:
        soc, ocv = self._soc_ocv()
        v = max(0.0, ocv - self.params.internal_resistance_ohm * current_a)
        return BatteryStatus(v, current_a, soc, self._consumed_mah)

    @property
    def status(self) -> BatteryStatus:
        """Voltage, current and charge after the last draw."""
        if self._status_cache is None:
            self._status_cache = self._status(self._current_a)
        return self._status_cache

    def draw(self, dt_s: float, rotor_speeds_rad_s: tuple[float, ...]) -> None:
        """Draw current for ``dt_s`` at the given rotor speeds; :attr:`status` reports the result."""
        p = self.params
        k_m = self._k_m
        power_w = 0.0
        for w in rotor_speeds_rad_s:  # the order sum() adds in: the same float result, without a generator
            power_w += k_m * abs(w) ** 3
        power_w /= p.propulsion_efficiency
        ocv = max(0.0, self._soc_ocv()[1])  # the no-load terminal voltage
        r = p.internal_resistance_ohm
        disc = ocv * ocv - 4.0 * r * power_w
        i_prop = power_w / ocv if r <= 0.0 else (ocv - math.sqrt(disc)) / (2 * r) if disc > 0 else ocv / (2 * r)
        current = i_prop + p.avionics_current_a
        self._consumed_mah += current * dt_s / 3.6
        self._current_a, self._status_cache = current, None


__all__ = ["Battery", "BatteryStatus"]
