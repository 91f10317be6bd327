"""Scaling: one sampling step of a deploying swarm of N agents (geometry, LPs, QPs and the
plant for every agent) for N = 10 ... 1000, in a workspace that grows with N."""

from __future__ import annotations

from dataclasses import replace

import pytest
from instances import large_swarm
from test_bench_onboard import overhead

from uavmpc.design import MpcDesign
from uavmpc.sim.simulator import simulate
from uavmpc.trees import library_for

SIZES = (10, 30, 100, 300, 1000)


def library(n_agents: int):
    """A tree whose neighbour tables hold the swarm (the packaged one takes 64 agents; a
    larger one, the next power of two, is generated on demand), else the packaged one."""
    if n_agents <= MpcDesign().max_agents:
        return None
    return library_for(replace(MpcDesign(), max_agents=1 << (n_agents - 1).bit_length()))


#: Simulated seconds per run: the first 4 s of deployment (20 steps), its busiest part.
DURATION = 4.0


@pytest.mark.parametrize("n_agents", SIZES)
def test_scaling_step(benchmark, n_agents: int) -> None:
    scenario = large_swarm(n_agents, DURATION)
    benchmark.group = "scaling"
    # five rounds: on these noisy machines a median of three let one slow second set the
    # curve's spread
    kwargs = {"library": library(n_agents)}
    traj = benchmark.pedantic(simulate, (scenario,), kwargs, rounds=5, warmup_rounds=1)
    steps = len(traj.t)  # every sample runs geometry, LPs and QPs; all but the last the plant
    wall = benchmark.stats.stats.median
    benchmark.extra_info.update(
        n_agents=n_agents,
        steps=steps,
        ms_per_step=round(1e3 * wall / steps, 3),
        us_per_agent_step=round(1e6 * wall / steps / n_agents, 2),
        us_per_agent_in_c_agents=round(1e6 * traj.phase_times["agents"] / steps / n_agents, 2),
        real_time_factor=round(DURATION / wall, 2),
        phases_s={k: round(v, 4) for k, v in traj.phase_times.items()},
        qp_failures=int(traj.qp_failures.sum()),
        **overhead(traj),
    )
