"""The onboard C agent in the simulator (issue 11): ``incoming`` with the C agents against the
Python agents, and the harness's overhead, wall time over the time spent inside the
generated code (the agents' two calls per sample; the QPs and LPs alone)."""

from __future__ import annotations

import pytest

from uavmpc.scenarios import builtin
from uavmpc.sim.simulator import simulate


def overhead(traj) -> dict[str, float]:
    """Wall time of a run over the time inside the C agents, and over the QP and LP solves."""
    solvers = float(traj.qp_times.sum() + traj.lp_times.sum())
    inside = traj.phase_times.get("agents", 0.0)
    return {
        "wall_over_agents": round(traj.wall_time / inside, 2) if inside else None,
        "wall_over_solvers": round(traj.wall_time / solvers, 2),
    }


@pytest.mark.parametrize("agent", ["c", "python"])
def test_incoming_by_agent(benchmark, agent: str) -> None:
    scenario = builtin("incoming")
    benchmark.group = "onboard"
    traj = benchmark.pedantic(
        simulate, args=(scenario,), kwargs={"onboard": agent == "c"}, rounds=3, warmup_rounds=1
    )
    steps, wall = len(traj.t), benchmark.stats.stats.median
    benchmark.extra_info.update(
        agent=agent,
        ms_per_step=round(1e3 * wall / steps, 3),
        real_time_factor=round(scenario.duration / wall, 1),
        **overhead(traj),
    )
