"""The closed loop's cost: the paper's three scenarios end to end (geometry, LPs, QPs and the
generated RK4 plant for every agent at every sample), per sampling step and against real
time."""

from __future__ import annotations

import pytest

from uavmpc.scenarios import builtin
from uavmpc.sim.simulator import simulate


@pytest.mark.parametrize("name", ["deploy", "outgoing", "incoming"])
def test_scenario_end_to_end(benchmark, name: str) -> None:
    scenario = builtin(name)
    benchmark.group = "scenario"
    traj = benchmark.pedantic(simulate, args=(scenario,), rounds=3, warmup_rounds=1)
    steps = len(traj.t)
    wall = benchmark.stats.stats.median
    benchmark.extra_info.update(
        steps=steps,
        ms_per_step=round(1e3 * wall / steps, 3),
        real_time_factor=round(scenario.duration / wall, 1),
        phases_s={k: round(v, 3) for k, v in traj.phase_times.items()},
    )
