"""What makes a simulated swarm's C agents fast changes nothing they fly: each agent reads
a table of this sample's messages only near itself (the sweep of agent_cell.c), against the
Python agents' full cells; and one QP scratch for all (uavmpc_qp_solve_in), bit for bit
against each solver's own scratch."""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest
from qp_cases import FAMILIES, instance

from uavmpc.agent.cells import tessellate
from uavmpc.agent.onboard import OnboardAgent, OnboardSwarm
from uavmpc.agent.settings import ControllerSettings, Mode
from uavmpc.design import MpcDesign
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state
from uavmpc.native import QpBatch, QpInfo, load_library
from uavmpc.scenarios import AgentSpec, Scenario, builtin, random_positions
from uavmpc.sim.simulator import simulate
from uavmpc.solvers import MpcSolver
from uavmpc.trees import library_for

#: A tree for the crowd's 150 agents (the packaged one takes 64), generated on demand
MANY = replace(MpcDesign(), max_agents=160)


def lattice() -> Scenario:
    """Agents on a 3 m grid in a W wider on two sides: every agent has four neighbours at
    exactly the same distance, and the grid moves apart (ties at every first sample)."""
    W = Workspace.from_vertices([[-2, -2], [20, -2], [20, 20], [-2, 20]])
    grid = [AgentSpec((3.0 * i, 3.0 * j)) for i in range(5) for j in range(5)]
    return Scenario("lattice", W, tuple(grid), 6.0)


def crowd() -> Scenario:
    """150 agents at random starts: every agent reads a small part of its inbox."""
    W = Workspace.square(90.0)
    starts = random_positions(W, 150, 4)
    return Scenario("crowd", W, tuple(AgentSpec(tuple(p)) for p in starts), 3.0)


CASES = {
    "outgoing": lambda: builtin("outgoing"),
    "outgoing-regions": lambda: replace(builtin("outgoing"), avoidance="regions"),
    "multi-outgoing": lambda: builtin("multi-outgoing"),
    "incoming": lambda: builtin("incoming"),
    "lattice": lattice,
    "crowd": crowd,
}


@pytest.mark.parametrize("case", CASES)
def test_a_fresh_table_is_swept_and_flies_what_the_python_agents_fly(case: str) -> None:
    """On a perfect network every entry of a C agent's table is of this sample, so it reads
    its table only near itself along x (neighbours.h: sorted by site x, the outgoing agents
    first); the Python agents compute every cell in full: the same trajectories to 1e-9 m
    (ties included: the lattice), the same modes and events."""
    scenario = CASES[case]()
    library = library_for(MANY) if len(scenario.agents) > 64 else None
    c = simulate(scenario, onboard=True, library=library)
    py = simulate(scenario, onboard=False, library=library)
    for field in ("x", "u", "target", "cell_center"):
        np.testing.assert_allclose(getattr(c, field), getattr(py, field), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(c.mode, py.mode)
    assert c.events == py.events


def test_a_swept_table_reads_on_to_the_nearest_site_it_leaves_out() -> None:
    """Agent 0's first cell is small (four neighbours 2 m away: it keeps sites within
    4.2 m); then they are 5-8 m away along x, where it keeps none: it must still read on to
    the nearest it leaves out, as that one cuts its new, larger cell."""
    lib = load_library()
    swarm = OnboardSwarm(lib, 5, ControllerSettings())
    agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(5)]
    for i in range(5):
        swarm.init(i, Mode.DEPLOY)
    W = Workspace.square(40.0)
    for t, pos in enumerate(
        ([[0, 0], [2, 0], [-2, 0], [0, 2], [0, -2]], [[0, 0], [5, 0], [-6, 0], [7, 10], [-8, -10]])
    ):
        x = np.array([hover_state(np.array(p, float), lib.design.params) for p in pos])
        _, outs = swarm.sample(0.2 * t, x, agents, W)
        cells = tessellate(np.array(pos, float), W)
        mine = {tuple(np.round(v, 9)) for v in outs[0]["cell_vertices"][: outs[0]["nfaces"]]}
        assert mine == {tuple(np.round(v, 9)) for v in cells.vertices[0, : cells.nfaces[0]]}, t
        assert outs[0]["neighbours"] == 4


def test_solves_sharing_one_scratch_are_the_solves_with_their_own() -> None:
    """Two hot-started solvers, alternately, through one shared scratch: the same statuses,
    iterations and solutions, bit for bit, as each through its own."""
    solver = MpcSolver()
    lib, rng = solver.library, np.random.default_rng(40)
    params = []
    for k in range(80):
        x0, x_obj, kw = instance(FAMILIES[k % 4], rng, solver.design)
        params.append(solver.pack(x0, x_obj, **kw).copy())
    own, shared = QpBatch(2, lib), QpBatch(2, lib)
    scratch = np.zeros(lib.lib.uavmpc_qp_scratch_size() // 8 + 1)
    solve, solve_in = lib.lib["uavmpc_qp_solve"], lib.lib["uavmpc_qp_solve_in"]
    nz, changes = lib.dims["nz"], 0
    for k, p in enumerate(params):
        slot, z, info = k % 2, np.zeros((2, nz)), (QpInfo(), QpInfo())
        out = [(ctypes.c_void_p(z[j].ctypes.data), None, ctypes.byref(info[j])) for j in (0, 1)]
        p_arg = ctypes.c_void_p(p.ctypes.data)
        a = solve(own.work(slot), p_arg, *out[0])
        b = solve_in(shared.work(slot), ctypes.c_void_p(scratch.ctypes.data), p_arg, *out[1])
        assert a == b and info[0].iterations == info[1].iterations, k
        np.testing.assert_array_equal(z[0], z[1], f"#{k}")
        changes += info[0].iterations
    assert changes > 40, "the streams change their working sets"
