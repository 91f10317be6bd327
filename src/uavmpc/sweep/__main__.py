"""``python -m uavmpc.sweep``: ``uavmpc-sweep``."""

import sys

from uavmpc.sweep.cli import main

sys.exit(main())
