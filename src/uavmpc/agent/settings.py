"""The settings of the control laws of Section IV (:class:`ControllerSettings`) and their
vocabulary: the modes (:class:`Mode`), the fallbacks of a failed QP (:class:`Fallback`), the
soft constraints' slacks."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from uavmpc.design import DESIGNS, SLACK_GROUPS  # DESIGNS: ControllerSettings.design's values

#: The flight design's outlier gate (``ControllerSettings.gate``): a chi-square threshold
#: on the innovation (12 degrees of freedom). Its false-alarm rate under the filter's own
#: noise model is chi2.sf(GATE, 12).
GATE = 100.0
#: A slack above this counts as an activation of its soft constraint.
SLACK_TOL = 1e-6
#: Names of the soft-constraint slacks of ``MpcSolution.slacks``, in order.
SLACK_NAMES = SLACK_GROUPS


class Mode(IntEnum):
    """Control mode of an agent (Section IV); the values are stored in trajectories."""

    DEPLOY = 0
    AVOID = 1
    OUTGOING = 2
    INCOMING = 3
    LEFT = 4


MODE_NAMES = tuple(m.name for m in Mode)


class Fallback(IntEnum):
    """What an agent applied after a failed QP solve."""

    SHIFTED_PLAN = 0
    HOVER = 1


@dataclass(frozen=True)
class ControllerSettings:
    """Run-time settings of the control laws.

    Attributes
    ----------
    lam : float
        Contraction factor of the terminal set ``V_lambda`` (23f), ``0 <= lam < 1``.
    w : float
        Base barycenter weight of IV-B, ``w > 0``.
    kappa : float
        Barycenter weight multiplier of IV-B, ``kappa > 1``.
    exit_radius : float
        A faulty agent outside W and closer than this to its exit target has left [m].
    avoidance : str
        How the cooperating agents avoid outgoing agents (IV-B): ``"barycenter"``, the
        paper's weighted barycenter of the neighbours, or ``"regions"``, the working regions
        of Chevet et al. 2020 (``uavmpc.agent.regions``).
    joining : str
        How joining agents outside W approach it (IV-C): ``"direct"``, the paper's, or
        ``"cells"``: each ends its prediction (23f) in its own cell of the Voronoi
        tessellation of the joining agents and the formation (in a box around all of them),
        so that two joining agents, or a joining agent and the formation, keep apart; the
        target stays the closest point of W. Not in the paper: with ``"direct"`` two agents
        joining near one corner of W came 0.87 m apart in a campaign (``uavmpc-sweep``).
    design : str
        The controller design: ``"paper"`` (the paper's model, eq. 15, acting on the
        measurement) or ``"flight"`` (``MpcDesign.flight``: the motor lag and a disturbance
        in the model, acting on a Kalman estimate, ``uavmpc.agent.estimation``; neighbours'
        broadcasts predicted to the present from their time stamp and velocity). Each has
        its own generated solver (``generated/`` and ``generated/flight``).
    corridor : float
        Half-width ``d`` of the corridor around each outgoing agent's path left free by
        ``"regions"`` [m]: 1.5, the 1.0 m safety distance of the scenarios and a 0.5 m
        margin. Measured (``outgoing`` and ``multi-outgoing``, seeds 0-19): the cooperating
        agents come no closer than about ``corridor`` + 0.1 m to an outgoing one (1.13,
        1.61, 2.08 m for 1.0, 1.5, 2.0), every run meeting its criteria.
    side_margin : float
        Hysteresis of ``"regions"``' sides [m] (0.25: ``uavmpc.agent.regions`` says why).
    neighbour_timeout : float
        A neighbour silent longer than this is dropped from the agent's table, hence from its
        cell [s] (``uavmpc.agent.neighbours``). 2 s is ten samples: on the Qball-X4's network
        (0.2 s delay, 10 % loss) a live neighbour then misses ten broadcasts in a row with
        probability 1e-10 per link and sample (at 30 % loss, 6e-6), while a silent one's
        part of W is covered again two seconds after its last broadcast.
    prediction_limit : float
        The flight design moves a stale broadcast on at its velocity for its age, at most
        this long [s]; beyond, where it was then. 1 s is the 0.2 s delay plus four lost
        broadcasts: a neighbour held longer is more likely stopped (landed, crashed) than
        still flying straight.
    hold_time : float
        With its own measurement rejected (not finite, physically impossible, or an outlier
        of the flight design's gate) the agent acts on its last accepted measurement (paper
        design) or its estimate predicted through (flight design) at most this long [s],
        then hovers without solving until a measurement is accepted (``AgentController``).
        0.6 s (three samples) rides through a glitch of one or two frames; a sensor that
        stays dead is not flown on for long.
    gate : float
        The flight design's outlier gate: a measurement whose innovation's chi-square
        statistic (12 degrees of freedom, ``KalmanEstimator.innovation``) exceeds it is
        rejected, unless none was accepted for ``hold_time`` (then it restarts the
        estimate). See ``GATE``.
    """

    #: Contraction factor of the terminal set V_lambda (23f); not in the paper's text. The
    #: terminal constraint is the part of (23) that keeps each agent's predicted end point in
    #: its own cell, hence away from the others. Measured: in deploy and incoming every lam in
    #: [0.3, 0.9] gives the same trajectories (seeds 0, 4, 8): with Np Ts = 2 s the predicted
    #: end point is already well inside the cell, so the constraint never binds; lam = 0 binds
    #: it and the angles overshoot more (0.029 rad over the bound instead of 0.006). In outgoing
    #: (seeds 0-19) a smaller lam binds while the faulty agent sweeps through the cells and
    #: drives agents into their state bounds (lam = 0.3: up to 0.18 rad over the angle bound,
    #: 0.5: 0.05) without keeping them clear of the faulty agent (closest approach 0.87-1.00 m
    #: at every lam). 0.9, RECONSTRUCTION.md's starting value, keeps a 10 % margin from the
    #: faces and never fights the tracking cost.
    lam: float = 0.9
    w: float = 1.0
    kappa: float = 3.0
    exit_radius: float = 0.5
    avoidance: str = "barycenter"
    corridor: float = 1.5
    joining: str = "direct"
    design: str = "paper"
    side_margin: float = 0.25
    neighbour_timeout: float = 2.0
    prediction_limit: float = 1.0
    hold_time: float = 0.6
    gate: float = GATE

    def __post_init__(self) -> None:
        for name, (ok, allowed) in SETTING_RULES.items():
            value = getattr(self, name)
            if not ok(value):
                raise ValueError(f"{name} must be {allowed}, got {value!r}")


#: The values of ``ControllerSettings.avoidance``.
AVOIDANCE = ("barycenter", "regions")
#: How joining agents approach W (``ControllerSettings.joining``).
JOINING = ("direct", "cells")
#: How far outside W an agent still counts as in it [m]: the incoming agent of IV-C flies to
#: the closest point of W and joins once in W; an approach without overshoot (the setpoint
#: design's) stops 1e-4 m short of the border, so joining at the border itself never came.
ENTER_TOL = 1e-3
#: Allowed values of the :class:`ControllerSettings` fields: name -> (test, description).
SETTING_RULES = {
    "lam": (lambda v: 0.0 <= v < 1.0, "a number in [0, 1)"),
    "w": (lambda v: v > 0, "a positive number"),
    "kappa": (lambda v: v > 1, "a number > 1"),
    "exit_radius": (lambda v: v > 0, "a positive number"),
    "avoidance": (lambda v: v in AVOIDANCE, " or ".join(map(repr, AVOIDANCE))),
    "corridor": (lambda v: v > 0, "a positive number"),
    "joining": (lambda v: v in JOINING, " or ".join(map(repr, JOINING))),
    "design": (lambda v: v in DESIGNS, " or ".join(map(repr, DESIGNS))),
    "side_margin": (lambda v: 0 <= v < float("inf"), "a number >= 0"),
    "neighbour_timeout": (lambda v: 0 < v < float("inf"), "a positive number of seconds"),
    "prediction_limit": (lambda v: 0 < v < float("inf"), "a positive number of seconds"),
    "hold_time": (lambda v: 0 < v < float("inf"), "a positive number of seconds"),
    "gate": (lambda v: 0 < v < float("inf"), "a positive chi-square threshold"),
}
