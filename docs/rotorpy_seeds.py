"""The built-in scenarios on RotorPy, seed by seed (docs/results.md, "On RotorPy"):
``python docs/rotorpy_seeds.py KIND AIRFRAME DESIGN SEEDS [--mismatch] [--workers N]
[--plant FILE] [--duration-factor F]``, e.g. ``outgoing qball-x4 flight 0-19`` or
``crazyflie-outgoing crazyflie setpoint 0-19 --plant examples/rotorpy-crazyflie.toml
--duration-factor 1.5``; one JSON line per run on standard output.

Each run is the built-in (``deploy``, ``incoming``, or ``outgoing`` with the working
regions; or one of the Crazyflie-scale ``crazyflie-*``) at ``F`` (default 2) times its
duration, on the ``[plant]`` and ``[realism]`` of ``FILE``, by default
``examples/rotorpy-qball.toml``: RotorPy 3.0.0 with its aerodynamics, a Dryden wind of mean
2 m/s and sigma (0.5, 0.5, 0.25) m/s, the Qball-X4's sensor and network realism, 4 RK4
sub-steps per sample; ``--plant builtin``: the builtin plant without realism (the
setpoint design's vehicles with their modelled attitude loop). ``--mismatch``: the
simulated vehicle 10 % heavier than the generated airframe and its motors twice as slow
(with ``--mismatch mass``: only 10 % heavier).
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
from uavmpc.design import DESIGNS
from uavmpc.realism import Realism
from uavmpc.scenarios import PlantSpec, builtin, load_plant, load_realism
from uavmpc.scenarios.builtins import LAB_BUILTINS
from uavmpc.sim.metrics import (
    altitude_error,
    check_success,
    convergence_time,
    lowest_height,
    rest_window,
)
from uavmpc.sim.simulator import simulate

FILE = Path(__file__).resolve().parents[1] / "examples" / "rotorpy-qball.toml"
KINDS = ("deploy", "incoming", "outgoing", *LAB_BUILTINS)


def run(job: tuple[str, str, str, int, str, str, float]) -> dict:
    """One run: every criterion it failed, its convergence time, the largest altitude
    error at rest [m], the lowest any agent flew [m], the closest approach [m]."""
    kind, name, design, seed, mismatch, file, factor = job
    airframe = load_airframe(name)
    builtin_plant = file == "builtin"
    plant = PlantSpec() if builtin_plant else load_plant(Path(file), airframe)
    if mismatch:
        changes = (("mass", 1.1 * airframe.mass),)
        if mismatch != "mass":
            changes += (("motor_time_constant", 2 * airframe.motor_time_constant),)
        plant = dataclasses.replace(plant, changes=changes)
    sc = builtin(kind, seed)
    sc = sc.with_overrides(
        design=design, airframe=airframe, plant=plant, duration=factor * sc.duration
    )
    regions = {"avoidance": "regions"} if kind.endswith("outgoing") else {}
    realism = Realism() if builtin_plant else load_realism(Path(file), airframe)
    sc = dataclasses.replace(sc, realism=realism, **regions)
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
    ap.add_argument("kind", choices=KINDS)
    ap.add_argument("airframe")
    ap.add_argument("design", choices=DESIGNS)
    ap.add_argument("seeds", help="A-B (inclusive)")
    ap.add_argument("--mismatch", nargs="?", const="both", choices=["both", "mass"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--plant", default=str(FILE), help="the [plant] and [realism] file, or builtin")
    ap.add_argument("--duration-factor", type=float, default=2.0)
    args = ap.parse_args()
    a, b = (int(s) for s in args.seeds.split("-"))
    common = (args.mismatch or "", args.plant, args.duration_factor)
    jobs = [(args.kind, args.airframe, args.design, s, *common) for s in range(a, b + 1)]
    with ProcessPoolExecutor(args.workers) as ex:
        for row in ex.map(run, jobs):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
