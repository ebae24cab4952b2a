"""Linear MPC: the controller (mpc.py), its condensed QP (mpc_qp_core.py, mpc_qp.py) and the preview maps (mpc_maps.py)."""
