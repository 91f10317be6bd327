"""How far a gust moves a resting agent: the flight design's linearised loop (plant, filter,
MPC; ``LinearLoop.disturbance_response``) under a sinusoidal push along x and along z, per
m/s^2, at the frequencies where gusts move an agent at rest, for each airframe, with the
altitude weight of the design (1000) and the x, y weight (100) it had before
(docs/results.md, "On RotorPy").

    python docs/vertical_gusts.py
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from uavmpc.airframe import BUILTIN_AIRFRAMES, load_airframe
from uavmpc.scenarios.limits import design_for
from uavmpc.tuning import LinearLoop

FREQUENCIES = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0)  # [Hz]


def main() -> None:
    print("position per m/s^2 of push [m] at", ", ".join(f"{f:g}" for f in FREQUENCIES), "Hz")
    for name in BUILTIN_AIRFRAMES:
        design = design_for("flight", load_airframe(name))
        before = list(design.q_diag)
        before[2] = before[0]
        for label, d in (("", design), (", z weighed as x", replace(design, q_diag=tuple(before)))):
            loop = LinearLoop(d)
            for axis in (0, 2):
                row = np.round(loop.disturbance_response(axis, FREQUENCIES), 3)
                print(f"{name:12s} {'xyz'[axis]}{label:18s}", " ".join(f"{v:6.3f}" for v in row))


if __name__ == "__main__":
    main()
