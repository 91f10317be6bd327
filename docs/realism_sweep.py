"""How each realism option alone degrades the deployment, with the paper's controller
design and the flight design side by side: writes docs/realism.png and docs/realism.json
(``python docs/realism_sweep.py [--workers N]``, a few minutes).

The ``deploy`` built-in (7 agents, seeds 0-3, 60 s), one option of ``uavmpc.realism`` on at
a time at 4-6 levels (the plant's values: the flight design's model keeps the Qball-X4's
1/15 s rotors whatever the plant's), for each design; the flight design flies the aircraft
it is designed for, so its plant keeps the Qball-X4's rotors under every other option
(its "none" is that plant alone); per run the convergence time
(``metrics.convergence_time``, with the rest window under random excitation), the closest
approach of two agents over the RK4 sub-steps, and whether the run met
``metrics.check_success``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from uavmpc.plots import realism_figure
from uavmpc.realism import ROTOR_TAU, Realism
from uavmpc.scenarios import Scenario, builtin
from uavmpc.sim.metrics import (
    bound_excess,
    check_success,
    convergence_time,
    distance_to_centers,
    rest_window,
)
from uavmpc.sim.simulator import SimulationError, simulate
from uavmpc.trajectory import Trajectory

SCENARIO, DURATION, SEEDS = "deploy", 60.0, (0, 1, 2, 3)
DESIGNS = ("paper", "flight")
LEVELS = {
    "rotor_tau": (0.002, 0.005, 0.01, 0.02, ROTOR_TAU, 0.1),  # [s]; 1/15 s: the Qball-X4's
    "position_noise": (0.005, 0.01, 0.02, 0.05),  # [m]
    "velocity_noise": (0.01, 0.02, 0.05, 0.1),  # [m/s]
    "delay": (0.2, 0.4, 0.6, 1.0),  # [s]
    "packet_loss": (0.1, 0.3, 0.5, 0.8),
    "wind_mean": (0.05, 0.1, 0.3, 1.0),  # [m/s^2] along +x
    "wind_gust": (0.02, 0.05, 0.1, 0.2),  # [m/s^2], correlation time 2 s
}
HERE = Path(__file__).resolve().parent


def run(job: tuple[str, str, float, int]) -> dict:
    design, option, level, seed = job
    value = (level, 0.0) if option == "wind_mean" else level
    options = {option: value} if level else {}
    if design == "flight" and option != "rotor_tau":  # on the aircraft it is designed for
        options["rotor_tau"] = ROTOR_TAU
    realism = Realism(**options)
    sc = builtin(SCENARIO, seed).with_overrides(duration=DURATION, design=design)
    sc = dataclasses.replace(sc, realism=realism)
    return fly(sc, {"design": design, "option": option, "level": level, "seed": seed})


def fly(sc: Scenario, row: dict, more: Callable[[Trajectory], dict] | None = None) -> dict:
    """``row`` with the measurements of a run of ``sc`` (and ``more(trajectory)``)."""
    try:
        traj = simulate(sc)
    except SimulationError as err:
        return row | {
            "convergence_time": float("nan"),
            "min_separation": 0.0,
            "success": False,
            "error": str(err),
        }
    dist = distance_to_centers(traj, rest_window(traj))[-1]
    excess = bound_excess(traj)
    return (
        row
        | {
            "convergence_time": convergence_time(traj),
            "min_separation": float(traj.closest[0]),
            "success": not check_success(traj),
            "final_offset": float(np.nanmax(dist)),
            "tilt_excess": float(max(excess["phi"], excess["theta"])),
        }
        | (more(traj) if more else {})
    )


def side_by_side(pngs: list[Path], out: Path) -> None:
    from PIL import Image

    images = [Image.open(p) for p in pngs]
    canvas = Image.new(
        "RGB", (sum(i.width for i in images), max(i.height for i in images)), "white"
    )
    x = 0
    for image in images:
        canvas.paste(image, (x, 0))
        x += image.width
    canvas.save(out)


def main() -> None:
    rows = sweep(run, LEVELS, "realism", "the {} design")
    print(
        f"{'design':>7} {'option':>15} {'level':>7} {'conv [s]':>9} {'n.c.':>4} "
        f"{'min sep [m]':>11} {'offset [m]':>10} {'tilt+ [rad]':>11} {'pass':>4}"
    )
    for d in DESIGNS:
        for option in ("none", *LEVELS):
            mine = [r for r in rows if r["design"] == d and r["option"] == option]
            for level in sorted({r["level"] for r in mine}):
                print(f"{d:>7} {line(option, level, [r for r in mine if r['level'] == level])}")


def sweep(run: Callable, levels: dict, name: str, title: str) -> list[dict]:
    """Both designs, every option at every level and seed (``--workers N`` processes), with
    the runs in ``docs/NAME.json`` and their figure in ``docs/NAME.png``."""
    ap = argparse.ArgumentParser(description=(sys.modules["__main__"].__doc__ or "").split("\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    jobs = []
    for d in DESIGNS:
        jobs += [(d, "none", 0.0, s) for s in SEEDS]
        jobs += [(d, o, lv, s) for o, values in levels.items() for lv in values for s in SEEDS]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, jobs))
    (HERE / f"{name}.json").write_text(json.dumps(rows, indent=1) + "\n")
    sc = builtin(SCENARIO)
    with tempfile.TemporaryDirectory() as tmp:
        pngs = [Path(tmp) / f"{d}.png" for d in DESIGNS]
        for d, png in zip(DESIGNS, pngs, strict=True):
            mine = [r for r in rows if r["design"] == d]
            realism_figure(mine, png, DURATION, sc.safety_distance, title.format(d))
        side_by_side(pngs, HERE / f"{name}.png")
    return rows


def line(option: str, level: float, here: list[dict], width: int = 15) -> str:
    """A row of the printed table: the runs ``here`` of one option at one level."""
    t = np.array([r["convergence_time"] for r in here])
    ok = np.isfinite(t)
    conv = f"{np.median(t[ok]):9.1f}" if ok.any() else f"{'-':>9}"
    offs = [r.get("final_offset", np.nan) for r in here]
    tilt = [r.get("tilt_excess", np.nan) for r in here]
    return (
        f"{option:>{width}} {level:>7.3g} {conv} {(~ok).sum():>4} "
        f"{min(r['min_separation'] for r in here):>11.2f} {np.nanmax(offs):>10.3f} "
        f"{np.nanmax(tilt):>11.3f} {sum(r['success'] for r in here):>2}/{len(here)}"
    )


if __name__ == "__main__":
    main()
