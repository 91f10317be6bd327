"""The tie-break of the Chebyshev LP (21) (``ControllerSettings.center_hold``, the flight
design's default 0.02 m): an agent in DEPLOY or AVOID keeps the center it used at the
previous sample while that point's inscribed radius in its current cell is at least the
LP's optimal radius minus the tolerance, in the Python agent (``held_center``,
``Neighbourhoods``) and in the onboard C agent (``center_of`` in agent.c) alike; and the
incoming trial it was made for."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uavmpc.agent.cells import CENTER_HOLD, held_center
from uavmpc.agent.controller import ControllerSettings, Mode
from uavmpc.agent.neighbourhood import Neighbourhoods
from uavmpc.agent.onboard import OnboardAgent, OnboardSwarm
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state
from uavmpc.native import load_library
from uavmpc.scenarios import QBALL, ScenarioError, builtin, load_scenario
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import simulate
from uavmpc.solvers import chebyshev_centers

#: Agent 0 at the origin, agent 1 2.5 m above it and S to its side: agent 0's cell is W's
#: lower part, a 6 m x 2.25 m near-rectangle under the bisector, tilted by S / 2.5 rad.
W = Workspace.from_vertices([[-3, -1], [3, -1], [3, 4], [-3, 4]])
#: agent 1's measured x: the tilt changes sign from sample to sample (noise)
S = (0.01, -0.01, 0.008, -0.012, 0.01, -0.009)


def _cell(s: float):
    """Agent 0's cell with agent 1 at (s, 2.5): H, theta (4 rows)."""
    mid = np.array([s / 2, 1.25])
    n = np.array([s, 2.5])
    H = np.array([[0.0, -1.0], [1.0, 0.0], n, [-1.0, 0.0]])
    theta = np.array([1.0, 3.0, n @ mid, 3.0])
    return H, theta


def _lp(H, theta):
    m = load_library().dims["max_faces"]
    Hp, tp = np.zeros((1, m, 2)), np.full((1, m), np.inf)
    Hp[0, : len(H)], tp[0, : len(H)] = H, theta
    c, r, _ = chebyshev_centers(Hp, tp, np.array([len(H)]))
    return c[0], float(r[0])


def test_the_lp_center_flips_between_the_ends_and_the_held_one_stays() -> None:
    """The LP's center jumps between the two ends of the cell (2.7 m apart) as the top face's
    tilt changes sign, its radius by 0.01 m only; the held center stays at the first one,
    which is never more than 0.02 m short of the optimum."""
    previous, lp_x, held = None, [], []
    for s in S:
        H, theta = _cell(s)
        c, r = _lp(H, theta)
        lp_x.append(c[0])
        previous = held_center(H, theta, 4, previous, c, r, 0.02)
        held.append(previous.copy())
        margin = np.min((theta - H @ previous) / np.linalg.norm(H, axis=1))
        assert r - 0.02 <= margin <= r + 1e-12
    assert np.all(np.array(lp_x[0::2]) < -1.5) and np.all(np.array(lp_x[1::2]) > 1.5)
    np.testing.assert_array_equal(held, [held[0]] * len(S))
    # hold 0 (the paper's design): the LP's center
    H, theta = _cell(S[1])
    c, r = _lp(H, theta)
    np.testing.assert_array_equal(held_center(H, theta, 4, held[0], c, r, 0.0), c)


def test_a_center_farther_from_optimal_than_the_tolerance_is_dropped() -> None:
    """A kept point short of the optimal radius by more than the tolerance (or than half of
    the radius) gives way to the LP's center."""
    H, theta = _cell(0.0)
    c, r = _lp(H, theta)  # r = 1.125
    below = c + np.array([0.0, -0.05])  # 0.05 m closer to the bottom face
    np.testing.assert_array_equal(held_center(H, theta, 4, below, c, r, 0.02), c)
    np.testing.assert_array_equal(held_center(H, theta, 4, below, c, r, 0.06), below)
    # a huge tolerance still keeps the center at least r / 2 inside the cell
    far = c + np.array([0.0, -0.7])
    np.testing.assert_array_equal(held_center(H, theta, 4, far, c, r, 10.0), c)


class _Pair:
    """Agents 0 and 1 flown by the C agents and by the Python agents' ``Neighbourhoods``
    from the same measured positions (ideal network)."""

    def __init__(self, design: str, hold: float | None = None) -> None:
        lib = load_library(design=design)
        self.settings = ControllerSettings(design=design, center_hold=hold)
        self.swarm = OnboardSwarm(lib, 2, self.settings)
        self.agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(2)]
        for i in range(2):
            self.swarm.init(i, Mode.DEPLOY)
        self.python = Neighbourhoods(lib, self.settings, 1.0)
        self.params, self.k = lib.design.params, 0

    def sample(self, s: float, members=(0, 1)) -> tuple[np.ndarray, np.ndarray]:
        """Agent 0's center from the C agent and from the Python one."""
        pos = np.array([[0.0, 0.0], [s, 2.5]])
        x = np.array([hover_state(p, self.params) for p in pos])
        _, outs = self.swarm.sample(0.2 * self.k, x, self.agents, W)
        self.k += 1
        views = self.python.shared(list(members), x, W, [], {}, False)
        return outs[0]["center"].copy(), views[0].center


@pytest.mark.parametrize(("design", "hold"), [("flight", None), ("paper", None), ("flight", 0.0)])
def test_c_and_python_agents_hold_the_center_alike(design: str, hold: float | None) -> None:
    """The flight design's agent 0 keeps its first center while the LP's flips between the
    cell's ends at every sample; the paper's design (and hold 0) follows the LP. The C
    agent's center is the Python agent's."""
    pair = _Pair(design, hold)
    centers = []
    for s in S:
        c, py = pair.sample(s)
        np.testing.assert_allclose(c, py, rtol=0, atol=1e-12)
        centers.append(c[0])
    if design == "flight" and hold is None:
        assert CENTER_HOLD["flight"] == ControllerSettings(design="flight").hold == 0.02
        assert centers == [centers[0]] * len(S) and centers[0] < -1.5
    else:
        assert all(x < -1.5 for x in centers[0::2]) and all(x > 1.5 for x in centers[1::2])


def test_the_center_is_forgotten_at_a_sample_without_a_cell() -> None:
    """A sample at which agent 0 has no cell in DEPLOY or AVOID (here: no members) clears
    the Python agents' memory, and the next sample takes the LP's center afresh."""
    pair = _Pair("flight")
    c0, _ = pair.sample(S[0])
    assert c0[0] < -1.5 and set(pair.python.centers) == {0, 1}
    pair.python.shared([], np.zeros((2, 12)), W, [], {}, False)  # no members: forgotten
    assert pair.python.centers == {}
    x = np.array([hover_state(p, pair.params) for p in ([0.0, 0.0], [S[1], 2.5])])
    views = pair.python.shared([0, 1], x, W, [], {}, False)
    assert views[0].center[0] > 1.5  # the LP's, not the one held before


def test_the_setting_reads_from_toml_and_defaults_to_the_design() -> None:
    sc = builtin("deploy")
    assert sc.center_hold is None and sc.controller_settings.hold == 0.0
    assert sc.with_overrides(design="flight").controller_settings.hold == 0.02
    data = sc.to_dict()
    assert "center_hold" not in data["controller"]
    data["controller"]["center_hold"] = 0.05
    back = type(sc).from_dict(data)
    assert back.center_hold == 0.05 and back.to_dict()["controller"]["center_hold"] == 0.05
    data["controller"]["center_hold"] = -1.0
    with pytest.raises(ScenarioError, match="center_hold"):
        type(sc).from_dict(data)


def test_incoming_qball_seed_14_no_longer_reorganises_late() -> None:
    """``incoming`` seed 14 on the Qball-X4 (flight design, 80 s): at rest from 38 s, a
    near-degenerate cell's LP center moved by 0.13 m at 67.6 s under the noise and the swarm
    re-organised until 95 s, two agents 0.053 and 0.059 m off their centers at 80 s. With
    the held centers every criterion holds; with center_hold = 0 (the rule before) it fails
    as it did."""
    sc = load_scenario("incoming", seed=14).with_overrides(duration=80.0, design="flight")
    sc = replace(sc, realism=QBALL)
    assert check_success(simulate(sc)) == []
    before = check_success(simulate(replace(sc, center_hold=0.0)))
    assert any("from its Chebyshev center" in f for f in before)


def test_incoming_qball_seed_10_settles_again_within_twice_the_scenario() -> None:
    """``incoming`` seed 10 on the Qball-X4 over twice its 50 s (as ``qball`` runs twice
    ``deploy``'s 40 s): the corner cell whose near-optimal centers span 1.8 m jumps once at
    71.8 s (0.74 m) and the swarm is at rest again, every criterion met, by 100 s."""
    sc = load_scenario("incoming", seed=10).with_overrides(duration=100.0, design="flight")
    assert check_success(simulate(replace(sc, realism=QBALL))) == []
