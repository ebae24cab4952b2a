"""Seed 003 (Tube-MPC + CFO-MCC): the simulation comparison, its metrics and report, the wind bound; NOTES.md."""
