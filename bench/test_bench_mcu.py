"""The onboard C on flight MCUs under QEMU (issue 11 item 4), and the float build against
the double one on the host (issue 13 item 5): every recorded QP and LP of the three
scenarios replayed by ``mcu/replay.c`` (``uavmpc.mcu``), one workspace hot-started along each
agent's stream."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from instances import SCENARIOS, scenario_replay

from uavmpc.mcu import (
    MCU_TARGETS,
    ReplayResult,
    build,
    estimated_us,
    flash_bytes,
    host_target,
    instructions,
    missing_tools,
    run,
)
from uavmpc.mcu.agent import record_agent_samples, run_agent
from uavmpc.scenarios import builtin

#: alternated host rounds per precision (the host is noisy; ratios from the same run)
HOST_ROUNDS = 5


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
    host = [run_agent(host_prog, smp).out for smp in samples.values()]
    out = np.concatenate([r.out for r in res])
    same = all(
        np.array_equal(r.out[f], h[f]) for r, h in zip(res, host, strict=True)
        for f in out.dtype.names if f != "ticks"
    )  # fmt: skip
    instr = instructions(out["ticks"])
    benchmark.extra_info.update(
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
        fallbacks=int((out["fallback"] >= 0).sum()),
        equal_to_host=same,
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
