"""``uavmpc-sweep``: random trials, the campaign table and its resume, the summary, the
process pool and Dask paths, and the command line's errors.

Campaigns here are small (N in 3:5, a few trials, durations just past the last event), so
that the file runs in well under a minute on the 2-core CI machine.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uavmpc import sweep
from uavmpc._build import generated_dir
from uavmpc.native import StaleSolverError, generated_manifest, generated_sources_digest
from uavmpc.realism import Realism
from uavmpc.scenarios import QBALL, Scenario
from uavmpc.sim.metrics import bound_tolerances, check_success, convergence_time
from uavmpc.sim.simulator import SimulationError, simulate
from uavmpc.sweep import cli as sweep_cli
from uavmpc.sweep import table as trial_table
from uavmpc.sweep import trials

#: Short runs: each lasts just past the last possible event of its kind.
DURATION = {"deploy": 8.0, "outgoing": 26.0, "incoming": 12.0, "crazyflie-outgoing": 13.0}
#: Columns that legitimately differ between two runs of the same trial.
TIMING = ["wall_time"]


def campaign(out: Path, kind: str, trials: int, *extra: str, quiet: bool = True) -> list[str]:
    args = ["--scenario", kind, "--trials", str(trials), "--agents", "3:5", "--out", str(out)]
    return [*args, "--duration", str(DURATION[kind]), *extra] + (["--quiet"] if quiet else [])


def read_rows(out: Path, fmt: str = "csv") -> pd.DataFrame:
    return trial_table.TrialTable(out / f"trials.{fmt}").read()


def independent_trial(kind: str, seed: int, lo: int = 3, hi: int = 5):
    """Simulate a trial in this process, from numpy's generator and the simulator alone."""
    n = int(np.random.default_rng(seed).integers(lo, hi + 1))
    scenario = trials.trial_scenario(kind, n, seed).with_overrides(duration=DURATION[kind])
    return n, simulate(scenario)


def wilson_by_hand(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    return centre - half, centre + half


# --- the random trials -----------------------------------------------------------------------
def _separations(points: np.ndarray) -> np.ndarray:
    i, j = np.triu_indices(len(points), 1)
    return np.linalg.norm(points[i] - points[j], axis=1)


@pytest.mark.parametrize("kind", trials.PAPER_KINDS)
def test_trial_scenario_is_reproducible_and_valid(kind):
    W_half = trials.SIDE / 2
    seen = set()
    for seed in range(25):
        n = 3 + seed % 28  # 3..30
        sc = trials.trial_scenario(kind, n, seed)
        again = trials.trial_scenario(kind, n, seed)
        assert sc.to_dict() == again.to_dict()
        # valid for the scenario schema too: the dict reads back to the same scenario
        assert Scenario.from_dict(sc.to_dict()).to_dict() == sc.to_dict()
        assert len(sc.agents) == n and sc.seed == seed
        assert sc.duration == trials.trial_duration(kind, n)
        assert np.allclose(sc.workspace.vertices, [[-10, -10], [10, -10], [10, 10], [-10, 10]])
        pos = np.array([a.position for a in sc.agents])
        inside = np.all(np.abs(pos) <= W_half - trials.MARGIN, axis=1)
        formation, joining = pos[inside], pos[~inside]
        assert _separations(formation).min(initial=np.inf) >= trials.MIN_SEPARATION
        assert all(a.velocity == (0.0, 0.0) for a in sc.agents)
        if kind == "incoming":
            assert 1 <= len(joining) <= min(3, n - 1)
            # beyond one side, 5-15 m out, |lateral| <= 9, 2 m apart laterally
            axis = int(np.argmax(np.abs(joining[0])))
            side = np.sign(joining[0, axis])
            assert np.all(np.sign(joining[:, axis]) == side)
            out = np.abs(joining[:, axis]) - W_half
            assert np.all((out >= 5) & (out <= 15))
            lateral = joining[:, 1 - axis]
            assert np.all(np.abs(lateral) <= trials.JOIN_LATERAL)
            assert _separations(lateral[:, None]).min(initial=np.inf) >= trials.JOIN_SEPARATION
            joins = [a.join_time for a, k in zip(sc.agents, inside, strict=True) if not k]
            assert all(0 <= t <= 10 for t in joins)
            assert all(a.join_time == 0 for a, k in zip(sc.agents, inside, strict=True) if k)
        else:
            assert len(joining) == 0 and all(a.join_time == 0 for a in sc.agents)
        if kind == "outgoing":
            (f,) = sc.faults
            assert 0 <= f.agent < n and 0 <= f.rotor < 4
            assert 0.4 <= f.effectiveness <= 0.8 and 15 <= f.time <= 25
            assert sorted(f.exit_target, key=lambda c: c is None)[0] in (40.0, -40.0)
            assert f.exit_target.count(None) == 1
        elif kind in ("silent", "lost-link"):
            (f,) = sc.faults
            assert f.kind == kind.replace("-", "_") and 0 <= f.agent < n and 15 <= f.time <= 25
            assert 1 <= f.duration <= 10 if kind == "lost-link" else f.duration == 0
        else:
            assert sc.faults == ()
        seen.add(json.dumps(sc.to_dict()["agents"]))
    assert len(seen) == 25  # different seeds, different trials


@pytest.mark.parametrize("kind", ["crazyflie-deploy", "crazyflie-incoming", "crazyflie-outgoing"])
def test_a_crazyflie_trial_is_the_paper_trial_at_the_lab_scale(kind):
    """W 4 m, every length x 0.2, the safety distance 0.3 m, the events at half the time,
    3/4 of the duration, the setpoint design on the Crazyflie, the working regions when an
    agent leaves (as the crazyflie-* built-ins)."""
    paper_kind = kind.removeprefix("crazyflie-")
    for seed in range(5):
        lab, paper = (
            trials.trial_scenario(kind, 8, seed),
            trials.trial_scenario(paper_kind, 8, seed),
        )
        assert lab.name == f"{kind}-seed{seed}" and lab.seed == seed
        assert np.allclose(lab.workspace.vertices, 0.2 * paper.workspace.vertices)
        pos = np.array([a.position for a in lab.agents])
        assert np.allclose(pos, 0.2 * np.array([a.position for a in paper.agents]))
        assert [a.join_time for a in lab.agents] == [0.5 * a.join_time for a in paper.agents]
        assert lab.duration == 0.75 * paper.duration
        assert (lab.safety_distance, lab.design, lab.airframe.name) == (
            0.3,
            "setpoint",
            "crazyflie",
        )
        assert lab.avoidance == ("regions" if paper.faults else "barycenter")
        for f, g in zip(lab.faults, paper.faults, strict=True):
            assert (f.agent, f.rotor, f.time, f.effectiveness) == (
                g.agent,
                g.rotor,
                0.5 * g.time,
                0.8,
            )
        assert Scenario.from_dict(lab.to_dict()).to_dict() == lab.to_dict()
    assert trials.LATEST_EVENT[kind] == 0.5 * trials.LATEST_EVENT[paper_kind]


def test_trials_vary_over_seeds():
    """The draws cover their ranges: all four sides, all rotors, 1-3 joining agents."""
    faults = [trials.trial_scenario("outgoing", 10, s).faults[0] for s in range(200)]
    sides = {
        trials.describe(trials.trial_scenario("outgoing", 10, s))["exit_side"] for s in range(200)
    }
    assert sides == set(trials.SIDE_NAMES)
    assert {f.rotor for f in faults} == {0, 1, 2, 3}
    assert {f.agent for f in faults} == set(range(10))
    eta = np.array([f.effectiveness for f in faults])
    assert eta.min() < 0.45 and eta.max() > 0.75
    joining = {
        trials.describe(trials.trial_scenario("incoming", 10, s))["n_joining"] for s in range(100)
    }
    assert joining == {1, 2, 3}


def test_n_agents_is_the_seeds_first_draw():
    for seed in range(50):
        expected = np.random.default_rng(seed).integers(5, 31)
        assert trials.n_agents_of(seed, 5, 30) == expected
    assert {trials.n_agents_of(s, 5, 30) for s in range(2000)} == set(range(5, 31))


def test_thirty_agents_fit():
    for seed in range(20):
        sc = trials.trial_scenario("deploy", 30, seed)
        pos = np.array([a.position for a in sc.agents])
        assert _separations(pos).min() >= 2.0 and np.abs(pos).max() <= 9.0


def test_trial_scenario_rejects_bad_arguments():
    with pytest.raises(ValueError, match="unknown scenario kind"):
        trials.trial_scenario("sideways", 5, 0)
    with pytest.raises(ValueError, match="at least 2 agents"):
        trials.trial_scenario("outgoing", 1, 0)


# --- a campaign on the process pool ----------------------------------------------------------
@pytest.fixture(scope="module")
def pool_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool")
    assert sweep.main(campaign(out, "outgoing", 4, "--workers", "2")) == 0
    return out


def test_pool_campaign_rows_match_independent_runs(pool_campaign):
    df = read_rows(pool_campaign)
    assert sorted(df["seed"]) == [0, 1, 2, 3]
    assert (df["error"] == "").all() and (df["scenario"] == "outgoing").all()
    for row in df.itertuples():
        n, traj = independent_trial("outgoing", row.seed)
        assert row.n_agents == n
        assert row.min_separation == traj.closest[0]  # exact: CSV floats round-trip
        assert row.collision == (traj.closest[0] < 1.0)
        t_conv = convergence_time(traj)
        assert (math.isnan(t_conv) and pd.isna(row.convergence_time)) or (
            row.convergence_time == t_conv
        )
        failures = check_success(traj)
        assert row.success == (not failures)
        assert row.failures == "; ".join(failures)
        assert row.qp_failures == traj.qp_failures.sum()
        assert row.slack_total == traj.slack_counts.sum()
        (fault,) = traj.scenario.faults
        assert (row.fault_agent, row.fault_rotor) == (fault.agent + 1, fault.rotor + 1)
        assert row.effectiveness == fault.effectiveness and row.fault_time == fault.time
        assert row.duration == DURATION["outgoing"] and row.wall_time > 0


def test_pool_campaign_summary(pool_campaign):
    df = read_rows(pool_campaign)
    summary = json.loads((pool_campaign / "summary.json").read_text())
    assert summary["trials"] == 4 and summary["new_trials"] == 4
    k = int(df["success"].sum())
    assert summary["success"]["count"] == k and summary["success"]["rate"] == k / 4
    assert summary["success"]["ci95"] == pytest.approx(wilson_by_hand(k, 4), abs=1e-12)
    c = int(df["collision"].sum())
    assert summary["collision"]["ci95"] == pytest.approx(wilson_by_hand(c, 4), abs=1e-12)
    assert summary["min_separation_m"]["min"] == df["min_separation"].min()
    assert summary["min_separation_m"]["median"] == pytest.approx(df["min_separation"].median())
    conv = df.loc[df["converged"], "convergence_time"]
    assert summary["convergence_time_s"]["count"] == len(conv)
    if len(conv):
        assert summary["convergence_time_s"]["mean"] == pytest.approx(conv.mean())
    by_n = {r["n_agents"]: r["trials"] for r in summary["by_n_agents"]}
    assert by_n == df["n_agents"].value_counts().to_dict()
    assert summary["seeds"]["range"] == [0, 3]
    for name in ("success_vs_n.png", "min_separation.png"):
        data = (pool_campaign / name).read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 5000


def test_printed_summary(tmp_path, capsys):
    assert sweep.main(campaign(tmp_path, "deploy", 2, "--workers", "1", quiet=False)) == 0
    out = capsys.readouterr().out
    summary = json.loads((tmp_path / "summary.json").read_text())
    s = summary["success"]
    lo, hi = (100 * v for v in s["ci95"])
    assert f"{s['count']}/2 = {100 * s['rate']:.1f} % (95 % Wilson CI {lo:.1f}-{hi:.1f} %)" in out
    assert "collisions (closer than 1.0 m)" in out and "min separation: mean" in out


# --- failures are data -----------------------------------------------------------------------
def test_crashed_trial_is_recorded(tmp_path, monkeypatch):
    def simulate_or_crash(scenario, **kwargs):
        if scenario.seed == 1:
            raise SimulationError("the state of agent 2 diverged\nbetween t = 1 and 2")
        return simulate(scenario, **kwargs)

    monkeypatch.setattr(trials, "simulate", simulate_or_crash)
    assert sweep.main(campaign(tmp_path, "deploy", 3, "--workers", "1")) == 0
    df = read_rows(tmp_path).set_index("seed")
    bad = df.loc[1]
    assert bad["error"] == "SimulationError: the state of agent 2 diverged between t = 1 and 2"
    assert bad["n_agents"] == trials.n_agents_of(1, 3, 5) and bad["scenario"] == "deploy"
    assert bad["duration"] == DURATION["deploy"]  # what the trial was is kept
    for col in ("min_separation", "convergence_time", "success", "collision", "qp_failures"):
        assert pd.isna(bad[col]), col
    assert (df.loc[[0, 2], "error"] == "").all() and df.loc[[0, 2], "min_separation"].notna().all()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["failures"]["errors"] == 1 and summary["seeds"]["error"] == [1]
    assert summary["trials"] == 3 and summary["success"]["trials"] == 3
    assert summary["collision"]["trials"] == 2  # over the trials that ran


def test_trial_that_cannot_be_built_returns_an_error_row():
    row = trials.run_trial(trials.TrialSpec("deploy", 7, 200))
    assert row["seed"] == 7 and row["n_agents"] == 200
    assert row["error"].startswith("ValueError: cannot place 200 agents")
    assert row["min_separation"] is None and row["success"] is None


def fake_trial(spec: trials.TrialSpec) -> dict:
    """A trial for the worker-death test: seed 2 kills its process."""
    if spec.seed == 2:
        os._exit(3)
    return {**trials.error_row(spec, "x"), "error": "", "min_separation": float(spec.seed)}


def test_worker_death_is_recorded_and_others_survive():
    rows = []
    specs = [trials.TrialSpec("deploy", s, 3) for s in range(5)]
    trials.run_local(specs, 2, rows.append, fn=fake_trial)
    by_seed = {r["seed"]: r for r in rows}
    assert sorted(by_seed) == [0, 1, 2, 3, 4] and len(rows) == 5
    assert "worker process died" in by_seed[2]["error"]
    assert all(by_seed[s]["min_separation"] == s for s in (0, 1, 3, 4))


# --- the flight design on the Qball-X4: trials of the 500-trial campaigns ------------------
def _qball_trial(kind: str, seed: int, duration: float | None = None) -> Scenario:
    """Trial ``seed`` of ``uavmpc-sweep --agents 5:30 --design flight --realism
    examples/qball-realism.toml``."""
    sc = trials.trial_scenario(kind, trials.n_agents_of(seed, 5, 30), seed)
    return replace(sc.with_overrides(duration=duration), design="flight", realism=QBALL)


def _windowed_rest(traj, samples: int) -> np.ndarray:
    """(T,) every agent in DEPLOY over the last ``samples`` samples with its mean distance
    to its center and its mean speed over them within 0.05: computed here from the
    trajectory alone, with cumulative sums."""

    def trailing_mean(a):
        c = np.cumsum(np.concatenate([np.zeros((1, *a.shape[1:])), a]), axis=0)
        out = np.full(a.shape, np.inf)
        out[samples - 1 :] = (c[samples:] - c[:-samples]) / samples
        return out

    deploy = traj.mode == 0  # Mode.DEPLOY
    e = np.where(deploy[..., None], traj.x[..., :2] - traj.cell_center, np.inf)
    gap = np.linalg.norm(trailing_mean(np.nan_to_num(e, nan=np.inf)), axis=-1)
    speed = np.linalg.norm(trailing_mean(traj.x[..., 6:9]), axis=-1)
    return np.all((gap <= 0.05) & (speed <= 0.05), axis=1)


def test_a_noisy_trial_stops_once_the_criteria_windowed_rest_held_for_settle_seconds():
    """deploy seed 47 (N = 7) under the Qball-X4 realism never rests at a single sample
    (gusts and noise), so a settle test that read the last sample ran it to its end, and
    at the 60 s it had then it failed: a Chebyshev center flipped by 5 m at 48 s. The
    settle test now reads the 5 s means of the criteria: the run stops at the first
    sample after which they held for SETTLE seconds (found here from the full run), and
    meets every criterion."""
    sc = _qball_trial("deploy", 47)
    full, early = simulate(sc), simulate(sc, settle=trials.SETTLE)
    rest = _windowed_rest(full, 25)
    streak = np.convolve(rest, np.ones(51), mode="valid")  # 51 samples: 10 s at Ts = 0.2
    stop = int(np.flatnonzero(streak == 51)[0]) + 50
    assert len(early.t) == stop + 1 and early.t[-1] < sc.duration
    np.testing.assert_array_equal(early.x, full.x[: stop + 1])
    assert check_success(early) == []
    cut = simulate(sc.with_overrides(duration=60.0))  # the old run: to its end
    assert any("from its Chebyshev center" in f for f in check_success(cut))


def test_a_small_flight_swarm_settles_within_its_duration():
    """deploy seed 389 (N = 9) under the Qball-X4 realism still closed on its centers at
    0.06 m/s at 60 s, the old duration; it settles at ~61 s, within the 120 s it has now."""
    sc = _qball_trial("deploy", 389)
    traj = simulate(sc, settle=trials.SETTLE)
    assert 60.0 < traj.t[-1] < sc.duration == 120.0
    assert check_success(traj) == []


def test_bound_violations_count_beyond_the_tolerances_of_check_success():
    """The ``bound_violations`` column uses the tolerances of ``check_success``, the noise's
    share included: outgoing seed 340 of the paper's design with the Qball-X4's sensor
    noise (no rotor lag: that design diverges on it) takes the faulty agent 0.061 m/s over
    its 5 m/s, within 0.03 + 4 x 0.02 m/s (such an excess counted as a violation of a trial
    that met every criterion). The flight design's faulty agent, governed at 2.2 m/s, no
    longer comes near the bound."""
    tol = bound_tolerances(QBALL)
    assert tol == pytest.approx(
        {
            "u_tilde": 1e-9,
            "phi": 0.03,
            "theta": 0.03,
            "psi": 0.15,
            "vx": 0.11,
            "vy": 0.11,
            "vz": 0.24,
        }
    )
    assert bound_tolerances(Realism())["vx"] == 0.03 and bound_tolerances(Realism())["vz"] == 0.16
    noisy = Realism(position_noise=QBALL.position_noise, velocity_noise=QBALL.velocity_noise)
    assert bound_tolerances(noisy)["vx"] == pytest.approx(0.11)
    sc = trials.trial_scenario("outgoing", trials.n_agents_of(340, 5, 30), 340)
    row = trials.measure(simulate(replace(sc, realism=noisy), settle=trials.SETTLE))
    assert row["success"] and 0.03 < row["speed_excess"] < 0.11
    assert row["bound_violations"] == 0


# --- the table: incremental, resumable, two formats ------------------------------------------
def test_resume_runs_only_the_missing_seeds(tmp_path, monkeypatch):
    ran = []
    real = trials.run_trial

    def counting(spec):
        ran.append(spec.seed)
        return real(spec)

    monkeypatch.setattr(trials, "run_trial", counting)
    args = campaign(tmp_path, "deploy", 4, "--workers", "1")
    assert sweep.main(args) == 0
    first = read_rows(tmp_path)
    assert ran == [0, 1, 2, 3]
    args[args.index("--trials") + 1] = "6"
    assert sweep.main(args) == 0
    assert ran == [0, 1, 2, 3, 4, 5]  # only 4 and 5 ran the second time
    df = read_rows(tmp_path)
    assert list(df["seed"]) == [0, 1, 2, 3, 4, 5]
    pd.testing.assert_frame_equal(df.iloc[:4], first)  # the old rows untouched (wall time too)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["trials"] == 6 and summary["new_trials"] == 2
    assert sweep.main(args) == 0 and len(ran) == 6  # all done: nothing runs


def test_cut_off_csv_line_is_dropped_and_rerun(tmp_path):
    args = campaign(tmp_path, "deploy", 3, "--workers", "1")
    assert sweep.main(args) == 0
    full = read_rows(tmp_path)
    path = tmp_path / "trials.csv"
    text = path.read_text()
    path.write_text(text[: text.rstrip("\n").rfind("\n") + 40])  # an interrupted append
    assert list(read_rows(tmp_path)["seed"]) == [0, 1]
    assert sweep.main(args) == 0
    again = read_rows(tmp_path)
    pd.testing.assert_frame_equal(again.drop(columns=TIMING), full.drop(columns=TIMING))


def test_table_round_trips_in_both_formats(tmp_path):
    spec = trials.TrialSpec("outgoing", 3, 4)
    ok = {"error": "", "success": True, "qp_failures": 2, "min_separation": 0.1 + 0.2}
    ok["failures"] = 'agent 1, agent 2; a "quoted" one'
    rows = [
        {**trials.error_row(spec, "x"), **ok},
        trials.error_row(trials.TrialSpec("outgoing", 4, 5), "ValueError: bad, really"),
    ]
    expected = trial_table.as_table(rows)
    for fmt in trial_table.FORMATS:
        table = trial_table.TrialTable(tmp_path / f"t.{fmt}")
        table.append(rows[:1])
        table.append(rows[1:])
        back = trial_table.TrialTable(tmp_path / f"t.{fmt}").read()
        pd.testing.assert_frame_equal(back, expected)
        assert back.loc[0, "min_separation"] == 0.1 + 0.2


def test_parquet_campaign_equals_csv_campaign(tmp_path):
    csv_dir, pq_dir = tmp_path / "csv", tmp_path / "pq"
    assert sweep.main(campaign(csv_dir, "incoming", 2, "--workers", "1")) == 0
    assert sweep.main(campaign(pq_dir, "incoming", 2, "--workers", "1", "--format", "parquet")) == 0
    assert not (pq_dir / "trials.csv").exists()
    pq = pd.read_parquet(pq_dir / "trials.parquet")
    assert list(pq.dtypes.astype(str)) == list(trial_table.COLUMNS.values())
    csv = read_rows(csv_dir)
    pd.testing.assert_frame_equal(pq.drop(columns=TIMING), csv.drop(columns=TIMING))
    assert (pq["n_joining"] >= 1).all() and (pq["error"] == "").all()


# --- Dask ------------------------------------------------------------------------------------
def test_dask_gives_the_rows_of_the_process_pool(pool_campaign, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        args = campaign(tmp_path, "outgoing", 4, "--scheduler", cluster.scheduler_address)
        assert sweep.main(args) == 0
    dask_rows = read_rows(tmp_path).sort_values("seed", ignore_index=True)
    pool_rows = read_rows(pool_campaign).sort_values("seed", ignore_index=True)
    pd.testing.assert_frame_equal(dask_rows.drop(columns=TIMING), pool_rows.drop(columns=TIMING))


# --- the command line's errors ---------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"--scenario": "sideways"}, "argument --scenario: invalid choice: 'sideways'"),
        ({"--agents": "30:5"}, "--agents: got '30:5'; allowed: A:B with 1 <= A <= B <= 50"),
        ({"--agents": "x"}, "--agents: got 'x'; allowed: A:B with integers A <= B"),
        ({"--agents": "1:2:3"}, "--agents: got '1:2:3'"),
        ({"--agents": "0:4"}, "--agents: got '0:4'"),
        ({"--trials": "0"}, "--trials: got 0; allowed: an integer >= 1"),
        ({"--trials": "many"}, "argument --trials: invalid int value: 'many'"),
        ({"--workers": "0"}, "--workers: got 0"),
        ({"--seed": "-1"}, "--seed: got -1"),
        ({"--duration": "-3"}, "--duration: got -3"),
        ({"--format": "xlsx"}, "argument --format: invalid choice: 'xlsx'"),
        ({"--scheduler": "tcp://127.0.0.1:9"}, "--scheduler: cannot reach a Dask scheduler at"),
        ({"--design": "fast"}, "argument --design: invalid choice: 'fast'"),
        ({"--realism": "{missing}"}, "--realism: {missing}: (file): cannot read it"),
        ({"--realism": "{not a table}"}, "--realism: {not a table}: realism: must be a table"),
        ({"--realism": "{negative tau}"}, "realism.rotor_tau: got -1.0; allowed"),
        ({"--realism": "{no realism}"}, "realism: missing; allowed: a [realism] table"),
    ],
)
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, monkeypatch, change, message):
    monkeypatch.setattr(trials, "CONNECT_TIMEOUT", 1.0)
    out = tmp_path / "out"
    args = campaign(out, "deploy", 2)
    files = {"{missing}": None, "{not a table}": "realism = 3\n"}
    files |= {"{negative tau}": "[realism]\nrotor_tau = -1.0\n", "{no realism}": "x = 1\n"}
    for name, text in files.items():
        path = tmp_path / (name.strip("{}").replace(" ", "-") + ".toml")
        if text is not None:
            path.write_text(text)
        change = {k: v.replace(name, str(path)) for k, v in change.items()}
        message = message.replace(name, str(path))
    for key, value in change.items():
        if key in args:
            args[args.index(key) + 1] = value
        else:
            args += [key, value]
    assert sweep.main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavmpc-sweep: error: "), captured.err
    assert message in lines[0]
    assert captured.out == "" and not out.exists()


def test_events_must_fit_in_the_duration(tmp_path, capsys):
    args = campaign(tmp_path, "outgoing", 2)
    args[args.index("--duration") + 1] = "20"
    assert sweep.main(args) == 2
    assert "--duration: got 20; allowed: a number > 25 s for outgoing" in capsys.readouterr().err
    args = campaign(tmp_path, "incoming", 2)
    args[args.index("--agents") + 1] = "1:3"
    assert sweep.main(args) == 2
    assert "2 <= A <= B <= 50 for incoming" in capsys.readouterr().err


def test_another_campaign_in_the_same_folder_is_refused(tmp_path, capsys):
    assert sweep.main(campaign(tmp_path, "deploy", 1, "--workers", "1")) == 0
    before = (tmp_path / "trials.csv").read_text()
    args = campaign(tmp_path, "deploy", 2, "--workers", "1")
    args[args.index("--agents") + 1] = "4:6"
    assert sweep.main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"uavmpc-sweep: error: --out: {tmp_path} holds another campaign")
    assert (tmp_path / "trials.csv").read_text() == before


@pytest.fixture(scope="module")
def one_trial_campaign(tmp_path_factory):
    """A finished one-trial deploy campaign, only read (tests change copies of it)."""
    out = tmp_path_factory.mktemp("one")
    assert sweep.main(campaign(out, "deploy", 1, "--workers", "1")) == 0
    return out


def copy_campaign(src: Path, dst: Path, **changes) -> list[str]:
    """The command of ``src``'s campaign into ``dst``, a copy of its folder whose
    campaign.json has ``changes`` (None: the key removed)."""
    shutil.copytree(src, dst)
    recorded = json.loads((dst / "campaign.json").read_text()) | changes
    recorded = {k: v for k, v in recorded.items() if v is not None}
    (dst / "campaign.json").write_text(json.dumps(recorded, indent=2) + "\n")
    return campaign(dst, "deploy", 1, "--workers", "1")


def refusal(args: list[str], out: Path, capsys) -> str:
    """The one error line of a rerun that is refused, which leaves its folder as it was."""
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert sweep.main(args) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("uavmpc-sweep: error: --out: "), captured.err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    return lines[0]


def test_campaign_json_records_the_design_realism_version_and_code(one_trial_campaign, tmp_path):
    recorded = json.loads((one_trial_campaign / "campaign.json").read_text())
    assert recorded == {
        "scenario": "deploy",
        "agents": [3, 5],
        "duration": DURATION["deploy"],
        "format": "csv",
        "avoidance": "barycenter",
        "joining": "direct",
        "design": "paper",
        "realism": Realism().to_dict(),  # without --realism too: what the trials ran with
        "uavmpc_version": importlib.metadata.version("uavmpc"),
        "generated_code": {
            "design_digest": generated_manifest("paper")["design_digest"],
            "sources_digest": generated_sources_digest("paper"),
        },
    }
    assert trials.trial_scenario("deploy", 3, 0).realism == Realism()
    args = copy_campaign(one_trial_campaign, tmp_path / "again")
    assert sweep.main(args) == 0  # the same options and code: it resumes, with nothing to run
    assert json.loads((tmp_path / "again" / "summary.json").read_text())["new_trials"] == 0
    assert json.loads((tmp_path / "again" / "campaign.json").read_text()) == recorded


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--design", "flight"], "(design: recorded 'paper', now 'flight'); use another --out"),
        (
            ["--realism", "{realism.toml}"],
            "(realism: rotor_tau recorded 0.0, now 0.1, wind_gust recorded 0.0, now 0.5)",
        ),
        (["--format", "parquet"], "(format: recorded 'csv', now 'parquet')"),
    ],
)
def test_a_rerun_with_another_design_or_realism_is_refused(
    one_trial_campaign, tmp_path, capsys, extra, message
):
    out = tmp_path / "out"
    args = copy_campaign(one_trial_campaign, out)
    toml = tmp_path / "realism.toml"
    toml.write_text("[realism]\nrotor_tau = 0.1\nwind_gust = 0.5\n")
    extra = [str(toml) if e == "{realism.toml}" else e for e in extra]
    line = refusal(args + extra, out, capsys)
    assert f"--out: {out} holds another campaign (" in line and message in line
    assert line.endswith("use another --out folder or the recorded options")
    assert "generated C" not in line  # another design's code differs, and that is no news


def test_a_rerun_with_another_airframe_or_plant_is_refused(one_trial_campaign, tmp_path, capsys):
    """--airframe and --plant are recorded in campaign.json (only when given, so that the
    folders of earlier campaigns stay valid): a rerun with them into a folder without them
    is refused, and so is one with another airframe or plant."""
    plant = tmp_path / "plant.toml"
    plant.write_text("[plant]\nmass = 1.5\n")
    for option in (["--airframe", "hummingbird"], ["--plant", str(plant)]):
        out = tmp_path / option[0].strip("-")
        line = refusal(copy_campaign(one_trial_campaign, out) + option, out, capsys)
        assert f"its campaign.json lacks {option[0].strip('-')}" in line, line
    out = tmp_path / "mine"
    args = campaign(out, "deploy", 1, "--workers", "1", "--plant", str(plant))
    assert sweep.main(args) == 0
    recorded = json.loads((out / "campaign.json").read_text())
    assert recorded["plant"] == {"engine": "builtin", "mass": 1.5}
    plant.write_text("[plant]\nmass = 1.6\n")
    line = refusal(args, out, capsys)
    assert "(plant: mass recorded 1.5, now 1.6)" in line, line


def test_a_campaign_of_other_code_is_refused(one_trial_campaign, tmp_path, capsys):
    recorded = json.loads((one_trial_campaign / "campaign.json").read_text())
    code = recorded["generated_code"] | {"sources_digest": "0" * 64}
    out = tmp_path / "code"
    line = refusal(copy_campaign(one_trial_campaign, out, generated_code=code), out, capsys)
    now = generated_sources_digest("paper")
    assert line == (
        f"uavmpc-sweep: error: --out: {out} holds rows made by other code (generated_code: "
        "the generated C of the 'paper' design changed since the rows were made, "
        f"sources_digest recorded '{'0' * 64}', now '{now}'); use another --out folder"
    )
    out = tmp_path / "version"
    line = refusal(copy_campaign(one_trial_campaign, out, uavmpc_version="0.0.1"), out, capsys)
    version = importlib.metadata.version("uavmpc")
    assert line.endswith(
        f"holds rows made by other code (uavmpc_version: recorded '0.0.1', now '{version}'); "
        "use another --out folder"
    )


@pytest.mark.parametrize(
    ("removed", "lacks"),
    [
        (
            ("realism", "uavmpc_version", "generated_code"),
            "realism, uavmpc_version, generated_code",
        ),
        (("design", "realism", "uavmpc_version", "generated_code"), "design, realism, uavmpc_"),
    ],
)
def test_an_old_campaign_json_is_refused_naming_what_it_lacks(
    one_trial_campaign, tmp_path, capsys, removed, lacks
):
    out = tmp_path / "old"
    args = copy_campaign(one_trial_campaign, out, **dict.fromkeys(removed))
    line = refusal(args, out, capsys)
    assert f"{out} holds a campaign recorded by an older uavmpc-sweep" in line
    assert f"its campaign.json lacks {lacks}" in line and line.endswith("use another --out folder")


def test_check_campaign_refuses_what_it_cannot_read(tmp_path):
    (tmp_path / "campaign.json").write_text("{not json")
    with pytest.raises(sweep_cli.UserError, match="cannot read .*campaign.json .*Expecting"):
        sweep_cli._check_campaign(tmp_path, {"design": "paper"})
    (tmp_path / "campaign.json").write_text("[1, 2]\n")
    with pytest.raises(sweep_cli.UserError, match="is not a campaign's record"):
        sweep_cli._check_campaign(tmp_path, {"design": "paper"})


def test_sources_digest_follows_the_generated_c(tmp_path, monkeypatch):
    src = tmp_path / "generated"
    shutil.copytree(generated_dir("paper"), src, ignore=shutil.ignore_patterns("flight"))
    monkeypatch.setenv("UAVMPC_GENERATED_DIR", str(src))
    digest = generated_sources_digest("paper")
    monkeypatch.delenv("UAVMPC_GENERATED_DIR")
    assert generated_sources_digest("paper") == digest  # the same files: the same digest
    assert len(digest) == 64 and generated_sources_digest("flight") != digest
    monkeypatch.setenv("UAVMPC_GENERATED_DIR", str(src))
    (src / "uavmpc_forms.json").write_text("{}")  # Python's tables, not compiled
    assert generated_sources_digest("paper") == digest
    for name in ("qp_solver.c", "uavmpc_config.h"):  # a listed source, a header
        path = src / name
        text = path.read_text()
        path.write_text(text + "\n")
        assert generated_sources_digest("paper") != digest, name
        path.write_text(text)
    assert generated_sources_digest("paper") == digest
    (src / "qp_solver.c").unlink()
    with pytest.raises(StaleSolverError, match="qp_solver.c .in its manifest. is missing"):
        generated_sources_digest("paper")


def test_console_script(tmp_path):
    import subprocess

    args = ["--scenario", "deploy", "--trials", "2", "--agents", "9:3", "--out", tmp_path / "o"]
    proc = subprocess.run(["uavmpc-sweep", *args], capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == (
        "uavmpc-sweep: error: --agents: got '9:3'; allowed: A:B with 1 <= A <= B <= 50 for deploy\n"
    )


def test_a_table_with_other_columns_is_refused(tmp_path, capsys):
    args = campaign(tmp_path, "deploy", 1, "--workers", "1")
    assert sweep.main(args) == 0
    path = tmp_path / "trials.csv"
    header, rest = path.read_text().split("\n", 1)
    path.write_text(header.replace("qp_failures", "qp_fails") + "\n" + rest)
    args[args.index("--trials") + 1] = "2"
    assert sweep.main(args) == 2
    err = capsys.readouterr().err
    assert "written with other columns (missing: qp_failures; unknown: qp_fails)" in err
    assert path.read_text().count("\n") == 2  # nothing appended


def test_defaults_are_the_papers_swarm_and_a_fresh_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert sweep.main(["--scenario", "deploy", "--trials", "1", "--quiet"]) == 0
    (out,) = tmp_path.glob("uavmpc-sweep-deploy-*")
    assert f"outputs in {out}" in capsys.readouterr().out
    assert list(read_rows(out)["n_agents"]) == [7]


def test_a_crazyflie_campaign_flies_its_kinds_design_and_airframe(tmp_path):
    """Without --design, --avoidance or --airframe a crazyflie-* kind runs its own (the
    setpoint design on the Crazyflie, the working regions), records them, and counts
    collisions against its 0.3 m."""
    out = tmp_path / "cf"
    assert sweep.main(campaign(out, "crazyflie-outgoing", 1)) == 0
    recorded = json.loads((out / "campaign.json").read_text())
    assert (recorded["design"], recorded["avoidance"]) == ("setpoint", "regions")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["safety_distance"] == 0.3
    (row,) = read_rows(out).to_dict("records")
    n, traj = independent_trial("crazyflie-outgoing", 0)
    assert traj.scenario.airframe.name == "crazyflie" and traj.scenario.design == "setpoint"
    assert row["n_agents"] == n
    assert row["min_separation"] == traj.closest[0]
    assert bool(row["collision"]) == (row["min_separation"] < 0.3)
