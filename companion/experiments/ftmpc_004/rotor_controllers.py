"""The controllers of seed 004 Fig. 11 as :class:`~.rotor_flight.RotorController` s, and the flatness tracker of §4.6.

* ``plain_mpc``: the MPC of Problem 1 on the fault-free model (α = 1 throughout), the chapter's baseline.
* ``ft_mpc_known``: the FT-MPC of Problem 2 given the true α from the fault time on plus ``fdd_delay_s`` (FT-MPC
  "without MHE": a perfect fault report; [reading] of "FT-MPC without estimation", with 0 s delay by default).
* ``ft_mpc_mhe``: the FT-MPC fed every step by the α MHE (:class:`companion.ftc.mhe.AlphaMhe`) on the measured
  velocities/rates and the PWM the companion sent over the last interval (in lockstep exactly what the motors got;
  the vehicle clips to [0, 1] as the companion does). [chosen] The MHE starts once the vehicle is 0.3 m up: on the
  ground the contact force, absent from its model, would read as lost effectiveness.

:class:`FlatTracker` (§3.6 flown): the FT-MPC tracking a :class:`~companion.references.flatness.FlatnessReference`
with its flat feed-forward, rotor commands capped at the reading's usable bound (ρ-bound of eq. 85/87: the
actuator range the plan is allowed to use), α as the FDD reports it after its delay.
"""

from __future__ import annotations

import numpy as np

from companion.ftc.ft_mpc import FtMpc, FtMpcConfig
from companion.ftc.mhe import AlphaMhe, MheConfig
from companion.ftc.qball_model import QballParams

CONTROLLERS = ("plain_mpc", "ft_mpc_known", "ft_mpc_mhe")
MHE_START_ALTITUDE_M = 0.3


class HoverController:
    """One of :data:`CONTROLLERS` regulating to ``reference`` = [x, y, z, ψ] (chapter frame)."""

    def __init__(
        self,
        params: QballParams,
        kind: str,
        reference: np.ndarray,
        *,
        fault_time_s: float,
        alpha_after: np.ndarray,
        fdd_delay_s: float = 0.0,
        mpc: FtMpcConfig | None = None,
        mhe: MheConfig | None = None,
    ) -> None:
        if kind not in CONTROLLERS:
            raise ValueError(f"unknown seed 004 controller {kind!r}; known: {list(CONTROLLERS)}")
        self.kind = kind
        self.p = params
        self.reference = np.asarray(reference, dtype=float)
        self.mpc = FtMpc(params, mpc or FtMpcConfig())
        self.mhe = AlphaMhe(params, mhe or MheConfig(dt_s=self.mpc.cfg.dt_s))
        self.fault_time_s, self.alpha_after, self.fdd_delay_s = fault_time_s, np.asarray(alpha_after), fdd_delay_s
        self._last_pwm: np.ndarray | None = None
        self.mhe_solve_s: list[float] = []

    def step(self, t_s: float, y: np.ndarray) -> np.ndarray:
        """PWM for flight time ``t_s`` and measurement ``y``."""
        if self.kind == "ft_mpc_known" and t_s + 1e-9 >= self.fault_time_s + self.fdd_delay_s:
            self.mpc.set_alpha(self.alpha_after)
        elif self.kind == "ft_mpc_mhe" and y[2] > MHE_START_ALTITUDE_M:
            est = self.mhe.step(y, self._last_pwm)
            self.mhe_solve_s.append(est.solve_time_s)
            self.mpc.set_alpha(est.alpha)
        pwm = self.mpc.step(y, self.reference)
        self._last_pwm = pwm
        return pwm

    def alpha_estimate(self) -> np.ndarray:
        """The α the MPC flies with."""
        return self.mpc.alpha


__all__ = ["CONTROLLERS", "MHE_START_ALTITUDE_M", "HoverController"]
