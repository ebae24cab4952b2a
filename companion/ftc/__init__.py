"""Fault-tolerant control cores for the Qball-X4 of seed 004 (§2, §3.5-3.6): model, planner, MHE, FT-MPC.

Self-contained computational cores (no MAVLink, no plant_sitl): :mod:`companion.ftc.qball_model` (the §2
model with per-rotor effectiveness α_i, loader of configs/airframes/qball_x4.toml),
:mod:`companion.ftc.bezier` (eq. 74-80 references), :mod:`companion.ftc.flatness` (eq. 72-87 planning,
the Steps 1-6 re-planning and the [reading]s of the ρ T_max bound), :mod:`companion.ftc.mhe` (the α
moving-horizon estimator of Problem 2), :mod:`companion.ftc.ft_mpc` (the FT-MPC / plain MPC),
:mod:`companion.ftc.qball_sim` (closed-loop data with known α) and the three ``*_report`` modules that
print the §4.5-4.6 figures and step times. :mod:`companion.ftc.flatness_reference` makes the plan the companion
trajectory type ``flatness_004``; the flights over MAVLink are :mod:`companion.experiments.ftmpc_004`.

Part 1 (§3.1-3.4, issue 18): :mod:`companion.ftc.tskf` (optimal two-stage Kalman filter) and
:mod:`companion.ftc.fdd` (detection / isolation / identification of α, report delay), fed by
:mod:`companion.ftc.fdd_trials` (random fault draws) or :mod:`companion.ftc.fdd_telemetry` (MAVLink);
the controllers :mod:`companion.ftc.gs_pid`, :mod:`companion.ftc.mrac`, :mod:`companion.ftc.smc_bsc`
(shared pieces :mod:`companion.ftc.laws_common`), flown by :mod:`companion.ftc.ftc_flight` on
:mod:`companion.ftc.references`.
"""
