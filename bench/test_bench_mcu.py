"""The onboard C on flight MCUs under QEMU (issue 11 item 4), and the float build against
the double one on the host (issue 13 item 5): every recorded QP and LP of the three
scenarios replayed by ``mcu/replay.c`` (``uavmpc.mcu``), one workspace hot-started along each
agent's stream; the agent's whole sample (``mcu/agent_replay.c``) of the paper's design, and
of the setpoint design on the Cortex-M4F against its targets (``-k setpoint``)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from instances import SCENARIOS, scenario_replay

from uavmpc.mcu import (
    M4F,
    MCU_TARGETS,
    Build,
    ReplayResult,
    build,
    estimated_us,
    flash_bytes,
    host_target,
    instructions,
    missing_tools,
    run,
)
from uavmpc.mcu.agent import AgentReplay, AgentSamples, record_agent_samples, run_agent
from uavmpc.scenarios import Scenario, builtin, load_scenario

#: alternated host rounds per precision (the host is noisy; ratios from the same run)
HOST_ROUNDS = 5
#: the setpoint design's agent on its two airframes' trees: the Crazyflie-scale built-ins
#: (which select it) and the Qball-X4's scenarios with ``design="setpoint"`` (the packaged
#: ``generated/setpoint``)
SETPOINT_SETS = {
    "crazyflie": ("crazyflie-deploy", "crazyflie-incoming", "crazyflie-outgoing"),
    "qball-x4": ("deploy", "incoming", "outgoing"),
}


def _stats(values: np.ndarray) -> dict[str, float]:
    return {
        "median": round(float(np.median(values)), 2),
        "p99": round(float(np.percentile(values, 99)), 2),
        "max": round(float(np.max(values)), 2),
    }


def _same(a: ReplayResult, b: ReplayResult) -> bool:
    fields = [(a.qp, b.qp, f) for f in ("status", "iterations", "z")]
    fields += [(a.lp, b.lp, f) for f in ("status", "center", "radius")]
    return all(np.array_equal(x[f], y[f]) for x, y, f in fields)


needs_mcu = pytest.mark.skipif(
    bool(missing_tools()), reason=f"missing {', '.join(missing_tools())}"
)


@needs_mcu
@pytest.mark.parametrize("target", MCU_TARGETS, ids=[t.name for t in MCU_TARGETS])
def test_mcu_replay(benchmark, tmp_path: Path, target) -> None:
    inst = scenario_replay()
    prog = build(target, tmp_path / "mcu")
    host = run(build(host_target("gcc", target.single), tmp_path / "host"), inst)
    benchmark.group = "mcu"
    res = benchmark.pedantic(run, args=(prog, inst), rounds=1, iterations=1)
    qp, lp = instructions(res.qp["ticks"]), instructions(res.lp["ticks"])
    benchmark.extra_info.update(
        target=target.name,
        machine=target.machine,
        chip=target.chip,
        clock_mhz=target.clock_hz / 1e6,
        precision=target.precision,
        qps=len(res.qp),
        lps=len(res.lp),
        qp_failed=int((res.qp["status"] != 0).sum()),
        lp_failed=int((res.lp["status"] != 0).sum()),
        flash_onboard_bytes=flash_bytes(prog.onboard_objects),
        flash_image_bytes=flash_bytes([prog.program]),
        qp_work_bytes=res.work_size,
        stack_bytes=res.stack_used,
        qp_instructions=_stats(qp),
        lp_instructions=_stats(lp),
        qp_est_us=_stats(estimated_us(qp, target)),
        lp_est_us=_stats(estimated_us(lp, target)),
        max_qp_iterations=res.max_qp_iterations,
        max_lp_iterations=res.max_lp_iterations,
        equal_to_host=_same(res, host),
    )


@cache
def _agent_samples() -> dict:
    """Every sample of every agent of the three scenarios, by scenario."""
    return {name: record_agent_samples(builtin(name)) for name in SCENARIOS}


def _agent_extra(
    target, res: list[AgentReplay], host: list[AgentReplay]
) -> tuple[dict, np.ndarray]:
    """What a replay of the agent's samples on ``target`` reports (``res``: one replay per
    scenario, ``host``: the same on the host build of its precision) and its instructions."""
    out = np.concatenate([r.out for r in res])
    same = all(
        np.array_equal(r.out[f], h.out[f], equal_nan=f == "setpoint")
        for r, h in zip(res, host, strict=True) for f in out.dtype.names if f != "ticks"
    )  # fmt: skip
    instr = instructions(out["ticks"])
    extra = dict(
        target=target.name,
        chip=target.chip,
        clock_mhz=target.clock_hz / 1e6,
        precision=target.precision,
        samples=len(out),
        agent_work_bytes=res[0].work_size,
        stack_bytes=max(r.stack_used for r in res),
        instructions=_stats(instr),
        est_us=_stats(estimated_us(instr, target)),
        max_qp_iterations=max(r.max_qp_iterations for r in res),
        qp_failed=int((out["qp_status"] != 0).sum()),
        qp_solver_failed=int((out["qp_status"] > 0).sum()),  # not skipped: solved and failed
        fallbacks=int((out["fallback"] >= 0).sum()),
        equal_to_host=same,
    )
    return extra, instr


@needs_mcu
@pytest.mark.parametrize("target", MCU_TARGETS, ids=[t.name for t in MCU_TARGETS])
def test_mcu_agent_replay(benchmark, tmp_path: Path, target) -> None:
    """The onboard agent's whole sample (broadcast + step) on the MCU, each scenario's
    samples replayed by ``mcu/agent_replay.c`` with one workspace per agent."""
    samples = _agent_samples()
    prog = build(target, tmp_path / "mcu", program="agent_replay")
    host_prog = build(host_target("gcc", target.single), tmp_path / "host", program="agent_replay")
    benchmark.group = "mcu-agent"
    res = benchmark.pedantic(
        lambda: [run_agent(prog, smp) for smp in samples.values()], rounds=1, iterations=1
    )
    host = [run_agent(host_prog, smp) for smp in samples.values()]
    benchmark.extra_info.update(_agent_extra(target, res, host)[0])


def _setpoint_scenario(name: str) -> Scenario:
    """Built-in ``name`` (seed 0) with the setpoint design (the Crazyflie's have it)."""
    sc = load_scenario(name, seed=0)
    setpoint = sc.controller_settings.design == "setpoint"
    return sc if setpoint else sc.with_overrides(design="setpoint")


def _setpoint_builds(tmp_path: Path, tree: Path) -> tuple[Build, Build]:
    """``agent_replay`` of ``tree`` for the M4F and the host in float."""
    host = host_target("gcc", single=True)
    m4f, host = (build(t, tmp_path / t.name, tree, "agent_replay") for t in (M4F, host))
    return m4f, host


@needs_mcu
@pytest.mark.parametrize("scenario_set", list(SETPOINT_SETS))
def test_mcu_setpoint_agent_replay(benchmark, tmp_path: Path, scenario_set: str) -> None:
    """The setpoint design's whole sample on the Cortex-M4F in float, every sample of every
    agent of the set's three scenarios, against its targets (a share of Ts, RAM per agent)."""
    scenarios = {name: _setpoint_scenario(name) for name in SETPOINT_SETS[scenario_set]}
    samples: dict[str, AgentSamples] = {n: record_agent_samples(s) for n, s in scenarios.items()}
    (tree,) = {smp.tree for smp in samples.values()}  # one airframe: one tree
    (ts,) = {s.mpc_design.params.Ts for s in scenarios.values()}
    prog, host_prog = _setpoint_builds(tmp_path, tree)
    benchmark.group = "mcu-setpoint"
    res = benchmark.pedantic(
        lambda: [run_agent(prog, smp, timeout=1800.0) for smp in samples.values()],
        rounds=1,
        iterations=1,
    )
    host = [run_agent(host_prog, smp, timeout=600.0) for smp in samples.values()]
    extra, instr = _agent_extra(M4F, res, host)
    share = _stats(100 * estimated_us(instr, M4F) / (ts * 1e6))
    benchmark.extra_info.update(
        extra,
        scenario_set=scenario_set,
        scenarios={n: len(s.inputs) for n, s in samples.items()},
        tree=str(tree),
        nu=next(iter(samples.values())).nu,
        ts_s=ts,
        pct_of_ts=share,
    )


def test_host_float_vs_double(benchmark, tmp_path: Path) -> None:
    """The replay's host builds (gcc -O2), float and double, run alternately; per-solve
    times [us] from CLOCK_MONOTONIC around each call."""
    inst = scenario_replay()
    progs = {s: build(host_target("gcc", s), tmp_path / str(s)) for s in (False, True)}
    qp: dict[bool, list[np.ndarray]] = {False: [], True: []}
    lp: dict[bool, list[np.ndarray]] = {False: [], True: []}
    solved: dict[bool, np.ndarray] = {}

    def rounds() -> None:
        for _ in range(HOST_ROUNDS):
            for single, prog in progs.items():
                res = run(prog, inst)
                qp[single].append(res.qp["ticks"] / 1e3)
                lp[single].append(res.lp["ticks"] / 1e3)
                solved[single] = res.qp["status"] == 0

    benchmark.group = "mcu-host"
    benchmark.pedantic(rounds, rounds=1, iterations=1)
    both = solved[False] & solved[True]  # a failed float solve runs to the iteration cap
    q = {s: _stats(np.concatenate([t[both] for t in ts])) for s, ts in qp.items()}
    m = {s: _stats(np.concatenate(t)) for s, t in lp.items()}
    benchmark.extra_info.update(
        qps=len(inst.qp_stream),
        qps_both_solved=int(both.sum()),
        lps=len(inst.lp_nfaces),
        rounds=HOST_ROUNDS,
        qp_double_us=q[False],
        qp_float_us=q[True],
        lp_double_us=m[False],
        lp_float_us=m[True],
        qp_float_over_double=round(q[True]["median"] / q[False]["median"], 3),
        lp_float_over_double=round(m[True]["median"] / m[False]["median"], 3),
    )
