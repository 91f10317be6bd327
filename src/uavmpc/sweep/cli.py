"""``uavmpc-sweep``: the command line of a campaign (the package docstring)."""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from uavmpc.agent.settings import AVOIDANCE, DESIGNS
from uavmpc.agent.settings import JOINING as JOINING_RULES
from uavmpc.airframe import DEFAULT_AIRFRAME, Airframe, builtin_airframe
from uavmpc.cli.common import (
    Parser,
    UserError,
    add_airframe_options,
    airframe_options,
    fresh_directory,
)
from uavmpc.native import generated_manifest, generated_sources_digest
from uavmpc.realism import Realism
from uavmpc.scenarios import (
    ScenarioError,
    design_for,
    load_realism,
)
from uavmpc.sweep.summary import campaign_summary, format_summary, save_figures
from uavmpc.sweep.table import FORMATS, TABLE, TrialTable
from uavmpc.sweep.trials import (
    KINDS,
    LATEST_EVENT,
    MAX_AGENTS,
    MIN_AGENTS,
    N_PAPER,
    TrialSpec,
    connect,
    n_agents_of,
    prepare_trees,
    run_dask,
    run_local,
    trial_scenario,
)
from uavmpc.trajectory import json_safe

PROG = "uavmpc-sweep"
#: The keys of ``campaign.json`` that say which code made the rows (the rest: the options).
CODE_KEYS = ("uavmpc_version", "generated_code")


# --- the command line ------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog=PROG,
        description="Monte Carlo campaign of random trials of a Section V scenario.",
    )
    ap.add_argument("--scenario", required=True, choices=KINDS, help="scenario kind")
    ap.add_argument("--trials", required=True, type=int, help="number of trials")
    ap.add_argument(
        "--agents",
        default=str(N_PAPER),
        metavar="A:B",
        help="N uniform in A..B (or N; default: the paper's %(default)s)",
    )
    ap.add_argument(
        "--out", type=Path, metavar="DIR", help="output folder (default: ./uavmpc-sweep-KIND-TIME)"
    )
    ap.add_argument("--seed", type=int, default=0, metavar="BASE", help="seed of trial 0")
    ap.add_argument("--workers", type=int, metavar="K", help="processes (default: all cores)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://h:8786")
    ap.add_argument("--format", choices=FORMATS, default="csv", help="table format")
    ap.add_argument("--duration", type=float, metavar="S", help="simulated time of every trial")
    ap.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    # default None: the kind's own (the paper's; a crazyflie-* kind's, its built-in's)
    ap.add_argument("--avoidance", choices=AVOIDANCE, help="IV-B rule (default: the kind's)")
    ap.add_argument("--joining", choices=JOINING_RULES, help="IV-C rule (default: the kind's)")
    ap.add_argument("--design", choices=DESIGNS, help="controller design (default: the kind's)")
    ap.add_argument(
        "--realism",
        type=Path,
        metavar="FILE.toml",
        help="run every trial with the [realism] table of FILE (uavmpc.realism)",
    )
    add_airframe_options(ap)
    return ap


def parse_agents(text: str, kind: str) -> tuple[int, int]:
    """``A:B`` (or ``N``) to ``(A, B)``; raises :class:`UserError` unless
    ``MIN_AGENTS[kind] <= A <= B <= MAX_AGENTS``."""
    parts = text.split(":")
    try:
        if len(parts) > 2:
            raise ValueError
        lo, hi = int(parts[0]), int(parts[-1])
    except ValueError:
        raise UserError(f"--agents: got {text!r}; allowed: A:B with integers A <= B") from None
    least = MIN_AGENTS[kind]
    if not least <= lo <= hi <= MAX_AGENTS:
        raise UserError(
            f"--agents: got {text!r}; allowed: A:B with {least} <= A <= B <= {MAX_AGENTS} "
            f"for {kind}"
        )
    return lo, hi


def _options(args: argparse.Namespace) -> tuple[int, int]:
    lo, hi = parse_agents(args.agents, args.scenario)
    if args.out is None:
        args.out = fresh_directory(f"uavmpc-sweep-{args.scenario}")
    if args.trials < 1:
        raise UserError(f"--trials: got {args.trials}; allowed: an integer >= 1")
    if args.seed < 0:
        raise UserError(f"--seed: got {args.seed}; allowed: an integer >= 0")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers: got {args.workers}; allowed: an integer >= 1")
    latest = LATEST_EVENT[args.scenario]
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > latest):
        raise UserError(
            f"--duration: got {args.duration:g}; allowed: a number > {latest:g} s for "
            f"{args.scenario} (its events happen up to then)"
        )
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out: {args.out} exists and is not a directory")
    return lo, hi


def _realism(path: Path, airframe: Airframe) -> Realism:
    try:
        return load_realism(path, airframe)
    except ScenarioError as err:
        raise UserError(f"--realism: {err}") from None


def _code(design: str, airframe: Airframe) -> dict[str, Any]:
    """The code the trials run: the package's version and the design's generated C (the
    packaged tree's digests; for another airframe, its design's, whose tree
    ``uavmpc.trees`` generates from the package's code)."""
    if airframe == builtin_airframe(DEFAULT_AIRFRAME):
        code = {
            "design_digest": generated_manifest(design)["design_digest"],
            "sources_digest": generated_sources_digest(design),
        }
    else:
        code = {"design_digest": design_for(design, airframe).digest()}
    return {"uavmpc_version": importlib.metadata.version("uavmpc"), "generated_code": code}


def _difference(key: str, before: Any, now: Any, design: str) -> str:
    """One differing key of ``campaign.json``, its recorded value and the new one (of a
    table, the realism or the code's digests, its differing entries)."""
    if isinstance(before, dict) and isinstance(now, dict):
        fields = [f for f in {**before, **now} if before.get(f) != now.get(f)]
        head = f"{key}: "
        if key == "generated_code":
            head += f"the generated C of the {design!r} design changed since the rows were made, "
        return head + ", ".join(
            f"{f} recorded {before.get(f)!r}, now {now.get(f)!r}" for f in fields
        )
    return f"{key}: recorded {before!r}, now {now!r}"


def _check_campaign(out: Path, campaign: dict[str, Any]) -> None:
    """Refuse to mix campaigns in one folder; record this one's identity.

    Parameters
    ----------
    out : Path
        The ``--out`` folder; ``out/campaign.json`` is written unless refused.
    campaign : dict
        What the rows depend on: the options, the realism, the version and the generated
        code (:func:`_code`).

    Raises
    ------
    UserError
        ``out/campaign.json`` cannot be read, lacks keys of ``campaign`` (an older
        ``uavmpc-sweep`` wrote it) or records other values (each differing key is named
        with its recorded value and the new one).
    """
    path = out / "campaign.json"
    if path.exists():
        try:
            before = json.loads(path.read_text())
        except (OSError, ValueError) as err:
            raise UserError(
                f"--out: cannot read {path} ({err}); use another --out folder"
            ) from None
        if not isinstance(before, dict):
            raise UserError(f"--out: {path} is not a campaign's record; use another --out folder")
        missing = [k for k in campaign if k not in before]
        if missing:
            raise UserError(
                f"--out: {out} holds a campaign recorded by an older {PROG}: its campaign.json "
                f"lacks {', '.join(missing)}, so its rows may come from another design, "
                "realism or code; use another --out folder"
            )
        differing = [k for k in {**campaign, **before} if before.get(k) != campaign.get(k)]
        other = before["design"] != campaign["design"] or "airframe" in differing
        if other and "generated_code" in differing:
            differing.remove("generated_code")  # another design has other code: no news
        if differing:
            detail = "; ".join(
                _difference(k, before.get(k), campaign.get(k), campaign["design"])
                for k in differing
            )
            if set(differing) <= set(CODE_KEYS):  # the same options, other code
                raise UserError(
                    f"--out: {out} holds rows made by other code ({detail}); use another --out "
                    "folder"
                )
            raise UserError(
                f"--out: {out} holds another campaign ({detail}); use another --out folder or "
                "the recorded options"
            )
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(campaign, indent=2) + "\n")


def main(argv: list[str] | None = None) -> int:
    """Run a campaign (module docstring); returns the exit code."""
    table: TrialTable | None = None
    try:
        args = _parser().parse_args(argv)
        lo, hi = _options(args)
        client = connect(args.scheduler) if args.scheduler is not None else None
        try:
            campaign = {"scenario": args.scenario, "agents": [lo, hi]}
            campaign |= {"duration": args.duration, "format": args.format}
            kind = trial_scenario(args.scenario, lo, args.seed)  # the kind's defaults
            settings = tuple(
                (name, getattr(kind, name) if args.__dict__[name] is None else args.__dict__[name])
                for name in ("avoidance", "joining", "design")
            )
            campaign |= dict(settings)
            airframe, plant = airframe_options(args, kind.airframe)
            # without --realism a trial runs with the Scenario's default, Realism()
            realism = Realism() if args.realism is None else _realism(args.realism, airframe)
            if args.realism is not None:
                settings += (("realism", realism),)
            for name, value in (("airframe", airframe), ("plant", plant)):
                if args.__dict__[name] is not None:  # recorded only when given: old folders
                    settings += ((name, value),)
                    campaign[name] = value.to_dict()
            campaign |= {"realism": realism.to_dict(), **_code(campaign["design"], airframe)}
            _check_campaign(args.out, campaign)
            table = TrialTable(args.out / f"{TABLE}.{args.format}")
            done = set(table.read()["seed"].dropna().astype(int))
            seeds = range(args.seed, args.seed + args.trials)
            specs = [
                TrialSpec(args.scenario, s, n_agents_of(s, lo, hi), args.duration, settings)
                for s in seeds
                if s not in done
            ]
            _run(specs, args, client, table)
        finally:
            if client is not None:
                client.close()
    except UserError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        kept = f"the finished trials are in {table.path}; " if table is not None else ""
        print(f"{PROG}: interrupted; {kept}rerun the same command to resume", file=sys.stderr)
        return 130
    df = table.read()
    df = df[df["seed"].isin(seeds)].drop_duplicates("seed", keep="last").sort_values("seed")
    summary = campaign_summary(df, kind.safety_distance)
    summary["agents"] = [lo, hi]
    summary["seeds"] = {"range": [seeds[0], seeds[-1]], **summary["seeds"]}
    summary["new_trials"] = len(specs)
    (args.out / "summary.json").write_text(json.dumps(json_safe(summary), indent=2) + "\n")
    save_figures(df, summary, args.out)
    if not args.quiet:
        print(format_summary(summary))
        print(f"{len(specs)} new trials, {len(df) - len(specs)} already in {table.path}")
    print(f"outputs in {args.out}")
    return 0


def _run(specs: list[TrialSpec], args: argparse.Namespace, client: Any, table: TrialTable) -> None:
    """Run the trials not done yet, appending each row to ``table`` as it comes."""
    if not specs:
        return
    progress = _Progress(len(specs), table, args.quiet)
    try:
        if client is not None:
            run_dask(specs, client, progress)
        else:
            prepare_trees(specs[0])  # generate and compile once, before the workers need it
            run_local(specs, args.workers or os.cpu_count() or 1, progress)
    finally:
        progress.close()


class _Progress:
    """Appends each row to the table and advances the progress bar."""

    def __init__(self, total: int, table: TrialTable, quiet: bool) -> None:
        self.table = table
        self.bar = tqdm(total=total, disable=quiet, unit="trial")
        self.failed = self.errors = 0

    def __call__(self, row: dict[str, Any]) -> None:
        self.table.append([row])
        self.errors += bool(row["error"])
        self.failed += not row["error"] and not row["success"]
        self.bar.set_postfix(failed=self.failed, errors=self.errors, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
