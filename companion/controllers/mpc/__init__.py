"""Linear MPC: the controller, its condensed QP (mpc_qp_core.py, mpc_qp.py) and the preview maps."""
