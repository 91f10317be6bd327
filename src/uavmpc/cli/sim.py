"""``uavmpc-sim``: run a scenario of Section V, write its outputs, print its summary.

Exit codes: 0 the scenario met its success criteria (``metrics.check_success``), 1 it did
not (the failed criteria are printed), 2 user error (one line on stderr).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from tqdm import tqdm

from uavmpc.agent.settings import DESIGNS
from uavmpc.cli.common import (
    Parser,
    UserError,
    add_airframe_options,
    airframe_options,
    fresh_directory,
)
from uavmpc.scenarios import BUILTINS, Scenario, ScenarioError, check_generated, load_scenario
from uavmpc.sim.metrics import check_success, summarize
from uavmpc.sim.simulator import SimulationError, n_samples, simulate
from uavmpc.trajectory import Trajectory

#: The paper's entry time of the incoming agents into W (Section V-B).
PAPER_ENTRY_TIME = 3.4


def _parser() -> argparse.ArgumentParser:
    ap = Parser(
        prog="uavmpc-sim",
        description="Simulate a Voronoi-based MPC swarm scenario (Chevet et al., ICUAS 2018).",
    )
    ap.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE.toml",
        help=f"built-in scenario ({', '.join(BUILTINS)}) or a TOML scenario file",
    )
    ap.add_argument("--out", type=Path, help="run directory (default: ./uavmpc-run-NAME-TIME)")
    ap.add_argument("--plot", action="store_true", help="write the paper's figures (PNG)")
    ap.add_argument("--animate", action="store_true", help="write an animation (GIF)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar and no table")
    ap.add_argument("--seed", type=int, help="seed of the random starts")
    ap.add_argument("--duration", type=float, metavar="S", help="simulated time [s]")
    ap.add_argument("--lam", type=float, metavar="L", help="terminal set contraction lambda")
    ap.add_argument(
        "--design",
        help="controller design: paper (the paper's MPC), flight (motor lag, disturbance "
        "and estimator in the MPC) or setpoint (roll, pitch and thrust setpoints to the "
        "vehicle's own attitude loop); default: the scenario's",
    )
    ap.add_argument(
        "--ts",
        type=float,
        metavar="TS",
        help="sampling time: only the one the solver was generated for (uavmpc-codegen --ts)",
    )
    add_airframe_options(ap)
    return ap


def _scenario(args: argparse.Namespace) -> Scenario:
    if args.design is not None and args.design not in DESIGNS:
        allowed = " or ".join(DESIGNS)
        raise UserError(f"--design: got {args.design!r}; allowed: {allowed}")
    if args.ts is not None:
        check_generated("command line", "ts", args.ts, "--ts", args.design or "paper")
    scenario = load_scenario(args.scenario, seed=args.seed)
    airframe, plant = airframe_options(args, scenario.airframe)
    return scenario.with_overrides(
        duration=args.duration, lam=args.lam, design=args.design, airframe=airframe, plant=plant
    )


def _run_dir(args: argparse.Namespace, scenario: Scenario) -> Path:
    if args.out is not None:
        if args.out.exists() and not args.out.is_dir():
            raise UserError(f"--out: {args.out} exists and is not a directory")
        parent = next(p for p in args.out.absolute().parents if p.exists())
        if not args.out.exists() and not (parent.is_dir() and os.access(parent, os.W_OK)):
            problem = f"{parent} is not a writable directory"
            raise UserError(f"--out: cannot create {args.out}: {problem}")
        return args.out
    return fresh_directory(f"uavmpc-run-{scenario.name}")


def main(argv: list[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
        scenario = _scenario(args)
        run_dir = _run_dir(args, scenario)
    except (UserError, ScenarioError) as err:
        print(f"uavmpc-sim: {err}", file=sys.stderr)
        return 2
    try:
        with tqdm(total=n_samples(scenario), disable=args.quiet, unit="step") as bar:
            traj = simulate(scenario, progress=bar.update)
    except SimulationError as err:
        print(f"uavmpc-sim: the simulation stopped: {err}", file=sys.stderr)
        return 1
    failures = check_success(traj)
    traj.save(run_dir, summarize(traj, failures))
    if not args.quiet:
        print(format_summary(traj))
    if args.plot or args.animate:
        from uavmpc import plots  # matplotlib: imported only when asked for

        if args.plot:
            plots.save_figures(run_dir)
        if args.animate:
            plots.save_animation(run_dir)
    print(f"outputs in {run_dir}")
    if failures:
        print("FAILED success criteria:\n" + "\n".join(f"  - {f}" for f in failures))
        return 1
    print(f"scenario {scenario.name!r}: all success criteria met")
    return 0


# --- the summary table -------------------------------------------------------------------
def _t(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def _agent_rows(summary: dict) -> list[str]:
    rows = [
        f"{'agent':>5}  {'final mode':<10}  {'to center [m]':>13}  {'in W [s]':>8}  "
        f"{'out W [s]':>9}  mode changes [s]"
    ]
    for a in summary["agents"]:
        d = a["final_distance_to_center"]
        changes = "; ".join(f"{t:.1f} {what}" for t, what in a["mode_changes"]) or "-"
        rows.append(
            f"{a['agent']:>5}  {a['final_mode'] or 'absent':<10}  "
            f"{'-' if d != d else f'{d:.4f}':>13}  {_t(a['entered_w']):>8}  "
            f"{_t(a['exited_w']):>9}  {changes}"
        )
    return rows


def _swarm_rows(summary: dict, name: str) -> list[str]:
    s, tm = summary["swarm"], summary["timings"]
    pair = s["min_pairwise_distance"]
    ex, mx, bt = s["bound_excess"], s["max_abs"], s["max_abs_between_samples"]
    entries = [a["entered_w"] for a in summary["agents"] if a["entered_w"] is not None]
    rows = [
        f"formation at the end: {s['n_final_formation']} agents, converged (all within "
        f"0.05 m of their Chebyshev centers) from t = {_t(s['convergence_time'])} s",
        f"final max distance to center: {s['final_max_distance_to_center']:.4f} m, "
        f"final max speed {s['final_max_speed']:.4f} m/s",
        f"min pairwise distance: {pair['distance']:.3f} m at t = {pair['time']:.1f} s "
        f"(agents {pair['agents'][0]}, {pair['agents'][1]})",
        f"max |u_tilde|: {s['max_abs_u_tilde']:.5f} (excess over its bound {ex['u_tilde']:.2e})",
        f"max |phi|, |theta| at the samples: {mx['phi']:.4f}, {mx['theta']:.4f} rad "
        f"(bound 0.2618, excess {max(ex['phi'], ex['theta']):.4f})",
        f"max |vx|, |vy| at the samples: {mx['vx']:.3f}, {mx['vy']:.3f} m/s (excess "
        f"{max(ex['vx'], ex['vy']):.4f}); max speed {s['max_speed']:.3f} m/s",
        f"between the samples (RK4 sub-steps): max |phi|, |theta| {bt['phi']:.4f}, "
        f"{bt['theta']:.4f} rad, max |vx|, |vy| {bt['vx']:.3f}, {bt['vy']:.3f} m/s",
        f"max |psi|: {mx['psi']:.4f} rad, max |vz|: {mx['vz']:.4f} m/s, "
        f"max outside W (agents in W): {s['max_outside_w']:.4f} m",
        f"QP failures: {s['qp_failures']}, fallbacks: {s['fallbacks']}, "
        f"LP failures: {s['lp_failures']}",
        f"slack activations: {s['slack_activations']}",
        f"QP solve: median {tm['qp']['median_us']:.1f} us, p99 {tm['qp']['p99_us']:.1f} us "
        f"({tm['qp']['count']} solves); LP: median {tm['lp']['median_us']:.1f} us, "
        f"p99 {tm['lp']['p99_us']:.1f} us",
        f"wall time {tm['wall_time_s']:.2f} s for {tm['simulated_s']:.1f} s simulated: "
        f"real-time factor {tm['real_time_factor']:.0f}",
    ]
    if entries:
        paper = (
            f" (paper: {PAPER_ENTRY_TIME} s; at |v| <= 5 m/s the 20 m to W take >= 4 s)"
            if name == "incoming"
            else ""
        )
        rows.append(f"entries into W [s]: {', '.join(f'{t:.1f}' for t in entries)}{paper}")
    return rows


def format_summary(traj: Trajectory) -> str:
    """The plain-text summary table of a run."""
    summary = summarize(traj)
    name = traj.scenario.name
    return "\n".join([f"scenario {name!r}", *_agent_rows(summary), "", *_swarm_rows(summary, name)])
