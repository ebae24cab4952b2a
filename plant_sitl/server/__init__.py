"""The MAVLink server: the vehicle object, commands, parameter and mission protocols, telemetry streams, runner."""
