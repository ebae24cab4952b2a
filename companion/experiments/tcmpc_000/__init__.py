"""Seed 000 (TCMPC paper): the simulation of section IV.A and the attitude-rig experiments of IV.B."""
