"""Joining agents that keep apart (``joining = "cells"``, beyond Section IV-C): two agents
joining at one corner of W collide when both fly to its closest point, as in the paper;
with their buffered cells as terminal sets they keep the safety distance and join."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavmpc.agent.settings import Mode
from uavmpc.geometry import Workspace
from uavmpc.scenarios import AgentSpec, Scenario, ScenarioError
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import simulate
from uavmpc.sweep.trials import SETTLE, trial_scenario

W = Workspace.square(20.0)
#: Three deploying agents; agents 4 and 5 start symmetric about W's diagonal, outside the
#: corner (10, 10), which is the closest point of W for both.
CORNER = Scenario(
    "corner",
    W,
    tuple(
        AgentSpec(p) for p in ((-5.0, -5.0), (5.0, -5.0), (-5.0, 5.0), (16.0, 12.0), (12.0, 16.0))
    ),
    40.0,
)


@pytest.fixture(scope="module")
def runs() -> dict:
    return {j: simulate(dataclasses.replace(CORNER, joining=j)) for j in ("direct", "cells")}


def test_direct_joining_agents_collide_at_the_corner(runs) -> None:
    d, _, pair = runs["direct"].closest
    assert d < 0.1 and set(pair) == {3, 4}


def test_joining_cells_keep_the_safety_distance_and_join(runs) -> None:
    traj = runs["cells"]
    assert check_success(traj) == []
    assert traj.closest[0] > CORNER.safety_distance
    assert np.all(traj.mode[-1] == Mode.DEPLOY)
    entered = {e.agent for e in traj.events if e.kind == "enter_w"}
    assert entered == {3, 4}
    assert traj.qp_failures.sum() == 0


def test_joining_setting_is_checked() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.joining.*'direct' or 'cells'"):
        dataclasses.replace(CORNER, joining="straight")
    data = dataclasses.replace(CORNER, joining="cells").to_dict()
    assert Scenario.from_dict(data).joining == "cells"


def test_a_joiner_by_a_corner_of_the_crazyflie_lab_joins() -> None:
    """The joining agents' box scales with W (``JOINING_BOX_SHARE``): with a margin of 5 m
    about the lab's 4 m square this trial's last joiner, by a corner of W, had its Chebyshev
    center so far outside W that its contracted cell never reached in, and it waited outside
    the corner to the end."""
    sc = dataclasses.replace(trial_scenario("crazyflie-incoming", 10, 43), joining="cells")
    assert check_success(simulate(sc, settle=SETTLE)) == []
