"""The C kernel's binary interface: ctypes mirrors of its structs and the loaded library.

``plant_sitl/physics/csrc`` + ``plant_sitl/onboard/csrc`` are C99 without the CPython API, built in
place as ``_kernel*.so``
(setuptools ext-modules) and loaded with ctypes. The ``Structure`` classes mirror the C structs
field by field; ``kernel_abi()`` reports the C sizes and the ABI version, which are checked at
load time, so a stale build fails with a clear :class:`KernelError` instead of corrupting memory.
"""

from __future__ import annotations

import ctypes
import importlib.machinery
from pathlib import Path

from plant_sitl.onboard.allocation import COLUMN_NORMS_SQ, mix_matrix
from plant_sitl.physics.airframe import ROTOR_SPIN, Airframe

_ABI_VERSION = 4

_MOTOR_MODEL = {"rotor_speed": 0, "thrust": 1}
"""Airframe.motor_model -> C MOTOR_SPEED_LAG / MOTOR_THRUST_LAG (kernel.h)."""

_D3 = ctypes.c_double * 3
_D4 = ctypes.c_double * 4
_D5 = ctypes.c_double * 5


class KernelError(RuntimeError):
    """The compiled kernel is missing or does not match this module."""


class _PlantParams(ctypes.Structure):
    _fields_ = [
        ("mass_kg", ctypes.c_double), ("inertia_kg_m2", _D3),
        ("rotor_x_m", _D4), ("rotor_y_m", _D4), ("spin", _D4),
        ("thrust_coeff", ctypes.c_double), ("torque_coeff", ctypes.c_double),
        ("rotor_inertia", ctypes.c_double), ("max_rotor_speed", ctypes.c_double),
        ("motor_time_constant_s", ctypes.c_double),
        ("drag_linear", _D3), ("drag_rotational", _D3),
        ("rotor_radius_m", ctypes.c_double), ("rotor_plane_height_m", ctypes.c_double),
        ("ground_effect_coeff", ctypes.c_double), ("ground_effect_max_gain", ctypes.c_double),
        ("gravity", ctypes.c_double), ("ground_damping_time_s", ctypes.c_double),
        ("motor_model", ctypes.c_int32), ("attitude_rig", ctypes.c_int32),
    ]  # fmt: skip


class _Gains(ctypes.Structure):
    _fields_ = [
        ("att_p", _D3), ("yaw_weight", ctypes.c_double), ("rate_max", _D3),
        ("rate_p", _D3), ("rate_i", _D3), ("rate_d", _D3), ("rate_ff", _D3), ("int_lim", _D3),
        ("gyro_lpf", _D5), ("dgyro_lpf", _D5), ("yaw_tq_alpha", ctypes.c_double),
    ]  # fmt: skip


class _CfoGains(ctypes.Structure):
    _fields_ = [
        ("inner_loop", ctypes.c_int32), ("reserved", ctypes.c_int32),
        ("alpha_h", _D3), ("alpha_e", _D3), ("alpha_m", _D3), ("inertia_kg_m2", _D3), ("torque_per_unit", _D3),
        ("actuator_tau_s", ctypes.c_double),
    ]  # fmt: skip


class _Inputs(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_int32), ("armed", ctypes.c_int32),
        ("q_sp", _D4), ("rates_sp", _D3), ("yaw_rate_ff", ctypes.c_double), ("thrust", ctypes.c_double),
        ("wind_ned", _D3), ("force_dist_ned", _D3), ("torque_dist_frd", _D3),
        ("motor_effectiveness", _D4), ("torque_sp", _D3), ("motor_sp", _D4),
        ("rotor_thrust_scale", _D4), ("rotor_torque_scale", _D4),
    ]  # fmt: skip


class _Mixer(ctypes.Structure):
    _fields_ = [("mix", _D4 * 4), ("col_norm_sq", _D3), ("reserved", ctypes.c_double)]


class _State(ctypes.Structure):
    _fields_ = [
        ("pos", _D3), ("vel", _D3), ("q", _D4), ("w", _D3), ("rotor", _D4),
        ("rate_int", _D3), ("gyro_d1", _D3), ("gyro_d2", _D3), ("dgyro_d1", _D3), ("dgyro_d2", _D3),
        ("gyro_prev", _D3), ("yaw_tq_filt", ctypes.c_double), ("sat_pos", _D3), ("sat_neg", _D3),
        ("motor_cmd", _D4), ("specific_force", _D3), ("rates_sp_out", _D3), ("torque_sp", _D3),
        ("thrust_sp", ctypes.c_double), ("contact", ctypes.c_double), ("fault_count", ctypes.c_double),
        ("step_count", ctypes.c_int64), ("inner_phase", ctypes.c_int64),
        ("hod_v", _D3 * 3), ("cfo_z", _D3 * 3), ("cfo_u", _D3), ("cfo_u_applied", _D3), ("torque_alloc", _D3),
        ("cfo_valid", ctypes.c_double), ("law_last", ctypes.c_double),
    ]  # fmt: skip


def fill_plant_params(p: _PlantParams, mixer: _Mixer, a: Airframe, ground_damping_time_s: float) -> None:
    """Write an airframe into the C PlantParams and Mixer."""
    r = a.rotor
    p.mass_kg, p.gravity, p.ground_damping_time_s = a.mass_kg, a.gravity_m_s2, ground_damping_time_s
    p.inertia_kg_m2[:] = a.inertia_kg_m2
    p.rotor_x_m[:] = [xy[0] for xy in a.rotor_positions_frd_m]
    p.rotor_y_m[:] = [xy[1] for xy in a.rotor_positions_frd_m]
    p.spin[:] = ROTOR_SPIN
    p.thrust_coeff, p.torque_coeff = r.thrust_coefficient_n_s2, r.torque_coefficient_n_m_s2
    p.rotor_inertia, p.max_rotor_speed = r.rotor_inertia_kg_m2, r.max_rotor_speed_rad_s
    p.motor_time_constant_s, p.rotor_radius_m = r.motor_time_constant_s, r.rotor_radius_m
    p.motor_model = _MOTOR_MODEL[a.motor_model]
    p.drag_linear[:] = a.drag.linear_n_s_m
    p.drag_rotational[:] = a.drag.rotational_n_m_s_rad
    ge = a.ground_effect
    p.rotor_plane_height_m, p.ground_effect_coeff, p.ground_effect_max_gain = (
        ge.rotor_plane_height_m, ge.coefficient, ge.max_gain)
    for i, row in enumerate(mix_matrix(a.geometry)):
        mixer.mix[i][:] = row
    mixer.col_norm_sq[:] = COLUMN_NORMS_SQ


def _load_library() -> ctypes.CDLL:
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        candidate = here / f"_kernel{suffix}"
        if candidate.is_file():
            lib = ctypes.CDLL(str(candidate))
            break
    else:
        raise KernelError(
            f"compiled kernel _kernel*.so not found in {here}; build it with "
            "`pip install -e . --no-deps --no-build-isolation`"
        )
    lib.kernel_abi.argtypes = [ctypes.POINTER(ctypes.c_int64)]
    lib.kernel_abi.restype = ctypes.c_int64
    lib.kernel_reset_controller.argtypes = [ctypes.POINTER(_State), ctypes.POINTER(_Gains)]
    lib.kernel_reset_controller.restype = None
    lib.kernel_advance.argtypes = [
        ctypes.POINTER(_State), ctypes.POINTER(_PlantParams), ctypes.POINTER(_Gains), ctypes.POINTER(_CfoGains),
        ctypes.POINTER(_Mixer), ctypes.POINTER(_Inputs), ctypes.c_double, ctypes.c_int64, ctypes.c_int64,
    ]  # fmt: skip
    lib.kernel_advance.restype = ctypes.c_int64
    sizes = (ctypes.c_int64 * 7)()
    lib.kernel_abi(sizes)
    structs = (_PlantParams, _Gains, _Inputs, _State, _CfoGains, _Mixer)
    expected = (_ABI_VERSION, *(ctypes.sizeof(s) for s in structs))
    if tuple(sizes) != expected:
        raise KernelError(f"kernel ABI mismatch: C reports {tuple(sizes)}, Python expects {expected}; rebuild")
    return lib


LIB = _load_library()


__all__ = ["LIB", "KernelError", "fill_plant_params"]
