"""The onboard C agent (generated/agent.h) flies what the Python agent flies, and its
worst-case guard falls back safely."""

from __future__ import annotations

import gc
from dataclasses import replace

import numpy as np
import pytest

from uavmpc.agent import onboard
from uavmpc.agent.cells import tessellate
from uavmpc.agent.onboard import COINCIDENT, MSG_LEAVING, OnboardAgent, OnboardSwarm
from uavmpc.agent.settings import ControllerSettings, Mode
from uavmpc.design import MpcDesign
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state
from uavmpc.native import agent_limits, load_library
from uavmpc.realism import ROTOR_TAU, Realism
from uavmpc.scenarios import QBALL, AgentSpec, builtin
from uavmpc.sim.metrics import check_success
from uavmpc.sim.onboard import onboard_scope
from uavmpc.sim.simulator import simulate
from uavmpc.solvers import QpStatus
from uavmpc.trees import library_for

SQUARE = Workspace.from_vertices([[0, 0], [10, 0], [10, 10], [0, 10]])


def both(name: str):
    sc = builtin(name)
    return simulate(sc, onboard=False), simulate(sc, onboard=True)


@pytest.mark.parametrize("name", ["deploy", "outgoing", "incoming", "hexagon", "shrinking"])
def test_builtin_trajectories_are_the_python_agents(name: str) -> None:
    """The same trajectories to 1e-9 m (measured: 1e-14 m, outgoing 7e-12 m) and the same
    modes and events. Not bit for bit: the C agent clips its cell nearest site first, the
    Python tessellation in Qhull's order, so the vertices differ in their last bits, and
    numpy sums the barycenter (IV-B) with BLAS."""
    py, c = both(name)
    for field in ("x", "u", "target", "cell_center"):
        np.testing.assert_allclose(getattr(c, field), getattr(py, field), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(c.u_bar, py.u_bar)
    np.testing.assert_array_equal(c.mode, py.mode)
    assert c.events == py.events
    assert np.array_equal(c.qp_failures, py.qp_failures) and c.lp_failures == py.lp_failures
    np.testing.assert_array_equal(c.slack_counts, py.slack_counts)
    assert (len(c.qp_times), len(c.lp_times)) == (len(py.qp_times), len(py.lp_times))


@pytest.mark.parametrize(
    ("name", "realism"),
    [("deploy", None), ("incoming", "lag"), ("hexagon", None), ("deploy", "qball")],
)
def test_flight_design_trajectories_are_the_python_agents(name: str, realism: str | None) -> None:
    """The flight design's C agent (its Kalman estimate, reference governor and the
    disturbance-cancelling objective: estimator.c) flies the Python agent's trajectories to
    1e-9 m (measured 1.1e-14 to 2.7e-14), on the ideal plant, on the Qball-X4's rotor lag
    alone, and with its noise and wind too (its network aside, which only the Python agent
    models). Not compared: outgoing, whose faulty agent's loop amplifies rounding (1e-17 m
    to metres after 25 s, in both agents alike), incoming on the ideal plant (without the
    rotor lag it is designed for, an incoming agent's saturated roll oscillation amplifies
    the estimators' 1e-17 of rounding to 1e-2 m after 35 s), and incoming with noise,
    where the C agent tells whether it entered W from its measurement, the Python one from
    the truth."""
    sc = builtin(name).with_overrides(design="flight")
    if realism == "lag":
        sc = replace(sc, realism=Realism(rotor_tau=ROTOR_TAU))
    if realism == "qball":
        sc = replace(sc, realism=replace(QBALL, delay=0.0, packet_loss=0.0))
    py, c = simulate(sc, onboard=False), simulate(sc, onboard=True)
    for field in ("x", "u", "target", "cell_center"):
        np.testing.assert_allclose(getattr(c, field), getattr(py, field), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(c.mode, py.mode)
    assert c.events == py.events


@pytest.mark.parametrize(
    ("name", "design", "realism"),
    [
        ("deploy", "paper", Realism(delay=0.4)),
        ("outgoing", "paper", Realism(delay=0.2, packet_loss=0.3)),
        ("deploy", "flight", Realism(delay=0.2, packet_loss=0.3)),
        ("deploy", "flight", QBALL),
    ],
)
def test_on_a_delayed_lossy_network_too(name: str, design: str, realism: Realism) -> None:
    """Each C agent's inbox holds what reached it at the sample (sim.network.Deliveries),
    its table the rest: the trajectories are the Python agents' (their own tables,
    Neighbourhoods.received) to 1e-9 m (measured 7e-15 to 4e-11), predicting stale
    broadcasts with the flight design, and the realism record of what each saw is the
    same."""
    sc = replace(builtin(name).with_overrides(design=design), realism=realism)
    py, c = simulate(sc, onboard=False), simulate(sc, onboard=True)
    np.testing.assert_allclose(c.x, py.x, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(c.mode, py.mode)
    assert c.events == py.events
    np.testing.assert_allclose(c.realism.seen, py.realism.seen, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(c.realism.delivered, py.realism.delivered)


def test_scope_is_every_rule_and_names_the_limit_it_has() -> None:
    lib = load_library()
    assert onboard_scope(builtin("deploy"), lib) is None
    assert onboard_scope(builtin("multi-outgoing"), lib) is None  # the working regions
    assert onboard_scope(replace(builtin("incoming"), joining="cells"), lib) is None
    assert onboard_scope(builtin("noisy"), lib) is None  # the realism network included
    assert onboard_scope(builtin("qball"), load_library(design="flight")) is None
    limit = agent_limits(lib)["max_outgoing"]
    sc = builtin("multi-outgoing")
    faults = tuple(replace(sc.faults[0], agent=i) for i in range(limit + 1))
    more = tuple(AgentSpec((a.position[0] + 0.5, a.position[1] + 0.5)) for a in sc.agents)
    many = replace(sc, agents=sc.agents + more, faults=faults)
    reason = onboard_scope(many, lib)
    assert f"-DUAVMPC_AGENT_MAX_OUTGOING={limit + 1}" in reason
    with pytest.raises(ValueError, match="onboard C agent cannot run.*UAVMPC_AGENT_MAX_OUTGOING"):
        simulate(many, onboard=True)  # refused before the first sample


def compare(py, c, atol: float = 1e-9, samples: int | None = None) -> float:
    """The C agents' run equals the Python agents' to ``atol`` (all of it: the same events
    too; else the decisions of the first ``samples`` samples and the states they led to);
    returns the largest position difference."""
    k = len(py.t) if samples is None else samples
    for field in ("u", "target", "cell_center"):
        a, b = getattr(c, field)[:k], getattr(py, field)[:k]
        np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=field)
    np.testing.assert_allclose(c.x[: k + 1], py.x[: k + 1], rtol=0, atol=atol, err_msg="x")
    np.testing.assert_array_equal(c.mode[:k], py.mode[:k])
    if samples is None:
        assert c.events == py.events
        assert np.array_equal(c.qp_failures, py.qp_failures) and c.lp_failures == py.lp_failures
    return float(np.nanmax(np.abs(c.x[: k + 1, :, :2] - py.x[: k + 1, :, :2])))


@pytest.mark.parametrize(
    ("name", "settings", "realism"),
    [
        ("outgoing", {"avoidance": "regions"}, None),
        ("multi-outgoing", {}, None),
        ("incoming", {"joining": "cells"}, None),
        ("multi-outgoing", {}, Realism(delay=0.2, packet_loss=0.3)),
        ("incoming", {"joining": "cells"}, Realism(delay=0.2, packet_loss=0.3)),
        ("outgoing", {"avoidance": "regions", "design": "flight"}, "qball-no-noise"),
        ("incoming", {"joining": "cells", "design": "flight"}, "qball-no-noise"),
    ],
)
def test_working_regions_and_joining_cells_are_the_python_agents(name, settings, realism) -> None:
    """The working regions (regions.c: one and several outgoing agents) and the joining cells
    (joining.c) in the C agent fly the Python agents' trajectories to 1e-9 m, with the same
    modes and events, on the perfect network, on a delayed lossy one (each agent's regions
    from its own view: Neighbourhoods.own_regions) and on the Qball-X4's realism but its
    sensor noise (the flight design; with the noise: the next test). Measured: 7.4e-12 m
    (outgoing), 1.4e-10 (multi-outgoing), 1.4e-13 (incoming); on the network 3.5e-11 and
    1.0e-10; on the Qball-X4 1.7e-10 and 2.9e-14."""
    sc = replace(builtin(name), **settings)
    if realism == "qball-no-noise":
        realism = replace(QBALL, position_noise=0.0, velocity_noise=0.0)
    if realism is not None:
        sc = replace(sc, realism=realism)
    py, c = simulate(sc, onboard=False), simulate(sc, onboard=True)
    compare(py, c)
    if realism is not None:
        np.testing.assert_allclose(c.realism.seen, py.realism.seen, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(c.realism.delivered, py.realism.delivered)


def test_working_regions_on_the_qball_x4_until_a_measurement_crosses_w() -> None:
    """outgoing with the working regions on the Qball-X4 as it is (flight design, delayed
    lossy network, noise, wind, rotor lag): the C agents fly the Python agents' trajectory
    to 1e-9 m (measured 1e-12 m over the fault and 3.4 s of avoidance) up to the sample where
    the faulty agent's measurement is still inside W and the truth is out, or within
    ``exit_radius`` of its exit target and the truth not (or the other way round). There the
    C agent tells it from its measurement, the Python harness from the truth; the runs part
    by design (and without the noise never do: the test above). Where no such sample comes,
    the runs are equal to the end."""
    sc = replace(builtin("outgoing"), avoidance="regions", design="flight", realism=QBALL)
    py, c = simulate(sc, onboard=False), simulate(sc, onboard=True)
    W, i = sc.workspace, sc.faults[0].agent
    fault = int(np.ceil(sc.faults[0].time / (py.t[1] - py.t[0]) - 1e-9))
    target = np.array([sc.faults[0].exit_target[0], py.x[fault, i, 1]])

    def where(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        arrived = np.linalg.norm(x - target, axis=1) <= sc.controller_settings.exit_radius
        return W.contains(x, tol=0.0), arrived

    truth, measured = where(py.x[:, i, :2]), where(py.realism.measured[:, i, :2])
    apart = (truth[0] != measured[0]) | (truth[1] != measured[1])
    parting = np.flatnonzero(apart & (np.arange(len(py.t)) >= fault))
    k = int(parting[0]) if parting.size else len(py.t)
    assert k > fault + 10  # more than 2 s of the regions compared
    assert compare(py, c, samples=k) <= 1e-9  # up to x[k], the state both agents read


def one_agent(**limits) -> tuple[OnboardSwarm, OnboardAgent]:
    swarm = OnboardSwarm(load_library(), 2, ControllerSettings(), **limits)
    swarm.init(0, Mode.DEPLOY)
    return swarm, OnboardAgent(0, Mode.DEPLOY, load_library().design.params)


def sample(swarm: OnboardSwarm, agent: OnboardAgent, position) -> np.ndarray:
    x = hover_state(np.asarray(position, dtype=float), agent.params)[None]
    return swarm.sample(0.0, x, [agent], SQUARE)[1][0]


def test_alone_in_w_the_agent_flies_to_the_center_of_w() -> None:
    out = sample(*one_agent(), [2.0, 3.0])
    assert out["qp_status"] == QpStatus.OPTIMAL and out["fallback"] == -1
    assert out["nfaces"] == 4 and out["has_cell"]
    np.testing.assert_allclose(out["center"], [5.0, 5.0], atol=1e-12)
    np.testing.assert_allclose(out["radius"], 5.0, atol=1e-12)
    np.testing.assert_array_equal(out["target"], out["center"])
    assert np.all(np.abs(out["u_tilde"]) <= load_library().design.input_bound + 1e-12)
    np.testing.assert_allclose(
        out["u"] - out["u_tilde"], load_library().design.params.hover_input()
    )


@pytest.mark.parametrize(
    ("limits", "status"),
    [({"time_budget_s": 1e-9}, QpStatus.TIME_LIMIT), ({"max_iter": 1}, QpStatus.MAX_ITER)],
)
def test_worst_case_guard_falls_back_to_the_shifted_plan_then_hover(limits, status) -> None:
    """A cold start far from the target needs several active-set changes: past the cap or
    the budget the agent applies the rest of its last plan, then hovers."""
    swarm, agent = one_agent(**limits)
    first = sample(swarm, agent, [0.5, 0.5])
    assert first["qp_status"] == status and first["fallback"] == 1  # no plan yet: hover
    np.testing.assert_array_equal(first["u_tilde"], np.zeros(4))
    assert np.all(np.isnan(first["slacks"]))


def test_the_alarm_turns_the_others_to_avoid_and_the_cells_tile_w() -> None:
    lib = load_library()
    swarm = OnboardSwarm(lib, 4, ControllerSettings())
    for i in range(4):
        swarm.init(i, Mode.DEPLOY)
    agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(4)]
    agents[3].fail(np.array([0.5, 1, 1, 1]), np.array([20.0, 5.0]))
    starts = ([2, 2], [8, 2], [5, 8], [5, 4])
    x = np.array([hover_state(np.array(p, float), lib.design.params) for p in starts])
    msgs, outs = swarm.sample(0.0, x, agents, SQUARE)
    assert list(outs["mode"]) == [Mode.AVOID] * 3 + [Mode.OUTGOING]
    assert list(msgs["flags"] & MSG_LEAVING) == [0, 0, 0, MSG_LEAVING]
    areas = [Workspace.from_vertices(o["cell_vertices"][: o["nfaces"]]).area for o in outs]
    assert sum(areas) == pytest.approx(100.0, rel=1e-12)


#: A tree for swarms of up to 128 agents (the packaged one takes 64), generated on demand
MANY = replace(MpcDesign(), max_agents=128)


def test_many_agents_clip_only_with_the_nearest_and_match_the_tessellation() -> None:
    """100 agents each receive all 99 others: the cells are the shared tessellation's."""
    lib = library_for(MANY)
    rng = np.random.default_rng(3)
    W = Workspace.square(40.0)
    pos = rng.uniform(-19, 19, (100, 2))
    swarm = OnboardSwarm(lib, 100, ControllerSettings())
    agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(100)]
    for i in range(100):
        swarm.init(i, Mode.DEPLOY)
    x = np.array([hover_state(p, lib.design.params) for p in pos])
    _, outs = swarm.sample(0.0, x, agents, W)
    cells = tessellate(pos, W)
    assert not np.any(outs["flags"])
    for i, o in enumerate(outs):
        mine = {tuple(np.round(v, 9)) for v in o["cell_vertices"][: o["nfaces"]]}
        theirs = {tuple(np.round(v, 9)) for v in cells.vertices[i, : cells.nfaces[i]]}
        assert mine == theirs, i


def test_cells_stay_exact_when_they_grow_past_what_each_agent_kept() -> None:
    """Each agent keeps only the members within three times its last cell's reach; when
    the swarm spreads out (W four times larger, cells twice as wide) the members it left
    out still cut its new cell: every cell is again the shared tessellation's."""
    lib = library_for(MANY)
    rng = np.random.default_rng(8)
    swarm = OnboardSwarm(lib, 100, ControllerSettings())
    agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(100)]
    for i in range(100):
        swarm.init(i, Mode.DEPLOY)
    for t, side in ((0.0, 40.0), (0.2, 160.0)):  # the next sample: newer messages
        W = Workspace.square(side)
        pos = rng.uniform(-side / 2 + 0.5, side / 2 - 0.5, (100, 2))
        x = np.array([hover_state(p, lib.design.params) for p in pos])
        _, outs = swarm.sample(t, x, agents, W)
        cells = tessellate(pos, W)
        for i, o in enumerate(outs):
            mine = {tuple(np.round(v, 9)) for v in o["cell_vertices"][: o["nfaces"]]}
            theirs = {tuple(np.round(v, 9)) for v in cells.vertices[i, : cells.nfaces[i]]}
            assert mine == theirs, (side, i)


def test_two_agents_beyond_one_corner_drop_each_other_and_count_once_for_a_third() -> None:
    """As the Python agent (test_realism): formation agents pushed beyond one corner of W
    project onto it; each clips without the other (flagged), the third agent's two
    identical bisectors are one face."""
    lib = load_library()
    W = Workspace.square(20.0)
    swarm = OnboardSwarm(lib, 3, ControllerSettings())
    agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(3)]
    for i in range(3):
        swarm.init(i, Mode.DEPLOY)
    x = np.array(
        [
            hover_state(np.array(p, float), lib.design.params)
            for p in ([11.0, 10.5], [10.5, 11.0], [-5.0, 3.0])
        ]
    )
    _, outs = swarm.sample(0.0, x, agents, W)
    assert [bool(o["flags"] & COINCIDENT) for o in outs] == [True, True, False]
    assert all(o["has_cell"] and o["qp_status"] == QpStatus.OPTIMAL for o in outs)
    owners = outs[2]["cell_owner"][: outs[2]["nfaces"]]
    assert sorted(owners[owners >= 0].tolist()) == [0]


@pytest.mark.parametrize(
    ("name", "settings"),
    [
        ("deploy", {}),
        ("incoming", {}),
        ("outgoing", {}),
        ("multi-outgoing", {}),
        ("incoming", {"joining": "cells"}),
    ],
)
def test_single_precision_agents_fly_the_paper_and_meet_the_criteria(name: str, settings) -> None:
    """The onboard sources built in float (as on a Cortex-M4F) fly the paper's scenarios and
    the rules beyond it (the working regions of multi-outgoing, the joining cells): every
    criterion holds, no QP fails, and the float swarm stays within 0.1 m of the double one
    (measured: 0.054, 0.088 and 0.031 m), but for outgoing, where the swarm may take the
    other way around the faulty agent, and the joining cells, where a cell that is a strip
    has a segment of Chebyshev centers and float's LP picks another point of it (0.91 m)."""
    sc = replace(builtin(name), **settings)
    single = simulate(sc, library=load_library(precision="single"), onboard=True)
    assert check_success(single) == []
    assert single.qp_failures.sum() == 0
    if name != "outgoing" and not settings:
        double = simulate(sc, onboard=True)
        assert np.nanmax(np.abs(single.x[..., :2] - double.x[..., :2])) <= 0.1


def test_precision_must_be_named() -> None:
    with pytest.raises(ValueError, match="precision must be one of.*'double', 'single'"):
        load_library(precision="half")


def test_a_sample_returns_its_own_arrays_and_checks_the_states() -> None:
    """The swarm keeps its buffers from sample to sample; what a sample returns is the
    caller's (a later sample does not overwrite it), and states of the wrong shape are
    refused by name."""
    swarm, agent = one_agent()
    x = hover_state(np.array([2.0, 3.0]), agent.params)[None]
    msgs, first = swarm.sample(0.0, x, [agent], SQUARE)
    kept = first.copy()
    x[0, :2] = [7.0, 8.0]
    _, second = swarm.sample(0.2, x, [agent], SQUARE)
    for name in first.dtype.names:
        a, b = first[name], kept[name]
        for field in a.dtype.names or (None,):  # nested records (setpoint) field by field
            pick = (lambda r: r) if field is None else (lambda r, f=field: r[f])
            np.testing.assert_array_equal(pick(a), pick(b), err_msg=f"{name} {field or ''}")
    assert msgs["stamp"][0] == 0.0
    assert not np.array_equal(second["u"], first["u"])
    with pytest.raises(ValueError, match=r"x must be \(1, 12\).*got \(2, 12\)"):
        swarm.sample(0.4, np.vstack([x, x]), [agent], SQUARE)


def test_a_swarm_takes_over_the_workspaces_of_one_that_is_gone_and_flies_the_same(
    monkeypatch,
) -> None:
    """The workspaces of a swarm that is gone serve the next of its size (no fresh mapping
    of a large swarm's memory every run); the agents initialise them: the same run twice
    gives the same trajectory, bit for bit."""
    monkeypatch.setattr(onboard, "_SPARE", {})
    scenario = builtin("deploy").with_overrides(duration=4.0)
    first = simulate(scenario)
    swarm, agent = one_agent()
    buffer = swarm._works
    del swarm, agent
    gc.collect()
    assert one_agent()[0]._works is buffer
    again = simulate(scenario)
    np.testing.assert_array_equal(again.x, first.x)
    np.testing.assert_array_equal(again.u, first.u)


def test_a_sample_without_copies_gives_read_only_views_of_the_next_samples_too() -> None:
    """``copy=False`` (the simulator's way) returns the swarm's own buffers, read-only: the
    same values as the copies, overwritten by the next sample."""
    swarm, agent = one_agent()
    x = hover_state(np.array([2.0, 3.0]), agent.params)[None]
    msgs, outs = swarm.sample(0.0, x, [agent], SQUARE, copy=False)
    twin_swarm, twin = one_agent()
    msgs_copy, outs_copy = twin_swarm.sample(0.0, x, [twin], SQUARE)
    assert msgs.tobytes() == msgs_copy.tobytes()
    for name in set(outs.dtype.names) - {"lp_time_s", "qp_info"}:  # all but the timings
        assert outs[name].tobytes() == outs_copy[name].tobytes(), name
    assert outs["qp_info"]["iterations"] == outs_copy["qp_info"]["iterations"]
    with pytest.raises(ValueError, match="read-only"):
        outs["u"][0] = 0.0
    x[0, :2] = [7.0, 8.0]
    later_msgs, later = swarm.sample(0.2, x, [agent], SQUARE, copy=False)
    assert later is outs and later_msgs is msgs
    assert msgs["stamp"][0] == 0.2 and not np.array_equal(outs["u"], outs_copy["u"])
