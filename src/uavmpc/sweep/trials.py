"""The random trials of a campaign (the package docstring lists the choices): their
scenarios, their measurements, and running them on a local pool or a Dask cluster."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np

from uavmpc.agent.settings import SLACK_NAMES
from uavmpc.cli.common import UserError
from uavmpc.geometry import Workspace
from uavmpc.scenarios import (
    AgentSpec,
    FaultSpec,
    Scenario,
    random_positions,
)
from uavmpc.scenarios.builtins import LAB_BUILTINS, LAB_TIME, lab_scale
from uavmpc.sim.metrics import check_success, run_tolerances, summarize
from uavmpc.sim.simulator import plant_library, simulate
from uavmpc.sweep.table import COLUMNS
from uavmpc.trajectory import Trajectory
from uavmpc.trees import library_for

PAPER_KINDS = ("deploy", "outgoing", "incoming", "silent", "lost-link")
#: The kinds at a Crazyflie's scale: a paper-scale trial of ``LAB_BUILTINS[kind]`` through
#: ``lab_scale``, as the ``crazyflie-*`` built-ins (module docstring).
KINDS = PAPER_KINDS + tuple(LAB_BUILTINS)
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
MIN_AGENTS = {"deploy": 1, "outgoing": 2, "incoming": 2, "silent": 2, "lost-link": 2}
MIN_AGENTS |= {lab: MIN_AGENTS[paper] for lab, paper in LAB_BUILTINS.items()}
#: outgoing: remaining effectiveness of the faulty rotor, fault time [s], exit distance [m].
EFFECTIVENESS = (0.4, 0.8)
FAULT_TIME = (15.0, 25.0)
EXIT_DISTANCE = 40.0
#: lost-link: how long the link is down [s]; from shorter than the agents' 2 s neighbour
#: timeout (nobody drops it) to five times it (they drop it and spread, it holds, and is
#: taken back when heard again). silent draws its agent and time as outgoing.
LINK_DOWN = (1.0, 10.0)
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
#:
#: The flight design under the Qball-X4 realism (``examples/qball-realism.toml``) is
#: slower for small swarms: its retuned MPC answers more gently (deploy seed 389, N = 9,
#: converges at 42 s with the paper's design, 54 s with the flight design on the same
#: ideal plant, 61 s under the realism), and the random excitation flips the centers of
#: near-degenerate cells (deploy seed 42, N = 7: a 3.5 m jump at t = 20 s, settled at
#: 62 s; 30 s on the ideal plant). Measured with the settle test (below), seeds 0-79 at
#: 400-500 s, the time at which the run stopped, largest for N = 5..10: deploy 72.0 s,
#: outgoing 72.2 s, incoming 105.2 s (N = 11..30: 89.6, 114.4, 93.2 s), and over 300 more
#: trials with N = 5..10 each (seeds 1000-1299), deploy 85.0 s (7 after 60 s), outgoing
#: 107.8 s (3 after 90 s) and incoming 95.6 s; in the 500-trial outgoing campaign with the
#: working regions one N = 10 trial (seed 425, fault at 24 s) was still converging at 90 s
#: (it stops at 106.4 s). So the short durations are 120, 150 and 150 s (they were 60, 90
#: and 120 s, which cut off 2 % of the small deploy trials and 1 % of the small outgoing
#: ones while they still converged), and the largest observed convergence time (the stop
#: less SETTLE) stays within 65 % of the run. The durations cost little: the simulator ran
#: an N = 30 trial at ~140x real time (1.1 s for 150 s) when this was written, and a trial
#: stops once settled.
DURATIONS = {"deploy": (120.0, 180.0), "outgoing": (150.0, 240.0), "incoming": (150.0, 300.0)}
#: A silent failure or a lost link re-organises the formation as a faulty agent's leaving
#: does: outgoing's durations.
DURATIONS |= {"silent": DURATIONS["outgoing"], "lost-link": DURATIONS["outgoing"]}
#: A trial stops once every event is past and the swarm has rested on its Chebyshev
#: centers for this long [s] (``simulate(settle=...)``), by the rest criteria of
#: ``check_success`` (under random excitation, their means over ``metrics.REST_WINDOW``):
#: the durations above are then only upper bounds, and a campaign costs what its transients
#: cost. A late re-organisation after 10 s at rest (the center jumps described above) is
#: then not simulated; under the Qball-X4 realism they come about once per swarm-hour
#: (deploy seeds 0-39 flown on to 300 s: 3 re-organisations, an agent's 5 s mean more than
#: 0.25 m from its center, in 2.8 swarm-hours after the first 10 s at rest).
SETTLE = 10.0
#: When a trial's events are over at the latest, by kind [s]: a shorter ``--duration`` is
#: refused.
LATEST_EVENT = {
    "deploy": 0.0, "outgoing": FAULT_TIME[1], "incoming": JOIN_TIME[1], "silent": FAULT_TIME[1],
    "lost-link": FAULT_TIME[1] + LINK_DOWN[1],
}  # fmt: skip
LATEST_EVENT |= {lab: LAB_TIME * LATEST_EVENT[paper] for lab, paper in LAB_BUILTINS.items()}
#: The N up to which a trial gets the short duration, and from which the long one.
DURATION_RAMP = (10, 15)
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT = 10.0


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
        One of ``KINDS`` (the package docstring says what is drawn).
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
    if kind in LAB_BUILTINS:
        return lab_scale(trial_scenario(LAB_BUILTINS[kind], n_agents, seed), f"{kind}-seed{seed}")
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
    elif kind in ("silent", "lost-link"):
        agent, when = int(rng.integers(n_agents)), float(rng.uniform(*FAULT_TIME))
        fault = (
            FaultSpec.silent(agent, when)
            if kind == "silent"
            else FaultSpec.lost_link(agent, when, float(rng.uniform(*LINK_DOWN)))
        )
        faults = (fault,)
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
    row: dict[str, Any] = {
        "n_agents": len(scenario.agents),
        "n_joining": len(scenario.joining_agents),
        "duration": scenario.duration,
    }
    if scenario.faults and scenario.faults[0].kind != "rotor":
        f = scenario.faults[0]
        row |= {"fault_agent": f.agent + 1, "fault_time": f.time, "link_down": f.duration}
    elif scenario.faults:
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
    faults = traj.scenario.faults
    faulty = {f.agent for f in faults if f.kind == "rotor"}
    gone = {f.agent for f in faults if f.kind == "silent"}
    placed = all(
        a["final_mode"] == ("LEFT" if i in faulty else "DEPLOY")
        for i, a in enumerate(summary["agents"])
        if i not in gone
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
        "bound_violations": sum(excess[n] > tol for n, tol in run_tolerances(traj).items()),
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


def spec_scenario(spec: TrialSpec) -> Scenario:
    """The scenario of one trial."""
    scenario = trial_scenario(spec.kind, spec.n_agents, spec.seed)
    return dataclasses.replace(
        scenario.with_overrides(duration=spec.duration), **dict(spec.settings)
    )


def prepare_trees(spec: TrialSpec) -> None:
    """Generate (if need be) and compile the trees a trial like ``spec`` runs: the agents'
    and the plant's, once, before the workers need them."""
    scenario = spec_scenario(spec)
    plant_library(scenario, library_for(scenario.mpc_design))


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
        scenario = spec_scenario(spec)
        described = describe(scenario)
        measured = measure(simulate(scenario, settle=SETTLE))
    except Exception as err:  # a trial's failure is data: record it, go on
        row = error_row(spec, f"{type(err).__name__}: {err}", time.perf_counter() - start)
        return row | described  # what the trial was, if it got that far
    return _blank_row(spec) | described | measured | {"wall_time": time.perf_counter() - start}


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
