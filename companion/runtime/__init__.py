"""The flight runtime: mission state machine, loop, missions, script API, run records, logs, SITL process."""
