"""The flight design's outlier gate against normal flight: the chi-square statistic of the
filter's innovation (``KalmanEstimator.innovation``) at every measurement of ``deploy``,
``incoming`` and ``outgoing`` (with the working regions) on the Qball-X4 realism, seeds
0-3 (docs/results.md, "Bad data"). The gate (``ControllerSettings.gate``, 100) must be far
above what normal flight gives.

    python docs/gate_statistic.py [SEEDS]
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from uavmpc.agent import measurement
from uavmpc.scenarios import QBALL, load_scenario
from uavmpc.sim.simulator import simulate


def statistics(name: str, seed: int, **settings) -> np.ndarray:
    """Every innovation statistic of a run's Python agents (the C agents' twin)."""
    values, measure = [], measurement.OwnState.measure

    def spy(self, t, x):
        est = self.estimator
        if est.x is not None and np.all(np.isfinite(x)):
            y = np.array(x, dtype=float)
            y[2] -= self.z_bar
            values.append(est.innovation(y))
        return measure(self, t, x)

    sc = load_scenario(name, seed=seed).with_overrides(design="flight")
    measurement.OwnState.measure = spy
    try:
        simulate(replace(sc, realism=QBALL, **settings), onboard=False)
    finally:
        measurement.OwnState.measure = measure
    return np.array(values)


def main(seeds: int) -> None:
    every = []
    for name, settings in (
        ("deploy", {}),
        ("incoming", {}),
        ("outgoing", {"avoidance": "regions"}),
    ):
        for seed in range(seeds):
            v = statistics(name, seed, **settings)
            every.append(v)
            print(f"{name:8} seed {seed}: {len(v)} updates, ", end="")
            print(f"median {np.median(v):.2f}, max {v.max():.2f}")
    v = np.concatenate(every)
    print(f"all: {len(v)} updates, median {np.median(v):.2f}, ", end="")
    print(f"p99.99 {np.percentile(v, 99.99):.2f}, max {v.max():.2f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 4)
