"""``python -m uavmpc.cli``: ``uavmpc-sim``."""

import sys

from uavmpc.cli.sim import main

sys.exit(main())
