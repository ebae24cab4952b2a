"""Seed 004 part 2 over MAVLink: FT-MPC + α MHE (§3.5, §4.5) and flatness re-planning (§3.6, §4.6) in lockstep."""
