"""Silent failures, lost links and bad data in whole swarms: the C agents fly the Python
agents' trajectories (each with its own neighbour table and input checks), the others
spread over W again after a silent failure, a lost-link agent collides with nobody and
rejoins, a lost frame no longer means "alone", and a burst of bad measurements is ridden
through."""

from __future__ import annotations

import importlib.util
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uavmpc.agent.settings import ControllerSettings
from uavmpc.realism import ROTOR_TAU, Realism
from uavmpc.scenarios import QBALL, FaultSpec, ScenarioError, builtin, load_scenario
from uavmpc.scenarios.model import Scenario
from uavmpc.sim import disturbances
from uavmpc.sim.metrics import check_success, convergence_time
from uavmpc.sim.simulator import simulate
from uavmpc.sweep.trials import SETTLE, n_agents_of, trial_scenario

NETWORK = Realism(delay=0.2, packet_loss=0.3)


def both(scenario: Scenario, **kwargs):
    return simulate(scenario, onboard=True, **kwargs), simulate(scenario, onboard=False, **kwargs)


def assert_same(c, py, atol: float = 1e-9) -> None:
    for field in ("x", "u", "target", "cell_center"):
        np.testing.assert_allclose(getattr(c, field), getattr(py, field), rtol=0, atol=atol)
    np.testing.assert_array_equal(c.mode, py.mode)
    assert c.events == py.events


CASES = {
    "silent": (builtin("silent"), None),
    "lost-link": (builtin("lost-link"), None),
    "lost-link, lossy network": (builtin("lost-link"), NETWORK),
    "silent, flight, network": (builtin("silent").with_overrides(design="flight"), NETWORK),
    "lost-link, regions": (replace(builtin("lost-link"), avoidance="regions"), None),
    "frame loss": (builtin("deploy"), Realism(frame_loss=0.3)),
    "glitches, paper": (builtin("deploy"), Realism(nan_rate=0.02)),
    "glitches, flight": (  # on the rotor lag it is designed for
        builtin("deploy").with_overrides(design="flight"),
        Realism(rotor_tau=ROTOR_TAU, nan_rate=0.02, outlier_rate=0.02),
    ),
}


@pytest.mark.parametrize("case", CASES)
def test_the_c_agents_fly_the_python_agents_trajectories(case: str) -> None:
    """Each agent's own table (neighbours.c against uavmpc.agent.neighbours), its checks of
    its measurement and its keep-outs of the silent: the same trajectories to 1e-9 m
    (measured 1e-14 m), the same modes and events, rejections and drops included."""
    sc, realism = CASES[case]
    if realism is not None:
        sc = replace(sc, realism=realism)
    c, py = both(sc)
    assert_same(c, py)
    assert check_success(c) == []


def test_after_a_silent_failure_the_others_spread_over_w_again() -> None:
    """Agent 5 drops out at 20 s, announcing nothing: 2 s later (the neighbour timeout)
    every other agent drops it, and they deploy as 6: at rest on their new centers 14 s
    after the failure (seed 5), every criterion met; over seeds 0-5, 8-15 s."""
    traj = simulate(builtin("silent"))
    assert check_success(traj) == []
    lost = [e for e in traj.events if e.kind == "neighbour_lost"]
    assert {e.agent for e in lost} == {0, 1, 2, 3, 5, 6} and {e.time for e in lost} == {22.0}
    assert np.isnan(traj.x[101:, 4]).all()  # out of the run from 20.2 s
    assert convergence_time(traj) - 20.0 < 16.0


def test_a_lost_link_agent_holds_rejoins_and_the_others_keep_out_of_its_way() -> None:
    """Agent 5 neither hears nor is heard from 20 s to 30 s: at 22 s it is alone (holds its
    position), the others drop it and spread, keeping out of safety_distance around where
    they last knew it; heard again at 30 s it is back in the formation."""
    sc = builtin("lost-link")
    traj = simulate(sc)
    assert check_success(traj) == []
    alone = [e for e in traj.events if e.kind == "alone"]
    assert [(e.time, e.agent) for e in alone] == [(22.0, 4)]
    held = traj.x[111:150, 4, :2]  # 22.2-29.8 s
    assert np.ptp(held, axis=0).max() < 0.05
    gap = np.linalg.norm(traj.x[110:151, :, :2] - traj.x[110:151, 4:5, :2], axis=2)
    gap[:, 4] = np.inf
    assert gap.min() > sc.safety_distance
    assert traj.mode[-1, 4] == 0  # DEPLOY, on its center (check_success)


@pytest.mark.parametrize("seed", [3, 130])
def test_the_campaign_trials_where_a_lost_link_agent_was_run_into_no_longer_collide(seed: int):
    """Of a 200-trial lost-link campaign (flight design, Qball-X4 realism, N 5-30), trials 3
    and 130 came 0.95 m and 0.93 m close when the others spread over the lost agent's part
    of W and their new centers lay by where it held (a corner of W): with the ghosts'
    keep-outs they meet every criterion (closest 1.98 m and 1.99 m)."""
    sc = trial_scenario("lost-link", n_agents_of(seed, 5, 30), seed)
    sc = replace(sc, design="flight", realism=QBALL)
    traj = simulate(sc, settle=SETTLE)
    assert check_success(traj) == []
    assert traj.closest[0] > 1.5


def test_a_lost_frame_is_not_being_alone() -> None:
    """The paper design with 30 % of the frames lost (an agent receives nothing at that
    sample): each keeps its neighbours and no two come within the safety distance
    (before the neighbour table, seeds 0-2 came within 0.34 m and 0.58 m)."""
    for seed in range(3):
        sc = replace(load_scenario("deploy", seed=seed), realism=Realism(frame_loss=0.3))
        traj = simulate(sc)
        assert check_success(traj) == [], seed
        assert not any(e.kind == "alone" for e in traj.events)


@contextmanager
def corrupted(agent: int, samples: set[int], component: int, value):
    """Agent ``agent``'s measured ``component`` replaced by ``value(v)`` at ``samples``."""
    measure = disturbances.Disturbances.measure

    def bad(self, k, x):
        xm = measure(self, k, x)
        if k in samples:
            xm = np.array(xm)
            xm[agent, component] = value(xm[agent, component])
        return xm

    disturbances.Disturbances.measure = bad
    try:
        yield
    finally:
        disturbances.Disturbances.measure = measure


RECOVERY = {  # design, bad value, samples: (largest deviation [m], back within 1 cm by [s])
    ("paper", "nan", 1): (0.01, 0.2),
    ("paper", "nan", 3): (0.06, 3.4),
    ("paper", "+1 m", 3): (0.6, 2.6),
    ("flight", "nan", 3): (0.01, 0.2),
    ("flight", "+1 m", 3): (0.01, 0.2),
    ("flight", "+1 m", 5): (0.65, 30.6),
}


@pytest.mark.parametrize(("design", "what", "burst"), RECOVERY)
def test_after_a_burst_of_bad_measurements_the_agent_is_back_on_its_plan(design, what, burst):
    """Agent 1's measured x is NaN, or 1 m off, for 1-5 samples from t = 5 s while it
    deploys (the flight design on the rotor lag it is designed for): within the stated time
    after the burst it is back within 1 cm of where it flies without it (measured: NaN 0.9
    / 4.8 cm off at most for 1 / 3 samples in the paper design, 0.5 cm in the flight design;
    +1 m for 3 samples: 0.59 m in the paper design, which has no gate, 0.5 cm in the flight
    design; for 5 samples, longer than the hold time, the flight design believes the jump
    and then the truth again: 0.61 m, within 1.3 cm 1.6 s later, but its wrong broadcasts
    pushed the others 2.5 cm, and their slow settling keeps it 1.0-1.3 cm off its clean
    path until 30.4 s after)."""
    sc = builtin("deploy").with_overrides(design=design)
    if design == "flight":  # on the rotor lag it is designed for
        sc = replace(sc, realism=Realism(rotor_tau=ROTOR_TAU))
    clean = simulate(sc)
    value = (lambda v: np.nan) if what == "nan" else (lambda v: v + 1.0)
    with corrupted(0, set(range(25, 25 + burst)), 0, value):
        bad = simulate(sc)
    d = np.linalg.norm(bad.x[:, 0, :2] - clean.x[:, 0, :2], axis=1)
    worst, within = RECOVERY[(design, what, burst)]
    assert d.max() <= worst
    after = 25 + burst + int(round(within / 0.2))
    assert d[after:].max() <= 0.01


def test_fault_kinds_in_toml_and_their_errors(tmp_path) -> None:
    base = 'name = "f"\nduration = 30.0\n[workspace]\n'
    base += "vertices = [[-10, -10], [10, -10], [10, 10], [-10, 10]]\n"
    base += "[[agents]]\nposition = [1.0, 2.0]\n[[agents]]\nposition = [-3.0, 2.0]\n"
    path = tmp_path / "s.toml"
    path.write_text(
        base + '[[faults]]\nkind = "lost_link"\nagent = 2\ntime = 5.0\nduration = 3.0\n'
    )
    sc = Scenario.from_toml(path)
    assert sc.faults == (FaultSpec.lost_link(1, 5.0, 3.0),)
    assert Scenario.from_dict(sc.to_dict()).faults == sc.faults
    for faults, key in [
        ('kind = "silent"\nagent = 1\ntime = 5.0\nrotor = 2\n', "faults[1].rotor"),
        ('kind = "lost_link"\nagent = 1\ntime = 5.0\n', "faults[1].duration"),
        ('kind = "lost_link"\nagent = 1\ntime = 5.0\nduration = -1.0\n', "faults[1].duration"),
        ('kind = "crash"\nagent = 1\ntime = 5.0\n', "faults[1].kind"),
    ]:
        path.write_text(base + "[[faults]]\n" + faults)
        with pytest.raises(ScenarioError) as err:
            Scenario.from_toml(path)
        assert err.value.key == key, faults


def _docs_script(name: str):
    path = Path(__file__).resolve().parents[1] / "docs" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_normal_flight_stays_far_below_the_outlier_gate() -> None:
    """The innovation statistic of every measurement of a Qball-X4 deploy and outgoing run
    (flight design, noise, wind, rotor lag) stays below a quarter of the gate (measured:
    median 1.7, max 14.1 over seeds 0-3 of three scenarios, docs/gate_statistic.py), so
    the gate rejects no good measurement; a 1 m position outlier scores ~3900."""
    gate_statistic = _docs_script("gate_statistic")
    gate = ControllerSettings().gate
    for name, settings in (("deploy", {}), ("outgoing", {"avoidance": "regions"})):
        assert gate_statistic.statistics(name, 0, **settings).max() < gate / 4
