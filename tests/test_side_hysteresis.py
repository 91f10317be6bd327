"""The hysteresis of the sides of the outgoing agents' paths (``"regions"`` avoidance,
``ControllerSettings.side_margin``): an agent keeps the side it kept at the previous sample
unless another is deeper by more than the margin, in the Python agent
(``Corridors.sides``, ``SideMemory``, ``Neighbourhoods``) and in the onboard C agent
(``regions.c``) alike; and the two campaign trials it was made for."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavmpc.agent.neighbourhood import Neighbourhoods
from uavmpc.agent.onboard import OnboardAgent, OnboardSwarm
from uavmpc.agent.regions import BEHIND, LEFT, RIGHT, Corridors, SideMemory
from uavmpc.agent.settings import ControllerSettings, Mode
from uavmpc.geometry import Workspace
from uavmpc.model import hover_state
from uavmpc.native import load_library
from uavmpc.scenarios import load_realism
from uavmpc.sim.simulator import simulate
from uavmpc.sweep.trials import SETTLE, TrialSpec, n_agents_of, run_trial, trial_scenario

REPO = Path(__file__).resolve().parents[1]

W = Workspace.from_vertices([[0, 0], [20, 0], [20, 20], [0, 20]])
#: The faulty agent at (3, 10) leaves along y = 10 towards (30, 10); agent 0 lies on that
#: line 5.5 m ahead of it, its measured y off the line by this noise (m), changing sign.
NOISE = (0.03, -0.02, 0.025, -0.03, 0.01, -0.015, 0.02, -0.025)
START, EXIT, AHEAD, FAR = (3.0, 10.0), (30.0, 10.0), 8.5, (10.0, 17.0)


def test_sides_alternate_on_the_line_without_hysteresis_and_stay_with_it() -> None:
    paths = Corridors.through([START], [EXIT], 1.5)
    points = np.array([[[AHEAD, 10.0 + e]] for e in NOISE])
    fresh = [int(paths.sides(p)[0, 0]) for p in points]
    assert fresh == [LEFT, RIGHT] * 4  # left of the path where y > 10
    kept, previous = [], None
    for p in points:
        previous = paths.sides(p, previous, 0.25)
        kept.append(int(previous[0, 0]))
    assert kept == [LEFT] * 8
    # margin 0: kept only on an exact tie, so it alternates as without memory
    previous, zero = None, []
    for p in points:
        previous = paths.sides(p, previous, 0.0)
        zero.append(int(previous[0, 0]))
    assert zero == fresh


def test_another_side_deeper_by_more_than_the_margin_wins() -> None:
    paths = Corridors.through([START], [EXIT], 1.5)
    left = np.array([[LEFT]])
    # 0.1 m right of the line: right deeper by 0.2 <= 0.25, left kept
    assert paths.sides([[AHEAD, 9.9]], left, 0.25)[0, 0] == LEFT
    # 0.15 m right: deeper by 0.3 > 0.25, right
    assert paths.sides([[AHEAD, 9.85]], left, 0.25)[0, 0] == RIGHT
    # 3 m behind the agent and 0.1 m left of its line: behind deeper by 2.9
    assert paths.sides([[0.0, 10.1]], left, 0.25)[0, 0] == BEHIND
    # -1: no side kept (a new path), assigned afresh
    assert paths.sides([[AHEAD, 9.9]], [[-1]], 0.25)[0, 0] == RIGHT


def test_the_memory_keeps_the_paths_of_the_last_sample_only() -> None:
    memory = SideMemory()
    memory.keep({0: ([7], [RIGHT])})
    assert memory.previous(0, [7, 9]).tolist() == [RIGHT, -1]  # 9: a new path
    assert memory.previous(1, [7]).tolist() == [-1]  # an agent that kept none
    memory.keep({0: ([9], [BEHIND])})  # 7 left W: forgotten
    assert memory.previous(0, [7, 9]).tolist() == [-1, BEHIND]
    memory.keep({})
    assert memory.previous(0, [9]).tolist() == [-1]


class _Pair:
    """Agent 0 on the faulty agent 2's exit line, agent 1 away from it, flown by the C
    agents and by the Python agents' ``Neighbourhoods.shared`` from the same positions."""

    def __init__(self, margin: float) -> None:
        lib = load_library()
        self.settings = ControllerSettings(avoidance="regions", side_margin=margin)
        self.swarm = OnboardSwarm(lib, 3, self.settings)
        self.agents = [OnboardAgent(i, Mode.DEPLOY, lib.design.params) for i in range(3)]
        for i in range(3):
            self.swarm.init(i, Mode.DEPLOY)
        self.agents[2].fail(np.array([0.5, 1, 1, 1]), np.array(EXIT))
        self.python = Neighbourhoods(lib, self.settings, 1.0)
        self.params, self.k = lib.design.params, 0

    def sample(self, y0: float, faulty=START) -> tuple[np.ndarray, np.ndarray | None]:
        """Agent 0's objective from the C agent and from the Python one (None outside
        AVOID), with agent 0 at (AHEAD, y0) and the faulty agent at ``faulty``."""
        pos = np.array([[AHEAD, y0], FAR, faulty], dtype=float)
        x = np.array([hover_state(p, self.params) for p in pos])
        _, outs = self.swarm.sample(0.2 * self.k, x, self.agents, W)
        self.k += 1
        inside = bool(W.contains(pos[2], tol=0.0))
        leaving = [2] if inside else []
        views = self.python.shared([0, 1], x, W, leaving, {2: np.array(EXIT)}, inside)
        assert outs[0]["mode"] == (Mode.AVOID if inside else Mode.DEPLOY)
        return outs[0]["target"].copy(), views[0].target


def _side(target: np.ndarray) -> int:
    assert abs(target[1] - 10.0) > 1.5  # out of the corridor, on one side
    return LEFT if target[1] > 10.0 else RIGHT


@pytest.mark.parametrize(("margin", "expected"), [(0.0, [LEFT, RIGHT] * 4), (0.25, [LEFT] * 8)])
def test_c_and_python_agents_alternate_without_and_keep_their_side_with_it(
    margin, expected
) -> None:
    """On a noisy measurement of a point of the exit line, agent 0's objective jumps across
    the corridor at every sample without the hysteresis (margin 0: the rule before it) and
    stays on its first side with it; the C agent's objective is the Python agent's."""
    pair, sides = _Pair(margin), []
    for e in NOISE:
        c, py = pair.sample(10.0 + e)
        np.testing.assert_allclose(c, py, rtol=0, atol=1e-9)
        sides.append(_side(c))
    assert sides == expected


def test_the_side_is_forgotten_when_the_path_disappears() -> None:
    """Agent 0 keeps the left side 0.05 m right of the line while the path stays; once the
    faulty agent's measurement leaves W (no path, DEPLOY) and comes back, the path is new
    and agent 0 takes the side it lies deepest in, right, in C and Python alike."""
    pair = _Pair(0.25)
    for y0, side in ((10.02, LEFT), (9.95, LEFT), (9.95, LEFT)):
        c, py = pair.sample(y0)
        np.testing.assert_allclose(c, py, rtol=0, atol=1e-9)
        assert _side(c) == side
    _, none = pair.sample(9.95, faulty=(25.0, 10.0))  # out of W
    assert none is None
    c, py = pair.sample(9.95)  # back inside: a new path
    np.testing.assert_allclose(c, py, rtol=0, atol=1e-9)
    assert _side(c) == RIGHT


QBALL_REALISM = load_realism(REPO / "examples" / "qball-realism.toml")
CAMPAIGN = (("avoidance", "regions"), ("design", "flight"), ("realism", QBALL_REALISM))


@pytest.mark.parametrize("seed", [73, 242])
def test_the_campaign_trials_that_collided_keep_apart_either_way(seed: int) -> None:
    """Seeds 73 and 242 of ``uavmpc-sweep --scenario outgoing --agents 5:30 --design flight
    --realism examples/qball-realism.toml --avoidance regions`` collided with the sides taken
    afresh at every sample (side_margin = 0: 0.39 and 0.77 m) while the faulty agent went
    straight out at up to 5 m/s; with the hysteresis they met every criterion (1.07 and
    1.39 m). Now the reference governor moves the faulty agent's objective too, at the
    design's ``exit_speed`` (2.2 m/s): both meet every criterion either way (measured 1.48
    and 1.55 m with the hysteresis, 1.22 and 1.62 m without; seed 73 is the closest of
    seeds 0-499 without it)."""
    spec = TrialSpec("outgoing", seed, n_agents_of(seed, 5, 30), None, CAMPAIGN)
    for settings in (CAMPAIGN, (*CAMPAIGN, ("side_margin", 0.0))):
        row = run_trial(replace(spec, settings=settings))
        assert row["error"] == "" and row["success"], row["failures"]
        assert row["min_separation"] > 1.1


def test_the_python_agents_fly_that_trial_as_the_c_agents_do() -> None:
    """Seed 242 on the Python agents, with the hysteresis and without: apart as on the C
    agents (1.55 m and 1.62 m there)."""
    sc = trial_scenario("outgoing", n_agents_of(242, 5, 30), 242)
    sc = replace(sc, **dict(CAMPAIGN))
    for margin in (0.0, 0.25):
        run = simulate(replace(sc, side_margin=margin), onboard=False, settle=SETTLE)
        assert run.closest[0] > 1.4
