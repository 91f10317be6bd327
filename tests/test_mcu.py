"""The onboard C on flight MCUs (issue 11, items 3-5): the manifest's onboard sources and
``mcu/replay.c`` built with -Werror for a Cortex-M4F (float) and a Cortex-M7 (double) and for
the host (gcc and clang, both precisions), then every QP and LP of a recorded ``deploy``
replayed under QEMU and on the host.

Tolerances:

- QEMU against the host build of the same precision: **bitwise equal** (statuses, iterations,
  working sets, z, centers, radii). Both sides are built with ``-ffp-contract=off`` (no fused
  multiply-adds, which the M4F/M7 FPUs have and x86-64 without -mfma does not; with
  ``-ffp-contract=fast`` the M4F's statuses and iterations differ from the host's and its z
  by up to 4e-3 on these QPs, measured), both do
  IEEE-754 binary32/binary64 arithmetic rounded to nearest (x86-64 SSE2; the Arm FPU leaves
  reset with flush-to-zero and default-NaN off), and the onboard sources call only sqrt,
  fabs, fmin and fmax from libm, which IEEE-754 specifies exactly (sqrt correctly rounded),
  so newlib and glibc cannot differ.
- gcc against clang on the host: bitwise equal, for the same reasons.
- float against double: first inputs within ``FLOAT_INPUT_ATOL``, Chebyshev centers and
  radii within ``FLOAT_LP_ATOL`` (see there), equal statuses.

Skips (with the reason) when ``arm-none-eabi-gcc``/``qemu-system-arm`` or clang are missing.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from uavmpc import MpcSolver, QpStatus, load_library
from uavmpc.mcu import (
    BOARD_TIMER_HZ,
    M4F,
    M7,
    MCU_TARGETS,
    Guard,
    Instances,
    ReplayResult,
    build,
    build_calibration,
    calibrate,
    host_target,
    instances_from,
    instructions,
    missing_tools,
    run,
)
from uavmpc.scenarios import builtin
from uavmpc.sim.simulator import simulate

NU = 4
#: |u_float - u_double| allowed on the first inputs: 1 % of their bound (0.015, the
#: deviation of a rotor input from hover), a change of thrust the closed loop does not
#: notice. Float rounds a parameter to 6e-8 of itself (2e-6 m of a 30 m position); the QP's
#: conditioning makes that up to 1.1e-4 on these inputs (measured, 0.71 % of the bound).
FLOAT_INPUT_ATOL = 0.01 * 0.015
#: |c_float - c_double| and |r_float - r_double| [m]: about 10 float ulps at the 20 m scale
#: of the cells (1.9e-6 m per ulp); measured 1.7e-6 m.
FLOAT_LP_ATOL = 2e-5
HOSTS = {
    (cc, single): host_target(cc, single) for cc in ("gcc", "clang") for single in (False, True)
}
MISSING = missing_tools()
needs_mcu = pytest.mark.skipif(
    bool(MISSING), reason=f"missing {', '.join(MISSING)} (apt-get install gcc-arm-none-eabi "
    "libnewlib-arm-none-eabi qemu-system-arm)"
)  # fmt: skip
needs_clang = pytest.mark.skipif(shutil.which("clang") is None, reason="clang is not installed")


@pytest.fixture(scope="module")
def recorded():
    return simulate(builtin("deploy"), record=True).recorded


@pytest.fixture(scope="module")
def instances(recorded) -> Instances:
    """Every QP (7 agents x 201 steps) and every cell of a recorded deploy."""
    return instances_from(recorded)


@pytest.fixture(scope="module")
def out_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("mcu")


@pytest.fixture(scope="module")
def replay(mcu_programs, instances):
    """``replay(target)``: its run on ``instances``, once per target in this module, with no
    guard beyond the solver's defaults."""
    results: dict[str, ReplayResult] = {}

    def get(target) -> ReplayResult:
        key = f"{target.name}-{target.precision}"
        if key not in results:
            results[key] = run(mcu_programs(target)["replay"], instances)
        return results[key]

    return get


def _assert_same(a: ReplayResult, b: ReplayResult) -> None:
    for field in ("status", "iterations", "n_active"):
        np.testing.assert_array_equal(a.qp[field], b.qp[field], err_msg=f"QP {field}")
    np.testing.assert_array_equal(a.qp["z"], b.qp["z"], err_msg="QP z")
    for field in ("status", "iterations", "center", "radius"):
        np.testing.assert_array_equal(a.lp[field], b.lp[field], err_msg=f"LP {field}")


@pytest.mark.parametrize("single", [False, True], ids=["double", "float"])
@pytest.mark.parametrize("cc", ["gcc", pytest.param("clang", marks=needs_clang)])
def test_host_build_runs_every_instance(cc, single, instances, replay) -> None:
    res = replay(HOSTS[(cc, single)])
    assert len(res.qp) == len(instances.qp_stream) >= 100
    assert len(res.lp) == len(instances.lp_nfaces) >= 100
    assert (res.lp["status"] == 0).all() and (res.qp["status"] == 0).all()
    # the replay's own worst-case readings (issue 11 item 5) agree with its records
    assert res.max_qp_iterations == res.qp["iterations"].max()
    assert res.max_lp_iterations == res.lp["iterations"].max()
    assert f"{len(res.qp)} QPs (max iterations {res.max_qp_iterations})" in res.console


@needs_clang
@pytest.mark.parametrize("single", [False, True], ids=["double", "float"])
def test_gcc_and_clang_builds_agree_bitwise(single, replay) -> None:
    _assert_same(replay(HOSTS[("gcc", single)]), replay(HOSTS[("clang", single)]))


def test_optimized_host_build_agrees_bitwise(replay) -> None:
    """The benchmarks time the replay built with the library's flags (-O3
    -fno-math-errno); it solves bit for bit what the -O2 build these tests check solves."""
    fast = host_target("gcc", optimized=True)
    assert fast.name != HOSTS[("gcc", False)].name  # two builds, not one cached twice
    _assert_same(replay(fast), replay(HOSTS[("gcc", False)]))


def test_host_replay_equals_the_simulators_solver(recorded, instances, replay) -> None:
    """The replay (one workspace, reset per agent) solves what the simulator's per-agent
    solvers solved: the library's solve of the same stream gives the same inputs."""
    res = replay(HOSTS[("gcc", False)])
    lib = load_library()
    solvers = {a: MpcSolver(lib) for a in np.unique(instances.qp_stream)}
    order = np.argsort(recorded.qp_agent, kind="stable")
    u = np.array(
        [
            solvers[a].solve_packed(p, eta).u * eta
            for a, p, eta in zip(
                instances.qp_stream,
                instances.qp_params,
                recorded.qp_effectiveness[order],
                strict=True,
            )
        ]
    )
    np.testing.assert_allclose(res.qp["z"][:, :NU], u, rtol=0, atol=1e-12)


@needs_mcu
@pytest.mark.parametrize("target", MCU_TARGETS, ids=[t.name for t in MCU_TARGETS])
def test_qemu_equals_the_host_build_bitwise(target, replay) -> None:
    mcu = replay(target)
    _assert_same(mcu, replay(HOSTS[("gcc", target.single)]))
    assert mcu.max_qp_iterations == mcu.qp["iterations"].max()
    assert 0 < mcu.stack_used < 16 * 1024  # the linker scripts' STACK_SIZE
    assert mcu.work_size > 0 and (mcu.qp["ticks"] > 0).all()


@needs_mcu
def test_float_build_inputs_match_double(replay) -> None:
    """The M4F's float solves against the M7's double ones, on the same closed-loop QPs
    and cells."""
    f, d = replay(M4F), replay(M7)
    du = f.qp["z"][:, :NU] - d.qp["z"][:, :NU]
    np.testing.assert_allclose(du, 0.0, rtol=0, atol=FLOAT_INPUT_ATOL)
    np.testing.assert_array_equal(f.lp["status"], d.lp["status"])
    np.testing.assert_allclose(f.lp["center"], d.lp["center"], rtol=0, atol=FLOAT_LP_ATOL)
    np.testing.assert_allclose(f.lp["radius"], d.lp["radius"], rtol=0, atol=FLOAT_LP_ATOL)


@needs_mcu
def test_float_build_statuses_match_double(replay) -> None:
    f, d = replay(M4F), replay(M7)
    np.testing.assert_array_equal(f.qp["status"], d.qp["status"])


@needs_mcu
@pytest.mark.parametrize("target", MCU_TARGETS, ids=[t.name for t in MCU_TARGETS])
def test_timer_ticks_count_instructions(target, out_root) -> None:
    """What instructions() assumes: a loop of 2 instructions per iteration counts 2 per
    iteration, plus the few of the timer reads."""
    elf = build_calibration(target, out_root / f"calibrate-{target.name}")
    iterations, ticks = calibrate(target, elf)
    assert 2 * iterations <= instructions(ticks) <= 2 * iterations + 20


@needs_mcu
def test_worst_case_guard_stops_solves_on_the_mcu(instances, mcu_programs) -> None:
    """Issue 11 item 5 on the M7: an iteration cap and a time budget per solve, read
    through the board timer's uavmpc_clock_s() (virtual time under QEMU: 8 ns per
    instruction). Solves that run out stop with their status and write nothing; the rest
    solve. (Unguarded, these QPs take at most 17 iterations and 449,000 instructions; a cap
    or budget below a cold start's cost, e.g. 3 iterations or 800 us here, stops every solve,
    since a stopped solve drops the hot start.)"""
    prog = mcu_programs(M7)["replay"]
    capped = run(prog, instances, guard=Guard(max_iter=12)).qp
    stopped = capped["status"] == QpStatus.MAX_ITER
    assert stopped.any() and (capped["status"][~stopped] == QpStatus.OPTIMAL).any()
    assert (capped["status"][~stopped] == QpStatus.OPTIMAL).all()
    assert (capped["iterations"][stopped] == 12).all() and (capped["z"][stopped] == 0).all()
    budget_us = 1500  # 187,500 instructions
    timed = run(prog, instances, guard=Guard(time_budget_us=budget_us)).qp
    late = timed["status"] == QpStatus.TIME_LIMIT
    assert late.any() and (timed["status"][~late] == QpStatus.OPTIMAL).any()
    assert (timed["status"][~late] == QpStatus.OPTIMAL).all()
    # a solve stops only once past its budget (checked once per iteration)
    assert (timed["ticks"][late] >= budget_us * 1e-6 * BOARD_TIMER_HZ).all()
    assert (timed["z"][late] == 0).all()


def test_a_relative_build_directory_works(instances, tmp_path, monkeypatch) -> None:
    """The programs run from a working directory of their own: a relative out_dir must
    still find them."""
    monkeypatch.chdir(tmp_path)
    prog = build(host_target("gcc"), Path("relative"))
    first = Instances(*(getattr(instances, f.name)[:3] for f in dataclasses.fields(instances)))
    assert (run(prog, first).qp["status"] == 0).all()
