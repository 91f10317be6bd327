"""The built-in scenarios on RotorPy, seed by seed (docs/results.md, "On RotorPy"):
``python docs/rotorpy_seeds.py KIND AIRFRAME DESIGN SEEDS [--mismatch] [--workers N]``,
e.g. ``outgoing qball-x4 flight 0-19``; one JSON line per run on standard output.

Each run is the built-in (``deploy``, ``incoming``, or ``outgoing`` with the working
regions) at twice its duration, on ``examples/rotorpy-qball.toml``: RotorPy 3.0.0 with its
aerodynamics, a Dryden wind of mean 2 m/s and sigma (0.5, 0.5, 0.25) m/s, the Qball-X4's
sensor and network realism, 4 RK4 sub-steps per sample. ``--mismatch``: the simulated
vehicle 10 % heavier than the generated airframe and its motors twice as slow.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from uavmpc.airframe import load_airframe
from uavmpc.scenarios import builtin, load_plant, load_realism
from uavmpc.sim.metrics import (
    altitude_error,
    check_success,
    convergence_time,
    lowest_height,
    rest_window,
)
from uavmpc.sim.simulator import simulate

FILE = Path(__file__).resolve().parents[1] / "examples" / "rotorpy-qball.toml"


def run(job: tuple[str, str, str, int, bool]) -> dict:
    """One run: every criterion it failed, its convergence time, the largest altitude
    error at rest [m], the lowest any agent flew [m], the closest approach [m]."""
    kind, name, design, seed, mismatch = job
    airframe = load_airframe(name)
    plant = load_plant(FILE, airframe)
    if mismatch:
        changes = (("mass", 1.1 * airframe.mass),)
        changes += (("motor_time_constant", 2 * airframe.motor_time_constant),)
        plant = dataclasses.replace(plant, changes=changes)
    sc = builtin(kind, seed)
    sc = sc.with_overrides(design=design, airframe=airframe, plant=plant, duration=2 * sc.duration)
    regions = {"avoidance": "regions"} if kind == "outgoing" else {}
    sc = dataclasses.replace(sc, realism=load_realism(FILE, airframe), **regions)
    t0 = time.perf_counter()
    tr = simulate(sc)
    return {
        "job": job,
        "failures": check_success(tr),
        "convergence_time": convergence_time(tr),
        "altitude_error": float(np.nanmax(altitude_error(tr, rest_window(tr)))),
        "lowest": lowest_height(tr)[0],
        "closest": float(tr.closest[0]),
        "wall_time": time.perf_counter() - t0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("kind", choices=["deploy", "incoming", "outgoing"])
    ap.add_argument("airframe")
    ap.add_argument("design", choices=["paper", "flight"])
    ap.add_argument("seeds", help="A-B (inclusive)")
    ap.add_argument("--mismatch", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    a, b = (int(s) for s in args.seeds.split("-"))
    jobs = [(args.kind, args.airframe, args.design, s, args.mismatch) for s in range(a, b + 1)]
    with ProcessPoolExecutor(args.workers) as ex:
        for row in ex.map(run, jobs):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
