"""plant_sitl: a PX4-like quadrotor SITL that speaks MAVLink."""

import os

# The vehicle is a single-threaded loop; an OpenBLAS thread pool only competes for the cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
