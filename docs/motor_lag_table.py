"""The flight design on motors slower than its model's, every built-in with agents that
cooperate (docs/results.md, "The plant is not the model"): ``deploy``, ``incoming`` and
``outgoing`` with either avoidance rule, at twice their durations, on the Qball-X4 realism
(``scenarios.QBALL``) with its rotor lag 1.25-2 times the model's, seeds 0-5; one line per
lag, the runs that met every criterion (``python docs/motor_lag_table.py [--workers N]``,
about 3 min on one worker).
"""

from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor

from uavmpc.realism import ROTOR_TAU
from uavmpc.scenarios import QBALL, builtin
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import SimulationError, simulate

FACTORS = (1.25, 1.5, 1.75, 2.0)
KINDS = (("deploy", None), ("incoming", None), ("outgoing", "regions"), ("outgoing", "barycenter"))
SEEDS = range(6)


def run(job: tuple[str, str | None, float, int]) -> list[str]:
    """Every criterion one run failed."""
    kind, avoidance, factor, seed = job
    sc = builtin(kind, seed)
    sc = sc.with_overrides(design="flight", duration=2 * sc.duration)
    realism = dataclasses.replace(QBALL, rotor_tau=factor * ROTOR_TAU)
    sc = dataclasses.replace(sc, realism=realism, **({"avoidance": avoidance} if avoidance else {}))
    try:
        return check_success(simulate(sc))
    except SimulationError as err:
        return [str(err)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=None)
    workers = ap.parse_args().workers
    jobs = [(k, a, f, s) for f in FACTORS for k, a in KINDS for s in SEEDS]
    with ProcessPoolExecutor(workers) as ex:
        failures = dict(zip(jobs, ex.map(run, jobs), strict=True))
    print(
        "| motor lag (x model's) | "
        + " | ".join(k + (f", {a}" if a else "") for k, a in KINDS)
        + " |"
    )
    for f in FACTORS:
        cells = [sum(not failures[(k, a, f, s)] for s in SEEDS) for k, a in KINDS]
        print(f"| {f:g} | " + " | ".join(f"{c}/{len(SEEDS)}" for c in cells) + " |")
    for job, failed in failures.items():
        if failed:
            print(*job, failed[0])


if __name__ == "__main__":
    main()
