"""Seed 001 (MIMO PI^λ-D on the Parrot minidrone): the paper's four scenarios flown over MAVLink in lockstep.

:mod:`.scenario` (the ``[pild]`` table of ``configs/scenarios/pild_*.toml``), :mod:`.flight` (one lockstep
flight), :mod:`.metrics` (overshoot, settling, ITAE, ISE, control-signal measures per axis), :mod:`.report`
(tables beside Tables 3–5, paired tests, PNGs, results.json/md), :mod:`.bench` (``companion bench pild_paper``).
"""
