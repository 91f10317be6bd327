"""Scenarios of Section V: the built-ins and user scenarios from TOML.

A :class:`Scenario` fixes everything a run depends on: the workspace, the agents (initial
positions and velocities, join times), the faults (rotor faults, silent failures, lost
links), the duration and the controller settings. The simulation is deterministic, so a
scenario reproduces its run exactly. Whether a run met the scenario's success criteria is
:func:`uavmpc.sim.metrics.check_success`.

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
``silent`` (60 s)
    ``deploy``, then at t = 20 s agent 5 falls silent and drops out, announcing nothing; the
    others drop it 2 s later (``neighbour_timeout``) and redeploy as 6.
``lost-link`` (70 s)
    ``deploy``, then agent 5 neither hears nor is heard from t = 20 s to 30 s: it holds its
    position once it has heard nobody for 2 s, the others spread but keep out of its way,
    and take it back when it is heard again.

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
    effectiveness = 0.6             # remaining, in [0.01, 1)
    time = 20.0                     # [s]
    exit_target = [40.0, "current"] # "current": that coordinate at the fault
    # kind = "rotor" (the default, above), or with only agent and time:
    # kind = "silent"               # stops broadcasting and drops out (FaultSpec)
    # kind = "lost_link"            # neither hears nor is heard for duration [s], then back
    # duration = 5.0

    [controller]
    lam = 0.9                       # terminal set contraction, [0, 1)
    w = 1.0                         # barycenter weights (IV-B)
    kappa = 3.0
    exit_radius = 0.5               # exit target area of a faulty agent [m]
    avoidance = "barycenter"        # or "regions": working regions of several outgoing agents
    corridor = 1.5                  # half-width of the corridor around each exit path [m]
    joining = "direct"              # or "cells": joining agents keep to their cells (IV-C)
    design = "paper"                # or "flight": motor lag, disturbance, estimator in the MPC
    side_margin = 0.25              # "regions": a side of a path is kept unless another is
                                    # deeper by more than this [m]
    safety_distance = 1.0           # [m]; also the keep-out of a silent neighbour's ghost
    neighbour_timeout = 2.0         # a neighbour silent longer is dropped [s]
    prediction_limit = 1.0          # flight: a stale message is predicted at most this far [s]
    hold_time = 0.6                 # a rejected measurement is held/predicted at most [s]
    gate = 100.0                    # flight: the outlier gate's chi-square threshold
    substeps = 10                   # RK4 steps per Ts
    # ts, horizon, q_diag, r1, r2: only the values the solver was generated for

    [realism]                       # uavmpc.realism; every option off by default
    rotor_tau = 0.0667              # rotor time constant [s]; true: the Qball-X4's 1/15 s
    position_noise = 0.05           # std of the measured x, y, z per axis [m]
    velocity_noise = 0.05           # std of the measured vx, vy, vz per axis [m/s]
    delay = 0.2                     # age of the neighbours' positions [s], a multiple of Ts
    packet_loss = 0.1               # probability a receiver misses a broadcast, [0, 1)
    frame_loss = 0.0                # probability a receiver misses all of a sample's, [0, 1)
    nan_rate = 0.0                  # probability a measurement has a NaN component
    outlier_rate = 0.0              # probability one of x..vz is off by outlier_size
    outlier_size = 1.0              # [m, rad, m/s]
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

from uavmpc.scenarios.builtins import (
    BUILTINS,
    DURATIONS,
    NOISY,
    QBALL,
    builtin,
    load_scenario,
)
from uavmpc.scenarios.limits import check_generated, design_for, generated_settings
from uavmpc.scenarios.model import Scenario
from uavmpc.scenarios.reader import load_plant, load_realism
from uavmpc.scenarios.specs import (
    DEFAULT_SAFETY_DISTANCE,
    DEFAULT_SEED,
    AgentSpec,
    FaultSpec,
    PlantSpec,
    ScenarioError,
    random_positions,
)

__all__ = [
    "BUILTINS",
    "DEFAULT_SAFETY_DISTANCE",
    "DEFAULT_SEED",
    "DURATIONS",
    "NOISY",
    "QBALL",
    "AgentSpec",
    "FaultSpec",
    "PlantSpec",
    "Scenario",
    "ScenarioError",
    "builtin",
    "check_generated",
    "design_for",
    "generated_settings",
    "load_plant",
    "load_realism",
    "load_scenario",
    "random_positions",
]
