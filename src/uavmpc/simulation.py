"""The swarm simulator of Section V.

The plant is the nonlinear model of eqs. (3)-(14), integrated with fixed-step RK4,
``substeps`` steps per sampling period ``Ts``, for all present agents at once in generated
C (``uavmpc.plant.Plant``, built from the formula of ``uavmpc.model.dynamics``). The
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
   regions, ``uavmpc.regions``);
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

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from uavmpc.agent.cells import coincident, receiver_sites, tessellate, tessellate_views
from uavmpc.controllers import (
    SLACK_NAMES,
    AgentController,
    Command,
    Fallback,
    Leaving,
    Mode,
    Neighbourhood,
    in_tessellation,
    slack_activations,
    uses_cell,
)
from uavmpc.geometry import Tessellation, Workspace
from uavmpc.metrics import CONVERGENCE_TOL, FIXED_POINT_SPEED
from uavmpc.model import NU, NX, hover_state
from uavmpc.native import QpBatch, SolverLibrary, load_library
from uavmpc.plant import Plant
from uavmpc.realism import Network, RealismRecord, Sensors, Wind
from uavmpc.regions import Corridors, safety_regions
from uavmpc.scenarios import AgentSpec, FaultSpec, Scenario
from uavmpc.solvers import LpStatus, MpcSolver, chebyshev_centers
from uavmpc.trajectory import Event, RecordedInstances, Trajectory


class SimulationError(RuntimeError):
    """The simulation cannot go on (e.g. a state diverged)."""


def closest_pair(positions: np.ndarray) -> tuple[float, int, int]:
    """Smallest distance between two of ``positions`` (n, 2) and the pair; inf if n < 2."""
    n = len(positions)
    if n < 2:
        return np.inf, -1, -1
    i, j = np.triu_indices(n, 1)
    d = np.linalg.norm(positions[i] - positions[j], axis=-1)
    m = int(np.argmin(d))
    return float(d[m]), int(i[m]), int(j[m])


class _Run:
    """The state of one simulation while it runs (see the module docstring for a step)."""

    def __init__(self, scenario: Scenario, library: SolverLibrary, record: bool) -> None:
        self.scenario = sc = scenario
        self.library = library
        self.params = p = library.design.params
        self.plant = Plant(library)
        self.qp = QpBatch(len(scenario.agents), library)
        self.W = sc.workspace
        self.settings = sc.controller_settings
        n_steps = int(np.ceil(sc.duration / p.Ts - 1e-9))
        self.t = np.round(np.arange(n_steps + 1) * p.Ts, 9)
        T, N = len(self.t), len(sc.agents)
        full = np.full
        self.rec = {
            "x": full((T, N, NX), np.nan),
            "u": full((T, N, NU), np.nan),
            "u_bar": full((T, N, NU), np.nan),
            "target": full((T, N, 2), np.nan),
            "cell_center": full((T, N, 2), np.nan),
            "mode": full((T, N), -1, dtype=np.int8),
        }
        self.x = full((N, NX), np.nan)
        self.eta = np.ones((N, NU))
        self.controllers: list[AgentController | None] = [None] * N
        self.inside = np.zeros(N, dtype=bool)
        self.fault_order: list[int] = []
        self.events: list[Event] = []
        self.qp_times: list[float] = []
        self.lp_times: list[float] = []
        self.qp_failures = np.zeros(N, dtype=int)
        self.fallbacks = np.zeros((N, len(Fallback)), dtype=int)
        self.slack_counts = np.zeros((N, len(SLACK_NAMES)), dtype=int)
        self.lp_failures = 0
        self.closest: tuple[float, float, tuple[int, int]] = (np.inf, np.nan, (-1, -1))
        self.peak = full((N, NX), np.nan)
        self.phase = dict.fromkeys(("events_modes", "geometry", "lp", "qp", "integrate"), 0.0)
        self.join_step = [self._step_of(a.join_time) for a in sc.agents]
        self.fault_step = [self._step_of(f.time) for f in sc.faults]
        self.recording: dict[str, list] | None = (
            {f.name: [] for f in dataclasses.fields(RecordedInstances)} if record else None
        )
        self.init_realism()

    def _step_of(self, when: float) -> int:
        return int(np.ceil(when / self.params.Ts - 1e-9))

    def log(self, k: int, agent: int, kind: str, detail: str) -> None:
        self.events.append(Event(float(self.t[k]), agent, kind, detail))

    @property
    def present(self) -> list[int]:
        return [i for i, c in enumerate(self.controllers) if c is not None]

    # --- 1. events, 2. modes ---------------------------------------------------------------
    def move_workspace(self, k: int) -> None:
        """W(t_k) of a time-varying workspace and the flight altitude at t_k, for every
        agent from sample k on."""
        W = self.scenario.workspace_at(float(self.t[k]))
        z = self.scenario.altitude_at(float(self.t[k]))
        for c in self.controllers:
            if c is not None:
                c.workspace, c.altitude = W, z
        self.W = W

    def apply_events(self, k: int) -> bool:
        """Joins and faults of sample k; returns whether an agent joined."""
        joined = False
        for i, spec in enumerate(self.scenario.agents):
            if self.join_step[i] == k:
                self.join(k, i, spec)
                joined = True
        for f, fault in enumerate(self.scenario.faults):
            if self.fault_step[f] == k:
                self.inject(k, fault)
        return joined

    def join(self, k: int, i: int, spec: AgentSpec) -> None:
        self.x[i] = hover_state(np.asarray(spec.position), self.params)
        self.x[i, 6:8] = spec.velocity
        self.inside[i] = bool(self.W.contains(self.x[i, :2], tol=0.0))
        mode = Mode.DEPLOY if self.inside[i] else Mode.INCOMING
        solver = MpcSolver(batch=self.qp, slot=i)
        self.controllers[i] = AgentController(solver, self.W, self.settings, mode)
        self.controllers[i].altitude = self.scenario.altitude_at(float(self.t[k]))
        where = "inside" if self.inside[i] else "outside"
        self.log(k, i, "join", f"at ({spec.position[0]:g}, {spec.position[1]:g}), {where} W")

    def inject(self, k: int, fault: FaultSpec) -> None:
        i = fault.agent  # present: Scenario checks that a fault comes after the join
        self.eta[i, fault.rotor] = fault.effectiveness
        target = [self.x[i, a] if c is None else c for a, c in enumerate(fault.exit_target)]
        self.controllers[i].fail(self.eta[i].copy(), np.asarray(target))
        self.fault_order.append(i)
        detail = (
            f"rotor {fault.rotor + 1} effectiveness {fault.effectiveness:g}; "
            f"exit target ({target[0]:.2f}, {target[1]:.2f})"
        )
        self.log(k, i, "fault", detail)

    def update_modes(self, k: int) -> None:
        present = self.present
        inside = self.W.contains(self.x[present, :2], tol=0.0)
        for i, now in zip(present, inside, strict=True):
            if now != self.inside[i]:
                self.log(k, i, "enter_w" if now else "exit_w", "")
            self.inside[i] = now
        avoiding = bool(self.leaving_agents())
        for i in present:
            c = self.controllers[i]
            before = c.mode
            if c.update_mode(self.x[i, :2], bool(self.inside[i]), avoiding) != before:
                self.log(k, i, "mode", f"{before.name} -> {c.mode.name}")

    def leaving_agents(self) -> list[int]:
        """The faulty agents inside W, in the order they failed."""
        return [
            i
            for i in self.fault_order
            if self.controllers[i].mode == Mode.OUTGOING and self.inside[i]
        ]

    def leaving_agent(self) -> int | None:
        """The faulty agent inside W that failed first, if any."""
        leaving = self.leaving_agents()
        return leaving[0] if leaving else None

    # --- realism (uavmpc.realism) ----------------------------------------------------------
    def init_realism(self) -> None:
        """The realism models the scenario switches on; ``xm`` is what the agents measure."""
        r, seed, N, T = self.scenario.realism, self.scenario.seed, len(self.x), len(self.t)
        self.xm = self.x  # the truth (the same array) without sensor noise
        self.sensors = Sensors(r, seed) if r.sensor_noise else None
        self.network = None
        if r.network:
            self.network = Network(N, r.delay_steps(self.params.Ts), r.packet_loss, seed)
        self.wind = Wind(r, N, self.params.Ts, seed) if r.wind else None
        self.rotor = np.full((N, NU), np.nan) if r.disturbed_plant else None
        self.substeps = r.plant_substeps(self.params.Ts, self.scenario.substeps)
        shapes = {
            "measured": ((T, N, NX), self.sensors),
            "rotor": ((T, N, NU), self.rotor),
            "wind": ((T, N, 2), self.wind),
            "seen": ((T, N, N, 2), self.network),
        }
        self.realism_rec = {
            k: np.full(s, np.nan) for k, (s, on) in shapes.items() if on is not None
        }
        if self.network is not None:
            self.realism_rec |= {k: np.zeros((T, N, N), bool) for k in ("attempted", "delivered")}

    def sense(self, k: int) -> None:
        """What every agent measures at sample k (sensor noise)."""
        if self.sensors is not None:
            self.xm = self.sensors.measure(self.x)
            self.realism_rec["measured"][k] = self.xm

    def received_neighbourhoods(self, k: int) -> dict[int, Neighbourhood]:
        """Every agent's own cell from the positions it received (delay, packet loss)."""
        N, present = len(self.x), np.zeros(len(self.x), dtype=bool)
        present[self.present] = True
        members = [
            i for i in self.present if in_tessellation(self.controllers[i].mode, self.inside[i])
        ]
        member = np.zeros(N, dtype=bool)
        member[members] = True
        net, rec = self.network, self.realism_rec
        rec["attempted"][k], rec["delivered"][k] = net.exchange(
            self.xm[:, :2], member, present, present, self.xm[:, 6:8], float(self.t[k])
        )
        # the flight design predicts each broadcast to the present; the paper's uses it as is
        predict = self.settings.design == "flight"

        def received(i: int, senders: np.ndarray) -> np.ndarray:
            if predict:
                return net.predicted(i, senders, float(self.t[k]))
            return net.position[i, senders]

        if not members:
            return {}
        regions = getattr(self.settings, "avoidance", "") == "regions"
        if regions and self.leaving_agent() is not None:
            raise SimulationError(
                "the 'regions' avoidance is not supported with realism.delay or "
                "realism.packet_loss (each agent's own view); use the barycenter avoidance"
            )

        def view(i: int) -> tuple[np.ndarray, np.ndarray]:
            senders = net.neighbours(i)
            senders = senders[senders != i]
            return senders, received(i, senders)

        def leaving_position(i: int, j: int) -> np.ndarray:
            # the alarm is reliable; the position is the last one received, if any
            return received(i, np.array([j]))[0] if net.known[i, j] else self.xm[j, :2]

        return self.own_neighbourhoods(k, members, view, leaving_position)

    def own_neighbourhoods(
        self,
        k: int,
        members: list[int],
        view: Callable[[int], tuple[np.ndarray, np.ndarray]],
        leaving_position: Callable[[int, int], np.ndarray],
    ) -> dict[int, Neighbourhood]:
        """Each member's cell in the tessellation of its own view of the others: ``view(i)``
        gives the agents i takes for members and their positions, ``leaving_position(i, j)``
        where i takes the leaving agent j to be if it is not among them. The sites are made
        safe by ``agent.cells.receiver_sites``; all the tessellations are one call of the
        generated code (``agent.cells.tessellate_views``), all the LPs another."""
        t0 = time.perf_counter()
        senders, received = zip(*(view(i) for i in members), strict=True)
        local = receiver_sites(members, self.xm[members, :2], senders, received, self.W)
        tessellations = tessellate_views([sites for _, sites, _ in local], self.W, self.library)
        own = [t.cell(index) for t, (_, _, index) in zip(tessellations, local, strict=True)]
        cells = Tessellation.from_cells(own, self.library.dims["max_faces"])
        if "seen" in self.realism_rec:
            for i, (agents, sites, _) in zip(members, local, strict=True):
                self.realism_rec["seen"][k, i, agents] = sites
        t1 = time.perf_counter()
        self.phase["geometry"] += t1 - t0
        centers = self.chebyshev(k, members, cells)
        dt = time.perf_counter() - t1
        self.phase["lp"] += dt
        self.lp_times.extend([dt / len(members)] * len(members))
        leaving, views = self.leaving_agent(), {}
        for n, i in enumerate(members):
            (agents, positions, index), broadcast = local[n], None
            if leaving is not None:
                hit = np.flatnonzero(agents == leaving)
                if hit.size:
                    j = int(hit[0])
                else:  # not among its sites: an extra row, in no cell
                    p = self.W.closest_point(leaving_position(i, leaving))
                    positions, j = np.vstack([positions, p]), len(positions)
                target = self.controllers[leaving].exit_target
                broadcast = Leaving(j, positions[j], target)
            views[i] = Neighbourhood(index, positions, tessellations[n], centers[n], broadcast)
        return views

    def realism_record(self) -> RealismRecord | None:
        if not self.scenario.realism.enabled:
            return None
        return RealismRecord(**self.realism_rec)

    # --- 3. geometry -----------------------------------------------------------------------
    def neighbourhoods(self, k: int) -> dict[int, Neighbourhood]:
        """What each agent with a cell knows: its cell among all of them in W, or, with the
        ``"regions"`` avoidance while faulty agents are inside W, its safety region in its
        working region (``uavmpc.regions``), the faulty agents then in no tessellation."""
        if self.network is not None:
            return self.received_neighbourhoods(k)
        leaving = self.leaving_agents()
        regions = self.settings.avoidance == "regions" and bool(leaving)
        members = [
            i
            for i in self.present
            if in_tessellation(self.controllers[i].mode, self.inside[i] and not regions)
        ]
        if not members:
            return {}
        t0 = time.perf_counter()
        positions = self.W.closest_point(self.xm[members, :2])
        beyond = coincident(positions, self.W) and not coincident(self.xm[members, :2], self.W)
        if beyond and not regions:  # distinct agents projected onto one point of W's border
            ids = np.asarray(members)
            return self.own_neighbourhoods(
                k,
                members,
                lambda i: (ids[ids != i], self.xm[ids[ids != i], :2]),
                lambda i, j: self.xm[j, :2],
            )
        if regions:
            targets = [self.controllers[j].exit_target for j in leaving]
            corridors = Corridors.through(self.xm[leaving, :2], targets, self.settings.corridor)
            found = safety_regions(positions, self.W, corridors, self.library)
            cells = found.cells
        else:
            cells = tessellate(positions, self.W, self.library)
        t1 = time.perf_counter()
        self.phase["geometry"] += t1 - t0
        centers = self.chebyshev(k, members, cells)
        dt = time.perf_counter() - t1
        self.phase["lp"] += dt
        self.lp_times.extend([dt / len(members)] * len(members))
        if regions:
            objectives = found.targets(positions, centers, self.settings.lam)
            edges = self.library.design.max_workspace_edges
            return {
                i: Neighbourhood(
                    n,
                    positions,
                    cells,
                    centers[n],
                    None,
                    objectives[n],
                    found.workspace(n, positions[n], self.W, edges),
                )
                for n, i in enumerate(members)
            }
        broadcast = None
        if leaving:
            j = members.index(leaving[0])
            broadcast = Leaving(j, positions[j], self.controllers[leaving[0]].exit_target)
        return {
            i: Neighbourhood(n, positions, cells, centers[n], broadcast)
            for n, i in enumerate(members)
        }

    def joining_neighbourhoods(self, k: int) -> dict[int, Neighbourhood]:
        """With ``joining = "cells"``: each joining agent's cell among the joining agents
        and every other present agent not yet LEFT, in a box 5 m around W and all of them,
        buffered by half the safety distance on the faces it shares with another agent
        (its terminal set, ``ControllerSettings.joining``)."""
        joining = [i for i in self.present if self.controllers[i].mode == Mode.INCOMING]
        if self.settings.joining != "cells" or not joining:
            return {}
        t0 = time.perf_counter()
        sites = joining + [
            i for i in self.present if i not in joining and self.controllers[i].mode != Mode.LEFT
        ]
        positions = self.xm[sites, :2]
        corners = np.vstack([positions, self.W.vertices])
        lo, hi = corners.min(axis=0) - 5.0, corners.max(axis=0) + 5.0
        box = Workspace.from_vertices([lo, [hi[0], lo[1]], hi, [lo[0], hi[1]]])
        cells = tessellate(positions, box, self.library)
        self.phase["geometry"] += time.perf_counter() - t0
        n = len(joining)
        # buffered: the faces shared with another agent move in by half the safety distance
        shared = (cells.face_owner[:n] >= 0) & (
            np.arange(cells.theta.shape[1]) < cells.nfaces[:n, None]
        )
        theta = cells.theta[:n] - np.where(shared, 0.5 * self.scenario.safety_distance, 0.0)
        sub = Tessellation(
            cells.H[:n], theta, cells.vertices[:n], cells.face_owner[:n], cells.nfaces[:n]
        )
        centers = self.chebyshev(k, joining, sub)
        return {
            i: Neighbourhood(j, positions, sub, centers[j], None) for j, i in enumerate(joining)
        }

    def chebyshev(self, k: int, members: list[int], cells: Tessellation) -> np.ndarray:
        """The Chebyshev centers (21) of all cells; a failed LP falls back to the mean of the
        cell's vertices (logged)."""
        centers, _, status = chebyshev_centers(cells.H, cells.theta, cells.nfaces, self.library)
        if self.recording is not None:
            self.remember(lp_H=cells.H, lp_theta=cells.theta, lp_nfaces=cells.nfaces)
        for n in np.flatnonzero(status != LpStatus.OPTIMAL):
            self.lp_failures += 1
            detail = f"{LpStatus(status[n]).name}; using the mean of the cell's vertices"
            self.log(k, members[n], "lp_failure", detail)
            centers[n] = cells.vertices[n, : cells.nfaces[n]].mean(axis=0)
        return centers

    # --- 4. control, 5. plant --------------------------------------------------------------
    def control(self, k: int, views: dict[int, Neighbourhood]) -> None:
        """Every present agent's QP (23), all solved in one call of the generated code."""
        t0 = time.perf_counter()
        present = self.present
        controllers = [self.controllers[i] for i in present]
        for i, c in zip(present, controllers, strict=True):
            c.prepare(
                self.xm[i], views.get(i) if uses_cell(c.mode) or c.mode == Mode.INCOMING else None
            )
        qp = self.qp
        status = qp.solve(np.asarray(present))
        if self.recording is not None:
            self.remember(
                qp_params=qp.params[present],
                qp_agent=present,
                qp_step=[k] * len(present),
                qp_mode=[c.mode for c in controllers],
                qp_effectiveness=[c.effectiveness for c in controllers],
            )
        commands = [
            c.finish(c.solver.solution(status[j], qp.z[j], qp.y[j], qp.info[j]))
            for j, c in enumerate(controllers)
        ]
        for i, cmd in zip(present, commands, strict=True):
            self.account(k, i, cmd)
        rec = self.rec
        u_bar = np.array([c.hover_input for c in controllers])
        rec["u_bar"][k, present] = u_bar
        rec["u"][k, present] = u_bar + np.array([cmd.u_tilde for cmd in commands])
        rec["target"][k, present] = np.array([cmd.target for cmd in commands])
        rec["mode"][k, present] = [c.mode for c in controllers]
        for i, view in views.items():
            if uses_cell(self.controllers[i].mode):
                rec["cell_center"][k, i] = view.center
        rec["x"][k, present] = self.x[present]
        self.phase["qp"] += time.perf_counter() - t0

    def remember(self, **arrays) -> None:
        for name, a in arrays.items():
            self.recording[name].append(np.array(a))

    def recorded(self) -> RecordedInstances | None:
        if self.recording is None:
            return None
        m = self.library.dims["max_faces"]
        empty = {"lp_H": (0, m, 2), "lp_theta": (0, m), "lp_nfaces": (0,)}
        return RecordedInstances(
            **{
                name: np.concatenate(parts) if parts else np.zeros(empty.get(name, (0,)))
                for name, parts in self.recording.items()
            }
        )

    def account(self, k: int, i: int, cmd: Command) -> None:
        self.qp_times.append(cmd.solve_time)
        self.slack_counts[i] += slack_activations(cmd)
        if cmd.fallback is not None:
            self.qp_failures[i] += 1
            self.fallbacks[i, cmd.fallback] += 1
            detail = f"QP {cmd.status.name}; applied {cmd.fallback.name.lower()}"
            self.log(k, i, "qp_failure", detail)

    def integrate(self, k: int) -> None:
        """Move the plant to ``t_{k+1}`` in one call of the generated code, which watches the
        closest approach and the largest ``|state|`` at every sub-step."""
        t0 = time.perf_counter()
        present = self.present
        x, peak = self.x[present], self.peak[present]  # fancy indexing: contiguous copies
        h = self.params.Ts / self.substeps
        closest = np.array([self.closest[0], 0.0, -1.0, -1.0])
        disturbance = {}
        if self.rotor is not None:  # the disturbed plant: rotor lag and/or wind
            fresh = np.asarray(present)[np.isnan(self.rotor[present, 0])]
            self.rotor[fresh] = self.params.hover_input()  # joined hovering
            rotor, rec = self.rotor[present], self.realism_rec
            rec["rotor"][k, present] = rotor
            accel = np.zeros((len(present), 2))
            if self.wind is not None:
                rec["wind"][k] = self.wind.sample()
                accel = rec["wind"][k, present]
            rotor_tau = self.scenario.realism.rotor_tau
            disturbance = {"rotor": rotor, "accel": accel, "rotor_tau": rotor_tau}
        bad = self.plant.advance(
            x,
            self.rec["u"][k, present],
            self.eta[present],
            h,
            self.substeps,
            peak,
            closest,
            **disturbance,
        )
        if self.rotor is not None:
            self.rotor[present] = disturbance["rotor"]
            self.realism_rec["rotor"][k + 1, present] = disturbance["rotor"]
        if bad >= 0:
            raise SimulationError(
                f"the state of agent {present[bad] + 1} diverged between t = {self.t[k]:g} s "
                f"and {self.t[k + 1]:g} s"
            )
        self.x[present], self.peak[present] = x, peak
        if closest[2] >= 0:
            a, b = int(closest[2]), int(closest[3])
            self.closest = (
                float(closest[0]),
                float(self.t[k] + closest[1] * h),
                (present[a], present[b]),
            )
        self.phase["integrate"] += time.perf_counter() - t0

    def watch(self, t: float, agents: list[int], positions: np.ndarray) -> None:
        """Keep the closest approach of two present agents seen so far."""
        d, a, b = closest_pair(positions)
        if d < self.closest[0]:
            self.closest = (d, float(t), (agents[a], agents[b]))

    def truncate(self, T: int) -> None:
        """Keep the first T samples (a run stopped early)."""
        self.t = self.t[:T]
        self.rec = {name: a[:T] for name, a in self.rec.items()}
        if self.scenario.realism.enabled:
            self.realism_rec = {
                name: a[:T] if isinstance(a, np.ndarray) and len(a) > T else a
                for name, a in self.realism_rec.items()
            }

    def settled(self, k: int) -> bool:
        """Every scheduled event is past and every present agent is LEFT or in DEPLOY at
        rest on its Chebyshev center (the tolerances of ``uavmpc.metrics``)."""
        if k < max(self.join_step + self.fault_step, default=0):
            return False
        mode = self.rec["mode"][k]
        deploy = mode == Mode.DEPLOY
        if np.any((mode >= 0) & ~deploy & (mode != Mode.LEFT)):
            return False
        x = self.rec["x"][k, deploy]
        gap = np.linalg.norm(x[:, :2] - self.rec["cell_center"][k, deploy], axis=1)
        speed = np.linalg.norm(x[:, 6:9], axis=1)
        return bool(np.all(gap <= CONVERGENCE_TOL) and np.all(speed <= FIXED_POINT_SPEED))

    def run(self, progress: Callable[[int], None] | None, settle: float | None) -> Trajectory:
        start = time.perf_counter()
        last, streak = len(self.t) - 1, 0
        for k in range(len(self.t)):
            t0 = time.perf_counter()
            self.move_workspace(k)
            if self.apply_events(k):  # otherwise the last sub-step saw these positions
                self.watch(self.t[k], self.present, self.x[self.present, :2])
            self.update_modes(k)
            self.sense(k)
            self.phase["events_modes"] += time.perf_counter() - t0
            try:
                self.control(k, self.neighbourhoods(k) | self.joining_neighbourhoods(k))
            except ValueError as err:  # e.g. agents at one point, a cell beyond max_faces
                raise SimulationError(f"at t = {self.t[k]:g} s: {err}") from err
            streak = streak + 1 if settle is not None and self.settled(k) else 0
            if settle is not None and (streak - 1) * self.params.Ts >= settle - 1e-9:
                self.truncate(k + 1)
                break
            if k < last:
                self.integrate(k)
            if progress is not None:
                progress(1)
        d = self.library.design
        return Trajectory(
            scenario=self.scenario,
            params=self.params,
            input_bound=d.input_bound,
            state_bounds=np.asarray(d.state_bounds, dtype=float),
            t=self.t,
            active=self.rec["mode"] >= 0,
            events=tuple(self.events),
            qp_times=np.asarray(self.qp_times),
            lp_times=np.asarray(self.lp_times),
            qp_failures=self.qp_failures,
            fallbacks=self.fallbacks,
            slack_counts=self.slack_counts,
            lp_failures=self.lp_failures,
            closest=self.closest,
            peak=self.peak,
            phase_times=dict(self.phase),
            wall_time=time.perf_counter() - start,
            recorded=self.recorded(),
            realism=self.realism_record(),
            **self.rec,
        )


def simulate(
    scenario: Scenario,
    *,
    progress: Callable[[int], None] | None = None,
    library: SolverLibrary | None = None,
    record: bool = False,
    settle: float | None = None,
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
        every agent LEFT or at rest within ``CONVERGENCE_TOL`` of its Chebyshev center
        (for campaigns; a late re-organisation after that is not seen).

    Returns
    -------
    Trajectory
    """
    if settle is not None and not settle >= 0:
        raise ValueError(f"settle must be a number of seconds >= 0, got {settle!r}")
    return _Run(scenario, _library(scenario, library), record).run(progress, settle)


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
