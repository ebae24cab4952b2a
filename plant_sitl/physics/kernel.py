"""Python face of the C physics + inner-loop kernel (``physics/csrc``, ``onboard/csrc``), loaded with ctypes.

:class:`Quadrotor` advances the simulated vehicle by ``n`` fixed steps (default 1 ms) in one C call:
the PX4-like inner loop (attitude P -> rate PID -> sequential-desaturation mixer, PX4 facts section 6)
every ``inner_loop_divider`` steps, then first-order rotor dynamics with per-motor loss of
effectiveness (seed 004 eq 7, 65), rotor forces and gyroscopic torque (seed 000 eq 1-3, seed 004 eq 1, 8-9),
air-relative drag, ground effect (seed 002), RK4 and the ground plane. :meth:`Quadrotor.set_inner_loop` selects
the attitude law instead: :attr:`InnerLoop.PX4` (above) or :attr:`InnerLoop.CFO_MCC`, seed 003 section 3.3's
compensation-function-observer model compensation control (gains :class:`~.cfo_mcc.CfoMccGains`), whose torques
go through the same mixer; body-rate setpoints always use the PX4 rate loop. Inputs are the :class:`InnerLoopCommand`
(SET_ATTITUDE_TARGET) and :class:`EnvironmentInputs` (wind, disturbances: :mod:`.environment`); ``snapshot``: truth.

The C structs and the library load live in :mod:`plant_sitl.physics.kernel_abi` (sizes checked at load time),
the values in :mod:`plant_sitl.physics.kernel_types` (re-exported here).
"""

from __future__ import annotations

import ctypes
import math

from plant_sitl.onboard.inner_loops.cfo_mcc import CfoMccGains
from plant_sitl.onboard.inner_loops.px4_cascade import InnerLoopGains, kernel_gain_values
from plant_sitl.physics import kernel_types
from plant_sitl.physics.airframe import Airframe, inner_loop_divider_for, mixer_torque_per_unit
from plant_sitl.physics.kernel_abi import LIB as _LIB
from plant_sitl.physics.kernel_abi import (
    KernelError,
    _CfoGains,
    _Gains,
    _Inputs,
    _Mixer,
    _PlantParams,
    _State,
    fill_plant_params,
)
from plant_sitl.physics.kernel_types import (
    CALM,
    CfoMccStatus,
    EnvironmentInputs,
    ExternalInnerLoop,
    ExternalLoopOutput,
    InnerLoop,
    InnerLoopCommand,
    InnerLoopStatus,
    PlantState,
    SetpointKind,
    Vec3,
    Vec4,
)

_KIND_TORQUE = 2
_KIND_MOTORS = 3
"""Kernel setpoint kinds for a plug-in loop's output (C ``KIND_TORQUE``, ``KIND_MOTORS``)."""

_GROUND_DAMPING_TIME_S = 0.05
"""Time constant of horizontal-velocity and yaw-rate damping while resting on the ground (skid friction)."""
PROPELLER_DAMAGE_TORQUE_EXPONENT = 1.25
"""A propeller that lost a fraction d of its thrust coefficient keeps (1 - d) ** 1.25 of its drag torque
coefficient: a blade shortened to radius r R at the same rotor speed has T ~ R^4 and Q ~ R^5 (constant C_T, C_Q),
so k_f scales by r^4 = 1 - d and k_m by r^5 [chosen: seed 004 section 4.2 describes the damage, not its model]."""


def _vec3(a: ctypes.Array[ctypes.c_double]) -> Vec3:
    return (a[0], a[1], a[2])


def _vec4(a: ctypes.Array[ctypes.c_double]) -> Vec4:
    return (a[0], a[1], a[2], a[3])


class Quadrotor:
    """One simulated quadrotor: physics + PX4-like inner loop, advanced in fixed steps by the C kernel."""

    def __init__(self, airframe: Airframe, dt_s: float = 0.001, inner_loop_divider: int | None = None) -> None:
        """Create the vehicle resting at the origin, disarmed.

        ``inner_loop_divider`` None: :func:`inner_loop_divider_for` the airframe (its ``control_rate_hz``).

        Raises:
            ValueError: ``dt_s`` not positive, ``inner_loop_divider`` < 1, or a control rate the step cannot make.
        """
        if not dt_s > 0.0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        if inner_loop_divider is None:
            inner_loop_divider = inner_loop_divider_for(airframe, dt_s)
        if inner_loop_divider < 1:
            raise ValueError(f"inner_loop_divider must be >= 1, got {inner_loop_divider}")
        self._airframe = airframe
        self._dt_s = float(dt_s)
        self._divider = int(inner_loop_divider)
        self._params = _PlantParams()
        self._gains_c = _Gains()
        self._cfo_c = _CfoGains()
        self._mixer = _Mixer()
        self._inputs = _Inputs()
        self._state = _State()
        self._snapshot: PlantState | None = None  # snapshot() of the current state, until it changes
        self._p_state, self._p_params = ctypes.byref(self._state), ctypes.byref(self._params)
        self._p_gains, self._p_cfo = ctypes.byref(self._gains_c), ctypes.byref(self._cfo_c)
        self._p_mixer, self._p_inputs = ctypes.byref(self._mixer), ctypes.byref(self._inputs)
        self._external: ExternalInnerLoop | None = None
        self._external_period, self._external_phase, self._external_dirty = 1, 0, False
        self._last_command: InnerLoopCommand | None = None
        self._last_env: EnvironmentInputs | None = None
        self._fill_params(airframe)
        self._inputs.motor_effectiveness[:] = (1.0, 1.0, 1.0, 1.0)
        self._inputs.rotor_thrust_scale[:] = (1.0, 1.0, 1.0, 1.0)
        self._inputs.rotor_torque_scale[:] = (1.0, 1.0, 1.0, 1.0)
        self.set_gains(airframe.inner_loop)
        self._cfo_c.inner_loop = int(InnerLoop.PX4)
        self._cfo_c.inertia_kg_m2[:] = airframe.inertia_kg_m2
        self._cfo_c.torque_per_unit[:] = mixer_torque_per_unit(airframe)
        self.set_cfo_gains(CfoMccGains())
        self.reset()

    @property
    def airframe(self) -> Airframe:
        """The airframe being simulated."""
        return self._airframe

    @property
    def dt_s(self) -> float:
        """Physics step."""
        return self._dt_s

    @property
    def inner_loop_divider(self) -> int:
        """The inner loop runs every this many physics steps."""
        return self._divider

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset (step count x dt, no accumulation error)."""
        return self._state.step_count * self._dt_s

    @property
    def step_count(self) -> int:
        """Physics steps since the last reset."""
        return int(self._state.step_count)

    @property
    def on_ground(self) -> bool:
        """True while resting on the ground plane (z_ned = 0)."""
        return self._state.contact > 0.5

    @property
    def gains(self) -> InnerLoopGains:
        """The inner-loop parameters in use."""
        return self._gains

    @property
    def inner_loop(self) -> InnerLoop:
        """The attitude law in use for attitude setpoints."""
        return InnerLoop(self._cfo_c.inner_loop)

    @property
    def cfo_gains(self) -> CfoMccGains:
        """The CFO-MCC bandwidths in use."""
        return self._cfo_gains

    @property
    def motor_effectiveness(self) -> Vec4:
        """Loss-of-effectiveness factors alpha_i (1 healthy, 0 failed)."""
        return _vec4(self._inputs.motor_effectiveness)

    def _fill_params(self, a: Airframe) -> None:
        fill_plant_params(self._params, self._mixer, a, _GROUND_DAMPING_TIME_S)

    def set_airframe(self, airframe: Airframe) -> None:
        """Use new physical parameters from the next step on (SIH_* PARAM_SET); the state is kept."""
        self._airframe = airframe
        self._fill_params(airframe)

    def set_gains(self, gains: InnerLoopGains) -> None:
        """Use new inner-loop parameters from the next step on (PARAM_SET in flight); state is kept."""
        v = kernel_gain_values(gains, 1.0 / (self._dt_s * self._divider))
        g = self._gains_c
        g.att_p[:] = v.att_p
        g.yaw_weight = v.yaw_weight
        g.rate_max[:] = v.rate_max_rad_s
        g.rate_p[:] = v.rate_p
        g.rate_i[:] = v.rate_i
        g.rate_d[:] = v.rate_d
        g.rate_ff[:] = v.rate_ff
        g.int_lim[:] = v.int_lim
        g.gyro_lpf[:] = v.gyro_lpf
        g.dgyro_lpf[:] = v.dgyro_lpf
        g.yaw_tq_alpha = v.yaw_tq_alpha
        self._gains = gains

    def set_inner_loop(self, loop: InnerLoop) -> None:
        """Fly attitude setpoints with ``loop`` from the next inner-loop update on (SIM_INNER_LOOP, safe in flight).

        The switch is bumpless: CFO-MCC starts its observers from the measured attitude and rates with
        ``f^ = -u_last / J`` (the torque that was holding the vehicle), PX4's rate integrator starts from
        CFO-MCC's last normalized torque (clipped to MC_*_INT_LIM).

        Raises:
            ValueError: ``loop`` is not an :class:`InnerLoop`.
        """
        self._cfo_c.inner_loop = int(InnerLoop(loop))

    @property
    def attitude_rig(self) -> bool:
        """Pinned at the centre of mass, free in roll, pitch and yaw only (SIM_ATT_RIG, seed 000 Fig 14)."""
        return bool(self._params.attitude_rig)

    def set_attitude_rig(self, enabled: bool) -> None:
        """Pin the vehicle from the next step on (rigid_body.c); only pinning a free vehicle stops it."""
        if enabled and not self._params.attitude_rig:
            self._state.vel[:] = (0.0, 0.0, 0.0)
            self._snapshot = None
        self._params.attitude_rig = 1 if enabled else 0

    @property
    def external_loop(self) -> ExternalInnerLoop | None:
        """The plug-in inner loop flying attitude setpoints, None while a kernel law does."""
        return self._external

    def set_external_loop(self, loop: ExternalInnerLoop | None) -> None:
        """Fly armed attitude setpoints with a plug-in loop outside the kernel from the next step on (None: back).

        The loop runs every ``round(1 / (loop.rate_hz dt))`` physics steps (at least one) and its output is held in
        between; the kernel's rate filters keep running, and a switch back to the kernel's PX4 loop starts its
        rate integrator from the plug-in's last torque, like a switch from CFO-MCC.

        Raises:
            ValueError: a rate that is not positive and finite.
        """
        if loop is not None:
            rate = loop.rate_hz
            if not (math.isfinite(rate) and rate > 0.0):
                raise ValueError(f"inner-loop rate must be positive, got {rate!r} Hz")
            self._external_period = max(1, round(1.0 / (rate * self._dt_s)))
            loop.reset()
        self._external = loop
        self._external_phase = 0
        self._last_command = None

    def set_cfo_gains(self, gains: CfoMccGains, inertia_model_kg_m2: Vec3 | None = None) -> None:
        """Use new CFO-MCC bandwidths from the next update on (PARAM_SET in flight); observer state is kept.

        ``inertia_model_kg_m2`` is the controller's J (``b = 1/J``), the airframe's when None; pass another to
        fly with a model error. The motor model is ``gains.actuator_tau_s(airframe motor time constant)``.

        Raises:
            ValueError: an inertia that is not positive and finite.
        """
        inertia = self._airframe.inertia_kg_m2 if inertia_model_kg_m2 is None else inertia_model_kg_m2
        if len(inertia) != 3 or not all(math.isfinite(j) and j > 0.0 for j in inertia):
            raise ValueError(f"inertia_model_kg_m2 must be 3 positive numbers, got {inertia!r}")
        c = self._cfo_c
        c.alpha_h[:] = gains.alpha_h_rad_s
        c.alpha_e[:] = gains.alpha_e_rad_s
        c.alpha_m[:] = gains.alpha_m_rad_s
        c.inertia_kg_m2[:] = inertia
        c.actuator_tau_s = gains.actuator_tau_s(self._airframe.rotor.motor_time_constant_s)
        self._cfo_gains = gains

    def set_motor_effectiveness(self, index: int, alpha: float) -> None:
        """Set motor ``index``'s effectiveness alpha in [0, 1] (0 = failed; seed 004 eq 65).

        alpha scales the motor's command as seen by the rotor (``w_sp = w_max sqrt(alpha u)``), so the steady
        thrust and drag torque scale by alpha and a failed rotor spins down; the mixer is not told.

        Raises:
            IndexError: ``index`` not in 0..3.
            ValueError: ``alpha`` outside [0, 1].
        """
        if not 0 <= index < 4:
            raise IndexError(f"motor index must be 0..3, got {index}")
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"motor effectiveness must be in [0, 1], got {alpha}")
        self._inputs.motor_effectiveness[index] = float(alpha)

    def set_propeller_damage(self, index: int, damage: float) -> None:
        """Rotor ``index``'s propeller lost the fraction ``damage`` in [0, 1] of its thrust coefficient (0 = healthy).

        Unlike :meth:`set_motor_effectiveness` the motor still follows its command (same rotor speed, so the
        controller must speed the rotor up to restore the lift and the speed limit w_max bounds it, seed 004
        section 4.2): ``k_f -> (1 - d) k_f`` and ``k_m -> (1 - d) ** PROPELLER_DAMAGE_TORQUE_EXPONENT k_m``.

        Raises:
            IndexError: ``index`` not in 0..3.
            ValueError: ``damage`` outside [0, 1].
        """
        if not 0 <= index < 4:
            raise IndexError(f"motor index must be 0..3, got {index}")
        if not 0.0 <= damage <= 1.0:
            raise ValueError(f"propeller damage must be in [0, 1], got {damage}")
        left = 1.0 - float(damage)
        self._inputs.rotor_thrust_scale[index] = left
        self._inputs.rotor_torque_scale[index] = left**PROPELLER_DAMAGE_TORQUE_EXPONENT

    @property
    def propeller_damage(self) -> Vec4:
        """Fraction of each rotor's thrust coefficient lost (0 healthy)."""
        return _vec4(tuple(1.0 - k for k in self._inputs.rotor_thrust_scale))  # type: ignore[arg-type]

    def reset(
        self,
        position_ned_m: Vec3 = (0.0, 0.0, 0.0),
        yaw_rad: float = 0.0,
        *,
        velocity_ned_m_s: Vec3 = (0.0, 0.0, 0.0),
        attitude_wxyz: Vec4 | None = None,
        body_rates_frd_rad_s: Vec3 = (0.0, 0.0, 0.0),
        rotor_speeds_rad_s: float | Vec4 = 0.0,
    ) -> None:
        """Put the vehicle at a pose (level at ``yaw_rad`` unless ``attitude_wxyz`` is given); time restarts.

        ``rotor_speeds_rad_s`` is one value for all rotors or four; pass
        ``airframe.hover_rotor_speed_rad_s`` to start in a trimmed hover. Motor effectiveness, gains and the
        selected inner loop are kept; the inner loop's memory (CFO-MCC observers included) is cleared.
        """
        s = self._state
        self._snapshot = None
        ctypes.memset(ctypes.addressof(s), 0, ctypes.sizeof(s))
        s.pos[:] = position_ned_m
        s.vel[:] = velocity_ned_m_s
        if attitude_wxyz is None:
            q: Vec4 = (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
        else:
            n = math.sqrt(sum(c * c for c in attitude_wxyz))
            q = (attitude_wxyz[0] / n, attitude_wxyz[1] / n, attitude_wxyz[2] / n, attitude_wxyz[3] / n)
        s.q[:] = q
        s.w[:] = body_rates_frd_rad_s
        speeds = (rotor_speeds_rad_s,) * 4 if isinstance(rotor_speeds_rad_s, int | float) else rotor_speeds_rad_s
        s.rotor[:] = speeds
        s.contact = 1.0 if position_ned_m[2] >= 0.0 else 0.0
        s.specific_force[:] = (0.0, 0.0, -self._airframe.gravity_m_s2) if s.contact else (0.0, 0.0, 0.0)
        _LIB.kernel_reset_controller(self._p_state, self._p_gains)
        if self._external is not None:
            self._external.reset()
            self._external_phase = 0

    def advance(
        self, n_steps: int, command: InnerLoopCommand | ExternalLoopOutput, env: EnvironmentInputs = CALM
    ) -> None:
        """Advance ``n_steps`` physics steps holding ``command`` and ``env`` (one C call, no allocation).

        With a plug-in loop (:meth:`set_external_loop`) and an armed attitude setpoint, the steps are advanced
        in pieces between the loop's updates. An :class:`ExternalLoopOutput` (actuator offboard) is flown armed.
        """
        self._set_env(env)
        if isinstance(command, ExternalLoopOutput):
            self._last_command, self._inputs.armed = None, 1
            self._write_external(command)
            self._kernel_advance(n_steps)
            return
        if self._external is not None and command.armed and command.kind == SetpointKind.ATTITUDE:
            self._advance_external(n_steps, command, self._external)
            return
        if self._external is not None and self._external_dirty and not command.armed:
            self._external.reset()  # disarmed: the plug-in forgets, as the kernel's loops do
            self._external_phase, self._external_dirty = 0, False
        if command is not self._last_command:
            i = self._inputs
            i.kind, i.armed = int(command.kind), 1 if command.armed else 0
            i.q_sp[:], i.rates_sp[:] = command.attitude_wxyz, command.body_rates_frd_rad_s
            i.yaw_rate_ff, i.thrust = command.yaw_rate_ff_rad_s, command.thrust_normalized
            self._last_command = command
        self._kernel_advance(n_steps)

    def _kernel_advance(self, n_steps: int) -> None:
        self._snapshot = None
        _LIB.kernel_advance(
            self._p_state, self._p_params, self._p_gains, self._p_cfo, self._p_mixer, self._p_inputs, self._dt_s,
            self._divider, n_steps,
        )  # fmt: skip

    def _set_env(self, env: EnvironmentInputs) -> None:
        if env is not self._last_env:
            i = self._inputs
            i.wind_ned[:] = env.wind_ned_m_s
            i.force_dist_ned[:] = env.force_disturbance_ned_n
            i.torque_dist_frd[:] = env.torque_disturbance_frd_n_m
            self._last_env = env

    def _advance_external(self, n_steps: int, command: InnerLoopCommand, loop: ExternalInnerLoop) -> None:
        i = self._inputs
        self._last_command = None  # the inputs now hold the plug-in's output, not ``command``
        i.armed = 1
        self._external_dirty = True
        left = n_steps
        while left > 0:
            if self._external_phase == 0:
                out = loop.update(self.snapshot(), command, self._external_period * self._dt_s)
                self._write_external(out)
            k = min(left, self._external_period - self._external_phase)
            self._kernel_advance(k)
            self._external_phase = (self._external_phase + k) % self._external_period
            left -= k

    def _write_external(self, out: ExternalLoopOutput) -> None:
        i = self._inputs
        i.thrust = out.thrust_normalized
        if out.motor_commands is not None:
            i.kind, i.motor_sp[:] = _KIND_MOTORS, out.motor_commands
        else:
            i.kind, i.torque_sp[:] = _KIND_TORQUE, out.torque_normalized

    def snapshot(self) -> PlantState:
        """The current ground truth (immutable; the same object until the state next changes)."""
        if self._snapshot is not None:
            return self._snapshot
        s = self._state
        self._snapshot = snap = PlantState(
            time_s=s.step_count * self._dt_s,
            position_ned_m=_vec3(s.pos),
            velocity_ned_m_s=_vec3(s.vel),
            attitude_wxyz=_vec4(s.q),
            body_rates_frd_rad_s=_vec3(s.w),
            rotor_speeds_rad_s=_vec4(s.rotor),
            motor_commands=_vec4(s.motor_cmd),
            specific_force_frd_m_s2=_vec3(s.specific_force),
            on_ground=s.contact > 0.5,
        )
        return snap

    def inner_loop_status(self) -> InnerLoopStatus:
        """Setpoints and integrator of the inner loop's last update."""
        s = self._state
        return InnerLoopStatus(
            rates_setpoint_frd_rad_s=_vec3(s.rates_sp_out),
            torque_setpoint_normalized=_vec3(s.torque_sp),
            thrust_setpoint_normalized=s.thrust_sp,
            rate_integrator=_vec3(s.rate_int),
            setpoint_faults=int(s.fault_count),
        )

    def cfo_status(self) -> CfoMccStatus:
        """HOD and CFO estimates of the last CFO-MCC update (stale while the PX4 loop flies)."""
        s = self._state
        v, z = s.hod_v, s.cfo_z
        return CfoMccStatus(
            valid=s.cfo_valid > 0.5,
            setpoint_rad=(v[0][0], v[1][0], v[2][0]),
            setpoint_rate_rad_s=(v[0][1], v[1][1], v[2][1]),
            setpoint_accel_rad_s2=(v[0][2], v[1][2], v[2][2]),
            angle_estimate_rad=(z[0][0], z[1][0], z[2][0]),
            rate_estimate_rad_s=(z[0][1], z[1][1], z[2][1]),
            disturbance_estimate_rad_s2=(z[0][2], z[1][2], z[2][2]),
            torque_n_m=_vec3(s.cfo_u),
        )


__all__ = ["PROPELLER_DAMAGE_TORQUE_EXPONENT", "KernelError", "Quadrotor", "inner_loop_divider_for",
           "mixer_torque_per_unit", *kernel_types.__all__]  # fmt: skip
