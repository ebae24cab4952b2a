"""Seed 004 part 1 (Qball-X4 FTC, sections 4.1-4.4): scenarios, metrics, the ftc_paper bench and its README table."""
