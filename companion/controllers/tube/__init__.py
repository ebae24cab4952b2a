"""Tube MPC on invariant sets (seed 003): the controller, its config and the RPI tube sets."""
