"""Scenarios: the built-ins as RECONSTRUCTION.md describes them, TOML user scenarios and
their errors, and the ``uavmpc-sim`` command line (exit codes, outputs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from uavmpc import cli
from uavmpc.scenarios import (
    DEFAULT_SEED,
    Scenario,
    ScenarioError,
    builtin,
    load_scenario,
    random_positions,
)
from uavmpc.sim.metrics import check_success
from uavmpc.sim.simulator import simulate

SQUARE = "[[-10, -10], [10, -10], [10, 10], [-10, 10]]"
NONAGON = np.round(12 * np.exp(2j * np.pi * np.arange(9) / 9), 6)
NONAGON_TOML = str([[z.real, z.imag] for z in NONAGON.tolist()])
BASE = f"""
duration = 4.0
[workspace]
vertices = {SQUARE}
[random_agents]
count = 3
[[agents]]
position = [0.0, 14.0]
[[faults]]
agent = 1
rotor = 2
effectiveness = 0.7
time = 1.0
exit_target = ["current", -30.0]
"""


def write(tmp_path: Path, text: str, name: str = "user.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# --- built-ins -----------------------------------------------------------------------------
def test_builtins_follow_the_reconstruction() -> None:
    deploy, outgoing, incoming = (builtin(n) for n in ("deploy", "outgoing", "incoming"))
    starts = np.array([a.position for a in deploy.agents])
    assert starts.shape == (7, 2) and deploy.workspace.contains(starts, tol=0.0).all()
    assert np.allclose(deploy.workspace.vertices, [[-10, -10], [10, -10], [10, 10], [-10, 10]])
    for sc in (outgoing, incoming):
        np.testing.assert_array_equal([a.position for a in sc.agents[:7]], starts)
    (fault,) = outgoing.faults
    assert (fault.agent, fault.rotor, fault.effectiveness, fault.time) == (4, 0, 0.6, 20.0)
    assert fault.exit_target == (40.0, None)
    assert [a.position for a in incoming.agents[7:]] == [(-10.0, 30.0), (0.0, 30.0), (10.0, 30.0)]
    assert all(a.join_time == 0.0 for a in incoming.agents)
    assert deploy.lam == 0.9 and (deploy.w, deploy.kappa) == (1.0, 3.0)


def test_seed_draws_other_starts() -> None:
    a, b = (np.array([s.position for s in builtin("deploy", seed).agents]) for seed in (0, 1))
    assert not np.allclose(a, b)
    W = builtin("deploy").workspace
    p = random_positions(W, 7, seed=3)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + 10 * np.eye(7)
    assert d.min() >= 2.0 and np.all(np.abs(p) <= 9.0)


# --- TOML ----------------------------------------------------------------------------------
def test_toml_scenario_reads_and_round_trips(tmp_path) -> None:
    sc = Scenario.from_toml(write(tmp_path, BASE))
    assert sc.name == "user" and len(sc.agents) == 4 and sc.duration == 4.0
    assert sc.agents[3].position == (0.0, 14.0)
    (f,) = sc.faults
    assert (f.agent, f.rotor, f.exit_target) == (0, 1, (None, -30.0))
    assert Scenario.from_dict(sc.to_dict()).to_dict() == sc.to_dict()
    with_seed = load_scenario(str(write(tmp_path, BASE)), seed=DEFAULT_SEED + 1)
    assert with_seed.agents[0].position != sc.agents[0].position


@pytest.mark.parametrize(
    "edit,key,allowed",
    [
        (lambda t: "colour = 'red'\n" + t, "colour", "allowed: name, duration"),
        (lambda t: t.replace("duration = 4.0", ""), "duration", "missing"),
        (lambda t: t.replace("duration = 4.0", "duration = 'long'"), "duration", "positive"),
        (lambda t: t.replace("rotor = 2", "rotor = 5"), "faults[1].rotor", "from 1 to 4"),
        (lambda t: t.replace("agent = 1", "agent = 9"), "faults[1].agent", "1..4"),
        (
            lambda t: t.replace("effectiveness = 0.7", "effectiveness = 1.5"),
            "faults[1].effectiveness",
            "[0.01, 1)",
        ),
        (
            lambda t: t.replace('["current", -30.0]', '["current", 3.0]'),
            "faults[1].exit_target",
            "outside W",
        ),
        (
            lambda t: t.replace("position = [0.0, 14.0]", "position = [0.0]"),
            "agents[1].position",
            "[x, y]",
        ),
        (
            lambda t: t.replace("position = [0.0, 14.0]", "position = [0.0, 14.0]\nspeed = 2"),
            "agents[1].speed",
            "allowed: position, velocity, join_time",
        ),
        (
            lambda t: t.replace("position = [0.0, 14.0]", "position = [0, 1]\njoin_time = 9.0"),
            "agents[1].join_time",
            "[0, duration)",
        ),
        (
            lambda t: t.replace(SQUARE, "[[0, 0], [10, 0], [2, 2], [0, 10]]"),
            "workspace.vertices",
            "convex",
        ),
        (lambda t: t.replace("count = 3", "count = 300"), "random_agents", "cannot place"),
        (
            lambda t: t.replace(SQUARE, NONAGON_TOML),
            "workspace.vertices",
            "uavmpc-codegen --max-workspace-edges 9",
        ),
        (lambda t: t + "[controller]\nlam = 1.0\n", "controller.lam", "[0, 1)"),
        (lambda t: t + "[controller]\nkappa = 0.5\n", "controller.kappa", "> 1"),
        (lambda t: t + "[controller]\nsubsteps = 0\n", "controller.substeps", ">= 1"),
        (lambda t: t + "[controller]\ngain = 2\n", "controller.gain", "allowed: lam"),
        (lambda t: t + "[controller]\nts = 0.1\n", "controller.ts", "uavmpc-codegen --ts 0.1"),
        (lambda t: t + "[controller]\nr1 = 10.0\n", "controller.r1", "not overridable"),
        (lambda t: t + "[controller]\nhorizon = 20\n", "controller.horizon", "--horizon 20"),
        (lambda t: t + "[workspace", "(syntax)", "not valid TOML"),
    ],
)
def test_toml_errors_name_the_file_and_key(tmp_path, edit, key, allowed) -> None:
    path = write(tmp_path, edit(BASE))
    with pytest.raises(ScenarioError) as info:
        Scenario.from_toml(path)
    err = info.value
    assert err.key == key and err.source == str(path)
    assert str(err).startswith(f"{path}: {key}: ") and allowed in str(err)


def test_generated_settings_with_their_values_are_accepted(tmp_path) -> None:
    text = BASE + "[controller]\nts = 0.2\nhorizon = 10\nr1 = 1000.0\nr2 = 10000.0\n"
    assert Scenario.from_toml(write(tmp_path, text)).duration == 4.0


def test_seed_needs_random_agents(tmp_path) -> None:
    text = BASE.replace("[random_agents]\ncount = 3\n", "")
    with pytest.raises(ScenarioError, match="seed.*random_agents"):
        load_scenario(str(write(tmp_path, text)), seed=2)


# --- the command line ----------------------------------------------------------------------
def test_cli_runs_a_builtin_and_writes_its_outputs(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert cli.main(["--scenario", "deploy", "--quiet", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"]["passed"] and summary["scenario"]["name"] == "deploy"
    assert summary["swarm"]["final_max_distance_to_center"] <= 0.05
    with np.load(out / "trajectory.npz") as npz:
        assert npz["x"].shape[1:] == (7, 12)
    assert "all success criteria met" in capsys.readouterr().out


def test_cli_table_and_failure_exit_code(tmp_path, capsys) -> None:
    code = cli.main(["--scenario", "incoming", "--duration", "3", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 1
    assert "FAILED success criteria" in out and "agent 8 is not in the formation" in out
    for text in ("min pairwise distance", "max |u_tilde|", "QP solve: median", "real-time factor"):
        assert text in out


def test_cli_user_toml_with_overrides(tmp_path) -> None:
    path = write(tmp_path, BASE)
    assert (
        cli.main(
            [
                "--scenario",
                str(path),
                "--quiet",
                "--out",
                str(tmp_path / "r"),
                "--duration",
                "2",
                "--lam",
                "0.5",
                "--seed",
                "4",
            ]
        )
        == 1
    )
    scenario = json.loads((tmp_path / "r" / "summary.json").read_text())["scenario"]
    assert scenario["duration"] == 2.0 and scenario["controller"]["lam"] == 0.5
    assert scenario["seed"] == 4


@pytest.mark.parametrize(
    "argv,message",
    [
        (
            ["--scenario", "cruise"],
            "unknown scenario 'cruise'; allowed: deploy, outgoing, incoming",
        ),
        (["--scenario", "deploy", "--ts", "0.1"], "run `uavmpc-codegen --ts 0.1`"),
        (["--scenario", "deploy", "--lam", "1.5"], "controller.lam"),
        (["--scenario", "deploy", "--duration", "-1"], "duration"),
        (["--scenario", "deploy", "--frobnicate"], "unrecognized arguments"),
        (["--scenario", "missing.toml"], "missing.toml: (file): cannot read it"),
    ],
)
def test_cli_user_errors_exit_2_with_one_line(argv, message, tmp_path, capsys) -> None:
    assert cli.main([*argv, "--quiet", "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in captured.err
    assert captured.out == ""


def test_cli_bad_toml_names_the_key(tmp_path, capsys) -> None:
    path = write(tmp_path, BASE.replace("rotor = 2", "rotor = 0"))
    assert cli.main(["--scenario", str(path), "--quiet"]) == 2
    assert f"{path}: faults[1].rotor:" in capsys.readouterr().err


def test_cli_plot_and_animate_call_the_plots_module(tmp_path, monkeypatch) -> None:
    from uavmpc import plots

    calls = []
    monkeypatch.setattr(plots, "save_figures", lambda d: calls.append(("figures", Path(d))))
    monkeypatch.setattr(plots, "save_animation", lambda d: calls.append(("animation", Path(d))))
    argv = ["--scenario", "deploy", "--duration", "1", "--quiet", "--plot", "--animate"]
    cli.main([*argv, "--out", str(tmp_path)])
    assert calls == [("figures", tmp_path), ("animation", tmp_path)]


def test_cli_default_out_dir_is_fresh(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        cli.main(["--scenario", "deploy", "--duration", "0.4", "--quiet"])
    runs = sorted(p.name for p in tmp_path.iterdir())
    assert len(runs) == 2 and all(r.startswith("uavmpc-run-deploy-") for r in runs)


def test_example_scenario_file_runs_and_meets_its_criteria() -> None:
    """examples/scenario.toml, the README's user-scenario example, stays valid and sound."""
    path = Path(__file__).resolve().parent.parent / "examples" / "scenario.toml"
    traj = simulate(Scenario.from_toml(path))
    assert check_success(traj) == []
    assert {e.kind for e in traj.events} >= {"join", "fault", "enter_w", "exit_w"}
