"""System identification (``companion identify``): OFFBOARD step tests and the G(s), K_T fits (seed 002)."""
