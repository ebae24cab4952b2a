"""Seed 002 (Bouffard, Aswani, Tomlin, LBMPC on a quadrotor): ground effect, step response, mis-learning, ball catching."""
