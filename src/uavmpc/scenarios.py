"""Scenarios of Section V: the built-ins and user scenarios from TOML.

A :class:`Scenario` fixes everything a run depends on: the workspace, the agents (initial
positions and velocities, join times), the rotor faults, the duration and the controller
settings. The simulation is deterministic, so a scenario reproduces its run exactly. Whether
a run met the scenario's success criteria is :func:`uavmpc.sim.metrics.check_success`.

Numbering: the dataclasses hold 0-based agent and rotor indices (as the trajectory
arrays); the TOML / dict schema, the summary and the printed table use the paper's
1-based agent and rotor numbers.

Built-ins (``shared/paper/RECONSTRUCTION.md``), all from the same 7 seeded starts:

``deploy`` (40 s)
    7 agents hovering at random positions in the 20 m square W converge to the Chebyshev
    configuration (IV-A).
``outgoing`` (60 s)
    At t = 20 s rotor 1 of agent 5 loses 40 % effectiveness; it leaves towards
    ``(40, y(20 s))`` (IV-B) while the others track their barycenter, then redeploy as 6.
``incoming`` (50 s)
    The 7 deploy while 3 agents join from (-10, 30), (0, 30), (10, 30) at t = 0 (IV-C).

Beyond the paper (any convex W, and the time-varying W of its conclusion):

``hexagon`` (40 s)
    7 agents at random positions in a regular hexagon of area 400 m^2 (the square's area:
    circumradius ``HEXAGON_RADIUS`` = 12.41 m, a vertex on the +x axis) deploy.
``shrinking`` (60 s)
    The 20 m square shrinks to half its area (side 20/sqrt(2) = 14.14 m) from t = 5 s to
    t = 35 s, its side linearly in time (so its area quadratically: 291.4 m^2 at t = 20 s;
    the border moves at 0.1 m/s, the corners at 0.14 m/s); the 7 agents of ``deploy``
    deploy and redeploy as it shrinks.
``multi-outgoing`` (60 s)
    ``deploy``, then at t = 20 s three rotor faults at once (``MULTI_FAULTS``): agent 1
    loses 40 % of rotor 1 and leaves along +x, agent 2 30 % of rotor 3 along -x, agent 4
    40 % of rotor 2 along +y; the other four avoid them all with the working regions of
    Chevet et al. 2020 (``avoidance = "regions"``, ``uavmpc.agent.regions``), then redeploy.
``noisy`` (60 s)
    ``deploy`` with every option of ``uavmpc.realism`` on, at the levels of an indoor
    motion-capture testbed (``NOISY``): 2 ms rotor lag, 1 cm / 2 cm/s sensor noise, 0.2 s
    delay and 10 % packet loss, a 0.05 m/s^2 draft with 0.02 m/s^2 gusts.
``qball`` (80 s)
    ``deploy`` on the Qball-X4 as it is (``QBALL``): its own 1/15 s rotors, 1 cm / 2 cm/s
    noise, 0.2 s delay, 10 % loss, a 0.3 m/s^2 wind with 0.05 m/s^2 gusts, flown by the
    flight design (``design = "flight"``).

TOML schema (every key but ``duration`` and ``workspace`` is optional)::

    name = "my-run"                 # default: the file name
    duration = 40.0                 # simulated time [s]
    seed = 0                        # draws [random_agents]

    [workspace]
    vertices = [[-10, -10], [10, -10], [10, 10], [-10, 10]]   # convex, in order
    # or W = {x : H x <= theta}, rows in any order:
    # H = [[0, -1], [1, 0], [0, 1], [-1, 0]]
    # theta = [10, 10, 10, 10]
    # or a time-varying W (WorkspaceSchedule), one table per keyframe, times increasing:
    # [[workspace.keyframes]]
    # time = 0.0                    # [s], >= 0; W is the first keyframe's before it
    # vertices = [...]              # or H and theta

    [random_agents]                 # agents 1..count, uniform in W
    count = 7
    min_separation = 2.0            # [m]
    margin = 1.0                    # distance from the border of W [m]

    altitude = [[20.0, 2.0]]        # [time, z] steps of the flight altitude (default z_bar)

    [[agents]]                      # then one table per agent, numbered on
    position = [0.0, 30.0]          # outside W: an incoming agent (IV-C)
    velocity = [0.0, 0.0]           # [m/s]
    join_time = 0.0                 # [s]

    [[faults]]
    agent = 5                       # agent number, from 1
    rotor = 1                       # 1..4
    effectiveness = 0.6             # remaining, in (0, 1)
    time = 20.0                     # [s]
    exit_target = [40.0, "current"] # "current": that coordinate at the fault

    [controller]
    lam = 0.9                       # terminal set contraction, [0, 1)
    w = 1.0                         # barycenter weights (IV-B)
    kappa = 3.0
    exit_radius = 0.5               # exit target area of a faulty agent [m]
    avoidance = "barycenter"        # or "regions": working regions of several outgoing agents
    corridor = 1.5                  # half-width of the corridor around each exit path [m]
    joining = "direct"              # or "cells": joining agents keep to their cells (IV-C)
    design = "paper"                # or "flight": motor lag, disturbance, estimator in the MPC
    safety_distance = 1.0           # [m]
    substeps = 10                   # RK4 steps per Ts
    # ts, horizon, q_diag, r1, r2: only the values the solver was generated for

    [realism]                       # uavmpc.realism; every option off by default
    rotor_tau = 0.0667              # rotor time constant [s]; true: the Qball-X4's 1/15 s
    position_noise = 0.05           # std of the measured x, y, z per axis [m]
    velocity_noise = 0.05           # std of the measured vx, vy, vz per axis [m/s]
    delay = 0.2                     # age of the neighbours' positions [s], a multiple of Ts
    packet_loss = 0.1               # probability a receiver misses a broadcast, [0, 1)
    wind_mean = [1.0, 0.0]          # mean wind acceleration [m/s^2]
    wind_gust = 0.5                 # std of the gusts per axis [m/s^2]
    wind_tau = 2.0                  # correlation time of the gusts [s]

Documented choices
------------------
* ``lam = 0.9``: see ``ControllerSettings``; ``safety_distance = 1.0 m``: see
  ``DEFAULT_SAFETY_DISTANCE``; the tolerances of the success criteria: see
  ``uavmpc.sim.metrics.ANGLE_TOL``.
* Random starts: uniform in W at least ``margin`` = 1 m from its border and at least
  ``min_separation`` = 2 m apart (rejection sampling, ``numpy.random.default_rng(seed)``);
  with a time-varying W, in W(0).
* A time-varying W moves between two keyframes as their Minkowski combination
  (:class:`~uavmpc.geometry.WorkspaceSchedule`: convex, and the same edge normals
  throughout when the keyframes share them). An agent inside W at its join time,
  ``W(join_time)``, is a formation agent, outside it an incoming one. A fault's exit target
  must be outside W at every time from the fault on (checked against the convex hull of
  those W(t), :meth:`~uavmpc.geometry.WorkspaceSchedule.envelope`), so that the faulty
  agent, once out, is never inside W again.
* Ts, the horizon and the weights Q, R1, R2 are baked into the generated solver: a
  scenario may state them only with the generated values (:func:`check_generated`).
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uavmpc.agent.controller import DESIGNS, SETTING_RULES, ControllerSettings
from uavmpc.geometry import Workspace, WorkspaceSchedule, is_finite_real
from uavmpc.native import generated_design
from uavmpc.realism import REALISM_RULES, ROTOR_TAU, Realism

#: Minimum centre-to-centre distance between two agents [m]. A Qball-X4 spans about
#: 2 (l + propeller radius) = 2 (0.2 + 0.127) ~ 0.65 m (10-inch propellers), so two touch
#: at ~0.65 m; 1.0 m adds a 0.35 m margin. Measured closest approaches (RK4 sub-steps),
#: seed 5: 2.93 m in deploy and incoming (the starts), 1.60 m in outgoing (agent 1 and the
#: faulty agent 5, 2.5 s after the fault). Over seeds 0-19 the outgoing built-in comes as close as
#: 0.87 m (seed 7: an agent lying on the faulty agent's exit line is chased along it), so
#: ``--scenario outgoing --seed 7`` fails this criterion: a limit of the IV-B barycenter rule
#: (the working regions, ``avoidance = "regions"``, keep it at 1.60 m).
DEFAULT_SAFETY_DISTANCE = 1.0
#: Seed of the 7 random starts: 5 is the first seed (of 0-10) whose agent 3 moves mainly
#: along y, so that Fig. 3 shows the paper's observation (rotors 1, 2 work harder than
#: 3, 4), and all three built-ins meet their criteria with it.
DEFAULT_SEED = 5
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
}
BUILTINS = tuple(DURATIONS)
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
MULTI_FAULTS = (
    (0, 0, 0.6, (PAPER_EXIT_X, None)),
    (1, 2, 0.7, (-PAPER_EXIT_X, None)),
    (3, 1, 0.6, (None, PAPER_EXIT_X)),
)
#: Candidates drawn by :func:`random_positions` before it gives up.
MAX_DRAWS = 100_000


class ScenarioError(ValueError):
    """A scenario (file or dict) has a wrong key or value.

    Attributes
    ----------
    source : str
        The file (or "scenario NAME") it came from.
    key : str
        The dotted key, e.g. ``faults[1].rotor``.
    problem : str
        What is wrong and what is allowed.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        super().__init__(f"{source}: {key}: {problem}")
        self.source, self.key, self.problem = source, key, problem


@dataclass(frozen=True)
class AgentSpec:
    """An agent of a scenario.

    Attributes
    ----------
    position : (x, y)
        Initial position [m]; outside W (at ``join_time``) makes it an incoming agent (IV-C).
    velocity : (vx, vy)
        Initial horizontal velocity [m/s]; it starts level at ``z_bar``.
    join_time : float
        Time it appears [s]; it is absent before.
    """

    position: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)
    join_time: float = 0.0


@dataclass(frozen=True)
class FaultSpec:
    """A loss of rotor effectiveness, diagnosed at once (Section V-B).

    Attributes
    ----------
    agent : int
        Agent index (0-based).
    rotor : int
        Rotor index (0-based).
    effectiveness : float
        Remaining effectiveness ``eta`` in (0, 1): thrust ``eta K u``.
    time : float
        Fault time [s].
    exit_target : (x or None, y or None)
        The faulty agent's target outside W; None takes that coordinate from the agent's
        position at the fault (the paper's ``(40, y(20 s))`` is ``(40.0, None)``).
    """

    agent: int
    rotor: int
    effectiveness: float
    time: float
    exit_target: tuple[float | None, float | None]


@dataclass(frozen=True)
class Scenario:
    """Everything a run depends on.

    Attributes
    ----------
    name : str
    workspace : Workspace
        W, or W(0) when ``workspace_schedule`` is given.
    agents : tuple of AgentSpec
    duration : float
        Simulated time [s].
    faults : tuple of FaultSpec
    seed : int
        Seed of the random starts (recorded even when every start is explicit).
    lam, w, kappa, exit_radius, corridor : float
        Controller settings (:class:`~uavmpc.agent.controller.ControllerSettings`).
    avoidance : str
        ``"barycenter"`` (IV-B) or ``"regions"`` (``ControllerSettings.avoidance``).
    joining : str
        ``"direct"`` (IV-C) or ``"cells"`` (``ControllerSettings.joining``).
    design : str
        ``"paper"`` or ``"flight"`` (``ControllerSettings.design``).
    safety_distance : float
        Minimum allowed distance between two agents [m] (success criterion).
    substeps : int
        RK4 steps per sampling period.
    workspace_schedule : WorkspaceSchedule or None
        A time-varying W (``workspace`` must then be its ``at(0.0)``); None: W is constant.
    realism : Realism
        Rotor lag, sensor noise, delayed and lost broadcasts, wind (``uavmpc.realism``);
        the default switches all off.
    altitude : tuple of (time, z) pairs
        Flight altitude of every agent from each time on [s, m] (the objective's z in
        (23); the climb stays within the vz bound of X); empty: ``z_bar`` throughout.
    """

    name: str
    workspace: Workspace
    agents: tuple[AgentSpec, ...]
    duration: float
    faults: tuple[FaultSpec, ...] = ()
    seed: int = DEFAULT_SEED
    lam: float = ControllerSettings.lam
    w: float = ControllerSettings.w
    kappa: float = ControllerSettings.kappa
    exit_radius: float = ControllerSettings.exit_radius
    avoidance: str = ControllerSettings.avoidance
    corridor: float = ControllerSettings.corridor
    joining: str = ControllerSettings.joining
    design: str = ControllerSettings.design
    safety_distance: float = DEFAULT_SAFETY_DISTANCE
    substeps: int = 10
    workspace_schedule: WorkspaceSchedule | None = None
    realism: Realism = Realism()
    altitude: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        src = f"scenario {self.name!r}"
        _check_values(self, src)
        _check_altitude(self, src)
        if not isinstance(self.realism, Realism):
            raise ScenarioError(
                src, "realism", f"got {type(self.realism).__name__}; allowed: a Realism"
            )
        if self.workspace_schedule is not None:
            W0 = self.workspace_schedule.at(0.0)
            if not all(
                np.array_equal(getattr(self.workspace, k), getattr(W0, k))
                for k in ("H", "theta", "vertices")
            ):
                raise ScenarioError(
                    src, "workspace", "differs from W(0); allowed: workspace_schedule.at(0.0)"
                )
        for name, (ok, allowed) in SETTING_RULES.items():
            value = getattr(self, name)
            if not ok(value):
                raise ScenarioError(src, f"controller.{name}", f"got {value!r}; allowed: {allowed}")
        if self.avoidance == "regions" and self.realism.network:
            raise ScenarioError(
                src,
                "controller.avoidance",
                "got 'regions' with delayed or lost broadcasts; allowed: 'barycenter' (the "
                "working regions are built from the same paths by every agent)",
            )
        if not self.agents:
            raise ScenarioError(src, "agents", "none given; allowed: at least one agent")
        if not self.duration > 0:
            raise ScenarioError(src, "duration", f"got {self.duration!r}; allowed: > 0")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ScenarioError(
                src, "controller.substeps", f"got {self.substeps!r}; allowed: an integer >= 1"
            )
        if not self.safety_distance > 0:
            raise ScenarioError(
                src, "controller.safety_distance", f"got {self.safety_distance!r}; allowed: > 0"
            )
        for k, a in enumerate(self.agents):
            if not 0 <= a.join_time < self.duration:
                raise ScenarioError(
                    src,
                    f"agents[{k + 1}].join_time",
                    f"got {a.join_time!r}; allowed: [0, duration)",
                )
        for k, f in enumerate(self.faults):
            self._check_fault(src, f"faults[{k + 1}]", f)

    def _check_fault(self, src: str, key: str, f: FaultSpec) -> None:
        if not 0 <= f.agent < len(self.agents):
            raise ScenarioError(
                src, f"{key}.agent", f"got {f.agent + 1}; allowed: 1..{len(self.agents)}"
            )
        if not 0 <= f.rotor < 4:
            raise ScenarioError(src, f"{key}.rotor", f"got {f.rotor + 1}; allowed: 1..4")
        if not 0 < f.effectiveness < 1:
            raise ScenarioError(
                src, f"{key}.effectiveness", f"got {f.effectiveness!r}; allowed: (0, 1)"
            )
        if not self.agents[f.agent].join_time <= f.time < self.duration:
            raise ScenarioError(
                src, f"{key}.time", f"got {f.time!r}; allowed: [the agent's join_time, duration)"
            )
        W = self.workspace
        if self.workspace_schedule is not None:
            W = self.workspace_schedule.envelope(f.time)
        if not _outside(W, f.exit_target):
            raise ScenarioError(
                src,
                f"{key}.exit_target",
                f"got {list(f.exit_target)}; allowed: a point outside W (with a 'current' "
                "coordinate, the other one must be outside W's extent along its axis)"
                + ("" if W is self.workspace else ", at every time from the fault on"),
            )

    @property
    def controller_settings(self) -> ControllerSettings:
        return ControllerSettings(
            self.lam,
            self.w,
            self.kappa,
            self.exit_radius,
            self.avoidance,
            self.corridor,
            self.joining,
            self.design,
        )

    def altitude_at(self, t: float) -> float | None:
        """The flight altitude in effect at ``t`` [m]; None: ``z_bar``."""
        z = None
        for start, value in self.altitude:
            if start <= t + 1e-9:
                z = value
        return z

    def workspace_at(self, t: float) -> Workspace:
        """W at time ``t`` [s]; the same object as long as W does not change."""
        if self.workspace_schedule is None:
            return self.workspace
        return self.workspace_schedule.at(t)

    def to_dict(self) -> dict[str, Any]:
        """The TOML schema (1-based numbers), which :meth:`from_dict` reads back.

        It also records the generated solver's Ts, horizon and weights, so that reading it
        back with another generated solver fails with a message naming ``uavmpc-codegen``.
        """
        return (
            {
                "name": self.name,
                "duration": self.duration,
                "seed": self.seed,
                "workspace": _workspace_dict(self.workspace, self.workspace_schedule),
                "agents": [
                    {
                        "position": list(a.position),
                        "velocity": list(a.velocity),
                        "join_time": a.join_time,
                    }
                    for a in self.agents
                ],
                "faults": [
                    {
                        "agent": f.agent + 1,
                        "rotor": f.rotor + 1,
                        "effectiveness": f.effectiveness,
                        "time": f.time,
                        "exit_target": ["current" if c is None else c for c in f.exit_target],
                    }
                    for f in self.faults
                ],
                "controller": {
                    **{k: getattr(self, k) for k in _SETTING_KEYS},
                    **generated_settings(self.design),
                },
            }
            | ({"realism": self.realism.to_dict()} if self.realism.enabled else {})
            | ({"altitude": [list(step) for step in self.altitude]} if self.altitude else {})
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> Scenario:
        """Read the TOML schema (module docstring); errors name ``source``."""
        return _Reader(source).scenario(data)

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a user scenario; a wrong key or value raises :class:`ScenarioError`."""
        return cls.from_dict(_read_toml(Path(path)), source=str(path))

    def with_overrides(
        self,
        *,
        duration: float | None = None,
        lam: float | None = None,
        design: str | None = None,
    ) -> Scenario:
        """A copy with a new duration, lambda and/or controller design (the run-time
        overridable settings)."""
        pairs = (("duration", duration), ("lam", lam), ("design", design))
        return dataclasses.replace(self, **{k: v for k, v in pairs if v is not None})


def _workspace_dict(W: Workspace, schedule: WorkspaceSchedule | None) -> dict[str, Any]:
    if schedule is None:
        return {"vertices": W.vertices.tolist()}
    frames = [{"time": t, "vertices": Wk.vertices.tolist()} for t, Wk in schedule.keyframes]
    return {"keyframes": frames}


def _index(value: Any) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def _check_altitude(sc: Scenario, src: str) -> None:
    steps = sc.altitude
    ok = isinstance(steps, tuple) and all(
        isinstance(p, tuple) and len(p) == 2 and all(is_finite_real(v) for v in p) for p in steps
    )
    times = [p[0] for p in steps] if ok else []
    if not ok or any(not 0 <= t < sc.duration for t in times) or times != sorted(set(times)):
        raise ScenarioError(
            src,
            "altitude",
            f"got {steps!r}; allowed: (time, z) pairs with increasing times in [0, duration)",
        )
    if any(z <= 0 for _, z in steps):
        raise ScenarioError(src, "altitude", f"got {steps!r}; allowed: altitudes z > 0 [m]")


def _check_values(sc: Scenario, src: str) -> None:
    """The types and finiteness of a :class:`Scenario`'s fields (the dataclasses do not
    check them; the TOML reader does), before the range checks of ``__post_init__``."""
    if not isinstance(sc.workspace, Workspace):
        raise ScenarioError(
            src, "workspace", f"got {type(sc.workspace).__name__}; allowed: a Workspace"
        )
    edges, limit = len(sc.workspace.theta), generated_design().max_workspace_edges
    if edges > limit:
        raise ScenarioError(
            src,
            "workspace",
            f"W has {edges} edges but the generated solver allows at most {limit}; run "
            f"`uavmpc-codegen --max-workspace-edges {edges}` first",
        )
    if not is_finite_real(sc.duration):
        raise ScenarioError(src, "duration", f"got {sc.duration!r}; allowed: a finite number > 0")
    if not (_index(sc.seed) and sc.seed >= 0):
        raise ScenarioError(src, "seed", f"got {sc.seed!r}; allowed: an integer >= 0")
    rules = {n: allowed for n, (_, allowed) in SETTING_RULES.items() if n not in _STRING_SETTINGS}
    rules["safety_distance"] = "a finite number > 0"
    for name, allowed in rules.items():
        if not is_finite_real(getattr(sc, name)):
            raise ScenarioError(
                src, f"controller.{name}", f"got {getattr(sc, name)!r}; allowed: {allowed}"
            )
    if isinstance(sc.substeps, bool):
        raise ScenarioError(
            src, "controller.substeps", f"got {sc.substeps!r}; allowed: an integer >= 1"
        )
    pair = "(x, y), two finite numbers"
    for k, a in enumerate(sc.agents):
        key = f"agents[{k + 1}]"
        if not isinstance(a, AgentSpec):
            raise ScenarioError(src, key, f"got {type(a).__name__}; allowed: an AgentSpec")
        for name in ("position", "velocity"):
            v = getattr(a, name)
            ok = isinstance(v, tuple | list | np.ndarray) and np.ndim(v) == 1 and len(v) == 2
            if not (ok and all(map(is_finite_real, v))):
                raise ScenarioError(src, f"{key}.{name}", f"got {v!r}; allowed: {pair}")
        if not is_finite_real(a.join_time):
            raise ScenarioError(
                src, f"{key}.join_time", f"got {a.join_time!r}; allowed: [0, duration)"
            )
    for k, f in enumerate(sc.faults):
        key = f"faults[{k + 1}]"
        if not isinstance(f, FaultSpec):
            raise ScenarioError(src, key, f"got {type(f).__name__}; allowed: a FaultSpec")
        for name, allowed in (("agent", "an agent index"), ("rotor", "a rotor index 0..3")):
            if not _index(getattr(f, name)):
                raise ScenarioError(
                    src, f"{key}.{name}", f"got {getattr(f, name)!r}; allowed: {allowed}"
                )
        for name, allowed in (("effectiveness", "(0, 1)"), ("time", "a finite number >= 0")):
            if not is_finite_real(getattr(f, name)):
                raise ScenarioError(
                    src, f"{key}.{name}", f"got {getattr(f, name)!r}; allowed: {allowed}"
                )
        t = f.exit_target
        ok = isinstance(t, tuple | list) and len(t) == 2
        if not (ok and all(c is None or is_finite_real(c) for c in t) and list(t).count(None) < 2):
            raise ScenarioError(
                src,
                f"{key}.exit_target",
                f"got {t!r}; allowed: (x, y), finite numbers, at most one None ('current')",
            )


def _outside(W: Workspace, target: tuple[float | None, float | None]) -> bool:
    lo, hi = W.vertices.min(axis=0), W.vertices.max(axis=0)
    if None in target:
        axis = 0 if target[1] is None else 1
        return not lo[axis] <= target[axis] <= hi[axis]
    return not bool(W.contains(np.asarray(target, dtype=float), tol=0.0))


def random_positions(
    workspace: Workspace,
    count: int,
    seed: int,
    min_separation: float = 2.0,
    margin: float = 1.0,
) -> np.ndarray:
    """(count, 2) uniform positions in W, ``margin`` from its border, ``min_separation`` apart.

    Rejection sampling in W's bounding box with ``numpy.random.default_rng(seed)``: each
    candidate is kept if it is deep enough in W and far enough from those kept before.
    Gives up after ``MAX_DRAWS`` candidates.
    """
    rng = np.random.default_rng(seed)
    lo, hi = workspace.vertices.min(axis=0), workspace.vertices.max(axis=0)
    pts = np.empty((0, 2))
    for _ in range(MAX_DRAWS // 1000):
        batch = rng.uniform(lo, hi, size=(1000, 2))  # the same stream as one draw at a time
        batch = batch[np.all(batch @ workspace.H.T <= workspace.theta - margin, axis=1)]
        for p in batch:
            if np.all(np.linalg.norm(pts - p, axis=1) >= min_separation):
                pts = np.vstack([pts, p])
                if len(pts) == count:
                    return pts
    raise ValueError(
        f"cannot place {count} agents {min_separation} m apart and {margin} m inside W "
        f"({MAX_DRAWS} random draws); lower the count, min_separation or margin"
    )


def builtin(name: str, seed: int = DEFAULT_SEED) -> Scenario:
    """One of ``BUILTINS`` (Section V), with the 7 starts drawn from ``seed``."""
    if name not in DURATIONS:
        raise ScenarioError(
            "command line",
            "--scenario",
            f"unknown scenario {name!r}; allowed: {', '.join(BUILTINS)} or a FILE.toml",
        )
    if not (_index(seed) and seed >= 0):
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


def load_scenario(spec: str, seed: int | None = None) -> Scenario:
    """A built-in name or a ``.toml`` path; ``seed`` redraws the random starts."""
    if spec.endswith(".toml"):
        data = _read_toml(Path(spec))
        if seed is not None:
            if "random_agents" not in data:
                raise ScenarioError(
                    spec, "seed", "--seed only redraws [random_agents]; this file has none"
                )
            data["seed"] = seed
        return Scenario.from_dict(data, source=spec)
    return builtin(spec, DEFAULT_SEED if seed is None else seed)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ScenarioError(str(path), "(file)", f"cannot read it: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ScenarioError(
            str(path), "(file)", f"not UTF-8 text (byte {err.start}); a TOML file is UTF-8"
        ) from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(str(path), "(syntax)", f"not valid TOML: {err}") from None
    data.setdefault("name", path.stem)
    return data


# --- the TOML / dict schema ----------------------------------------------------------------
_TOP_KEYS = ("name", "duration", "seed", "workspace", "random_agents", "agents", "faults")
_TOP_KEYS += ("controller", "realism", "altitude")
_WORKSPACE_KEYS = ("vertices", "H", "theta", "keyframes")
_KEYFRAME_KEYS = ("time", "vertices", "H", "theta")
_RANDOM_KEYS = ("count", "min_separation", "margin")
_AGENT_KEYS = ("position", "velocity", "join_time")
_FAULT_KEYS = ("agent", "rotor", "effectiveness", "time", "exit_target")
_SETTING_KEYS = ("lam", "w", "kappa", "exit_radius", "avoidance", "corridor", "joining")
_SETTING_KEYS += ("design", "safety_distance", "substeps")
_STRING_SETTINGS = ("avoidance", "joining", "design")
_REALISM_KEYS = tuple(REALISM_RULES)
#: Settings baked into the generated solver: allowed only with the generated value.
_GENERATED_KEYS = ("ts", "horizon", "q_diag", "r1", "r2")
_REQUIRED = object()


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


class _Reader:
    """Checks the schema of a scenario dict and names the offending key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> None:
        raise ScenarioError(self.source, key, problem)

    def table(self, value: Any, path: str, allowed: tuple[str, ...]) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(path or "(top level)", f"must be a table with keys {', '.join(allowed)}")
        for k in value:
            if k not in allowed:
                self.fail(_join(path, k), f"unknown key; allowed: {', '.join(allowed)}")
        return value

    def get(self, d: dict, key: str, path: str, read, default: Any = _REQUIRED) -> Any:
        full = _join(path, key)
        if key not in d:
            if default is _REQUIRED:
                self.fail(full, "missing (required)")
            return default
        return read(d[key], full)

    def number(self, value: Any, key: str, ok=np.isfinite, allowed: str = "a number") -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not ok(value):
            self.fail(key, f"got {value!r}; allowed: {allowed}")
        return float(value)

    def integer(self, value: Any, key: str, lo: int, hi: int | None = None) -> int:
        span = f"an integer >= {lo}" if hi is None else f"an integer from {lo} to {hi}"
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"got {value!r}; allowed: {span}")
        if value < lo or (hi is not None and value > hi):
            self.fail(key, f"got {value!r}; allowed: {span}")
        return value

    def point(self, value: Any, key: str, current: bool = False) -> tuple:
        allowed = "[x, y], numbers" + (' or "current"' if current else "")
        if not (isinstance(value, list) and len(value) == 2):
            self.fail(key, f"got {value!r}; allowed: {allowed}")
        if current:
            return tuple(
                None if c == "current" else self.number(c, key, allowed=allowed) for c in value
            )
        return tuple(self.number(c, key, allowed=allowed) for c in value)

    def tables(
        self, d: dict, key: str, allowed: tuple[str, ...], path: str = ""
    ) -> list[tuple[str, dict]]:
        full = _join(path, key)
        items = d.get(key, [])
        if not isinstance(items, list):
            self.fail(full, f"must be an array of tables [[{full}]]")
        return [
            (f"{full}[{k + 1}]", self.table(t, f"{full}[{k + 1}]", allowed))
            for k, t in enumerate(items)
        ]

    # --- sections ------------------------------------------------------------------------
    def scenario(self, d: dict) -> Scenario:
        self.table(d, "", _TOP_KEYS)
        positive = "a positive number"
        name = self.get(d, "name", "", self.string, "scenario")
        duration = self.get(d, "duration", "", lambda v, k: self.number(v, k, _pos, positive))
        seed = self.get(d, "seed", "", lambda v, k: self.integer(v, k, 0), DEFAULT_SEED)
        W, schedule = self.workspace(d)
        randoms = self.random_agents(d, W, seed)
        agents = randoms + [self.agent(t, key) for key, t in self.tables(d, "agents", _AGENT_KEYS)]
        faults = [self.fault(t, key) for key, t in self.tables(d, "faults", _FAULT_KEYS)]
        settings = self.controller(d)
        realism = self.realism(d)
        altitude = self.get(d, "altitude", "", self.altitude, ())
        try:
            return Scenario(
                name,
                W,
                tuple(agents),
                duration,
                tuple(faults),
                seed,
                **settings,
                workspace_schedule=schedule,
                realism=realism,
                altitude=altitude,
            )
        except ScenarioError as err:
            key = self.agent_key(err.key, len(randoms))
            raise ScenarioError(self.source, key, err.problem) from None

    def string(self, value: Any, key: str) -> str:
        if not (isinstance(value, str) and value):
            self.fail(key, f"got {value!r}; allowed: a non-empty string")
        return value

    @staticmethod
    def agent_key(key: str, n_random: int) -> str:
        """Map ``agents[n]`` (agent number n) onto the table that made the agent."""
        if not key.startswith("agents["):
            return key
        n, rest = key[len("agents[") :].split("]", 1)
        n = int(n)
        return f"random_agents{rest}" if n <= n_random else f"agents[{n - n_random}]{rest}"

    def workspace(self, d: dict) -> tuple[Workspace, WorkspaceSchedule | None]:
        """W, or W(0) and the schedule of ``[[workspace.keyframes]]``."""
        ws = self.get(d, "workspace", "", lambda v, k: v)
        ws = self.table(ws, "workspace", _WORKSPACE_KEYS)
        if "keyframes" not in ws:
            return self.polygon(ws, "workspace"), None
        if len(ws) > 1:
            self.fail("workspace", "give either keyframes or vertices, or H and theta, not both")
        frames: list[tuple[float, Workspace]] = []
        for key, t in self.tables(ws, "keyframes", _KEYFRAME_KEYS, "workspace"):
            time = self.get(
                t, "time", key, lambda v, k: self.number(v, k, _nonneg, "a number >= 0")
            )
            if frames and time <= frames[-1][0]:
                previous = frames[-1][0]
                self.fail(
                    f"{key}.time",
                    f"got {time!r}; allowed: a time after the previous keyframe's ({previous!r})",
                )
            frames.append((time, self.polygon(t, key)))
        if not frames:
            self.fail("workspace.keyframes", "empty; allowed: at least one keyframe table")
        try:
            schedule = WorkspaceSchedule(
                tuple(frames), max_edges=generated_design().max_workspace_edges
            )
        except ValueError as err:
            self.fail("workspace.keyframes", str(err))
        return schedule.at(0.0), schedule

    def polygon(self, t: dict, path: str) -> Workspace:
        """A convex polygon from the ``vertices``, or the ``H`` and ``theta``, of table ``t``."""
        halfspaces = "H" in t or "theta" in t
        if halfspaces and "vertices" in t:
            self.fail(path, "give either vertices or H and theta, not both")
        if halfspaces:
            key = _join(path, "H")
            H = self.get(t, "H", path, self.rows)
            theta = self.get(t, "theta", path, self.offsets)
            if len(theta) != len(H):
                self.fail(
                    _join(path, "theta"),
                    f"got {len(theta)} offsets; allowed: one per row of H ({len(H)})",
                )
            make, args = Workspace.from_halfspaces, (H, theta)
        else:
            key = _join(path, "vertices")
            make, args = Workspace.from_vertices, (self.get(t, "vertices", path, self.vertex_list),)
        try:
            W = make(*args)
        except ValueError as err:
            self.fail(key, str(err))
        limit = generated_design().max_workspace_edges
        if len(W.theta) > limit:
            self.fail(
                key,
                f"W has {len(W.theta)} edges but the generated solver allows at most {limit}; "
                f"run `uavmpc-codegen --max-workspace-edges {len(W.theta)}` first",
            )
        return W

    def rows(self, value: Any, key: str) -> list[tuple]:
        if not (isinstance(value, list) and len(value) >= 3):
            self.fail(key, "allowed: a list of at least 3 rows [a, b] of H, W = {x : H x <= theta}")
        return [self.point(v, key) for v in value]

    def offsets(self, value: Any, key: str) -> list[float]:
        if not isinstance(value, list):
            self.fail(key, f"got {value!r}; allowed: a list of numbers, one per row of H")
        return [self.number(v, key) for v in value]

    def vertex_list(self, value: Any, key: str) -> list[tuple]:
        if not (isinstance(value, list) and len(value) >= 3):
            self.fail(key, "allowed: a list of at least 3 [x, y] corners of a convex polygon")
        return [self.point(v, key) for v in value]

    def random_agents(self, d: dict, W: Workspace, seed: int) -> list[AgentSpec]:
        if "random_agents" not in d:
            return []
        ra = self.table(d["random_agents"], "random_agents", _RANDOM_KEYS)
        count = self.get(ra, "count", "random_agents", lambda v, k: self.integer(v, k, 1))
        opts = {
            key: self.get(
                ra,
                key,
                "random_agents",
                lambda v, k: self.number(v, k, _nonneg, "a number >= 0"),
                default,
            )
            for key, default in (("min_separation", 2.0), ("margin", 1.0))
        }
        try:
            return [AgentSpec(tuple(p)) for p in random_positions(W, count, seed, **opts).tolist()]
        except ValueError as err:
            self.fail("random_agents", str(err))

    def agent(self, t: dict, key: str) -> AgentSpec:
        position = self.get(t, "position", key, self.point)
        velocity = self.get(t, "velocity", key, self.point, (0.0, 0.0))
        join = self.get(
            t, "join_time", key, lambda v, k: self.number(v, k, _nonneg, "a number >= 0"), 0.0
        )
        return AgentSpec(position, velocity, join)

    def fault(self, t: dict, key: str) -> FaultSpec:
        agent = self.get(t, "agent", key, lambda v, k: self.integer(v, k, 1))
        rotor = self.get(t, "rotor", key, lambda v, k: self.integer(v, k, 1, 4))
        eta = self.get(
            t, "effectiveness", key, lambda v, k: self.number(v, k, _unit, "a number in (0, 1)")
        )
        time = self.get(t, "time", key, lambda v, k: self.number(v, k, _nonneg, "a number >= 0"))
        target = self.get(t, "exit_target", key, lambda v, k: self.point(v, k, current=True))
        if target == (None, None):
            self.fail(f"{key}.exit_target", 'at most one coordinate may be "current"')
        return FaultSpec(agent - 1, rotor - 1, eta, time, target)

    def controller(self, d: dict) -> dict[str, Any]:
        c = self.table(d.get("controller", {}), "controller", _SETTING_KEYS + _GENERATED_KEYS)
        settings = {
            k: self.get(c, k, "controller", lambda v, key: self.number(v, key, allowed="a number"))
            for k in _SETTING_KEYS
            if k in c and k not in ("substeps", *_STRING_SETTINGS)
        }
        if "substeps" in c:
            settings["substeps"] = self.integer(c["substeps"], "controller.substeps", 1)
        for k in _STRING_SETTINGS:  # checked with the settings by Scenario
            if k in c:
                settings[k] = c[k]
        design = c.get("design") if c.get("design") in DESIGNS else "paper"
        for k in _GENERATED_KEYS:
            if k in c:
                check_generated(self.source, k, c[k], f"controller.{k}", design)
        return settings

    def altitude(self, value: Any, key: str) -> tuple[tuple[float, float], ...]:
        """``altitude = [[time, z], ...]``."""
        if not isinstance(value, list):
            self.fail(key, f"got {value!r}; allowed: a list of [time, z] pairs")
        steps = []
        for n, step in enumerate(value):
            if not (isinstance(step, list) and len(step) == 2):
                self.fail(f"{key}[{n + 1}]", f"got {step!r}; allowed: [time, z]")
            steps.append(tuple(self.number(v, f"{key}[{n + 1}]") for v in step))
        return tuple(steps)

    def realism(self, d: dict) -> Realism:
        """The ``[realism]`` table; ``rotor_tau = true`` is the Qball-X4's ``ROTOR_TAU``."""
        r = self.table(d.get("realism", {}), "realism", _REALISM_KEYS)
        values = {}
        for k in _REALISM_KEYS:
            if k not in r:
                continue
            v = r[k]
            if k == "rotor_tau" and v is True:
                v = ROTOR_TAU
            ok, allowed = REALISM_RULES[k]
            if isinstance(v, bool) or not ok(v):
                self.fail(f"realism.{k}", f"got {v!r}; allowed: {allowed}")
            values[k] = tuple(v) if k == "wind_mean" else float(v)
        return Realism(**values)


def load_realism(path: Path) -> Realism:
    """The ``[realism]`` table of a TOML file (``uavmpc-sweep --realism``); the file's other
    tables, if any, are ignored (a scenario file may serve)."""
    data = _read_toml(Path(path))
    if "realism" not in data:
        raise ScenarioError(str(path), "realism", "missing; allowed: a [realism] table")
    return _Reader(str(path)).realism(data)


def generated_settings(design: str = "paper") -> dict[str, Any]:
    """Ts, horizon and weights of a design's generated solver, under their TOML keys."""
    design = generated_design(design)
    return {
        "ts": design.params.Ts,
        "horizon": design.horizon,
        "q_diag": list(design.q_diag),
        "r1": design.r1,
        "r2": design.r2,
    }


def check_generated(source: str, key: str, value: Any, label: str, design: str = "paper") -> None:
    """Accept a setting baked into the generated solver only with its generated value.

    Parameters
    ----------
    source : str
        Where the setting came from (a file, "command line").
    key : str
        One of ``ts``, ``horizon``, ``q_diag``, ``r1``, ``r2``.
    value
        The requested value.
    label : str
        The key as the user wrote it (``controller.ts``, ``--ts``).
    design : str
        The controller design whose generated solver decides.

    Raises
    ------
    ScenarioError
        The value differs from the generated one; says how to regenerate.
    """
    built = generated_settings(design)[key]
    if value == built:
        return
    if key in ("ts", "horizon"):
        what, option = ("Ts", "--ts") if key == "ts" else ("the horizon Np", "--horizon")
        raise ScenarioError(
            source,
            label,
            f"the generated solver is built for {key} = {built}; {what} is not overridable at "
            f"run time: run `uavmpc-codegen {option} {value}` first",
        )
    raise ScenarioError(
        source,
        label,
        f"the generated solver is built for {key} = {built}; the weights Q, R1, R2 are baked "
        "into it (its Hessian is factorised at code generation) and are not overridable at run "
        "time: edit MpcDesign in uavmpc/design.py and run `uavmpc-codegen`",
    )


def _pos(v: float) -> bool:
    return bool(np.isfinite(v) and v > 0)


def _nonneg(v: float) -> bool:
    return bool(np.isfinite(v) and v >= 0)


def _unit(v: float) -> bool:
    return 0 < v < 1
