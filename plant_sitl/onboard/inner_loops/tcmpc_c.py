"""The onboard TCMPC's sample in C (``plant_sitl/onboard/csrc/tcmpc.c``): eq 4-13 and Hildreth in one call.

The numpy reference (:mod:`.tcmpc_model`, :meth:`.tcmpc_attitude.TcmpcAttitudeLoop.qp`) costs ~100 us per
sample in numpy calls alone; the C sample does the same arithmetic (tested equal in tests/plant/onboard/
test_tcmpc.py) and is what the loop flies. The configuration is one array of doubles (the C file's header).
"""

from __future__ import annotations

import ctypes

import numpy as np

from plant_sitl.onboard.inner_loops.tcmpc_model import AttitudeModelParams, Horizons
from plant_sitl.physics.kernel_abi import LIB as _LIB

_D = ctypes.c_void_p
_I = ctypes.c_int
_LIB.tcmpc_sample.argtypes = [_D, _D, _D, ctypes.c_double, _D, _D, _I, ctypes.c_double, _D, _D, _D, _D]
_LIB.tcmpc_sample.restype = _I
_LIB.tcmpc_sample_size.argtypes = [_I, _I, _I, _I]
_LIB.tcmpc_sample_size.restype = _I
_SAMPLE = _LIB.tcmpc_sample


class TcmpcSampleC:
    """Buffers and the configuration array for :c:func:`tcmpc_sample` (one per loop)."""

    def __init__(self, model: AttitudeModelParams, horizons: Horizons, ts_s: float) -> None:
        """Fix the model and horizons; weights and bounds come from :meth:`set_weights_and_bounds`."""
        h = horizons
        n, nx = 3 * h.control, model.n_states
        m = 4 * n + 10 * h.output_constrained
        if n > 64:
            raise ValueError(f"the C TCMPC takes Nc <= 21, got {h.control}")
        self.cfg = np.zeros(27)
        self.cfg[:13] = [
            *model.inertia_kg_m2, model.arm_length_m, model.rotor_inertia_kg_m2, *model.rotational_drag_n_m_s,
            model.motor_time_constant_s, ts_s, h.prediction, h.control, h.output_constrained,
        ]  # fmt: skip
        self.work = np.zeros(_LIB.tcmpc_sample_size(nx, h.prediction, h.control, h.output_constrained))
        self.lam = np.zeros(m)
        self.z = np.zeros(n)
        self._flag = np.zeros(1, dtype=np.int32)
        self.x = np.zeros(nx)
        """Inputs of :meth:`run`: x(k), Delta x(k), the reference (roll, pitch, yaw unwrapped), u(k-1)."""
        self.dx = np.zeros(nx)
        self.ref = np.zeros(3)
        self.u_prev = np.zeros(3)
        arrays = (self.cfg, self.x, self.dx, self.ref, self.u_prev, self.lam, self.z, self._flag, self.work)
        self._pointers = tuple(a.ctypes.data for a in arrays)

    def set_weights_and_bounds(
        self, rbar: np.ndarray, u_max: np.ndarray, du_max: np.ndarray, y_max: np.ndarray
    ) -> None:
        """Lambda per channel (3), |U| (3), |Delta U| (3), output bounds (phi, p, theta, q, r)."""
        self.cfg[13:16], self.cfg[16:19], self.cfg[19:22], self.cfg[22:27] = rbar, u_max, du_max, y_max

    def reset(self) -> None:
        """Cold-start the dual."""
        self.lam.fill(0.0)

    @property
    def converged(self) -> bool:
        """The last sample's tolerance test passed (or no sweep was needed)."""
        return bool(self._flag[0])

    def run(self, omega_r: float, iterations: int, tolerance: float) -> int:
        """One sample on the inputs :attr:`x`, :attr:`dx`, :attr:`ref`, :attr:`u_prev`; Hildreth's sweeps (-1: no PD E).

        The moves land in :attr:`z`.
        """
        cfg, x, dx, ref, u_prev, lam, z, flag, work = self._pointers
        return int(_SAMPLE(cfg, x, dx, omega_r, ref, u_prev, iterations, tolerance, lam, z, flag, work))

    def sample(
        self, x: np.ndarray, dx: np.ndarray, omega_r: float, ref: np.ndarray, u_prev: np.ndarray,
        iterations: int, tolerance: float,
    ) -> tuple[np.ndarray, int]:  # fmt: skip
        """:meth:`run` on copies of the given inputs: the moves (a view, overwritten next sample), sweeps."""
        self.x[:], self.dx[:], self.ref[:], self.u_prev[:] = x, dx, ref, u_prev
        return self.z, self.run(omega_r, iterations, tolerance)


__all__ = ["TcmpcSampleC"]
