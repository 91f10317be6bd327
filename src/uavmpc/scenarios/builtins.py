"""The built-in scenarios (the package docstring lists them): the paper's three and those
beyond it, all from the same seeded starts."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from uavmpc.agent.settings import ControllerSettings
from uavmpc.geometry import Workspace, WorkspaceSchedule
from uavmpc.realism import ROTOR_TAU, Realism
from uavmpc.scenarios.model import Scenario
from uavmpc.scenarios.reader import read_toml
from uavmpc.scenarios.specs import (
    DEFAULT_SEED,
    AgentSpec,
    FaultSpec,
    ScenarioError,
    is_index,
    random_positions,
)

#: Durations of the built-ins [s]. Measured convergence (all agents within 0.05 m of their
#: centers from then on) with seed 5: deploy 23.8 s, outgoing 41.2 s (21.2 s after the
#: fault), incoming 36.0 s. Over seeds 0-19: deploy 10-37 s, outgoing 29-50 s (one 62 s),
#: incoming 23-44 s (three 58-86 s: a late re-organisation after a Chebyshev center jumps
#: between two nearly equal inscribed balls, where Assumption 5 nearly fails). hexagon:
#: 26.0 s (seeds 0-19: 9-36 s). shrinking, with W(t_k) in effect at every sample t_k:
#: 36.0 s, 1 s after W stops shrinking (seeds 0-19: 36-55 s; the agents track their moving
#: centers while it shrinks). multi-outgoing: 27.4 s (seeds 0-19: 27-47 s).
DURATIONS = {
    "deploy": 40.0,
    "outgoing": 60.0,
    "incoming": 50.0,
    "hexagon": 40.0,
    "shrinking": 60.0,
    "multi-outgoing": 60.0,
    "noisy": 60.0,
    "qball": 80.0,
    "silent": 60.0,
    "lost-link": 70.0,
}
#: The paper's scenarios at a Crazyflie's scale (issue 24): W a 4 m square, the starts, exit
#: targets and joining agents scaled with it, agents 0.3 m apart at least (the safety
#: distance, the corridor and side margin scaled with it, the exit radius with W), the Crazyflie
#: flown by the setpoint design. Its governor's 0.8 m/s over 5 times shorter distances: the
#: fault at 10 s (``LAB_TIME``) and 3/4 of the durations (``LAB_DURATION``: the slowest
#: of seeds 0-9 on the builtin plant converged at 19.5 s of deploy's 30 s, 24.7 s of
#: outgoing's 45 s). The fault leaves rotor 1 ``LAB_EFFECTIVENESS``:
#: the Crazyflie's attitude loop (RotorPy's PD, no integral) holds a rotor's torque
#: deficit with a steady tilt error ``d K l / (I kp)``, 0.29 rad (past the tilt bound) for
#: the paper's 0.6, 0.14 rad for 0.8.
LAB_SCALE, LAB_SAFETY_DISTANCE, LAB_EFFECTIVENESS = 4.0 / 20.0, 0.3, 0.8
LAB_TIME, LAB_DURATION = 0.5, 0.75
LAB_BUILTINS = {"crazyflie-deploy": "deploy", "crazyflie-incoming": "incoming",
                "crazyflie-outgoing": "outgoing"}  # fmt: skip
BUILTINS = tuple(DURATIONS) + tuple(LAB_BUILTINS)
#: The ``noisy`` built-in: ``deploy`` with every realism option on, at the levels of an
#: indoor motion-capture testbed like the paper's (Qball-X4s at Concordia's NAVL):
#: positions measured to 1 cm and velocities to 2 cm/s (per axis, white), neighbours'
#: positions one sample (0.2 s) old with 10 % of the broadcasts lost, a 0.05 m/s^2 mean draft
#: (0.07 N on 1.4 kg, along +x) with 0.02 m/s^2 gusts (2 s correlation), and 2 ms rotors.
#: The rotor lag is the binding one: this controller, which commands the rotors directly at
#: Ts = 0.2 s, keeps the tilt within pi/12 + ANGLE_TOL with rotors up to 5 ms alone (10 ms:
#: 0.039 rad over the bound), and diverges with the Qball-X4's own 1/15 s
#: (``realism.ROTOR_TAU``); with the 0.2 s delay, whose stale cells make the agents manoeuvre
#: harder, 5 ms rotors exceed it in 5 of seeds 0-9, 2 ms ones in 2 of seeds 0-19 (by 0.001
#: and 0.003 rad): see docs/realism.png and README. Duration 60 s (deploy: 40 s), as the rest
#: criteria read means over the last ``metrics.REST_WINDOW``.
NOISY = Realism(
    rotor_tau=0.002,
    position_noise=0.01,
    velocity_noise=0.02,
    delay=0.2,
    packet_loss=0.1,
    wind_mean=(0.05, 0.0),
    wind_gust=0.02,
)
#: The ``qball`` built-in: ``deploy`` with the Qball-X4 as it is, flown by the flight design
#: (``ControllerSettings.design``): its own 1/15 s rotors (``realism.ROTOR_TAU``), 1 cm /
#: 2 cm/s sensor noise, neighbours' broadcasts 0.2 s old with 10 % lost, a 0.3 m/s^2 wind
#: along +x with 0.05 m/s^2 gusts. The paper's design diverges in it.
QBALL = Realism(
    rotor_tau=ROTOR_TAU,
    position_noise=0.01,
    velocity_noise=0.02,
    delay=0.2,
    packet_loss=0.1,
    wind_mean=(0.3, 0.0),
    wind_gust=0.05,
)
#: Side of the paper's square W [m].
PAPER_SIDE = 20.0
#: Circumradius of the ``hexagon`` built-in [m]: its area (3 sqrt(3) / 2) R^2 is 400 m^2,
#: the paper's square's.
HEXAGON_RADIUS = float(np.sqrt(2 * PAPER_SIDE**2 / (3 * np.sqrt(3))))
#: The ``shrinking`` built-in: keyframes (time [s], side of the square [m]).
SHRINKING_KEYFRAMES = ((5.0, PAPER_SIDE), (35.0, PAPER_SIDE / np.sqrt(2)))
#: The random starts shared by the built-ins.
N_DEPLOY = 7
INCOMING_STARTS = ((-10.0, 30.0), (0.0, 30.0), (10.0, 30.0))
PAPER_FAULT = {"agent": 4, "rotor": 0, "effectiveness": 0.6, "time": 20.0}
PAPER_EXIT_X = 40.0
#: The ``multi-outgoing`` built-in: (agent, rotor, remaining effectiveness, exit target) of
#: the rotor faults at ``PAPER_FAULT["time"]`` (0-based numbers, as ``FaultSpec``). With
#: seed 5 the three are at (6.8, 6.8), (-2.0, -1.8) and (3.4, 1.5) when they fail: two paths
#: run 8 m across W and their corridors cross, while the paths themselves do not (the
#: method does not keep two outgoing agents apart, ``uavmpc.agent.regions``).
#: The ``silent`` and ``lost-link`` built-ins: ``deploy`` with agent 5 falling silent at 20 s
#: (it drops out, announcing nothing), or losing its link at 20 s for ``LOST_LINK_DURATION``:
#: longer than the agents' 2 s ``neighbour_timeout``, so that the others drop it and spread
#: while it holds its position, then take it back when it is heard again.
SILENT_FAULT = {"agent": 4, "time": 20.0}
LOST_LINK_DURATION = 10.0
MULTI_FAULTS = (
    (0, 0, 0.6, (PAPER_EXIT_X, None)),
    (1, 2, 0.7, (-PAPER_EXIT_X, None)),
    (3, 1, 0.6, (None, PAPER_EXIT_X)),
)


def builtin(name: str, seed: int = DEFAULT_SEED) -> Scenario:
    """One of ``BUILTINS`` (Section V), with the 7 starts drawn from ``seed``."""
    if name in LAB_BUILTINS:
        return lab_scale(builtin(LAB_BUILTINS[name], seed), name)
    if name not in DURATIONS:
        raise ScenarioError(
            "command line",
            "--scenario",
            f"unknown scenario {name!r}; allowed: {', '.join(BUILTINS)} or a FILE.toml",
        )
    if not (is_index(seed) and seed >= 0):
        raise ScenarioError("command line", "--seed", f"got {seed!r}; allowed: an integer >= 0")
    W = Workspace.square(PAPER_SIDE)
    if name == "hexagon":
        a = np.pi / 3 * np.arange(6)
        W = Workspace.from_vertices(HEXAGON_RADIUS * np.column_stack([np.cos(a), np.sin(a)]))
    agents = [AgentSpec(tuple(p)) for p in random_positions(W, N_DEPLOY, seed).tolist()]
    faults: tuple[FaultSpec, ...] = ()
    if name == "outgoing":
        faults = (FaultSpec(**PAPER_FAULT, exit_target=(PAPER_EXIT_X, None)),)
    if name == "multi-outgoing":
        faults = tuple(FaultSpec(*f[:3], PAPER_FAULT["time"], f[3]) for f in MULTI_FAULTS)
    if name == "incoming":
        agents += [AgentSpec(p) for p in INCOMING_STARTS]
    if name == "silent":
        faults = (FaultSpec.silent(**SILENT_FAULT),)
    if name == "lost-link":
        faults = (FaultSpec.lost_link(**SILENT_FAULT, duration=LOST_LINK_DURATION),)
    schedule = None
    if name == "shrinking":
        schedule = WorkspaceSchedule(
            tuple((t, Workspace.square(side)) for t, side in SHRINKING_KEYFRAMES)
        )
        W = schedule.at(0.0)
    avoidance = "regions" if name == "multi-outgoing" else ControllerSettings.avoidance
    return Scenario(
        name,
        W,
        tuple(agents),
        DURATIONS[name],
        faults,
        seed,
        avoidance=avoidance,
        workspace_schedule=schedule,
        design="flight" if name == "qball" else ControllerSettings.design,
        realism={"noisy": NOISY, "qball": QBALL}.get(name, Realism()),
    )


def lab_scale(paper: Scenario, name: str) -> Scenario:
    """``paper`` (a built-in at the paper's scale) at the Crazyflie's (``LAB_SCALE``, the
    module's notes): the outgoing one with the ``"regions"`` avoidance, the incoming one
    with the ``"cells"`` joining (at 0.3 m of safety distance, the paper's direct flight
    brought two joiners 0.25 m close in 1 of 100 trials, the cells none)."""
    from uavmpc.airframe import builtin_airframe

    k, ks = LAB_SCALE, LAB_SAFETY_DISTANCE / paper.safety_distance
    agents = tuple(
        dataclasses.replace(a, position=tuple(k * float(c) for c in a.position),
                            join_time=LAB_TIME * a.join_time)
        for a in paper.agents
    )  # fmt: skip
    faults = tuple(
        dataclasses.replace(f, time=LAB_TIME * f.time, effectiveness=LAB_EFFECTIVENESS,
                            exit_target=tuple(None if c is None else k * c for c in f.exit_target))
        for f in paper.faults
    )  # fmt: skip
    return dataclasses.replace(
        paper, name=name, workspace=Workspace.square(k * PAPER_SIDE), agents=agents,
        faults=faults, duration=LAB_DURATION * paper.duration, design="setpoint",
        airframe=builtin_airframe("crazyflie"), safety_distance=LAB_SAFETY_DISTANCE,
        corridor=ks * paper.corridor, exit_radius=k * paper.exit_radius,
        side_margin=ks * paper.side_margin,
        avoidance="regions" if paper.faults else paper.avoidance,
        joining="cells" if paper.joining_agents else paper.joining,
    )  # fmt: skip


def load_scenario(spec: str, seed: int | None = None) -> Scenario:
    """A built-in name or a ``.toml`` path; ``seed`` redraws the random starts."""
    if spec.endswith(".toml"):
        data = read_toml(Path(spec))
        if seed is not None:
            if "random_agents" not in data:
                raise ScenarioError(
                    spec, "seed", "--seed only redraws [random_agents]; this file has none"
                )
            data["seed"] = seed
        return Scenario.from_dict(data, source=spec)
    return builtin(spec, DEFAULT_SEED if seed is None else seed)
