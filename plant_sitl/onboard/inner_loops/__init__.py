"""Onboard inner loops (SIM_INNER_LOOP): the PX4 cascade, CFO-MCC, and the registry that lists them."""
