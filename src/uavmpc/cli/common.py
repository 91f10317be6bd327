"""What the commands share: :class:`UserError`, the :class:`Parser` that raises it, the
default output folder (:func:`fresh_directory`) and the airframe and plant options."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path

from uavmpc.airframe import BUILTIN_AIRFRAMES, Airframe, AirframeError, load_airframe
from uavmpc.scenarios import PlantSpec, ScenarioError, load_plant


class UserError(Exception):
    """Bad command-line input: reported on one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    """The parser of the commands: a usage error raises :class:`UserError`."""

    def error(self, message: str) -> None:  # one line, no usage dump
        raise UserError(message)


def fresh_directory(prefix: str) -> Path:
    """``./PREFIX-TIME`` (with ``-2``, ``-3``, ... if that exists): a run's default folder."""
    stem = f"{prefix}-{datetime.now():%Y%m%d-%H%M%S}"
    out, n = Path.cwd() / stem, 1
    while out.exists():
        n += 1
        out = Path.cwd() / f"{stem}-{n}"
    return out


def add_airframe_options(ap: argparse.ArgumentParser) -> None:
    """``--airframe`` and ``--plant``, which the commands that fly a scenario share."""
    ap.add_argument(
        "--airframe",
        metavar="NAME|FILE.toml",
        help=f"the quadrotors: a built-in airframe ({', '.join(BUILTIN_AIRFRAMES)}) or a TOML "
        "file (uavmpc.airframe); default: the scenario's (qball-x4)",
    )
    ap.add_argument(
        "--plant",
        type=Path,
        metavar="FILE.toml",
        help="the simulated vehicle: the [plant] table of FILE (its engine, and where it "
        "differs from the airframe)",
    )


def airframe_options(args: argparse.Namespace, default: Airframe) -> tuple[Airframe, PlantSpec]:
    """The airframe and the plant of ``--airframe`` and ``--plant`` (``default``: the
    airframe without ``--airframe``; the builtin plant of it without ``--plant``)."""
    try:
        airframe = default if args.airframe is None else load_airframe(args.airframe)
    except AirframeError as err:
        raise UserError(f"--airframe: {err}") from None
    try:
        plant = PlantSpec() if args.plant is None else load_plant(args.plant, airframe)
    except ScenarioError as err:
        raise UserError(f"--plant: {err}") from None
    return airframe, plant
