"""Tests of uavmpc.plots on synthetic run directories (no simulator needed).

``write_run`` fabricates a run with a tiny kinematic swarm: agents in formation move towards
the centre of their Voronoi cell, a faulty agent leaves W along +x (the others AVOID
meanwhile, heading near their barycenter), and joining agents appear outside W, head for
it and then deploy.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from uavmpc.geometry import Workspace
from uavmpc.plots import save_animation, save_figures
from uavmpc.plots.animation import _frame_samples
from uavmpc.plots.figures import _controls_views
from uavmpc.trajectory import SavedRun
from uavmpc.voronoi import voronoi_cells

MODES = ("DEPLOY", "AVOID", "OUTGOING", "INCOMING", "LEFT")
DEPLOY, AVOID, OUTGOING, INCOMING, LEFT = range(len(MODES))
U_BAR = 0.0286
SPEED = 4.0  # m/s


def _step_towards(p: np.ndarray, goal: np.ndarray, dt: float) -> np.ndarray:
    """Velocity towards ``goal`` with gain 1/s, saturated at ``SPEED``."""
    v = goal - p
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return v * np.minimum(1.0, SPEED / np.maximum(n, 1e-12))


def write_run(
    run_dir: Path,
    n_formation: int = 4,
    fault: tuple[int, float] | None = (1, 3.0),
    joining: tuple[tuple[float, float, float], ...] = ((-6.0, 22.0, 0.0), (5.0, 25.0, 1.0)),
    duration: float = 12.0,
    dt: float = 0.1,
    name: str = "synthetic",
) -> Path:
    """Fabricate ``trajectory.npz`` and ``summary.json`` in ``run_dir``.

    ``fault = (agent, time)`` makes that agent OUTGOING at ``time``; ``joining`` holds
    ``(x, y, appear_time)`` of agents starting outside W (absent, NaN, before they appear).
    """
    W = Workspace.square()
    rng = np.random.default_rng(3)
    N, T = n_formation + len(joining), int(round(duration / dt)) + 1
    t = dt * np.arange(T)
    p = np.vstack(
        [rng.uniform(-8, 8, (n_formation, 2)), np.reshape([j[:2] for j in joining], (-1, 2))]
    )
    appear = np.array([0.0] * n_formation + [j[2] for j in joining])
    mode = np.array([DEPLOY] * n_formation + [INCOMING] * len(joining))
    u_bar, v, hold = np.full((N, 4), U_BAR), np.zeros((N, 2)), p.copy()
    gone = np.zeros(N, dtype=bool)
    goal_out, left_at = np.zeros(2), np.inf
    out = {
        "x": np.full((T, N, 12), np.nan),
        "u": np.full((T, N, 4), np.nan),
        "u_bar": np.full((T, N, 4), np.nan),
        "target": np.full((T, N, 2), np.nan),
        "cell_center": np.full((T, N, 2), np.nan),
        "mode": np.full((T, N), -1, dtype=np.int8),
        "active": np.zeros((T, N), dtype=bool),
    }
    events = []
    for k, tk in enumerate(t):
        present = (appear <= tk + 1e-9) & ~gone
        if fault and tk >= fault[1] and mode[fault[0]] == DEPLOY:
            f = fault[0]
            mode[f], u_bar[f, 0], goal_out = OUTGOING, U_BAR / 0.6, np.array([40.0, p[f, 1]])
            others = np.flatnonzero(mode == DEPLOY)
            mode[others] = AVOID
            hold[others] = 0.8 * p[others] + 0.2 * p[others].mean(axis=0)  # near barycenter
            events.append({"time": tk, "agent": f, "kind": "fault", "detail": "rotor 1 at 60 %"})
        if fault and mode[fault[0]] == OUTGOING and not W.contains(p[fault[0]]):
            mode[fault[0]], mode[mode == AVOID], left_at = LEFT, DEPLOY, tk
            events.append({"time": tk, "agent": fault[0], "kind": "left", "detail": ""})
        if fault and tk - left_at > 3.0:
            gone[fault[0]], present[fault[0]] = True, False
        entered = present & (mode == INCOMING) & W.contains(p, tol=-0.2)
        mode[entered] = DEPLOY
        form = np.flatnonzero(present & ((mode == DEPLOY) | (mode == AVOID)))
        centre = np.full((N, 2), np.nan)
        centre[form] = [c.vertices.mean(axis=0) for c in voronoi_cells(p[form], W)]
        target = np.select(
            [mode[:, None] == m for m in (DEPLOY, AVOID, INCOMING)],
            [centre, hold, 0.9 * W.closest_point(p)],
            goal_out,
        )
        v_new = _step_towards(p, target, dt)
        a = (v_new - v) / dt
        du = np.clip(0.002 * np.column_stack([a[:, 1], -a[:, 1], -a[:, 0], a[:, 0]]), -0.015, 0.015)
        du += 3e-4 * np.sin(7.0 * tk + np.arange(4))
        z = np.ones((N, 1))
        att = np.column_stack([-a[:, 1] / 9.81, a[:, 0] / 9.81, np.zeros(N)]).clip(-0.26, 0.26)
        row = np.hstack([p, z, att, v_new, np.zeros((N, 4))])
        for key, value in [("x", row), ("u", u_bar + du), ("u_bar", u_bar), ("target", target)]:
            out[key][k, present] = value[present]
        out["cell_center"][k], out["mode"][k], out["active"][k] = centre, mode, present
        out["cell_center"][k, ~present] = np.nan
        p = np.where(present[:, None], p + dt * v_new, p)
        v = v_new
    run_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        run_dir / "trajectory.npz",
        t=t,
        **out,
        mode_names=np.array(MODES),
        workspace=W.vertices,
        safety_distance=0.5,
    )
    summary = {"scenario": {"name": name}, "events": events}
    (run_dir / "summary.json").write_text(json.dumps(summary))
    return run_dir


SCENARIOS = {  # name -> (write_run arguments, figures expected)
    "deploy": (
        {"fault": None, "joining": ()},
        {"fig2_trajectories.png", "fig3_controls.png", "fig5_distances.png"},
    ),
    "outgoing": (
        {"joining": ()},
        {"fig2_trajectories.png", "fig4_controls_faulty.png", "fig5_distances.png"},
    ),
    "incoming": (
        {"fault": None},
        {
            "fig2_trajectories.png",
            "fig6_controls_joining.png",
            "fig5_distances.png",
            "fig7_joining.png",
        },
    ),
    "mixed": (
        {},
        {
            "fig2_trajectories.png",
            "fig4_controls_faulty.png",
            "fig6_controls_joining.png",
            "fig5_distances.png",
            "fig7_joining.png",
        },
    ),
}


@pytest.fixture(scope="module")
def mixed_run(tmp_path_factory) -> Path:
    """A synthetic swarm with a fault and two joining agents."""
    return write_run(tmp_path_factory.mktemp("mixed"), name="mixed")


def _assert_image(path: Path, fmt: str, min_size: tuple[int, int]) -> None:
    with Image.open(path) as img:
        assert img.format == fmt
        assert img.width >= min_size[0] and img.height >= min_size[1], img.size
        grey = np.asarray(img.convert("L"), dtype=float)
    assert grey.std() > 5.0, f"{path.name} looks blank"


def test_synthetic_run_is_plausible(mixed_run):
    run = SavedRun.load(mixed_run)
    assert run.mode_names == MODES
    assert run.positions.shape == (121, 6, 2)
    assert list(run.agents_in_mode("OUTGOING")) == [1]
    assert list(run.agents_in_mode("INCOMING")) == [4, 5]
    assert not run.active[:, 1][-1], "the faulty agent is gone at the end"
    assert np.isnan(run.x[0, 5]).all(), "agent 6 appears after t = 0"
    assert run.workspace.contains(run.positions[-1, [0, 2, 3, 4, 5]]).all()


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_figures_adapt_to_modes(tmp_path, scenario):
    kwargs, expected = SCENARIOS[scenario]
    run_dir = write_run(tmp_path / scenario, name=scenario, **kwargs)
    paths = save_figures(run_dir)
    assert {p.name for p in paths} == expected
    assert sorted(p.name for p in run_dir.glob("*.png")) == sorted(expected)
    for path in paths:
        _assert_image(path, "PNG", (800, 600))


PAPER_JOIN = ((-10.0, 30.0, 0.0), (0.0, 30.0, 0.0), (10.0, 30.0, 0.0))


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [
        ({"n_formation": 7, "fault": None, "joining": ()}, [("fig3_controls.png", 2)]),
        ({"n_formation": 7, "fault": (4, 2.0), "joining": ()}, [("fig4_controls_faulty.png", 4)]),
        (
            {"n_formation": 7, "fault": None, "joining": PAPER_JOIN},
            [("fig6_controls_joining.png", 8)],
        ),
        ({"fault": None}, [("fig6_controls_joining.png", 4)]),  # no agent 9: the first joining
    ],
)
def test_controls_agent_is_the_papers(tmp_path, kwargs, expected):
    run = SavedRun.load(write_run(tmp_path, duration=3.0, **kwargs))
    views = _controls_views(run, None)
    assert [(v.filename, v.agent) for v in views] == expected
    if views[0].filename.startswith("fig4"):
        assert run.t[views[0].start] == pytest.approx(2.0), "from fault detection onward"


def test_agent_override(mixed_run, tmp_path):
    run_dir = write_run(tmp_path / "deploy", fault=None, joining=())
    paths = save_figures(run_dir, agent=2)
    assert {p.name for p in paths} == {
        "fig2_trajectories.png",
        "controls_agent2.png",
        "fig5_distances.png",
    }
    _assert_image(run_dir / "controls_agent2.png", "PNG", (800, 600))
    with pytest.raises(ValueError, match="agent 9"):
        save_figures(run_dir, agent=9)


def test_animation(mixed_run):
    gif = save_animation(mixed_run, fps=5, max_frames=12)
    assert gif == mixed_run / "swarm.gif"
    _assert_image(gif, "GIF", (400, 400))
    with Image.open(gif) as img:
        assert img.n_frames == 12
        first = np.asarray(img.convert("RGB"), dtype=float)
        img.seek(11)
        last = np.asarray(img.convert("RGB"), dtype=float)
    assert np.abs(first - last).mean() > 1.0, "the swarm does not move"
    assert (mixed_run / "swarm.mp4").exists() == (shutil.which("ffmpeg") is not None)


def test_animation_calls_ffmpeg(tmp_path, monkeypatch):
    """With an ffmpeg on PATH the MP4 is made from the GIF (a stub ffmpeg here)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    stub = bin_dir / "ffmpeg"
    stub.write_text('#!/bin/sh\nfor a; do last="$a"; done\necho "$@" > "$last"\n')
    stub.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    run_dir = write_run(tmp_path / "run", fault=None, joining=(), duration=2.0)
    save_animation(run_dir, max_frames=3)
    args = (run_dir / "swarm.mp4").read_text().split()
    assert args[args.index("-i") + 1] == str(run_dir / "swarm.gif")


def test_frame_samples():
    assert list(_frame_samples(5, 300)) == [0, 1, 2, 3, 4]
    s = _frame_samples(4001, 300)
    assert len(s) == 300 and s[0] == 0 and s[-1] == 4000


@pytest.fixture
def broken_run(tmp_path) -> Path:
    return write_run(tmp_path / "run", duration=1.0)


@pytest.mark.parametrize("save", [save_figures, save_animation])
def test_missing_npz(broken_run, save):
    (broken_run / "trajectory.npz").unlink()
    with pytest.raises(FileNotFoundError, match="trajectory.npz"):
        save(broken_run)


@pytest.mark.parametrize("save", [save_figures, save_animation])
def test_corrupt_npz(broken_run, save):
    (broken_run / "trajectory.npz").write_bytes(b"this is not a zip archive" * 10)
    with pytest.raises(ValueError, match="trajectory.npz"):
        save(broken_run)


def test_truncated_npz(broken_run):
    path = broken_run / "trajectory.npz"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ValueError, match="trajectory.npz"):
        SavedRun.load(broken_run)


def test_missing_and_misshapen_arrays(broken_run):
    path = broken_run / "trajectory.npz"
    with np.load(path) as npz:
        arrays = dict(npz)
    np.savez(path, **{k: v for k, v in arrays.items() if k != "u_bar"})
    with pytest.raises(ValueError, match=r"trajectory.npz: missing arrays \['u_bar'\]"):
        SavedRun.load(broken_run)
    np.savez(path, **{**arrays, "target": arrays["target"][:, :, :1]})
    with pytest.raises(ValueError, match="trajectory.npz: 'target' has shape"):
        SavedRun.load(broken_run)


def test_bad_mode_index(broken_run):
    path = broken_run / "trajectory.npz"
    with np.load(path) as npz:
        arrays = dict(npz)
    np.savez(path, **{**arrays, "mode": np.full_like(arrays["mode"], 7)})
    with pytest.raises(ValueError, match="trajectory.npz: 'mode'"):
        SavedRun.load(broken_run)


def test_bad_summary(broken_run):
    (broken_run / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match="summary.json"):
        SavedRun.load(broken_run)
    (broken_run / "summary.json").unlink()
    with pytest.raises(FileNotFoundError, match="summary.json"):
        SavedRun.load(broken_run)
