"""Physical constants shared by the controllers, the estimators and the experiments (the lowest companion layer).

Gravity is the 9.81 m/s² every outer-loop model and estimator uses (PX4's ``CONSTANTS_ONE_G`` is 9.80665; the
companion's models were identified and tuned with 9.81, so the value stays; the ball observer keeps its own
standard-gravity constant because it models the thrown ball, not the vehicle).
"""

from __future__ import annotations

GRAVITY_M_S2 = 9.81

__all__ = ["GRAVITY_M_S2"]
