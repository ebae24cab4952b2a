"""The control allocator's mix for the airframe's rotor geometry, "x" or "+" (PX4 control_allocator).

PX4 builds the effectiveness matrix from ``CA_ROTORi_PX/PY/KM``, takes its pseudo-inverse and normalizes it
(``ActuatorEffectivenessRotors``, ``ControlAllocationPseudoInverse::normalizeControlAllocationMatrix``): the
roll and pitch columns are scaled to a squared norm of N/2 = 2 and the yaw column to N = 4, the thrust column
to -1 per rotor. For the two quad geometries the result is exact and listed here (rotor numbering: PX4's
``quadrotor_x`` 0 front-right, 1 rear-left, 2 front-left, 3 rear-right, and ``quadrotor_plus`` 0 right, 1 left,
2 front, 3 rear; rotors 0 and 1 spin CCW in both, see :mod:`plant_sitl.physics.airframe`):

* ``"x"``: +-sqrt(1/2) roll and pitch on every rotor, so one unit of roll torque is ``2 L T_max``.
* ``"+"``: roll only on the right/left pair (-1, +1), pitch only on the front/rear pair (+1, -1); one unit of
  roll torque is again ``2 L T_max`` (two rotors at the full arm instead of four at ``L / sqrt 2``).

The C mixer (``onboard/csrc/mixer.c``) desaturates with these columns; a zero entry takes no part.
"""

from __future__ import annotations

import math

GEOMETRIES = ("x", "+")
"""Rotor geometries an airframe may choose (``geometry`` in configs/airframes/*.toml; default "x")."""

Mix = tuple[tuple[float, float, float, float], ...]

_S = math.sqrt(0.5)
_MIX: dict[str, Mix] = {
    # columns: roll, pitch, yaw, thrust_z (the thrust setpoint is -T, as PX4's vehicle_thrust_setpoint)
    "x": (
        (-_S, +_S, +1.0, -1.0),  # 0 front-right, CCW
        (+_S, -_S, +1.0, -1.0),  # 1 rear-left,   CCW
        (+_S, +_S, -1.0, -1.0),  # 2 front-left,  CW
        (-_S, -_S, -1.0, -1.0),  # 3 rear-right,  CW
    ),
    "+": (
        (-1.0, 0.0, +1.0, -1.0),  # 0 right, CCW
        (+1.0, 0.0, +1.0, -1.0),  # 1 left,  CCW
        (0.0, +1.0, -1.0, -1.0),  # 2 front, CW
        (0.0, -1.0, -1.0, -1.0),  # 3 rear,  CW
    ),
}
COLUMN_NORMS_SQ = (2.0, 2.0, 4.0)
"""Squared norms of the roll, pitch and yaw columns, the same for both geometries (PX4's normalization)."""


def check_geometry(geometry: str) -> str:
    """``geometry`` if it is one of :data:`GEOMETRIES`, else ValueError naming the choices."""
    if geometry not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {', '.join(repr(g) for g in GEOMETRIES)}, got {geometry!r}")
    return geometry


def mix_matrix(geometry: str) -> Mix:
    """The normalized mix, rows = motors, columns = (roll, pitch, yaw, thrust_z)."""
    return _MIX[check_geometry(geometry)]


__all__ = ["COLUMN_NORMS_SQ", "GEOMETRIES", "Mix", "check_geometry", "mix_matrix"]
