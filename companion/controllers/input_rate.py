"""Input-rate (jerk) limit of an explicit outer loop: |u_k − u_{k−1}| ≤ J Δt per axis, then the box.

The linear MPC holds its input's rate through the Δu rows of its QP (companion/controllers/mpc/mpc_qp_core.py:
u_{k−1} clipped to the current box U, then u_0 ∈ [u_{k−1} − J Δt, u_{k−1} + J Δt] ∩ U, with J =
``limits.max_jerk_m_s3`` and Δt the controller's step). This is PX4's MPC_JERK_MAX-like limit on how fast the
commanded acceleration may change. The explicit laws (LQR, PID) get the same limit with the same semantics from
here, so every row of one table flies with the same limits (issue 13 rule 1, companion/experiments):

* u is the whole applied input (after feed-forward and disturbance compensation), in NED m/s², and u_{k−1} is the
  acceleration the previous tick's setpoint realised (``ControlOutput.acceleration_ned_m_s2``, as the MPC's
  ``_u_applied``) whether or not the vehicle flew it (the MPC does not look at ``setpoint_applied`` either);
* the first tick after construction or :meth:`InputRateLimit.reset`, and the tick after a level-hover fallback,
  start from u_{k−1} = 0 (level hover), as the MPC's;
* u_{k−1} is clipped into the current box first (the box moves with the hover thrust and the disturbance), so
  the rate window always meets the box and the box still holds;
* a non-finite u_{k−1} never propagates: it is replaced by 0 (level hover);
* J = ``math.inf`` is no limit: :meth:`InputRateLimit.bounds` returns the box unchanged (the same arrays), so the
  law's output is bit-for-bit that of the law without it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Vec = Sequence[float] | np.ndarray
"""A per-axis (3,) vector: the box's bounds as acceleration_bounds returns them, or an array."""


class InputRateLimit:
    """Per-axis rate window around the previous applied input, intersected with the box."""

    def __init__(self, max_jerk_m_s3: float, dt_s: float) -> None:
        if not (max_jerk_m_s3 > 0.0 and math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"input rate limit needs max_jerk_m_s3 > 0 and a finite dt_s > 0, got "
                             f"{max_jerk_m_s3}, {dt_s}")  # fmt: skip
        self.max_step_m_s2 = max_jerk_m_s3 * dt_s
        self.active = math.isfinite(self.max_step_m_s2)
        self._previous = np.zeros(3)

    @property
    def previous_m_s2(self) -> np.ndarray:
        """u_{k−1} as the next :meth:`bounds` will use it (before the box clip)."""
        return self._previous.copy()

    def reset(self) -> None:
        """Forget the previous input: the next tick starts from level hover (u_{k−1} = 0)."""
        self._previous[:] = 0.0

    def record(self, applied_m_s2: Vec) -> None:
        """Remember this tick's applied input; a non-finite one is replaced by level hover (0)."""
        u = np.asarray(applied_m_s2, dtype=float).reshape(3)
        if np.isfinite(u).all():
            self._previous[:] = u
        else:
            self._previous[:] = 0.0

    def bounds(self, lo: Vec, hi: Vec) -> tuple[Vec, Vec]:
        """The box [lo, hi] narrowed to u_{k−1} ± J Δt (u_{k−1} clipped into the box first).

        Without a finite limit the box itself (the same objects) is returned. The result is never empty: the
        clipped u_{k−1} lies in both windows.
        """
        if not self.active:
            return lo, hi
        up = np.minimum(np.maximum(self._previous, lo), hi)
        return np.maximum(lo, up - self.max_step_m_s2), np.minimum(hi, up + self.max_step_m_s2)


__all__ = ["InputRateLimit", "Vec"]
