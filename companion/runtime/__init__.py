"""The flight runtime: the mission state machine, the loop, missions, the script API, run records, logs and the SITL process."""
