"""PX4-named parameters: the typed table, the defaults list, and the parameter groups the modules read."""
