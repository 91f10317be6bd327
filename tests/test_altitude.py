"""A formation that changes its flight altitude during the run (issue 6, item 4): the
objective's z of (23) follows the scenario's ``altitude`` steps, the climb stays within
the vz bound of X, and the deployment is unchanged in the plane."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uavmpc.scenarios import Scenario, ScenarioError, builtin
from uavmpc.sim.metrics import SPEED_TOL, check_success
from uavmpc.sim.simulator import simulate

STEPS = ((10.0, 2.0), (40.0, 1.5))  # up 1 m at 10 s, down 0.5 m at 40 s


@pytest.fixture(scope="module")
def runs() -> dict:
    deploy = builtin("deploy").with_overrides(duration=60.0)
    return {
        "flat": simulate(deploy),
        "climbing": simulate(dataclasses.replace(deploy, altitude=STEPS)),
    }


def test_the_formation_reaches_each_altitude_within_the_vz_bound(runs) -> None:
    traj = runs["climbing"]
    z, vz = traj.x[..., 2], traj.x[..., 8]
    vz_bound = traj.state_bounds[5]
    assert np.all(np.abs(z[traj.t < 10.0] - 1.0) < 0.15)  # z_bar (with the transients) until 10 s
    k40 = np.searchsorted(traj.t, 40.0)
    np.testing.assert_allclose(z[k40 - 1], 2.0, atol=0.02)  # 1 m at <= 0.1 m/s: 10 s
    np.testing.assert_allclose(z[-1], 1.5, atol=0.02)
    climb = np.abs(vz[traj.t >= 10.0])  # before: the deployment's own transients (0.14 m/s)
    assert climb.max() > 0.09 and climb.max() <= vz_bound + SPEED_TOL
    assert check_success(traj) == []


def test_the_altitude_leaves_the_planar_deployment_alone(runs) -> None:
    flat, climbing = runs["flat"], runs["climbing"]
    np.testing.assert_allclose(climbing.x[-1, :, :2], flat.x[-1, :, :2], atol=0.02)


def test_altitude_steps_are_checked_and_round_trip() -> None:
    deploy = builtin("deploy").with_overrides(duration=60.0)
    with pytest.raises(ScenarioError, match=r"altitude: .*increasing times in \[0, duration\)"):
        dataclasses.replace(deploy, altitude=((20.0, 2.0), (10.0, 1.0)))
    with pytest.raises(ScenarioError, match=r"altitude: .*allowed: altitudes z > 0"):
        dataclasses.replace(deploy, altitude=((5.0, -1.0),))
    data = dataclasses.replace(deploy, altitude=STEPS).to_dict()
    assert Scenario.from_dict(data).altitude == STEPS
    data["altitude"] = [[1.0, "high"]]
    with pytest.raises(ScenarioError, match=r"altitude\[1\]"):
        Scenario.from_dict(data)
