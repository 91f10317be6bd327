"""The swarm simulator of Section V.

The plant is the nonlinear model of eqs. (3)-(14), integrated with fixed-step RK4,
``substeps`` steps per sampling period ``Ts``, for all present agents at once in generated
C (``uavmpc.sim.plant.Plant``, built from the formula of ``uavmpc.model.dynamics``). The
inputs are held over ``Ts`` (zero-order hold). At every sample ``t_k = k Ts``, in this order:

0. a time-varying workspace (``Scenario.workspace_schedule``) takes its shape ``W(t_k)``,
   used by every agent until the next sample (the QP assumes it constant over its horizon);
1. scheduled events: agents join (present from then on), rotor faults hit the plant and
   the faulty agent's controller at once (perfect diagnosis, as in the paper), a silent
   agent drops out of the run (it neither broadcasts nor flies on: crashed, or landed below
   the formation), a lost link cuts an agent off (it neither hears nor is heard) until it
   comes back; an event time that is not a sample instant takes effect at the next sample
   (and the run covers ``ceil(duration / Ts)`` periods);
2. every agent checks its measurement, switches its own modes and broadcasts; the network
   delivers (``uavmpc.sim.network``); each agent merges what reached it into its neighbour
   table and knows from it whether to avoid a faulty agent (IV-B);
3. the Voronoi cells (19) of the agents in the tessellation, and one Chebyshev LP (21)
   per cell, all in one call of the generated code each (with the ``"regions"`` avoidance
   while faulty agents are inside W: the cooperating agents' cells cut by their working
   regions, ``uavmpc.agent.regions``);
4. one QP (23) per present agent (``AgentController.prepare``), all solved in one call of
   the generated code (each agent keeps its own solver workspace and warm start);
5. the plant moves to ``t_{k+1}`` (except after the last sample).

Steps 2-4 are the onboard C agents' (``uavmpc.sim.onboard.OnboardAgents``) or the Python
agents' (``uavmpc.sim.python_agents.PythonAgents``, the reference). Where every agent hears
every other at once the Python agents' tessellation is computed once for all, which gives
every agent the cell it would compute from its table. A formation agent that its soft W
constraint let drift a little outside W takes part with its projection onto W; if two such
projections coincide (two agents pushed beyond one corner), each of the two computes its
cell without the other (``agent.cells.receiver_sites``) instead of the run stopping (agents
that do coincide still stop it).

``Scenario.realism`` (``uavmpc.realism``, all off by default) adds: first-order rotors and
wind in the plant (step 5, the generated ``uavmpc_plant_advance_disturbed``); sensor noise
and glitches on what every agent measures, controls from and broadcasts (drawn before
step 2); delayed and lost broadcasts, with which every agent computes its own cell from what
it received (step 3, instead of the one shared tessellation, which is exact only when all
agents see the same positions). With every option off the run is the paper's, bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from uavmpc.agent.settings import ENTER_TOL, Mode
from uavmpc.design import MpcDesign
from uavmpc.model import NU, NX, hover_state
from uavmpc.native import SolverLibrary
from uavmpc.scenarios import FaultSpec, Scenario
from uavmpc.sim.disturbances import Disturbances
from uavmpc.sim.metrics import (
    CONVERGENCE_TOL,
    FIXED_POINT_SPEED,
    scenario_rest_window,
    window_samples,
)
from uavmpc.sim.network import Deliveries
from uavmpc.sim.onboard import OnboardAgents, onboard_swarm
from uavmpc.sim.plant import Plant, PlantStep
from uavmpc.sim.python_agents import PythonAgents
from uavmpc.sim.recording import Recorder
from uavmpc.trajectory import RealismRecord, Trajectory

if TYPE_CHECKING:
    from uavmpc.sim.rotorpy_plant import RotorPyStep
from uavmpc.trees import library_for
from uavmpc.tuning import warn_if_unstable


class SimulationError(RuntimeError):
    """The simulation cannot go on (e.g. a state diverged)."""


class _Run:
    """One simulation while it runs: the loop of Section V (:meth:`step`, the module
    docstring), over the agents (``agents``: the onboard C agents or the Python ones), the
    network, the plant, the realism models and the records."""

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
        N = len(sc.agents)
        if N > (limit := library.dims["max_agents"]):
            raise ValueError(
                f"the scenario has {N} agents, but the generated tree {library.src} takes "
                f"{limit} at most (the onboard agent's neighbour table); run "
                f"`uavmpc-codegen --max-agents {N}`"
            )
        warn_if_unstable(library.design, sc.plant_motor_lag)
        rotorpy = sc.plant.simulates_rotors  # else the generated plant of the truth
        self.plant = None if rotorpy else Plant(plant_library(sc, library))
        self._rotorpy: RotorPyStep | None = None  # one per run: it keeps rotors and gusts
        self.W = sc.workspace
        self.altitude: float | None = None  # in effect at the last sample (None: z_bar)
        self.settings = sc.controller_settings
        n_steps = int(np.ceil(sc.duration / p.Ts - 1e-9))
        t = np.round(np.arange(n_steps + 1) * p.Ts, 9)
        self.x = np.full((N, NX), np.nan)
        self.xm = self.x  # what the agents measure: the truth (the same array) without noise
        self.eta = np.ones((N, NU))
        self.controllers: list = [None] * N
        self._present: list[int] = []
        self.agents: list = []  # the present agents' controllers
        self.rows: slice | np.ndarray = slice(0, 0)  # of the present agents (_joined)
        self.design = library.design
        self.u_bar = np.full((N, self.design.nu), np.nan)  # every agent's hover input (eq. 15)
        self.rotor_states: np.ndarray | None = None  # the setpoint design's, builtin plant
        self.inside = np.zeros(N, dtype=bool)
        self.fault_order: list[int] = []
        self.events: dict[int, list[tuple[str, object]]] = {}  # sample -> its events
        for i, a in enumerate(sc.agents):
            self._schedule(a.join_time, "join", i)
        for f in sc.faults:
            self._schedule(f.time, f.kind, f)
            if f.kind == "lost_link":
                self._schedule(f.time + f.duration, "link_back", f)
        self.last_event = max(self.events, default=0)
        self.rest_samples = window_samples(scenario_rest_window(sc), p.Ts)
        self.realism = Disturbances(sc.plant_realism, sc.seed, N, len(t), p.Ts)
        self.deliveries = Deliveries(self.realism, N, self.settings.joining == "cells")
        self.substeps = sc.plant_substeps
        if self.design.setpoints:  # sub-steps: the vehicles' attitude-loop periods
            from uavmpc.sim.setpoint_plant import inner_periods

            self.substeps = inner_periods(p.Ts)
        seen = self.realism.rec.get("seen")
        self.rec = Recorder(t, N, record, library.dims["max_faces"], seen, self.design.nu)
        swarm = onboard_swarm(sc, library, onboard)
        self.swarm = PythonAgents(self) if swarm is None else OnboardAgents(self, swarm)
        self._plant_step: PlantStep | RotorPyStep | None = None

    def _schedule(self, when: float, kind: str, what: object) -> None:
        step = int(np.ceil(when / self.params.Ts - 1e-9))
        self.events.setdefault(step, []).append((kind, what))

    @property
    def t(self) -> np.ndarray:
        return self.rec.t

    @property
    def present(self) -> list[int]:
        """The agents in the run, in order (kept by :meth:`_arrange`)."""
        return self._present

    def step(self, k: int) -> None:
        """Sample k up to the commands (Section V; the module docstring's steps 0-4)."""
        t0 = time.perf_counter()
        self.rec.k = k
        self.move_workspace(k)
        if self.apply_events(k):  # otherwise the last sub-step saw these positions
            self.rec.watch(self.t[k], self.present, self.x[self.present, :2])
        self.sense(k)
        self.rec.phase["events_modes"] += time.perf_counter() - t0
        try:
            self.swarm.sample(k)
        except ValueError as err:  # e.g. agents at one point, a cell beyond max_faces
            raise SimulationError(f"at t = {self.t[k]:g} s: {err}") from err

    # --- 0. the workspace, 1. events --------------------------------------------------------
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
        """Joins, faults and links of sample k; returns whether an agent joined."""
        events = self.events.get(k, ())
        joining = [i for kind, i in events if kind == "join"]
        if joining:
            self.join(k, joining)
        for kind, f in events:
            if kind == "rotor":
                self.inject(f)
            elif kind == "silent":
                self.drop(f)
            elif kind in ("lost_link", "link_back"):
                self.deliveries.linked[f.agent] = kind == "link_back"
                detail = "neither hears nor is heard" if kind == "lost_link" else "hears again"
                self.rec.log(f.agent, kind, detail)
        return bool(joining)

    def join(self, k: int, joining: list[int]) -> None:
        """The agents ``joining`` at sample k, hovering where their specs say."""
        specs = [self.scenario.agents[i] for i in joining]
        new = np.asarray(joining)
        self.x[new] = hover_state(np.zeros(2), self.params)
        self.x[new, :2] = [s.position for s in specs]
        self.x[new, 6:8] = [s.velocity for s in specs]
        self.inside[new] = self.W.contains_finite(self.x[new, :2], ENTER_TOL)  # Scenario checked
        self.u_bar[new] = [self.design.hover_input(e) for e in self.eta[new]]
        altitude = self.scenario.altitude_at(float(self.t[k]))
        for i, spec in zip(joining, specs, strict=True):
            mode = Mode.DEPLOY if self.inside[i] else Mode.INCOMING
            self.controllers[i] = self.swarm.join(i, mode)
            self.controllers[i].altitude = altitude
            where = "inside" if self.inside[i] else "outside"
            self.rec.log(i, "join", f"at ({spec.position[0]:g}, {spec.position[1]:g}), {where} W")
        self._arrange(sorted([*self._present, *joining]))

    def drop(self, fault: FaultSpec) -> None:
        """A silent failure: the agent drops out of the run (and of the plant) at once."""
        i = fault.agent
        self.rec.log(i, "silent", "stops broadcasting; drops out")
        self.x[i] = np.nan
        self._arrange([j for j in self._present if j != i])

    def _arrange(self, present: list[int]) -> None:
        """What is kept per set of present agents: their rows (a slice while they are the
        first ones), their controllers, and the bound plant call (made again)."""
        self._present = present
        n = len(present)
        self.rows = slice(0, n) if present == list(range(n)) else np.asarray(present, dtype=int)
        self.agents = [self.controllers[i] for i in present]
        self._plant_step = None

    def inject(self, fault: FaultSpec) -> None:
        i = fault.agent  # present: Scenario checks that a fault comes after the join
        self.eta[i, fault.rotor] = fault.effectiveness
        self.u_bar[i] = self.design.hover_input(self.eta[i])
        target = [self.x[i, a] if c is None else c for a, c in enumerate(fault.exit_target)]
        self.controllers[i].fail(self.eta[i].copy(), np.asarray(target), float(self.t[self.rec.k]))
        self.fault_order.append(i)
        detail = (
            f"rotor {fault.rotor + 1} effectiveness {fault.effectiveness:g}; "
            f"exit target ({target[0]:.2f}, {target[1]:.2f})"
        )
        self.rec.log(i, "fault", detail)

    def sense(self, k: int) -> None:
        """What every agent measures at sample k (sensor noise and glitches)."""
        self.xm = self.realism.measure(k, self.x)

    # --- 5. the plant -------------------------------------------------------------------------
    def integrate(self, k: int) -> None:
        """Move the plant to ``t_{k+1}`` in one call of the generated code, which watches the
        closest approach and the largest ``|state|`` at every sub-step."""
        t0 = time.perf_counter()
        present, rec = self.present, self.rec
        step = self._plant_step
        if step is None:
            step = self._plant_step = self._engine_step()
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

    def _engine_step(self) -> PlantStep | RotorPyStep:
        """The plant's step for the present agents: the builtin plant's, made anew, or the
        run's RotorPy engine, moved onto them; for the setpoint design, one attitude-loop
        period of it inside the vehicles' attitude loop (``uavmpc.sim.setpoint_plant``)."""
        if not self.design.setpoints:
            return self._rotor_step(self.substeps)
        from uavmpc.sim.setpoint_plant import attitude_loop_step

        engine = self._rotor_step(1, self.scenario.plant_motor_lag or None)
        return attitude_loop_step(self, engine, self.scenario.plant_airframe, self.plant is None)

    def _rotor_step(self, substeps: int, lag: float | None = 0.0) -> PlantStep | RotorPyStep:
        """The rotor-level step of ``substeps`` sub-steps of ``Ts / self.substeps``; ``lag``
        None: the builtin plant's rotors lag with the simulated airframe's motors."""
        h, peak = self.params.Ts / self.substeps, self.rec.peak
        if self.plant is not None:
            tau = self.scenario.plant_realism.rotor_tau
            disturbed = self.realism.rotor is not None
            if lag is None:
                tau, disturbed = self.scenario.plant_airframe.motor_time_constant, True
            return PlantStep(self.plant, self.rows, self.x, peak, self.eta, h, substeps,
                             disturbed, tau)  # fmt: skip
        if self._rotorpy is None:
            from uavmpc.sim import rotorpy_plant  # RotorPy: imported only when it flies

            self._rotorpy = rotorpy_plant.scenario_step(
                self.scenario, self.rows, self.x, peak, self.eta, h, substeps, self.params.z_bar
            )
        else:
            self._rotorpy.set_rows(self.rows)
        return self._rotorpy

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
    """The generated solvers of the scenario's controller design for its airframe (or
    ``library``, which must be of that design and airframe)."""
    design = scenario.controller_settings.design
    if library is None:
        return library_for(scenario.mpc_design)
    if library.design.name != design:
        raise ValueError(
            f"the scenario's controller design is {design!r} but the library in "
            f"{library.src} was generated for the {library.design.name!r} design"
        )
    if library.design.params != scenario.mpc_design.params:
        raise ValueError(
            f"the scenario's airframe is {scenario.airframe.name!r} but the library in "
            f"{library.src} was generated for the {library.design.airframe!r} one"
        )
    return library


def plant_library(scenario: Scenario, library: SolverLibrary) -> SolverLibrary:
    """The generated plant of the scenario's simulated vehicle: the agents' ``library``
    when the ``[plant]`` changes nothing of the airframe's model, else the paper design's
    tree for the truth (generated into the cache on first use: ``uavmpc.trees``)."""
    truth = scenario.plant_airframe.params(library.design.params.Ts, library.design.params.z_bar)
    if truth == library.design.params:
        return library
    return library_for(MpcDesign.for_airframe(scenario.plant_airframe, params=truth))


def n_samples(scenario: Scenario, library: SolverLibrary | None = None) -> int:
    """Number of samples a run of ``scenario`` records (for a progress bar)."""
    Ts = _library(scenario, library).design.params.Ts
    return int(np.ceil(scenario.duration / Ts - 1e-9)) + 1
