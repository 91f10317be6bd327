"""The swarm simulator of Section V.

The plant is the nonlinear model of eqs. (3)-(14), integrated with fixed-step RK4,
``substeps`` steps per sampling period ``Ts``, for all present agents at once in generated
C (``uavmpc.sim.plant.Plant``, built from the formula of ``uavmpc.model.dynamics``). The
inputs are held over ``Ts`` (zero-order hold). At every sample ``t_k = k Ts``, in this order:

0. a time-varying workspace (``Scenario.workspace_schedule``) takes its shape ``W(t_k)``,
   used by every agent until the next sample (the QP assumes it constant over its horizon);
1. scheduled events: agents join (present from then on), rotor faults hit the plant and
   the faulty agent's controller at once (perfect diagnosis, as in the paper); an event
   time that is not a sample instant takes effect at the next sample (and the run covers
   ``ceil(duration / Ts)`` periods);
2. every agent updates its mode (``AgentController.update_mode``);
3. the Voronoi cells (19) of the agents in the tessellation, and one Chebyshev LP (21)
   per cell, all in one call of the generated code each (with the ``"regions"`` avoidance
   while faulty agents are inside W: the cooperating agents' cells cut by their working
   regions, ``uavmpc.agent.regions``);
4. one QP (23) per present agent (``AgentController.prepare``), all solved in one call of
   the generated code (each agent keeps its own solver workspace and warm start);
5. the plant moves to ``t_{k+1}`` (except after the last sample).

The tessellation is computed once for all agents, which gives every agent the cell it
would compute from its neighbours' positions. A formation agent that its soft W
constraint let drift a little outside W takes part with its projection onto W; if two such
projections coincide (two agents pushed beyond one corner), each of the two computes its
cell without the other (``agent.cells.receiver_sites``) instead of the run stopping (agents
that do coincide still stop it).

``Scenario.realism`` (``uavmpc.realism``, all off by default) adds: first-order rotors and
wind in the plant (step 5, the generated ``uavmpc_plant_advance_disturbed``); sensor noise
on what every agent measures, controls from and broadcasts (drawn after step 2); delayed
and lost broadcasts, with which every agent computes its own cell from what it received
(step 3, instead of the one shared tessellation, which is exact only when all agents see
the same positions). With every option off the run is the paper's, bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from uavmpc.agent.controller import AgentController, Mode, Neighbourhood, in_tessellation
from uavmpc.agent.neighbourhood import Neighbourhoods, joining_agents, uses_neighbourhood
from uavmpc.agent.onboard import OnboardAgent
from uavmpc.model import NU, NX, hover_state
from uavmpc.native import QpBatch, SolverLibrary, load_library
from uavmpc.scenarios import FaultSpec, Scenario
from uavmpc.sim.disturbances import Disturbances
from uavmpc.sim.metrics import (
    CONVERGENCE_TOL,
    FIXED_POINT_SPEED,
    realism_rest_window,
    window_samples,
)
from uavmpc.sim.onboard import Account, network_delivery, onboard_swarm
from uavmpc.sim.plant import Plant, PlantStep
from uavmpc.sim.recording import Recorder, cell_centers
from uavmpc.solvers import MpcSolver
from uavmpc.trajectory import RealismRecord, Trajectory


class SimulationError(RuntimeError):
    """The simulation cannot go on (e.g. a state diverged)."""


class _Run:
    """One simulation while it runs: the loop of Section V (:meth:`step`, the module
    docstring), over the agents' controllers and cells (``uavmpc.agent``), the plant, the
    realism models and the records."""

    def __init__(
        self,
        scenario: Scenario,
        library: SolverLibrary,
        record: bool,
        onboard: bool | None = None,
    ) -> None:
        self.scenario = sc = scenario
        self.library = library
        self.params = p = library.design.params
        self.plant = Plant(library)
        self.W = sc.workspace
        self.altitude: float | None = None  # in effect at the last sample (None: z_bar)
        self.settings = sc.controller_settings
        n_steps = int(np.ceil(sc.duration / p.Ts - 1e-9))
        t = np.round(np.arange(n_steps + 1) * p.Ts, 9)
        N = len(sc.agents)
        self.x = np.full((N, NX), np.nan)
        self.xm = self.x  # what the agents measure: the truth (the same array) without noise
        self.eta = np.ones((N, NU))
        self.controllers: list[AgentController | None] = [None] * N
        self._present: list[int] = []
        self.rows: slice | np.ndarray = slice(0, 0)  # of the present agents (_joined)
        self.u_bar = np.full((N, NU), np.nan)  # every agent's hover input (eq. 15)
        self.inside = np.zeros(N, dtype=bool)
        self.fault_order: list[int] = []
        self.joins: dict[int, list[int]] = {}  # sample -> the agents joining then
        for i, a in enumerate(sc.agents):
            self.joins.setdefault(self._step_of(a.join_time), []).append(i)
        self.faults: dict[int, list[FaultSpec]] = {}  # sample -> the faults then
        for f in sc.faults:
            self.faults.setdefault(self._step_of(f.time), []).append(f)
        self.last_event = max([*self.joins, *self.faults], default=0)
        self.rest_samples = window_samples(realism_rest_window(sc.realism), p.Ts)
        self.realism = Disturbances(sc.realism, sc.seed, N, len(t), p.Ts)
        self.substeps = sc.realism.plant_substeps(p.Ts, sc.substeps)
        seen = self.realism.rec.get("seen")
        self.rec = Recorder(t, N, record, library.dims["max_faces"], seen)
        self.cells = Neighbourhoods(library, self.settings, sc.safety_distance, self.rec)
        self.onboard = onboard_swarm(sc, library, onboard)
        self.qp = QpBatch(N, library) if self.onboard is None else None
        account = Account(self.rec, library, self.x, self.u_bar, self.inside)
        self.account = None if self.onboard is None else account
        self._plant_step: PlantStep | None = None

    def _step_of(self, when: float) -> int:
        return int(np.ceil(when / self.params.Ts - 1e-9))

    @property
    def t(self) -> np.ndarray:
        return self.rec.t

    @property
    def present(self) -> list[int]:
        """The agents that have joined, in order (kept by :meth:`join`)."""
        return self._present

    def step(self, k: int) -> None:
        """Sample k up to the commands (Section V; the module docstring's steps 0-4)."""
        t0 = time.perf_counter()
        self.rec.k = k
        self.move_workspace(k)
        if self.apply_events(k):  # otherwise the last sub-step saw these positions
            self.rec.watch(self.t[k], self.present, self.x[self.present, :2])
        self.update_modes()
        self.sense(k)
        self.rec.phase["events_modes"] += time.perf_counter() - t0
        try:
            if self.onboard is not None:
                self.onboard_control(k)
            else:
                self.control(self.neighbourhoods(k) | self.joining_neighbourhoods())
        except ValueError as err:  # e.g. agents at one point, a cell beyond max_faces
            raise SimulationError(f"at t = {self.t[k]:g} s: {err}") from err

    # --- 0. the workspace, 1. events, 2. modes ---------------------------------------------
    def move_workspace(self, k: int) -> None:
        """W(t_k) of a time-varying workspace and the flight altitude at t_k, for every
        agent from sample k on."""
        W = self.scenario.workspace_at(float(self.t[k]))
        z = self.scenario.altitude_at(float(self.t[k]))
        if W is not self.W or z != self.altitude:
            for i in self.present:
                self.controllers[i].workspace, self.controllers[i].altitude = W, z
        self.W, self.altitude = W, z

    def apply_events(self, k: int) -> bool:
        """Joins and faults of sample k; returns whether an agent joined."""
        joining = self.joins.get(k)
        if joining:
            self.join(k, joining)
        for fault in self.faults.get(k, ()):
            self.inject(fault)
        return bool(joining)

    def join(self, k: int, joining: list[int]) -> None:
        """The agents ``joining`` at sample k, hovering where their specs say; then what is
        kept per set of present agents: their rows (a slice while they are the first ones)
        and the bound plant call."""
        specs = [self.scenario.agents[i] for i in joining]
        new = np.asarray(joining)
        self.x[new] = hover_state(np.zeros(2), self.params)
        self.x[new, :2] = [s.position for s in specs]
        self.x[new, 6:8] = [s.velocity for s in specs]
        self.inside[new] = self.W.contains_finite(self.x[new, :2])  # Scenario checked them
        self.u_bar[new] = self.params.hover_input(self.eta[new])
        altitude = self.scenario.altitude_at(float(self.t[k]))
        for i, spec in zip(joining, specs, strict=True):
            mode = Mode.DEPLOY if self.inside[i] else Mode.INCOMING
            if self.onboard is not None:
                self.onboard.init(i, mode)
                self.controllers[i] = OnboardAgent(i, mode, self.params)
            else:
                solver = MpcSolver(batch=self.qp, slot=i)
                self.controllers[i] = AgentController(solver, self.W, self.settings, mode)
            self.controllers[i].altitude = altitude
            where = "inside" if self.inside[i] else "outside"
            self.rec.log(i, "join", f"at ({spec.position[0]:g}, {spec.position[1]:g}), {where} W")
        self._present = present = sorted([*self._present, *joining])
        n = len(present)
        self.rows = slice(0, n) if present == list(range(n)) else np.asarray(present)
        self._agents = [self.controllers[i] for i in present]
        self._plant_step = None

    def inject(self, fault: FaultSpec) -> None:
        i = fault.agent  # present: Scenario checks that a fault comes after the join
        self.eta[i, fault.rotor] = fault.effectiveness
        self.u_bar[i] = self.params.hover_input(self.eta[i])
        target = [self.x[i, a] if c is None else c for a, c in enumerate(fault.exit_target)]
        self.controllers[i].fail(self.eta[i].copy(), np.asarray(target))
        self.fault_order.append(i)
        detail = (
            f"rotor {fault.rotor + 1} effectiveness {fault.effectiveness:g}; "
            f"exit target ({target[0]:.2f}, {target[1]:.2f})"
        )
        self.rec.log(i, "fault", detail)

    def update_modes(self) -> None:
        """Who entered or left W and the Python agents' modes (the C agents switch their own;
        ``Account`` logs their crossings of W's border from the same states)."""
        if self.onboard is not None:
            return
        present, rows = self.present, self.rows
        inside = self.W.contains_finite(self.x[rows, :2])
        changed = inside != self.inside[rows]
        if changed.any():
            for j in np.flatnonzero(changed):
                self.rec.log(present[j], "enter_w" if inside[j] else "exit_w", "")
            self.inside[rows] = inside
        avoiding = bool(self.leaving_agents())
        for i in present:
            c = self.controllers[i]
            before = c.mode
            if c.update_mode(self.x[i, :2], bool(self.inside[i]), avoiding) != before:
                self.rec.log(i, "mode", f"{before.name} -> {c.mode.name}")

    def leaving_agents(self) -> list[int]:
        """The faulty agents inside W, in the order they failed."""
        return [
            i
            for i in self.fault_order
            if self.controllers[i].mode == Mode.OUTGOING and self.inside[i]
        ]

    def sense(self, k: int) -> None:
        """What every agent measures at sample k (sensor noise)."""
        self.xm = self.realism.measure(k, self.x)

    # --- 3. the cells ----------------------------------------------------------------------
    def neighbourhoods(self, k: int) -> dict[int, Neighbourhood]:
        """What each agent with a cell knows (``Neighbourhoods``): from what it received
        with a realistic network, else from the one shared tessellation."""
        leaving = self.leaving_agents()
        targets = {j: self.controllers[j].exit_target for j in leaving}
        if self.realism.network is not None:
            members = [i for i in self.present if in_tessellation(self.mode(i), self.inside[i])]
            present = np.zeros(len(self.x), dtype=bool)
            present[self.present] = True
            member = np.zeros(len(self.x), dtype=bool)
            member[members] = True
            now = float(self.t[k])
            self.realism.exchange(k, self.xm, member, present, now)
            first = leaving[0] if leaving else None
            return self.cells.received(
                members, self.xm, self.W, self.realism.network, now, first, targets
            )
        regions = self.settings.avoidance == "regions" and bool(leaving)
        members = [
            i for i in self.present if in_tessellation(self.mode(i), self.inside[i] and not regions)
        ]
        return self.cells.shared(members, self.xm, self.W, leaving, targets, regions)

    def joining_neighbourhoods(self) -> dict[int, Neighbourhood]:
        """The joining agents' cells (``ControllerSettings.joining``)."""
        joining, others = joining_agents({i: self.mode(i) for i in self.present})
        return self.cells.joining(joining, others, self.xm, self.W)

    def mode(self, i: int) -> Mode:
        return self.controllers[i].mode

    # --- 4. control, 5. plant --------------------------------------------------------------
    def control(self, views: dict[int, Neighbourhood]) -> None:
        """Every present agent's QP (23), all solved in one call of the generated code."""
        t0 = time.perf_counter()
        present = self.present
        controllers = [self.controllers[i] for i in present]
        for i, c in zip(present, controllers, strict=True):
            view = views.get(i) if uses_neighbourhood(c.mode) else None
            c.prepare(self.xm[i], view)
        qp = self.qp
        status = qp.solve(np.asarray(present))
        self.rec.qps(qp.params[present], present, controllers)
        commands = [
            c.finish(c.solver.solution(status[j], qp.z[j], qp.y[j], qp.info[j]))
            for j, c in enumerate(controllers)
        ]
        centers = cell_centers(views, self.controllers)
        self.rec.controls(present, controllers, commands, centers, self.x)
        self.rec.phase["qp"] += time.perf_counter() - t0

    def onboard_control(self, k: int) -> None:
        """Steps 2-4 by the C agents: two foreign calls for the whole swarm, and one that
        writes their outputs into the records (``Account``)."""
        t0, c0 = time.perf_counter(), self.onboard.c_time
        present, agents, now, deliver = self.present, self._agents, float(self.t[k]), None
        if self.realism.network is not None:
            types = self.onboard.types["message"]
            deliver = network_delivery(
                self.realism, self.rec, self.xm, present, self.W, now, self.settings, types
            )
        xm = self.xm[self.rows]
        _, outs = self.onboard.sample(now, xm, agents, self.W, self.altitude, deliver, copy=False)
        self.account(present, agents, outs, self.onboard, self.W)
        inside = self.onboard.c_time - c0
        self.rec.phase["agents"] += inside
        self.rec.phase["qp"] += time.perf_counter() - t0 - inside

    def integrate(self, k: int) -> None:
        """Move the plant to ``t_{k+1}`` in one call of the generated code, which watches the
        closest approach and the largest ``|state|`` at every sub-step."""
        t0 = time.perf_counter()
        present, rec = self.present, self.rec
        step = self._plant_step
        if step is None:
            h, tau = self.params.Ts / self.substeps, self.scenario.realism.rotor_tau
            disturbed = self.realism.rotor is not None
            step = self._plant_step = PlantStep(
                self.plant, self.rows, self.x, rec.peak, self.eta, h, self.substeps, disturbed, tau
            )
        if step.disturbed:
            disturbance = self.realism.plant_inputs(k, present, self.params.hover_input())
            step.rotor[:], step.accel[:] = disturbance["rotor"], disturbance["accel"]
        bad = step.advance(rec.rec["u"][k, self.rows], rec.closest[0])
        if step.disturbed:  # the applied rotor inputs at t_{k+1}
            self.realism.plant_moved(k, present, step.rotor)
        if bad >= 0:
            raise SimulationError(
                f"the state of agent {present[bad] + 1} diverged between t = {self.t[k]:g} s "
                f"and {self.t[k + 1]:g} s"
            )
        d, s, a, b = step.closest
        if a >= 0:
            t = float(self.t[k] + s * self.params.Ts / self.substeps)
            rec.closest = (float(d), t, (present[int(a)], present[int(b)]))
        rec.phase["integrate"] += time.perf_counter() - t0

    def settled(self, k: int) -> bool:
        """Every scheduled event is past and every present agent is LEFT or in DEPLOY at
        rest on its Chebyshev center: the rest criteria of ``uavmpc.sim.metrics``, with
        their tolerances and, under random excitation, their window (``rest_window``)."""
        if k < self.last_event:
            return False
        return self.rec.at_rest(k, CONVERGENCE_TOL, FIXED_POINT_SPEED, self.rest_samples)

    def run(self, progress: Callable[[int], None] | None, settle: float | None) -> Trajectory:
        start = time.perf_counter()
        last, streak = len(self.t) - 1, 0
        for k in range(len(self.t)):
            self.step(k)
            streak = streak + 1 if settle is not None and self.settled(k) else 0
            if settle is not None and (streak - 1) * self.params.Ts >= settle - 1e-9:
                self.rec.truncate(k + 1)
                if self.scenario.realism.enabled:
                    self.realism.truncate(k + 1)
                break
            if k < last:
                self.integrate(k)
            if progress is not None:
                progress(1)
        return self.trajectory(time.perf_counter() - start)

    def trajectory(self, wall_time: float) -> Trajectory:
        realism = RealismRecord(**self.realism.rec) if self.scenario.realism.enabled else None
        return self.rec.trajectory(self.scenario, self.library.design, wall_time, realism)


def simulate(
    scenario: Scenario,
    *,
    progress: Callable[[int], None] | None = None,
    library: SolverLibrary | None = None,
    record: bool = False,
    settle: float | None = None,
    onboard: bool | None = None,
) -> Trajectory:
    """Run ``scenario`` (Section V).

    Parameters
    ----------
    scenario : Scenario
    progress : callable, optional
        Called with 1 after every sample (e.g. ``tqdm.update``).
    library : SolverLibrary, optional
        Generated solvers; default the packaged ones. Its model is the plant's.
    record : bool
        Keep every QP and LP instance solved (``Trajectory.recorded``).
    settle : float, optional
        Stop early once the swarm has been settled for ``settle`` seconds: every event past,
        every agent LEFT or at rest within ``CONVERGENCE_TOL`` of its Chebyshev center, by
        the rest criteria of ``check_success`` (under sensor noise or gusts, their means
        over ``metrics.REST_WINDOW``; for campaigns; a late re-organisation after that is
        not seen).
    onboard : bool, optional
        Whether the agents are the generated C agent (``uavmpc.agent.onboard``) or the Python
        one (``uavmpc.agent.controller``); default: the C agent wherever it has the
        scenario's settings in scope (:func:`~uavmpc.sim.onboard.onboard_scope`). Both fly
        the same trajectories.

    Returns
    -------
    Trajectory
    """
    if settle is not None and not settle >= 0:
        raise ValueError(f"settle must be a number of seconds >= 0, got {settle!r}")
    return _Run(scenario, _library(scenario, library), record, onboard).run(progress, settle)


def _library(scenario: Scenario, library: SolverLibrary | None) -> SolverLibrary:
    """The generated solvers of the scenario's controller design (or ``library``, which
    must be of that design)."""
    design = scenario.controller_settings.design
    if library is None:
        return load_library(design=design)
    if library.design.name != design:
        raise ValueError(
            f"the scenario's controller design is {design!r} but the library in "
            f"{library.src} was generated for the {library.design.name!r} design"
        )
    return library


def n_samples(scenario: Scenario, library: SolverLibrary | None = None) -> int:
    """Number of samples a run of ``scenario`` records (for a progress bar)."""
    Ts = _library(scenario, library).design.params.Ts
    return int(np.ceil(scenario.duration / Ts - 1e-9)) + 1
