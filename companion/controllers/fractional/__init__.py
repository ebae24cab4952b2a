"""Seed 001: fractional-order PI^λ-D control of the Parrot minidrone (the computational core).

:mod:`.operator` (s^α, Oustaloup and Grünwald–Letnikov), :mod:`.validation` (against the closed forms),
:mod:`.pild` (PI^λ-D and the integer PD/PID baselines, eq. 16–20), :mod:`.plant_model` (the second-order
integrator loops of eq. 32 and their closed-loop step), :mod:`.stability` (RRB/CRB/IRB, eq. 21–29),
:mod:`.stability_plots` (PNG), :mod:`.tuning` (GA on ITAE, eq. 30–31), :mod:`.benchmark`.
"""
