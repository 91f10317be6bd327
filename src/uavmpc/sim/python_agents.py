"""The Python agents of a run (``uavmpc.agent.controller``: the reference the onboard C
agents are tested against), sample by sample as a decentralised swarm runs them
(:class:`PythonAgents`): each checks its own measurement (``AgentController.measure``),
switches its own modes and broadcasts; each hears what the network delivers; the faulty
agents inside W it knows of put it in ``AVOID``; then its neighbourhood, and all the QPs in
one call of the generated code.

Where every agent hears every other at once and nobody's measurement can be rejected (no
realism network, no silent or lost-link fault, no sensor glitch), each agent's cell is its
cell in the one shared tessellation of the broadcast positions (``Neighbourhoods.shared``),
which is what each would compute from its own table; else each keeps its own neighbour
table (``uavmpc.agent.neighbours``) and computes its own cell from it
(``Neighbourhoods.received``).
"""

from __future__ import annotations

import time

import numpy as np

from uavmpc.agent.controller import AgentController, in_tessellation, uses_cell
from uavmpc.agent.controller import uses_neighbourhood as reads_view
from uavmpc.agent.neighbourhood import Neighbourhoods, joining_agents
from uavmpc.agent.neighbours import ALONE, MESSAGE, NEIGHBOUR_LOST, NeighbourTables
from uavmpc.agent.settings import ENTER_TOL, Mode
from uavmpc.native import QpBatch
from uavmpc.scenarios import Scenario
from uavmpc.sim.recording import cell_centers
from uavmpc.solvers import MpcSolver


def needs_tables(scenario: Scenario) -> bool:
    """Whether an agent's knowledge of the others can differ from the shared tessellation's:
    a realism network, a silent or lost-link fault, a sensor glitch."""
    r = scenario.realism
    return r.network or r.glitches or any(f.kind != "rotor" for f in scenario.faults)


class PythonAgents:
    """The Python agents of one run (the module docstring).

    Parameters
    ----------
    run : uavmpc.sim.simulator._Run
        The run: its state, records, network and controllers.
    """

    def __init__(self, run) -> None:
        self.run = run
        sc, lib, n = run.scenario, run.library, len(run.scenario.agents)
        self.qp = QpBatch(n, lib)
        self.cells = Neighbourhoods(lib, run.settings, sc.safety_distance, run.rec)
        max_agents = lib.dims["max_agents"]
        self.tables = NeighbourTables(n, run.settings, max_agents) if needs_tables(sc) else None

    def join(self, i: int, mode: Mode) -> AgentController:
        solver = MpcSolver(batch=self.qp, slot=i)
        return AgentController(solver, self.run.W, self.run.settings, mode)

    def sample(self, k: int) -> None:
        """Sample k up to the commands (the module docstring)."""
        run = self.run
        t0, now = time.perf_counter(), float(run.t[k])
        before = self.switch_modes()
        for i in run.present:
            run.controllers[i].measure(now, run.xm[i])
        own = np.full((len(run.x), 12), np.nan)
        own[run.present] = [run.controllers[i].own.x for i in run.present]
        flags = np.array([run.controllers[i].own.flags for i in run.present], dtype=np.int64)
        if self.tables is None:
            avoiding = bool(self.leaving_agents())
            for i in run.present:
                run.controllers[i].avoid(avoiding)
        else:
            flags |= self.hear(k, now)
        self.log_modes(before)
        run.rec.log_flags(np.asarray(run.present), flags)
        run.rec.phase["events_modes"] += time.perf_counter() - t0
        views = self.neighbourhoods(now, own) | self.joining(own)
        self.control(views)

    def switch_modes(self) -> list[Mode]:
        """Who entered or left W (logged) and the agents' own mode switches, from the true
        positions; returns the modes before."""
        run, present, rows = self.run, self.run.present, self.run.rows
        before = [run.controllers[i].mode for i in present]
        inside = run.W.contains_finite(run.x[rows, :2], ENTER_TOL)
        changed = inside != run.inside[rows]
        if changed.any():
            for j in np.flatnonzero(changed):
                run.rec.log(present[j], "enter_w" if inside[j] else "exit_w", "")
            run.inside[rows] = inside
        for i in present:
            run.controllers[i].switch_mode(run.x[i, :2], bool(run.inside[i]))
        return before

    def log_modes(self, before: list[Mode]) -> None:
        run = self.run
        for i, mode in zip(run.present, before, strict=True):
            if run.controllers[i].mode != mode:
                run.rec.log(i, "mode", f"{mode.name} -> {run.controllers[i].mode.name}")

    def leaving_agents(self) -> list[int]:
        """The faulty agents inside W, in the order they failed."""
        run = self.run
        return [
            i
            for i in run.fault_order
            if i in run.present and run.controllers[i].mode == Mode.OUTGOING and run.inside[i]
        ]

    def hear(self, k: int, now: float) -> np.ndarray:
        """Every agent broadcasts; what the network delivers enters the receivers' tables;
        the silent senders drop out of them; each agent in a cell mode avoids the faulty
        agents it knows of. Returns the present agents' flags of it: the messages rejected,
        a neighbour dropped, alone."""
        run, present = self.run, np.asarray(self.run.present)
        n = len(run.x)
        msgs = np.zeros(n, MESSAGE)
        msgs["id"] = np.arange(n)
        for i in present:
            for name, value in run.controllers[i].message(bool(run.inside[i])).items():
                msgs[name][i] = value
        on = np.zeros(n, dtype=bool)
        on[present] = True
        sent = on & (msgs["stamp"] > -np.inf)
        receivers, arrivals = run.deliveries(k, msgs, sent, on)
        kinds = self.tables.merge(now, receivers, arrivals)
        lost = self.tables.expire(now, present)
        flags = np.zeros(n, dtype=np.int64)
        bad = kinds >= 0
        np.bitwise_or.at(flags, receivers[bad], 256 << kinds[bad])
        flags[present[lost]] |= NEIGHBOUR_LOST
        for i in present:
            c = run.controllers[i]
            c.avoid(bool(self.tables.leaving(i)))
            if uses_cell(c.mode) and self.tables.alone(i):
                flags[i] |= ALONE
        return flags[present]

    def neighbourhoods(self, now: float, own: np.ndarray) -> dict:
        """What each agent with a cell knows: from its table, else the shared tessellation."""
        run = self.run
        modes = {i: run.controllers[i].mode for i in run.present}
        members = [i for i in run.present if in_tessellation(modes[i], bool(run.inside[i]))]
        if self.tables is not None:
            outgoing = {i for i in members if modes[i] == Mode.OUTGOING}
            return self.cells.received(members, self.tables, own, run.W, now, outgoing)
        leaving = self.leaving_agents()
        targets = {j: run.controllers[j].exit_target for j in leaving}
        regions = run.settings.avoidance == "regions" and bool(leaving)
        if regions:
            members = [i for i in members if modes[i] != Mode.OUTGOING]
        return self.cells.shared(members, own, run.W, leaving, targets, regions)

    def joining(self, own: np.ndarray) -> dict:
        """The joining agents' cells (``ControllerSettings.joining``)."""
        run = self.run
        joining, others = joining_agents({i: run.controllers[i].mode for i in run.present})
        return self.cells.joining(joining, others, own, run.W)

    def control(self, views: dict) -> None:
        """Every present agent's QP (23), all solved in one call of the generated code (but
        those with no measurement to act on, which hover)."""
        run, t0 = self.run, time.perf_counter()
        present = run.present
        controllers = [run.controllers[i] for i in present]
        for i, c in zip(present, controllers, strict=True):
            c.prepare(views.get(i) if reads_view(c.mode) else None)
        solving = [j for j, c in enumerate(controllers) if not c.skips]
        slots = np.asarray(present)[solving]
        status = np.full(len(present), -1)
        status[solving] = self.qp.solve(slots)
        run.rec.qps(self.qp.params[present], present, controllers)
        commands = []
        for j, c in enumerate(controllers):
            row = solving.index(j) if j in solving else None
            sol = (
                None
                if row is None
                else c.solver.solution(status[j], self.qp.z[row], self.qp.y[row], self.qp.info[row])
            )
            commands.append(c.finish(sol))
        centers = cell_centers(views, run.controllers)
        run.rec.controls(present, controllers, commands, centers, run.x)
        run.rec.phase["qp"] += time.perf_counter() - t0


__all__ = ["PythonAgents", "needs_tables"]
