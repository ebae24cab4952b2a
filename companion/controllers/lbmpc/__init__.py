"""Learning-based MPC with a dual-EKF oracle (seed 002): controller, config, model, frames, QP and terminal sets."""
