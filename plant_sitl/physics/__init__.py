"""The simulated world: rigid body and rotors (C kernel), airframes, environment, wind, battery, the thrown ball."""
