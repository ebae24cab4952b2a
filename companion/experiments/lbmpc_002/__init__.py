"""Seed 002 (LBMPC on a quadrotor): ground effect, step response, mis-learning, ball catching."""
