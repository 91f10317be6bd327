"""``uavmpc-sweep``: Monte Carlo campaigns of random trials of the Section V scenarios.

A campaign runs ``--trials`` random trials of one scenario kind (``deploy``, ``outgoing``
or ``incoming``) and writes one row per trial to ``DIR/trials.csv`` (or ``.parquet``), then
``DIR/summary.json``, a printed summary and two figures::

    uavmpc-sweep --scenario outgoing --trials 1000 --agents 5:30 --out DIR

Trial ``k`` has the seed ``--seed + k``, which fixes everything about it: its number of
agents N, uniform in ``--agents A:B`` (the first draw of ``numpy.random.default_rng(seed)``,
:func:`n_agents_of`) and its scenario (:func:`trial_scenario`). The simulation is
deterministic, so a row is reproduced exactly by its seed, whichever machine runs it.

Execution: a local ``concurrent.futures.ProcessPoolExecutor`` with ``--workers`` processes
(default: all cores), or the Dask cluster at ``--scheduler ADDRESS`` (its workers need
``uavmpc`` installed; ``--workers`` is then the cluster's business). Rows are appended as
the trials finish, so an interrupted campaign keeps its finished rows, and rerunning the
same command with the same ``--out`` runs only the seeds that are not in the table yet
(also to extend a campaign with a larger ``--trials``). ``DIR/campaign.json`` records what
the table holds (kind, ``--agents``, ``--duration``, format); a rerun asking for another
campaign in the same folder is refused.

A trial that raises (a ``SimulationError``, an impossible placement, ...) gives a row with
its seed, its ``error`` message and missing values (NaN / NA) for the measurements; a trial
whose worker process dies (a crash in C) is rerun alone and recorded with an ``error`` if it
kills its process again. Nothing is lost.

Exit codes: 0 the campaign ran (whatever its success rate: failures are data), 2 a usage
error (one line ``uavmpc-sweep: error: ...`` on stderr), 130 interrupted (the finished rows
are kept; rerun to resume).

Documented choices of the random trials
---------------------------------------
* W is the paper's 20 m square (``Workspace.square(20.0)``). The formation agents start
  hovering at rest uniformly in W, at least ``MARGIN`` = 1 m from its border and
  ``MIN_SEPARATION`` = 2 m apart (:func:`uavmpc.scenarios.random_positions`, the built-ins'
  values). 30 agents fit easily: an 18 m x 18 m square holds ~56 random 2 m-apart points
  at jamming; ``random_positions`` placed 30, 40 and 50 agents for each of seeds 0-49 in at
  most 5 ms. ``MAX_AGENTS`` = 50 is the largest N accepted.
* ``outgoing``: one random agent; a random rotor keeps a uniform effectiveness in
  [0.4, 0.8] (a 20-60 % loss; the paper's is 40 %) from a uniform time in [15, 25] s (the
  paper's is 20 s); it leaves towards a random side of W, ``(+-40, y(t_fault))`` or
  ``(x(t_fault), +-40)`` (the paper's ``(40, y(20 s))`` on any of the four sides).
* ``incoming``: N counts the formation and 1-3 joining agents (at most N - 1). These start
  at rest beyond one random side of W, 5-15 m outside it, at lateral coordinates uniform in
  [-9, 9] m (so that the closest point of W lies on that side, 1 m from its corners) and at
  least 2 m apart laterally (so that their straight paths to W keep 2 m apart too); each
  appears at a uniform time in [0, 10] s, the later ones farther out (so that none appears
  in the path of one already flying).
* The draws: ``numpy.random.SeedSequence(seed)`` spawns two child seeds, one for the
  positions of the formation (``random_positions``), one for the events above, so that the
  first agents of a seed sit at the same places whatever N is.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import binomtest
from tqdm import tqdm

from uavmpc.agent.controller import AVOIDANCE, DESIGNS, SLACK_NAMES, Fallback
from uavmpc.agent.controller import JOINING as JOINING_RULES
from uavmpc.cli.common import Parser, UserError, fresh_directory
from uavmpc.geometry import Workspace
from uavmpc.realism import Realism
from uavmpc.scenarios import (
    DEFAULT_SAFETY_DISTANCE,
    AgentSpec,
    FaultSpec,
    Scenario,
    ScenarioError,
    load_realism,
    random_positions,
)
from uavmpc.sim.metrics import ANGLE_TOL, INPUT_TOL, SPEED_TOL, check_success, summarize
from uavmpc.sim.simulator import simulate
from uavmpc.trajectory import Trajectory, json_safe

PROG = "uavmpc-sweep"
KINDS = ("deploy", "outgoing", "incoming")
#: Side of the square workspace W [m] (Section V-A).
SIDE = 20.0
#: Random starts of the formation: distance apart and from the border of W [m].
MIN_SEPARATION = 2.0
MARGIN = 1.0
#: The paper's swarm: the default of ``--agents``.
N_PAPER = 7
#: Largest N accepted by ``--agents`` (see the module docstring).
MAX_AGENTS = 50
#: Fewest agents per kind: a faulty agent needs someone to avoid it, a joining agent a
#: formation to join.
MIN_AGENTS = {"deploy": 1, "outgoing": 2, "incoming": 2}
#: outgoing: remaining effectiveness of the faulty rotor, fault time [s], exit distance [m].
EFFECTIVENESS = (0.4, 0.8)
FAULT_TIME = (15.0, 25.0)
EXIT_DISTANCE = 40.0
#: incoming: number of joining agents, distance outside W [m], largest |lateral
#: coordinate| [m], lateral separation [m], join time [s].
JOINING = (1, 3)
JOIN_OFFSET = (5.0, 15.0)
JOIN_LATERAL = 9.0
JOIN_SEPARATION = 2.0
JOIN_TIME = (0.0, 10.0)
#: Outward normals of the sides of W, in the order a side is drawn, and their names.
SIDES = ((1, 0), (0, 1), (-1, 0), (0, -1))
SIDE_NAMES = ("+x", "+y", "-x", "-y")
#: Simulated time [s] of a trial, by kind: (for N <= 10, for N >= 15), linear in N in
#: between (:func:`trial_duration`). The built-ins (N = 7, 40 / 60 / 50 s) converge over
#: seeds 0-19 within 10-37 s (deploy), 29-62 s (outgoing) and 23-44 s, three at 58-86 s
#: (incoming). Measured here, seeds 0-79 with N uniform in 5..30, every trial simulated for
#: 240 s (all 240 converged); convergence time median / 90th percentile / largest:
#:
#: ========  =====================  ================================================
#: kind      N = 5..10 (19 trials)  N = 11..30 (61 trials); the slowest (their N)
#: ========  =====================  ================================================
#: deploy    16.0 / 22.2 / 32.8     24.2 / 72.8 / 130.2 (19); 127.8 (29), 116.6 (17)
#: outgoing  42.4 / 49.9 / 52.4     54.8 / 101.2 / 188.0 (24); 128.0 (27), 112.6 (19)
#: incoming  29.8 / 51.9 / 58.2     31.4 / 140.2 / 231.4 (28); 197.8 (25), 185.0 (17)
#: ========  =====================  ================================================
#:
#: (and N = 30, seeds 0-11 at 150 s: deploy 16-108 s, outgoing 48-118 s, incoming
#: 23-126 s). Small swarms settle in well under a minute; from N ~ 12 on the tail is long
#: and hardly grows with N. It comes from late jumps of a Chebyshev center (a cell whose
#: largest inscribed balls are nearly equal, where Assumption 5 nearly fails, as in the
#: built-ins): deploy seed 40 (N = 19) is within 0.03 m of its centers from t = 20 s, then
#: a center jumps by 0.19 m at t ~ 100 s and 0.18 m at t ~ 125 s, and it settles at 130 s.
#: The durations keep the largest observed time at <= 78 % of the run, and cost little:
#: the simulator ran an N = 30 trial at ~140x real time (1.1 s for 150 s) when this was
#: written.
DURATIONS = {"deploy": (60.0, 180.0), "outgoing": (90.0, 240.0), "incoming": (120.0, 300.0)}
#: A trial stops once every event is past and the swarm has rested on its Chebyshev
#: centers for this long [s] (``simulate(settle=...)``): the durations above are then only
#: upper bounds, and a campaign costs what its transients cost. A late re-organisation
#: after 10 s at rest (the center jumps described above) is then not simulated.
SETTLE = 10.0
#: The N up to which a trial gets the short duration, and from which the long one.
DURATION_RAMP = (10, 15)
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 10.0
#: Table file and the other outputs in ``--out``.
TABLE = "trials"
FORMATS = ("csv", "parquet")

#: The columns of a row and their pandas dtypes (nullable, so that the row of a failed trial
#: keeps its seed and has NA elsewhere). Booleans and counts are missing when the trial raised.
COLUMNS: dict[str, str] = {
    "seed": "Int64",
    "scenario": "string",
    "n_agents": "Int64",
    "n_joining": "Int64",
    "fault_agent": "Int64",  # 1-based, as in the paper
    "fault_rotor": "Int64",  # 1-based
    "effectiveness": "float64",
    "fault_time": "float64",
    "exit_side": "string",
    "duration": "float64",
    "success": "boolean",  # check_success met every criterion
    "converged": "boolean",  # every agent ended where it should, at its center
    "convergence_time": "float64",
    "min_separation": "float64",
    "min_separation_time": "float64",
    "collision": "boolean",  # min_separation < safety distance
    "bound_violations": "Int64",  # bounds exceeded beyond check_success's tolerances
    "tilt_excess": "float64",
    "speed_excess": "float64",
    "input_excess": "float64",
    "max_outside_w": "float64",
    **{f"slack_{name}": "Int64" for name in SLACK_NAMES},
    "slack_total": "Int64",
    "qp_failures": "Int64",
    "lp_failures": "Int64",
    **{f"fallback_{f.name.lower()}": "Int64" for f in Fallback},
    "wall_time": "float64",
    "failures": "string",  # check_success's messages, "; "-joined
    "error": "string",  # empty when the trial ran
}
_STRINGS = [c for c, t in COLUMNS.items() if t == "string"]
#: CSV floats are read as text and converted by Python's float(), which round-trips what
#: pandas wrote (the shortest repr) exactly, whatever the version of pandas' own parser.
_CSV_DTYPES = {c: object if t == "float64" else t for c, t in COLUMNS.items()}
#: The tolerances of ``check_success`` on the bound excesses.
BOUND_TOLERANCES = {
    "u_tilde": INPUT_TOL,
    "phi": ANGLE_TOL,
    "theta": ANGLE_TOL,
    "vx": SPEED_TOL,
    "vy": SPEED_TOL,
}


# --- the trials ------------------------------------------------------------------------------
def n_agents_of(seed: int, lo: int, hi: int) -> int:
    """N of the trial with ``seed``: uniform in ``lo..hi``, ``default_rng(seed)``'s first draw."""
    return int(np.random.default_rng(seed).integers(lo, hi + 1))


def trial_duration(kind: str, n_agents: int) -> float:
    """Simulated time of a trial [s]: ``DURATIONS[kind]``, short up to ``DURATION_RAMP[0]``
    agents, long from ``DURATION_RAMP[1]`` on, linear in between (whole seconds)."""
    short, long = DURATIONS[kind]
    lo, hi = DURATION_RAMP
    share = min(max((n_agents - lo) / (hi - lo), 0.0), 1.0)
    return float(round(short + (long - short) * share))


def _child_seeds(seed: int, count: int) -> list[int]:
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(count)]


def trial_scenario(kind: str, n_agents: int, seed: int) -> Scenario:
    """The random trial of ``kind`` with ``n_agents`` agents drawn from ``seed``.

    Parameters
    ----------
    kind : str
        ``deploy``, ``outgoing`` or ``incoming`` (the module docstring says what is drawn).
    n_agents : int
        N, every agent of the scenario (for ``incoming``, the formation and the joining
        agents).
    seed : int
        Non-negative seed; the same arguments give the same scenario.

    Returns
    -------
    Scenario
        Named ``KIND-seedSEED``, lasting :func:`trial_duration`.

    Raises
    ------
    ValueError
        Unknown kind, N out of ``MIN_AGENTS[kind]..``, or the agents cannot be placed.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown scenario kind {kind!r}; allowed: {', '.join(KINDS)}")
    if n_agents < MIN_AGENTS[kind]:
        raise ValueError(f"{kind} needs at least {MIN_AGENTS[kind]} agents, got {n_agents}")
    W = Workspace.square(SIDE)
    position_seed, event_seed = _child_seeds(seed, 2)
    rng = np.random.default_rng(event_seed)
    n_join = 0
    if kind == "incoming":
        n_join = int(rng.integers(JOINING[0], min(JOINING[1], n_agents - 1) + 1))
    starts = random_positions(W, n_agents - n_join, position_seed, MIN_SEPARATION, MARGIN)
    agents = [AgentSpec((float(x), float(y))) for x, y in starts]
    faults: tuple[FaultSpec, ...] = ()
    if kind == "outgoing":
        agent, rotor = int(rng.integers(n_agents)), int(rng.integers(4))
        eta, when = float(rng.uniform(*EFFECTIVENESS)), float(rng.uniform(*FAULT_TIME))
        normal = SIDES[int(rng.integers(len(SIDES)))]
        target = tuple(None if c == 0 else EXIT_DISTANCE * c for c in normal)
        faults = (FaultSpec(agent, rotor, eta, when, target),)
    elif kind == "incoming":
        agents += _joining_agents(rng, n_join)
    return Scenario(
        f"{kind}-seed{seed}", W, tuple(agents), trial_duration(kind, n_agents), faults, seed
    )


def _joining_agents(rng: np.random.Generator, count: int) -> list[AgentSpec]:
    """``count`` agents beyond one random side of W (module docstring)."""
    normal = np.array(SIDES[int(rng.integers(len(SIDES)))], dtype=float)
    axis = int(np.flatnonzero(normal)[0])
    lateral: list[float] = []
    while len(lateral) < count:  # 3 points 2 m apart in 18 m: a few draws at most
        c = float(rng.uniform(-JOIN_LATERAL, JOIN_LATERAL))
        if all(abs(c - other) >= JOIN_SEPARATION for other in lateral):
            lateral.append(c)
    # A later joiner starts farther out: one appearing in front of an earlier one, in its
    # path, is a spawn next to a moving agent that no controller can avoid (the first
    # campaign had two, at 0.57 and 0.13 m, 0.2-0.5 s after the later agent appeared).
    offsets = np.sort([rng.uniform(*JOIN_OFFSET) for _ in lateral])
    times = np.sort([rng.uniform(*JOIN_TIME) for _ in lateral])
    agents = []
    for c, offset, t in zip(lateral, offsets, times, strict=True):
        p = np.empty(2)
        p[axis] = normal[axis] * (SIDE / 2 + offset)
        p[1 - axis] = c
        agents.append(AgentSpec((float(p[0]), float(p[1])), join_time=float(t)))
    return agents


@dataclass(frozen=True)
class TrialSpec:
    """What a worker needs to run one trial (picklable).

    Attributes
    ----------
    kind : str
    seed : int
    n_agents : int
    duration : float or None
        Override of :func:`trial_duration` (``--duration``).
    settings : tuple of (name, value) pairs
        Scenario settings of every trial (``--avoidance``, ``--joining``, ``--design``, and
        ``realism``, a :class:`~uavmpc.realism.Realism`, from ``--realism``), e.g.
        ``(("avoidance", "regions"),)``; empty: the paper's rules and plant.
    """

    kind: str
    seed: int
    n_agents: int
    duration: float | None = None
    settings: tuple[tuple[str, Any], ...] = ()


def describe(scenario: Scenario) -> dict[str, Any]:
    """The columns that say what a trial was: N, joining agents, fault, duration."""
    W = scenario.workspace
    outside = [not bool(W.contains(np.asarray(a.position), tol=0.0)) for a in scenario.agents]
    row: dict[str, Any] = {
        "n_agents": len(scenario.agents),
        "n_joining": sum(outside),
        "duration": scenario.duration,
    }
    if scenario.faults:
        f = scenario.faults[0]
        axis = 0 if f.exit_target[0] is not None else 1
        normal = [0, 0]
        normal[axis] = 1 if f.exit_target[axis] > 0 else -1
        row |= {
            "fault_agent": f.agent + 1,
            "fault_rotor": f.rotor + 1,
            "effectiveness": f.effectiveness,
            "fault_time": f.time,
            "exit_side": SIDE_NAMES[SIDES.index(tuple(normal))],
        }
    return row


def measure(traj: Trajectory) -> dict[str, Any]:
    """The measurement columns of a run, from :func:`~uavmpc.sim.metrics.summarize` and
    :func:`~uavmpc.sim.metrics.check_success`."""
    summary = summarize(traj)
    swarm = summary["swarm"]
    failures = check_success(traj)
    faulty = {f.agent for f in traj.scenario.faults}
    placed = all(
        a["final_mode"] == ("LEFT" if i in faulty else "DEPLOY")
        for i, a in enumerate(summary["agents"])
    )
    t_conv = swarm["convergence_time"]
    excess = swarm["bound_excess"]
    slacks = swarm["slack_activations"]
    d_min = swarm["min_pairwise_distance"]
    return {
        "success": not failures,
        "converged": placed and math.isfinite(t_conv),
        "convergence_time": t_conv,
        "min_separation": d_min["distance"],
        "min_separation_time": d_min["time"],
        "collision": d_min["distance"] < traj.scenario.safety_distance,
        "bound_violations": sum(excess[n] > tol for n, tol in BOUND_TOLERANCES.items()),
        "tilt_excess": max(excess["phi"], excess["theta"]),
        "speed_excess": max(excess["vx"], excess["vy"]),
        "input_excess": excess["u_tilde"],
        "max_outside_w": swarm["max_outside_w"],
        **{f"slack_{name}": slacks[name] for name in SLACK_NAMES},
        "slack_total": sum(slacks.values()),
        "qp_failures": swarm["qp_failures"],
        "lp_failures": swarm["lp_failures"],
        **{f"fallback_{name}": count for name, count in swarm["fallbacks"].items()},
        "failures": "; ".join(failures),
    }


def _blank_row(spec: TrialSpec) -> dict[str, Any]:
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row |= {"seed": spec.seed, "scenario": spec.kind, "n_agents": spec.n_agents}
    row |= {"failures": "", "error": "", "exit_side": ""}
    return row


def error_row(spec: TrialSpec, message: str, wall_time: float | None = None) -> dict[str, Any]:
    """The row of a trial that could not run: its seed, kind, N and ``message`` (one line)."""
    row = _blank_row(spec)
    row |= {"error": " ".join(message.split()) or "error", "wall_time": wall_time}
    return row


def run_trial(spec: TrialSpec) -> dict[str, Any]:
    """Build, simulate and measure one trial; never raises (errors go into the row, which
    then keeps the description of the trial and has no measurements).

    Returns
    -------
    dict
        A row with the keys of ``COLUMNS``.
    """
    start = time.perf_counter()
    described: dict[str, Any] = {}
    try:
        scenario = trial_scenario(spec.kind, spec.n_agents, spec.seed)
        scenario = dataclasses.replace(
            scenario.with_overrides(duration=spec.duration), **dict(spec.settings)
        )
        described = describe(scenario)
        measured = measure(simulate(scenario, settle=SETTLE))
    except Exception as err:  # a trial's failure is data: record it, go on
        row = error_row(spec, f"{type(err).__name__}: {err}", time.perf_counter() - start)
        return row | described  # what the trial was, if it got that far
    return _blank_row(spec) | described | measured | {"wall_time": time.perf_counter() - start}


# --- the table -------------------------------------------------------------------------------
def as_table(rows: Iterable[dict[str, Any]] | pd.DataFrame) -> pd.DataFrame:
    """Rows as a DataFrame with the columns and dtypes of ``COLUMNS``."""
    df = pd.DataFrame(rows)
    df = df.reindex(columns=list(COLUMNS))
    for col in _STRINGS:
        df[col] = df[col].fillna("")
    return df.astype(COLUMNS)


class TrialTable:
    """``trials.csv`` or ``trials.parquet``: read back and appended to, row by row.

    CSV rows are appended to the file and flushed; Parquet (which cannot be appended to) is
    rewritten to a temporary file that replaces the table atomically. Either way an
    interrupted campaign leaves a readable table of its finished rows.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.format = path.suffix.lstrip(".")
        self._frame: pd.DataFrame | None = None

    def read(self) -> pd.DataFrame:
        """The rows so far (none if there is no file); a cut-off last CSV line is dropped.

        Raises
        ------
        UserError
            The file has other columns than ``COLUMNS`` (another version wrote it), so that
            rows appended now would not line up.
        """
        if self.format == "csv" and self.path.exists():
            self._repair()
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._frame = as_table([])
            return self._frame
        if self.format == "csv":
            frame = pd.read_csv(self.path, dtype=str, keep_default_na=False, nrows=0)
            self._check_columns(list(frame.columns))
            frame = pd.read_csv(self.path, dtype=_CSV_DTYPES, keep_default_na=False, na_values=[""])
        else:
            frame = pd.read_parquet(self.path)
            self._check_columns(list(frame.columns))
        self._frame = as_table(frame)
        return self._frame

    def _check_columns(self, columns: list[str]) -> None:
        if columns == list(COLUMNS) or not columns:
            return
        missing = [c for c in COLUMNS if c not in columns]
        extra = [c for c in columns if c not in COLUMNS]
        raise UserError(
            f"{self.path}: written with other columns (missing: {', '.join(missing) or '-'}; "
            f"unknown: {', '.join(extra) or '-'}); use another --out, or convert the table"
        )

    def _repair(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def append(self, rows: list[dict[str, Any]]) -> None:
        new = as_table(rows)
        if self.format == "csv":
            header = not self.path.exists() or self.path.stat().st_size == 0
            with self.path.open("a", newline="") as f:
                new.to_csv(f, header=header, index=False)
                f.flush()
            return
        frame = self.read() if self._frame is None else self._frame
        self._frame = new if frame.empty else pd.concat([frame, new], ignore_index=True)
        tmp = self.path.with_suffix(".parquet.tmp")
        self._frame.to_parquet(tmp, index=False)
        os.replace(tmp, self.path)


# --- running the trials ----------------------------------------------------------------------
def run_local(
    specs: list[TrialSpec],
    workers: int,
    record: Callable[[dict[str, Any]], None],
    fn: Callable[[TrialSpec], dict[str, Any]] | None = None,
) -> None:
    """Run ``specs`` on a pool of ``workers`` processes, ``record``-ing each row as it comes.

    ``workers == 1`` runs them in this process. At most ``2 workers`` trials are in flight;
    if a worker process dies, those are rerun one by one, each in a fresh process, and one
    that kills its process again is recorded as an error. ``fn`` runs a trial (default
    :func:`run_trial`; it must be importable by the worker processes).
    """
    fn = fn or run_trial
    if workers == 1:
        for spec in specs:
            record(fn(spec))
        return
    todo = deque(specs)
    while todo:
        for spec in _pool_pass(todo, workers, record, fn):
            if not _pool_pass(deque([spec]), 1, record, fn):
                continue
            record(error_row(spec, "the worker process died running this trial (twice)"))


def _pool_pass(
    todo: deque[TrialSpec],
    workers: int,
    record: Callable[[dict[str, Any]], None],
    fn: Callable[[TrialSpec], dict[str, Any]],
) -> list[TrialSpec]:
    """Run ``todo`` on one pool until done or broken; returns the trials lost if broken."""
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
    running: dict[Future, TrialSpec] = {}
    try:
        while todo or running:
            broken = False
            while todo and len(running) < 2 * workers and not broken:
                spec = todo.popleft()
                try:
                    running[pool.submit(fn, spec)] = spec
                except BrokenProcessPool:  # a worker died since the last wait
                    todo.appendleft(spec)
                    broken = True
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            lost = []
            for future in done:
                spec = running.pop(future)
                try:
                    row = future.result()
                except BrokenProcessPool:
                    lost.append(spec)
                    continue
                record(row)
            if lost or broken:
                return lost + list(running.values())
        return []
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def connect(address: str) -> Any:
    """A ``distributed.Client`` of the Dask scheduler at ``address``.

    Raises
    ------
    UserError
        The scheduler does not answer within ``CONNECT_TIMEOUT`` seconds, or ``address`` is
        not an address.
    """
    from distributed import Client  # only for --scheduler: a heavy import

    try:
        return Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False)
    except Exception as err:  # OSError, TimeoutError, ValueError (bad address), ...
        reason = " ".join(str(err).split()) or type(err).__name__
        raise UserError(
            f"--scheduler: cannot reach a Dask scheduler at {address}: {reason}"
        ) from None


def run_dask(specs: list[TrialSpec], client: Any, record: Callable[[dict[str, Any]], None]) -> None:
    """Run ``specs`` on a Dask cluster (``client`` from :func:`connect`), ``record``-ing each
    row as it comes. A trial whose workers die (``KilledWorker``) is recorded as an error."""
    from distributed import as_completed

    futures = client.map(run_trial, specs, pure=False)
    spec_of = {f.key: s for f, s in zip(futures, specs, strict=True)}
    for future in as_completed(futures, loop=client.loop):
        try:
            row = future.result()
        except Exception as err:  # e.g. KilledWorker
            row = error_row(spec_of[future.key], f"{type(err).__name__}: {err}")
        record(row)
        future.release()


# --- the summary -----------------------------------------------------------------------------
def wilson(successes: int, trials: int) -> dict[str, Any]:
    """Count, rate and 95 % Wilson confidence interval (``scipy.stats.binomtest``)."""
    if trials == 0:
        return {"count": successes, "trials": 0, "rate": math.nan, "ci95": [math.nan, math.nan]}
    ci = binomtest(successes, trials).proportion_ci(0.95, method="wilson")
    return {
        "count": successes,
        "trials": trials,
        "rate": successes / trials,
        "ci95": [float(ci.low), float(ci.high)],
    }


def _stats(values: pd.Series) -> dict[str, Any]:
    v = values.dropna().to_numpy(dtype=float)
    if v.size == 0:
        return {"count": 0}
    p = np.percentile(v, [5, 50, 95])
    return {
        "count": int(v.size),
        "mean": float(v.mean()),
        "min": float(v.min()),
        "p5": float(p[0]),
        "median": float(p[1]),
        "p95": float(p[2]),
        "max": float(v.max()),
    }


def _seeds(df: pd.DataFrame, mask: pd.Series) -> list[int]:
    return sorted(int(s) for s in df.loc[mask.fillna(False).astype(bool), "seed"])


def campaign_summary(df: pd.DataFrame, safety_distance: float = DEFAULT_SAFETY_DISTANCE) -> dict:
    """The numbers of a campaign's table.

    Rates: success and convergence over all trials (a trial that raised counts as failed),
    collisions over the trials that ran. Convergence-time statistics over the converged
    trials, minimum separation over the trials that ran.
    """
    ran = df["error"] == ""
    n, n_ran = len(df), int(ran.sum())
    by_n = []
    for n_agents, group in df.groupby("n_agents"):
        by_n.append(
            {
                "n_agents": int(n_agents),
                **wilson(int(group["success"].fillna(False).sum()), len(group)),
            }
        )
    counts = {
        c: int(df.loc[ran, c].sum()) for c in COLUMNS if c.startswith(("slack_", "fallback_"))
    }
    return {
        "scenario": sorted(set(df["scenario"])),
        "trials": n,
        "trials_ran": n_ran,
        "safety_distance": safety_distance,
        "success": wilson(int(df["success"].fillna(False).sum()), n),
        "converged": wilson(int(df["converged"].fillna(False).sum()), n),
        "collision": wilson(int(df.loc[ran, "collision"].sum()), n_ran),
        "failures": {
            "errors": n - n_ran,
            "not_converged": n_ran - int(df.loc[ran, "converged"].sum()),
            "collisions": int(df.loc[ran, "collision"].sum()),
            "trials_with_bound_violations": int((df.loc[ran, "bound_violations"] > 0).sum()),
            "qp_failures": int(df.loc[ran, "qp_failures"].sum()),
            "trials_with_qp_failures": int((df.loc[ran, "qp_failures"] > 0).sum()),
            "lp_failures": int(df.loc[ran, "lp_failures"].sum()),
            **counts,
        },
        "convergence_time_s": _stats(df.loc[df["converged"].fillna(False), "convergence_time"]),
        "min_separation_m": _stats(df.loc[ran, "min_separation"]),
        "wall_time_s": {**_stats(df["wall_time"]), "total": float(df["wall_time"].sum())},
        "by_n_agents": by_n,
        "seeds": {
            "error": _seeds(df, ~ran),
            "not_successful": _seeds(df, ran & ~df["success"].fillna(False)),
            "collision": _seeds(df, df["collision"]),
        },
    }


def _pct(r: dict) -> str:
    if not r["trials"]:
        return f"{r['count']}/0"
    lo, hi = r["ci95"]
    return (
        f"{r['count']}/{r['trials']} = {100 * r['rate']:.1f} % "
        f"(95 % Wilson CI {100 * lo:.1f}-{100 * hi:.1f} %)"
    )


def _dist(s: dict, unit: str) -> str:
    if not s["count"]:
        return "-"
    return (
        f"mean {s['mean']:.2f} {unit}, min {s['min']:.2f}, p5 {s['p5']:.2f}, "
        f"median {s['median']:.2f}, p95 {s['p95']:.2f}, max {s['max']:.2f} ({s['count']} trials)"
    )


def _seed_list(seeds: list[int], limit: int = 20) -> str:
    more = f" ... (+{len(seeds) - limit})" if len(seeds) > limit else ""
    return ", ".join(map(str, seeds[:limit])) + more if seeds else "-"


def format_summary(summary: dict) -> str:
    """The printed summary of :func:`campaign_summary`."""
    f = summary["failures"]
    fallbacks = ", ".join(
        f"{k.removeprefix('fallback_')} {v}" for k, v in f.items() if k.startswith("fallback_")
    )
    slacks = ", ".join(
        f"{k.removeprefix('slack_')} {v}" for k, v in f.items() if k.startswith("slack_")
    )
    return "\n".join(
        [
            f"{'/'.join(summary['scenario'])}: {summary['trials']} trials, "
            f"{summary['trials_ran']} ran",
            f"success (all criteria of check_success): {_pct(summary['success'])}",
            f"converged: {_pct(summary['converged'])}",
            f"collisions (closer than {summary['safety_distance']} m): "
            f"{_pct(summary['collision'])}",
            f"errors {f['errors']}, not converged {f['not_converged']}, bound violations in "
            f"{f['trials_with_bound_violations']} trials, QP failures {f['qp_failures']} (in "
            f"{f['trials_with_qp_failures']} trials), LP failures {f['lp_failures']}",
            f"fallbacks: {fallbacks}; slack activations: {slacks}",
            f"convergence time: {_dist(summary['convergence_time_s'], 's')}",
            f"min separation: {_dist(summary['min_separation_m'], 'm')}",
            f"wall time per trial: {_dist(summary['wall_time_s'], 's')}, total "
            f"{summary['wall_time_s']['total']:.0f} s",
            f"seeds with an error: {_seed_list(summary['seeds']['error'])}",
            f"seeds not successful: {_seed_list(summary['seeds']['not_successful'])}",
            f"seeds with a collision: {_seed_list(summary['seeds']['collision'])}",
        ]
    )


def save_figures(df: pd.DataFrame, summary: dict, out: Path) -> list[Path]:
    """``success_vs_n.png`` (success rate vs N, Wilson 95 % error bars) and
    ``min_separation.png`` (histogram, safety distance marked), on Agg canvases."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    paths = []
    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    rows = summary["by_n_agents"]
    if rows:
        n = np.array([r["n_agents"] for r in rows])
        rate = np.array([r["rate"] for r in rows])
        ci = np.array([r["ci95"] for r in rows])
        yerr = np.vstack([rate - ci[:, 0], ci[:, 1] - rate])
        ax.errorbar(n, rate, yerr=yerr, fmt="o", capsize=3, label="success, 95 % Wilson CI")
    ax.set(xlabel="number of agents N", ylabel="success rate", ylim=(-0.05, 1.05))
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{'/'.join(summary['scenario'])}: {summary['trials']} trials")
    ax.grid(alpha=0.3)
    if rows:
        ax.legend(loc="best")
    paths.append(out / "success_vs_n.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")

    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    d = df.loc[df["error"] == "", "min_separation"].dropna().to_numpy(dtype=float)
    if d.size:
        ax.hist(d, bins=min(50, max(10, d.size // 5)), color="tab:blue", alpha=0.8)
    safety = summary["safety_distance"]
    ax.axvline(safety, color="tab:red", ls="--", label=f"safety distance {safety:g} m")
    ax.set(xlabel="minimum separation over the run [m]", ylabel="trials")
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_title(f"{'/'.join(summary['scenario'])}: closest approach of two agents")
    ax.legend()
    paths.append(out / "min_separation.png")
    fig.savefig(paths[-1], dpi=120, bbox_inches="tight")
    return paths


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
    ap.add_argument(
        "--avoidance", choices=AVOIDANCE, default=AVOIDANCE[0], help="IV-B rule (default: paper)"
    )
    ap.add_argument(
        "--joining",
        choices=JOINING_RULES,
        default=JOINING_RULES[0],
        help="IV-C rule (default: paper)",
    )
    ap.add_argument(
        "--design", choices=DESIGNS, default=DESIGNS[0], help="controller design (default: paper)"
    )
    ap.add_argument(
        "--realism",
        type=Path,
        metavar="FILE.toml",
        help="run every trial with the [realism] table of FILE (uavmpc.realism)",
    )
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
    latest = {"deploy": 0.0, "outgoing": FAULT_TIME[1], "incoming": JOIN_TIME[1]}[args.scenario]
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > latest):
        raise UserError(
            f"--duration: got {args.duration:g}; allowed: a number > {latest:g} s for "
            f"{args.scenario} (its events happen up to then)"
        )
    if args.out.exists() and not args.out.is_dir():
        raise UserError(f"--out: {args.out} exists and is not a directory")
    return lo, hi


def _realism(path: Path) -> Realism:
    try:
        return load_realism(path)
    except ScenarioError as err:
        raise UserError(f"--realism: {err}") from None


def _check_campaign(out: Path, campaign: dict[str, Any]) -> None:
    """Refuse to mix campaigns in one folder; record this one's identity."""
    path = out / "campaign.json"
    if path.exists():
        try:
            before = json.loads(path.read_text())
        except (OSError, ValueError):
            before = None
        if before != campaign:
            raise UserError(
                f"--out: {out} holds another campaign ({before}); use another folder or "
                f"the same --scenario, --agents, --duration, --format, --avoidance, "
                f"--joining, --design and --realism ({campaign})"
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
            settings = (("avoidance", args.avoidance), ("joining", args.joining))
            settings += (("design", args.design),)
            campaign |= dict(settings)
            if args.realism is not None:
                realism = _realism(args.realism)
                settings += (("realism", realism),)
                campaign["realism"] = realism.to_dict()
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
    summary = campaign_summary(df)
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
            from uavmpc.native import load_library

            load_library(design=args.design)  # compile the C once, before the workers need it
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


if __name__ == "__main__":
    sys.exit(main())
