"""Instances for the benchmarks: QPs and LPs recorded from closed-loop runs of the paper's
three scenarios, and large deploying swarms for the scaling curve."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from uavmpc import load_library
from uavmpc.agent.settings import Mode
from uavmpc.geometry import Workspace
from uavmpc.model import NU, NX
from uavmpc.scenarios import AgentSpec, Scenario, builtin, random_positions
from uavmpc.sim.simulator import simulate

SCENARIOS = ("deploy", "outgoing", "incoming")
#: What the agent was doing when it solved the QP (Section IV).
FAMILY = {
    Mode.DEPLOY: "deploying",
    Mode.AVOID: "barycenter",
    Mode.OUTGOING: "leaving",
    Mode.INCOMING: "joining",
    Mode.LEFT: "left",
}
#: Area per agent of the paper's runs: 7 agents in the 20 m square [m^2].
AREA_PER_AGENT = 400.0 / 7


@dataclass(frozen=True)
class RecordedQps:
    """QPs in the order the agents solved them.

    Attributes
    ----------
    params : (M, nparams) array
    effectiveness : (M, 4) array
    stream : (M,) int array
        One number per (scenario, agent): the QPs of a stream share one warm start.
    family : (M,) str array
        ``FAMILY`` of the agent's mode.
    """

    params: np.ndarray
    effectiveness: np.ndarray
    stream: np.ndarray
    family: np.ndarray


@cache
def _recorded(name: str):
    return simulate(builtin(name), record=True).recorded


@cache
def scenario_qps() -> RecordedQps:
    """Every QP of the three built-in scenarios (about 6000)."""
    parts = [_recorded(name) for name in SCENARIOS]
    return RecordedQps(
        params=np.concatenate([r.qp_params for r in parts]),
        effectiveness=np.concatenate([r.qp_effectiveness for r in parts]),
        stream=np.concatenate([100 * s + r.qp_agent for s, r in enumerate(parts)]),
        family=np.concatenate([[FAMILY[Mode(m)] for m in r.qp_mode] for r in parts]),
    )


@cache
def scenario_cells() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H, theta, nfaces)`` of every Voronoi cell of the three scenarios (padded)."""
    parts = [_recorded(name) for name in SCENARIOS]
    return tuple(
        np.concatenate([getattr(r, f"lp_{k}") for r in parts]) for k in ("H", "theta", "nfaces")
    )


def large_swarm(n_agents: int, duration: float, seed: int = 0) -> Scenario:
    """``n_agents`` hovering at random starts in a square W of ``AREA_PER_AGENT`` per agent
    (the paper's density), deploying."""
    W = Workspace.square(float(np.sqrt(AREA_PER_AGENT * n_agents)))
    starts = random_positions(W, n_agents, seed)
    agents = tuple(AgentSpec((float(x), float(y))) for x, y in starts)
    return Scenario(f"swarm-{n_agents}", W, agents, duration, seed=seed)


def inputs_and_slacks(x: np.ndarray, form: str) -> np.ndarray:
    """``[v_0..v_{Np-1}, s]`` (the condensed variables) from a solution of either form."""
    if form == "condensed":
        return x
    N, nz = load_library().dims["horizon"], load_library().dims["nz"]
    stage = (NX + NU) * N  # [v_0, x_1, ..., v_{N-1}, x_N] then the slacks
    return np.concatenate([x[:stage].reshape(N, NX + NU)[:, :NU].ravel(), x[stage:]])[:nz]


@cache
def scenario_replay():
    """Every QP and LP of the three scenarios for ``uavmpc.mcu``'s replay: each agent's QPs
    together, in time order (one stream per scenario and agent), then every cell."""
    from uavmpc.mcu import Instances

    qps, (H, theta, nfaces) = scenario_qps(), scenario_cells()
    order = np.argsort(qps.stream, kind="stable")
    return Instances(qps.stream[order].astype(np.int32), qps.params[order], nfaces, H, theta)


def scenario_replay_qps():
    """:func:`scenario_replay` without the LPs, and the family of each of its QPs (in the
    replay's order)."""
    from uavmpc.mcu import Instances

    qps, inst = scenario_qps(), scenario_replay()
    m = inst.lp_H.shape[1]
    empty = Instances(
        inst.qp_stream, inst.qp_params, np.zeros(0, np.int32), np.zeros((0, m, 2)), np.zeros((0, m))
    )
    return empty, qps.family[np.argsort(qps.stream, kind="stable")]
