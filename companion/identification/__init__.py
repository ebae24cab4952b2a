"""System identification (``companion identify``): step-test flights in OFFBOARD and the G(s), K_T fits (seed 002 §III-A)."""
