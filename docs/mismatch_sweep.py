"""The plant is not the model: how far each airframe parameter of the simulated vehicle
(the truth, ``[plant]``) may differ from the generated one (the belief), with the paper's
design and the flight design side by side: writes docs/mismatch.png and docs/mismatch.json
(``python docs/mismatch_sweep.py [--workers N]``, a few minutes; the first run also
generates a plant tree per mismatched model into the cache, about 5 s each).

The ``deploy`` built-in (7 agents, seeds 0-3, 60 s), one parameter off at a time: the mass
by +-5/10/20 %, the inertia (all three axes) by +-30 %, the thrust coefficient K by +-15 %
and the motor time constant by x0.5 to x2. The flight design flies the Qball-X4 as it is
(``scenarios.QBALL``: its 1/15 s rotors, noise, delay, loss, wind), the paper's design its
ideal plant (on the Qball-X4's rotors it diverges, README); each ``level`` is the relative
change (``-0.5``: half the motor time constant). Per run, besides the columns of
``realism_sweep.py``, the altitude error at the end and the lowest height of any agent.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from realism_sweep import DESIGNS, DURATION, SCENARIO, fly, line, sweep

from uavmpc.realism import Realism
from uavmpc.scenarios import QBALL, PlantSpec, builtin
from uavmpc.sim.metrics import (
    altitude_error,
    lowest_height,
    rest_window,
)
from uavmpc.trajectory import Trajectory

LEVELS = {
    "mass": (-0.2, -0.1, -0.05, 0.05, 0.1, 0.2),
    "inertia": (-0.3, 0.3),
    "thrust_coefficient": (-0.15, 0.15),
    "motor_time_constant": (-0.5, -0.25, 0.5, 1.0),  # x0.5, x0.75, x1.5, x2
}


def plant(option: str, level: float) -> PlantSpec:
    """The truth: the Qball-X4 with ``option`` scaled by ``1 + level``."""
    qball = builtin(SCENARIO).airframe
    if option == "none":
        return PlantSpec()
    value = getattr(qball, option)
    if isinstance(value, tuple):
        value = [v * (1 + level) for v in value]
    else:
        value *= 1 + level
    return PlantSpec(changes=((option, value),))


def run(job: tuple[str, str, float, int]) -> dict:
    design, option, level, seed = job
    realism = QBALL if design == "flight" else Realism()
    sc = builtin(SCENARIO, seed).with_overrides(duration=DURATION, design=design)
    sc = dataclasses.replace(sc, realism=realism, plant=plant(option, level))
    row = {"design": design, "option": option, "level": level, "seed": seed}
    return fly(sc, row, heights)


def heights(traj: Trajectory) -> dict:
    """The largest altitude error at rest and the lowest any agent flew [m]."""
    return {
        "altitude_error": float(np.nanmax(altitude_error(traj, rest_window(traj)))),
        "lowest": lowest_height(traj)[0],
    }


def main() -> None:
    rows = sweep(run, LEVELS, "mismatch", "the {} design, plant != model")
    print(
        f"{'design':>7} {'option':>19} {'level':>7} {'conv [s]':>9} {'n.c.':>4} "
        f"{'min sep [m]':>11} {'offset [m]':>10} {'tilt+ [rad]':>11} {'pass':>4} "
        f"{'z off [m]':>9} {'lowest [m]':>10}"
    )
    for d in DESIGNS:
        for option in ("none", *LEVELS):
            mine = [r for r in rows if r["design"] == d and r["option"] == option]
            for level in sorted({r["level"] for r in mine}):
                here = [r for r in mine if r["level"] == level]
                z = np.nanmax([r.get("altitude_error", np.nan) for r in here])
                low = np.nanmin([r.get("lowest", np.nan) for r in here])
                print(f"{d:>7} {line(option, level, here, 19)} {z:>9.3f} {low:>10.2f}")


if __name__ == "__main__":
    main()
