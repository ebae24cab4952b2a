"""Fault-tolerant control cores for the Qball-X4 of seed 004 (§2, §3.5-3.6): model, flatness planner, MHE.

Self-contained computational cores (no MAVLink, no plant): :mod:`companion.ftc.qball_model` (the §2
model with per-rotor effectiveness), :mod:`companion.ftc.bezier` (eq. 74-80 references),
:mod:`companion.ftc.flatness` (eq. 77-87 planning and the Steps 1-5 re-planning) and
:mod:`companion.ftc.mhe` (the α moving-horizon estimator of Problem 2).
"""
