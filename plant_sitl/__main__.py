"""``python -m plant_sitl``."""

import sys

from plant_sitl.cli import main

sys.exit(main())
