"""Decentralized per-agent MPC control laws of Section IV.

Every agent runs one :class:`AgentController` with its own :class:`~uavmpc.MpcSolver` (and
so its own warm start). At each sample it uses only its own state and what its neighbours
broadcast (Assumption 6): its Voronoi cell, computed from its neighbours' positions, with
that cell's Chebyshev center (21), and, while a faulty agent is leaving, that agent's
position and exit target. It then solves the QP (23) once.

Modes (:class:`Mode`, small integers in a stable order):

``DEPLOY`` (IV-A)
    Target: the extended Chebyshev center of the own cell; terminal set (23f): ``V_lambda``
    of the own cell; (23d) with the workspace W.
``AVOID`` (IV-B, cooperating agents while a faulty agent is inside W)
    With ``avoidance = "barycenter"`` (the paper's rule): target: the weighted barycenter of
    the neighbours (``voronoi.barycenter_target``); terminal set and W as in ``DEPLOY``.
    With ``avoidance = "regions"`` (Chevet et al. 2020, for several outgoing agents,
    ``uavmpc.agent.regions``): target: the point of its contracted safety region (its cell cut by
    its working region, clear of the corridors around the outgoing agents' paths) closest
    to it; terminal set: that safety region contracted; (23d) with its working region.
``OUTGOING`` (IV-B, the faulty agent)
    Target: its exit point outside W; the rotor effectiveness in the prediction model (23c)
    and input bounds enlarged to ``input_bound / eta`` per rotor; no W (replaced by X), no
    terminal set.
``INCOMING`` (IV-C)
    Target: the closest point of W (``Workspace.closest_point``); no W, no terminal set.
    Switches to ``DEPLOY`` once inside W.
``LEFT``
    The faulty agent once outside W and within ``exit_radius`` of its target: it keeps
    hovering at its target and is no longer part of anything.

Documented choices
------------------
* While the faulty agent is inside W it stays in the tessellation, so that the other
  agents' cells, hence their terminal sets, keep clear of it; it is excluded from their
  barycenters (``barycenter_target`` skips the leaving agent). Once outside W it leaves
  the tessellation and the others deploy again. Incoming agents outside W are not in the
  tessellation.
* With several faulty agents inside W at once (the paper has one) the barycenter rule
  avoids the one that failed first; the others still bound their cells. The ``"regions"``
  rule avoids them all: a corridor of half-width ``corridor`` around the path of every
  outgoing agent inside W, from just behind it towards its exit target, is left free, the
  rest of W splits into convex working regions, and each cooperating agent keeps to the
  part of its Voronoi cell in its region (the module docstring of ``uavmpc.agent.regions`` lists
  the choices: half-strips rather than lines, the region of an agent in a corridor, its
  objective, crossing paths, polygons beyond the generated limits). The outgoing agents are
  then in no tessellation; once all are outside W everybody deploys in W again.
  "barycenter" stays the default of the paper's scenarios.
* On a fault the hover input ``u_bar`` jumps to ``m g / (4 K eta)`` (the paper's 66.6 %
  compensation) while ``u_tilde`` stays continuous: ``u_prev`` is the last deviation. The
  previous plan is dropped, since it was computed for the healthy model.
* The flight design (``ControllerSettings.design = "flight"``) acts on its Kalman
  estimate (``uavmpc.agent.estimation``), tracks the steady state that cancels the estimated
  wind, and moves its objective towards the mode's target at ``design.objective_speed`` at
  most (a reference governor, after Bemporad 1998; the faulty agent's at ``exit_speed``).
* A QP that does not return ``OPTIMAL`` is a failure: the agent applies its previous plan
  shifted by one step if one is left, else hovers (``u_tilde = 0``). The caller logs it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uavmpc.agent.checks import MSG_JOINING, MSG_LEAVING, MSG_LEFT, MSG_MEMBER
from uavmpc.agent.estimation import KalmanEstimator
from uavmpc.agent.measurement import HELD, NO_MEASUREMENT, OwnState
from uavmpc.agent.settings import SLACK_NAMES, SLACK_TOL, ControllerSettings, Fallback, Mode
from uavmpc.geometry import Workspace
from uavmpc.model import NU, NX, rotor_effectiveness
from uavmpc.solvers import MpcSolution, MpcSolver, QpStatus
from uavmpc.voronoi import Tessellation, VoronoiCell, barycenter_target

#: How far inside W a joining agent aims with ``joining = "cells"`` [m].
JOIN_MARGIN = 0.2


@dataclass(frozen=True)
class Leaving:
    """What a faulty agent inside W broadcasts (IV-B).

    Attributes
    ----------
    index : int
        Its index in the tessellation (``Neighbourhood.positions``).
    position, target : (2,) ndarray
        Its position and exit target; they define the line H of IV-B.
    """

    index: int
    position: np.ndarray
    target: np.ndarray


@dataclass(frozen=True)
class Neighbourhood:
    """What an agent in the formation knows at one sample.

    Attributes
    ----------
    index : int
        The agent's index in ``positions`` (and in the cells' ``face_owner``).
    positions : (n, 2) ndarray
        Positions of the agents in the tessellation; only the agent's neighbours' are used.
    cells : Tessellation
        The cells (19); only the agent's own, ``cells.cell(index)``, is used.
    center : (2,) ndarray
        Its Chebyshev center (21).
    leaving : Leaving or None
        The faulty agent inside W, if any, for the barycenter rule.
    target : (2,) ndarray or None
        The objective in ``AVOID`` set by the working regions (``"regions"``); None: the
        barycenter rule.
    workspace : Workspace or None
        The polygon of (23d) set by the working regions; None: W.
    alone : bool
        The agent heard others but none for the timeout (``NeighbourTables.alone``): it
        holds its position (``UAVMPC_AGENT_ALONE``).
    """

    index: int
    positions: np.ndarray
    cells: Tessellation
    center: np.ndarray
    leaving: Leaving | None
    target: np.ndarray | None = None
    workspace: Workspace | None = None
    alone: bool = False

    @property
    def cell(self) -> VoronoiCell:
        """The agent's Voronoi cell (19)."""
        return self.cells.cell(self.index)


@dataclass(frozen=True)
class Command:
    """One sample of an agent's control.

    Attributes
    ----------
    u_tilde : (4,) ndarray
        Rotor input deviation applied over the next sampling period (rotor units).
    target : (2,) ndarray
        Position of the objective ``x_obj`` the QP tracked.
    status : QpStatus
        Status of the QP solve.
    fallback : Fallback or None
        What was applied instead of the QP's answer, None if the solve succeeded.
    slacks : (4,) ndarray
        Soft-constraint slacks (``SLACK_NAMES``); NaN after a failure.
    solve_time : float
        Seconds spent in the C solve.
    """

    u_tilde: np.ndarray
    target: np.ndarray
    status: QpStatus
    fallback: Fallback | None
    slacks: np.ndarray
    solve_time: float


def uses_cell(mode: Mode) -> bool:
    """Whether ``mode`` tracks a target in its own cell with the terminal set (23f)."""
    return mode in (Mode.DEPLOY, Mode.AVOID)


def uses_neighbourhood(mode: Mode) -> bool:
    """Whether an agent in ``mode`` reads a neighbourhood: its own cell (``uses_cell``), or
    a joining agent's cell (``joining = "cells"``)."""
    return uses_cell(mode) or mode == Mode.INCOMING


def in_tessellation(mode: Mode, inside: bool) -> bool:
    """Whether an agent in ``mode`` owns a Voronoi cell: the formation, and a faulty agent
    while it is still inside W."""
    return uses_cell(mode) or (mode == Mode.OUTGOING and inside)


class AgentController:
    """The control law of one agent (Section IV).

    Parameters
    ----------
    solver : MpcSolver
        This agent's QP solver (it keeps the warm start).
    workspace : Workspace
    settings : ControllerSettings
    mode : Mode
        Initial mode: ``DEPLOY`` inside W, ``INCOMING`` outside.
    """

    def __init__(
        self,
        solver: MpcSolver,
        workspace: Workspace,
        settings: ControllerSettings,
        mode: Mode,
    ) -> None:
        if mode not in (Mode.DEPLOY, Mode.INCOMING):
            raise ValueError(f"an agent starts in DEPLOY or INCOMING, not {mode.name}")
        self.solver = solver
        self.workspace = workspace
        self.settings = settings
        self.design = solver.design
        self.params = solver.design.params  # the model the solver was generated for
        #: the flight design's estimate (None: the paper's design acts on the measurement)
        self.estimator = KalmanEstimator(self.design) if self.design.nx > NX else None
        #: what it takes itself to be: its measurement checked, else what stands in for it
        self.own = OwnState(settings, self.params, self.estimator)
        self._objective: np.ndarray | None = None  # the governed objective (flight design)
        self.mode = mode
        self.effectiveness = np.ones(NU)
        self.exit_target: np.ndarray | None = None
        #: Flight altitude to hold [m]; None: ``z_bar`` (the scenario's ``altitude`` steps).
        self.altitude: float | None = None
        self._u_prev = np.zeros(self.design.nu)
        self._plan: np.ndarray | None = None
        self._next = 0  # index of the next unused input of the plan
        self.fault_time = 0.0
        self._hold: np.ndarray | None = None  # where it holds while alone

    @property
    def hover_input(self) -> np.ndarray:
        """``u_bar`` in effect: ``m g / (4 K eta)`` (Section V-B), or the setpoint design's
        level setpoints and ``m g`` (``MpcDesign.hover_input``)."""
        return self.design.hover_input(self.effectiveness)

    @property
    def input_effectiveness(self) -> np.ndarray:
        """How much of each input the vehicle delivers (``MpcDesign.input_effectiveness``)."""
        return self.design.input_effectiveness(self.effectiveness)

    def fail(self, effectiveness: np.ndarray, exit_target: np.ndarray, t: float = 0.0) -> None:
        """Perfect diagnosis of a rotor fault at ``t``: become ``OUTGOING`` towards
        ``exit_target``."""
        eta = rotor_effectiveness(effectiveness)
        if self.estimator is not None and self.estimator.x is not None:
            e_new = self.design.input_effectiveness(eta)
            self.estimator.input_fault(self.input_effectiveness, e_new, self.design.hover_input())
            self.estimator.attitude_fault(self.effectiveness, eta)
        self.effectiveness = eta
        self.own.fault_time = t
        self.exit_target = np.asarray(exit_target, dtype=float).reshape(2)
        self.mode = Mode.OUTGOING
        self.fault_time = t
        self._plan = None

    def measure(self, t: float, x: np.ndarray) -> int:
        """The sample's own measurement ``x`` (12, absolute) at ``t`` (``OwnState``);
        returns its flags. An estimate restarted after ``hold_time`` without a measurement
        restarts the reference governor from it (no step in the tracking error)."""
        flags = self.own.measure(t, x)
        if self.own.restarted:
            self._objective = None
        return flags

    def message(self, inside: bool) -> dict[str, object]:
        """What the agent broadcasts (``agent.h``'s message fields), ``inside`` W or not."""
        mode, member = self.mode, in_tessellation(self.mode, inside)
        leaving = mode == Mode.OUTGOING and inside
        flags = (MSG_MEMBER if member else 0) | (MSG_LEAVING if leaving else 0)
        flags |= MSG_JOINING if mode == Mode.INCOMING else 0
        flags |= MSG_LEFT if mode == Mode.LEFT else 0
        x = self.own.x
        return {
            "flags": flags,
            "stamp": self.own.stamp,
            "position": x[:2],
            "velocity": x[6:8],
            "site": self.workspace.closest_point(x[:2]),
            "exit_target": np.zeros(2) if self.exit_target is None else self.exit_target,
            "fault_time": self.fault_time,
        }

    def switch_mode(self, position: np.ndarray, inside: bool) -> Mode:
        """The agent's own mode switches of Section IV from its position: into ``DEPLOY``
        once inside W (IV-C), ``LEFT`` at its exit target (IV-B).

        Parameters
        ----------
        position : (2,) ndarray
        inside : bool
            Whether ``position`` is in W.
        """
        if self.mode == Mode.INCOMING and inside:
            self.mode = Mode.DEPLOY
        elif self.mode == Mode.OUTGOING and not inside:
            if np.linalg.norm(position - self.exit_target) <= self.settings.exit_radius:
                self.mode = Mode.LEFT
        return self.mode

    def avoid(self, avoiding: bool) -> Mode:
        """``AVOID`` while the agent knows of a faulty agent inside W (IV-B), else ``DEPLOY``
        (an agent in either)."""
        if uses_cell(self.mode):
            self.mode = Mode.AVOID if avoiding else Mode.DEPLOY
        return self.mode

    def target(self, position: np.ndarray, view: Neighbourhood | None) -> np.ndarray:
        """Position of the objective ``x_obj`` in the current mode."""
        if uses_cell(self.mode) and view.alone:  # heard nobody for the timeout: hold
            if self._hold is None:
                self._hold = self.workspace.closest_point(self.own.x[:2])
            return self._hold
        self._hold = None
        if self.mode == Mode.DEPLOY:
            return view.center
        if self.mode == Mode.AVOID and view.target is not None:
            return view.target
        if self.mode == Mode.AVOID:
            lv = view.leaving
            s = self.settings
            return barycenter_target(
                view.index,
                view.positions,
                view.cell,
                lv.position,
                lv.target,
                lv.index,
                s.w,
                s.kappa,
            )
        if self.mode == Mode.INCOMING and view is not None:  # joining = "cells"
            return joining_target(position, self.workspace, view, self.settings.lam)
        if self.mode == Mode.INCOMING:
            return self.workspace.closest_point(position)
        return self.exit_target

    def step(self, x: np.ndarray, view: Neighbourhood | None, t: float | None = None) -> Command:
        """Solve the QP (23) of the current mode at the absolute measured state ``x`` (12,)
        of time ``t`` (default: the last sample's plus Ts, from 0).

        ``view`` is required in ``DEPLOY`` and ``AVOID`` (the modes that use a cell).
        """
        self.measure(self.own.next_time() if t is None else t, x)
        self.prepare(view)
        return self.finish(None if self.skips else self.solver.solve_filled())

    @property
    def skips(self) -> bool:
        """Whether the prepared QP is not to be solved: no measurement for ``hold_time``
        (``NO_MEASUREMENT``: :meth:`finish` hovers), or, in the paper design (no estimate),
        one held (``HELD``: it goes on with the plan it made from the last accepted one)."""
        held = self.estimator is None and self.own.flags & HELD
        return bool(self.own.flags & NO_MEASUREMENT or held)

    def prepare(self, view: Neighbourhood | None) -> None:
        """The first half of :meth:`step`, after :meth:`measure`: write the QP's parameters
        into the solver, to be solved by ``solver.solve_filled()`` or with the swarm's
        ``QpBatch`` (unless it :attr:`skips`)."""
        if uses_cell(self.mode) and view is None:
            raise ValueError(f"an agent in {self.mode.name} needs its Neighbourhood")
        x_model = self.own.model_state
        if view is None or not view.alone:
            self._hold = None
        target = np.asarray(self.target(x_model[:2], view), dtype=float)
        if self.estimator is not None:
            target = self._governed(target, x_model[:2])
        self._target = target
        x_obj = np.zeros(NX)
        x_obj[:2] = target
        if self.altitude is not None:  # a hover state at any altitude is an equilibrium (23b)
            x_obj[2] = self.altitude - self.params.z_bar
        u_obj = None
        if self.estimator is not None:  # the steady state that cancels the disturbance
            x_obj = self.design.objective(x_obj, self.estimator.disturbance)
            u_obj = self.design.objective_input(self.estimator.disturbance)
            u_obj = u_obj / self.input_effectiveness
        e, dist = self.input_effectiveness, None
        if self.estimator is not None and self.estimator.x is not None:
            dist = self.estimator.disturbance
        lo, hi = self.design.input_range(dist)
        polygons = {}
        holding = view is not None and view.alone and uses_cell(self.mode)
        if view is not None and not holding and uses_neighbourhood(self.mode):
            # the terminal set (23f); a joining agent has a view with joining = "cells"
            cells = view.cells
            polygons = {
                "cell": (cells.H[view.index], cells.theta[view.index]),
                "cell_center": view.center,
            }
        if uses_cell(self.mode):
            W = self.workspace if view.workspace is None else view.workspace
            polygons["workspace"] = (W.H, W.theta)
        self.solver.fill(
            x_model,
            x_obj,
            u_prev=self._u_prev,
            u_obj=u_obj,
            u_bounds=(lo / e, hi / e),
            effectiveness=self.input_effectiveness,
            lam=self.settings.lam,
            **polygons,
        )

    def _governed(self, target: np.ndarray, position: np.ndarray) -> np.ndarray:
        """The flight design's reference governor: the objective moves towards ``target`` at
        ``design.objective_speed`` at most, the faulty agent's on its way out at
        ``design.exit_speed`` (going straight, it saturated its weakened rotors and fell on
        motors 1.25x slower than the model's)."""
        start = position if self._objective is None else self._objective
        step = target - start
        outgoing = self.mode == Mode.OUTGOING
        speed = self.design.exit_speed if outgoing else self.design.objective_speed
        reach = speed * self.params.Ts
        n = math.sqrt(step[0] * step[0] + step[1] * step[1])  # as agent.c (norm() rounds apart)
        if n > reach:
            target = start + step * (reach / n)
        self._objective = target
        return target

    def finish(self, sol: MpcSolution | None) -> Command:
        """The second half of :meth:`step`: apply the solution of the prepared QP (None: it
        was not solved, :attr:`skips`: hover)."""
        if sol is None:
            if self.own.flags & NO_MEASUREMENT:
                self._plan = None
            fallback, u = self._fallback()
            status, slacks, solve_time = QpStatus.SKIPPED, np.full(len(SLACK_NAMES), np.nan), 0.0
        elif sol.ok:
            self._plan, self._next, fallback, u = sol.inputs, 1, None, sol.u
        else:
            fallback, u = self._fallback()
        if sol is not None:
            status, slacks, solve_time = sol.status, sol.slacks, sol.solve_time
        self._u_prev = u
        if self.estimator is not None and self.estimator.x is not None:
            self.estimator.predict(self.input_effectiveness * u)
        return Command(u, self._target, status, fallback, slacks, solve_time)

    def _fallback(self) -> tuple[Fallback, np.ndarray]:
        """The previous plan shifted by one step if any is left, else hover."""
        if self._plan is not None and self._next < len(self._plan):
            self._next += 1
            return Fallback.SHIFTED_PLAN, self._plan[self._next - 1]
        return Fallback.HOVER, np.zeros(self.design.nu)


def joining_target(
    position: np.ndarray, workspace: Workspace, view: Neighbourhood, lam: float
) -> np.ndarray:
    """Objective of a joining agent with ``joining = "cells"``: the point closest to it of
    its contracted cell (its terminal set) and of W shrunk by ``JOIN_MARGIN`` (so that it
    ends inside W, not on its border); where the two do not meet, the point of the
    contracted cell closest to W's closest point. The objective must lie in the terminal
    set, or the receding horizon would keep postponing the move into it."""
    cells, j = view.cells, view.index
    k = cells.nfaces[j]
    H, theta = cells.H[j, :k], cells.theta[j, :k]
    theta_lam = lam * theta + (1.0 - lam) * (H @ view.center)
    try:
        region = Workspace.from_halfspaces(
            np.vstack([H, workspace.H]), np.concatenate([theta_lam, workspace.theta - JOIN_MARGIN])
        )
    except ValueError:  # empty: the cell does not reach into W yet
        cell = Workspace.from_halfspaces(H, theta_lam)
        return cell.closest_point(workspace.closest_point(position))
    return region.closest_point(position)


def slack_activations(command: Command) -> np.ndarray:
    """(4,) bool: which soft constraints ``command``'s solve relaxed (slack > ``SLACK_TOL``)."""
    return command.slacks > SLACK_TOL  # NaN (a failed solve) compares False
