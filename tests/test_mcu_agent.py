"""The onboard agent's whole sample (agent.h: broadcast, then step: modes, cell, LP,
objective, QP, fallback) on flight MCUs (issue 11 item 4): every sample of every agent of a
recorded ``deploy`` (7 agents x 201 samples), replayed by ``mcu/agent_replay.c`` with one
workspace per agent, on a Cortex-M4F (float) and a Cortex-M7 (double) under QEMU and on the
host; and the rules beyond the paper's: the working regions (``multi-outgoing``, its first
30 s: 10 s of three outgoing agents) and the joining cells (``incoming``, its first 10 s);
and the setpoint design's agent (3 inputs: roll and pitch setpoints, thrust), on its
Crazyflie tree (``crazyflie-outgoing``: its 10 s of deploying and 2 s past the rotor fault,
with the working regions).

Tolerances, for the reasons given in ``test_mcu.py``: the host replay equals the simulator's
own answers bitwise, and QEMU equals the host build of its precision bitwise. Float against
double: equal modes, flags and statuses, rotor input deviations within 1 % of their bound
and centres within FLOAT_LP_ATOL (``test_mcu.py``; the float agent's own last input, which
enters its next QP, carries its rounding along: measured 1.1e-4 at most).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.lib.recfunctions import structured_to_unstructured
from test_mcu import FLOAT_INPUT_ATOL, FLOAT_LP_ATOL, needs_mcu

from uavmpc.agent.settings import Mode
from uavmpc.mcu import M4F, M7, MCU_TARGETS, McuError, host_target
from uavmpc.mcu.agent import (
    OUTPUT_FIELDS,
    AgentReplay,
    AgentSamples,
    record_agent_samples,
    run_agent,
)
from uavmpc.scenarios import builtin, load_scenario

#: the rules beyond the paper's, each in a recorded run
RULES = {
    "regions": lambda: builtin("multi-outgoing").with_overrides(duration=30.0),
    "cells": lambda: replace(builtin("incoming").with_overrides(duration=10.0), joining="cells"),
}

VALUES = ("u", "u_tilde", "target", "center", "radius")


def assert_equal_to_the_simulator(res: AgentReplay, samples: AgentSamples) -> None:
    """Every field the replay writes equals the simulator's answer, bit for bit (the
    setpoint record too: NaN but in the setpoint design)."""
    for field in (*OUTPUT_FIELDS, *VALUES):
        np.testing.assert_array_equal(res.out[field], samples.answers[field], err_msg=field)
    setpoint = structured_to_unstructured(samples.answers["setpoint"])
    np.testing.assert_array_equal(res.out["setpoint"], setpoint, err_msg="setpoint")


@pytest.fixture(scope="module")
def samples() -> AgentSamples:
    return record_agent_samples(builtin("deploy"))


@pytest.fixture(scope="module")
def replay(mcu_programs, samples):
    """``replay(target)``: its run on ``samples``, once per target in this module."""
    results: dict[str, AgentReplay] = {}

    def get(target) -> AgentReplay:
        key = f"{target.name}-{target.precision}"
        if key not in results:
            results[key] = run_agent(mcu_programs(target)["agent_replay"], samples)
        return results[key]

    return get


def test_host_agent_replay_equals_the_simulator(samples, replay) -> None:
    res = replay(host_target("gcc"))
    assert len(res.out) == len(samples.inputs) >= 100
    assert_equal_to_the_simulator(res, samples)
    assert res.max_qp_iterations == res.out["iterations"].max()


@needs_mcu
@pytest.mark.parametrize("target", MCU_TARGETS, ids=[t.name for t in MCU_TARGETS])
def test_agent_on_qemu_equals_the_host_build_bitwise(target, replay) -> None:
    mcu = replay(target)
    host = replay(host_target("gcc", target.single)).out
    for field in mcu.out.dtype.names:
        if field != "ticks":
            np.testing.assert_array_equal(mcu.out[field], host[field], err_msg=field)
    assert 0 < mcu.stack_used < 16 * 1024 and mcu.work_size > 0


@needs_mcu
def test_float_agent_matches_double(replay) -> None:
    f, d = replay(M4F).out, replay(M7).out
    for field in OUTPUT_FIELDS:
        np.testing.assert_array_equal(f[field], d[field], err_msg=field)
    du = f["u_tilde"] - d["u_tilde"]
    np.testing.assert_allclose(du, 0.0, rtol=0, atol=FLOAT_INPUT_ATOL)
    cell = d["has_cell"] == 1
    np.testing.assert_allclose(f["center"][cell], d["center"][cell], rtol=0, atol=FLOAT_LP_ATOL)


@pytest.fixture(scope="module")
def rule_replay(mcu_programs):
    """``rule_replay(rule, target)``: the recorded samples of ``RULES[rule]`` and their replay
    on ``target``, once each in this module."""
    samples: dict[str, AgentSamples] = {}
    results: dict[tuple[str, str], AgentReplay] = {}

    def get(rule: str, target) -> tuple[AgentSamples, AgentReplay]:
        if rule not in samples:
            samples[rule] = record_agent_samples(RULES[rule]())
        key = (rule, f"{target.name}-{target.precision}")
        if key not in results:
            prog = mcu_programs(target)["agent_replay"]
            results[key] = run_agent(prog, samples[rule])
        return samples[rule], results[key]

    return get


@pytest.mark.parametrize("rule", sorted(RULES))
def test_host_replay_of_the_regions_and_cells_equals_the_simulator(rule, rule_replay) -> None:
    samples, res = rule_replay(rule, host_target("gcc"))
    assert len(res.out) == len(samples.inputs) >= 500
    assert_equal_to_the_simulator(res, samples)


@needs_mcu
@pytest.mark.parametrize("rule", sorted(RULES))
@pytest.mark.parametrize("target", MCU_TARGETS, ids=[t.name for t in MCU_TARGETS])
def test_regions_and_cells_on_qemu_equal_the_host_build_bitwise(rule, target, rule_replay) -> None:
    _, mcu = rule_replay(rule, target)
    _, host = rule_replay(rule, host_target("gcc", target.single))
    for field in mcu.out.dtype.names:
        if field != "ticks":
            np.testing.assert_array_equal(mcu.out[field], host.out[field], err_msg=field)
    assert 0 < mcu.stack_used < 16 * 1024


@pytest.fixture(scope="module")
def setpoint_replay(mcu_programs):
    """``setpoint_replay(target)``: the setpoint design's samples of a short
    ``crazyflie-outgoing`` (built from its tree, ``AgentSamples.tree``) and their replay on
    ``target``, once each in this module."""
    scenario = load_scenario("crazyflie-outgoing", seed=0).with_overrides(duration=12.0)
    samples = record_agent_samples(scenario)
    results: dict[str, AgentReplay] = {}

    def get(target) -> tuple[AgentSamples, AgentReplay]:
        key = f"{target.name}-{target.precision}"
        if key not in results:
            prog = mcu_programs(target, samples.tree)["agent_replay"]
            results[key] = run_agent(prog, samples)
        return samples, results[key]

    return get


def test_host_replay_of_the_setpoint_design_equals_the_simulator(setpoint_replay) -> None:
    samples, res = setpoint_replay(host_target("gcc"))
    assert samples.nu == 3 and res.out["u"].shape == (len(samples.inputs), 3)
    assert len(res.out) == len(samples.inputs) >= 1000
    assert_equal_to_the_simulator(res, samples)
    assert np.isfinite(res.out["setpoint"]).all() and (res.out["mode"] == Mode.OUTGOING).any()


@needs_mcu
def test_setpoint_design_on_the_m4f_equals_the_host_build_bitwise(setpoint_replay) -> None:
    _, mcu = setpoint_replay(M4F)
    _, host = setpoint_replay(host_target("gcc", single=True))
    for field in mcu.out.dtype.names:
        if field != "ticks":
            np.testing.assert_array_equal(mcu.out[field], host.out[field], err_msg=field)
    assert 0 < mcu.stack_used < 16 * 1024 and mcu.work_size > 0


def test_a_replay_of_another_design_refuses_the_samples(mcu_programs, setpoint_replay) -> None:
    samples, _ = setpoint_replay(host_target("gcc"))
    with pytest.raises(McuError, match="built from"):
        run_agent(mcu_programs(host_target("gcc"))["agent_replay"], samples)
