"""What a simulated swarm's C agents share for speed changes nothing they fly: the sorted
inbox (uavmpc_agent_sort_inbox: each agent reads only the messages near it) and one QP
scratch for all (uavmpc_qp_solve_in), bit for bit against the whole inbox and each
solver's own scratch."""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest
from qp_cases import FAMILIES, instance

from uavmpc.agent import onboard
from uavmpc.agent.cells import tessellate
from uavmpc.agent.controller import ControllerSettings, Mode
from uavmpc.agent.onboard import MSG_LEAVING, MSG_MEMBER, OnboardAgent, OnboardSwarm, layouts
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state
from uavmpc.native import QpBatch, QpInfo, load_library
from uavmpc.scenarios import AgentSpec, Scenario, builtin, random_positions
from uavmpc.sim.simulator import simulate
from uavmpc.solvers import MpcSolver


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
def test_a_sorted_inbox_flies_what_the_whole_inbox_flies(case: str, monkeypatch) -> None:
    scenario = CASES[case]()
    hear_all, used = onboard._Batch.hear_all, []

    def spy(batch, sorted_: bool) -> None:
        used.append(sorted_)
        hear_all(batch, sorted_)

    monkeypatch.setattr(onboard._Batch, "hear_all", spy)
    sorted_run = simulate(scenario, onboard=True)
    assert used and all(used), "every sample of a perfect network has its sorted inbox"
    monkeypatch.setattr(onboard._Batch, "hear_all", lambda batch, _: hear_all(batch, False))
    whole = simulate(scenario, onboard=True)
    for field in ("x", "u", "target", "cell_center", "mode"):
        np.testing.assert_array_equal(getattr(sorted_run, field), getattr(whole, field), field)
    assert sorted_run.events == whole.events


def test_a_sorted_inbox_reads_on_to_the_nearest_site_it_leaves_out() -> None:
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
    assert swarm._last.inbox is swarm._last.sorted


def _messages(sites, flags, stamps):
    lib = load_library()
    m = np.zeros(len(sites), layouts(lib.dims["max_faces"], 1)["message"])
    m["id"], m["flags"], m["stamp"], m["site"] = np.arange(len(sites)) + 10, flags, stamps, sites
    return m


def _sort(msgs, order):
    out = np.zeros_like(msgs)
    fn = load_library().lib["uavmpc_agent_sort_inbox"]
    status = fn(
        ctypes.c_void_p(msgs.ctypes.data),
        len(msgs),
        ctypes.c_void_p(order.ctypes.data),
        ctypes.c_void_p(out.ctypes.data),
    )
    return status, out


def test_sort_inbox_puts_the_outgoing_agents_first_then_sorts_by_site_x() -> None:
    rng = np.random.default_rng(5)
    sites = rng.uniform(-50, 50, (40, 2))
    sites[7, 0] = sites[3, 0]  # a tie: stable
    flags = np.where(np.arange(40) % 9 == 4, MSG_LEAVING | MSG_MEMBER, MSG_MEMBER)
    msgs = _messages(sites, flags, 2.0)
    order = rng.permutation(40).astype(np.intc)
    status, out = _sort(msgs, order)
    assert status == 0
    assert sorted(order) == list(range(40)), "order stays a permutation"
    np.testing.assert_array_equal(out, msgs[order])
    leaving = (out["flags"] & MSG_LEAVING) != 0
    k = int(leaving.sum())
    assert leaving[:k].all() and not leaving[k:].any(), "the outgoing agents come first"
    assert np.all(np.diff(out["site"][k:, 0]) >= 0), "then by nondecreasing site x"
    again = order.copy()
    assert _sort(msgs, again)[0] == 0 and np.array_equal(again, order), "sorted stays sorted"


@pytest.mark.parametrize("defect", ["stamps", "nan"])
def test_sort_inbox_refuses_mixed_stamps_and_nan_sites(defect: str) -> None:
    sites = np.arange(12.0).reshape(6, 2)
    stamps = np.full(6, 1.0)
    if defect == "stamps":
        stamps[4] = 0.8  # an older message: its site is where its sender has moved since
    else:
        sites[2, 0] = np.nan
    msgs = _messages(sites, MSG_MEMBER, stamps)
    order = np.arange(6, dtype=np.intc)
    status, out = _sort(msgs, order)
    assert status == -1
    assert not out.view(np.uint8).any(), "nothing written"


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
