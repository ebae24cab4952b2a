"""The companion computer: MPC outer loops flying a PX4 (or plant-sitl) over MAVLink."""

import os

# One control loop per process on a 2-core companion: OpenBLAS's thread pool would compete with
# it (measured: +60 % median MPC step and 4 ms spikes). Must be set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
