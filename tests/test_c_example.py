"""The generated solvers called from a plain C main(), without Python."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from uavmpc import MpcSolver, chebyshev_center
from uavmpc._build import compiler, generated_dir
from uavmpc.geometry import Workspace
from uavmpc.scenarios import AgentSpec, Scenario
from uavmpc.sim.simulator import simulate

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "c" / "main.c"
CELL_H = np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1], [0.6, 0.8]])
CELL_THETA = np.array([6.0, 7, 1, 0, 6.5])
SQUARE = (np.array([[1.0, 0], [-1, 0], [0, 1], [0, -1]]), np.full(4, 10.0))


@pytest.fixture(scope="module")
def example_output(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[float]]:
    exe = tmp_path_factory.mktemp("example") / "uavmpc-example"
    src = generated_dir()
    sources = sorted(str(p) for p in src.glob("*.c"))
    cmd = [
        *compiler(),
        "-O1",
        "-std=c99",
        f"-I{src}",
        str(EXAMPLE),
        *sources,
        "-lm",
        "-o",
        str(exe),
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    run = subprocess.run([str(exe)], capture_output=True, text=True, check=True)
    return {
        line.split()[0]: [float(v) for v in line.split()[1:]] for line in run.stdout.splitlines()
    }


def test_c_example_lp_matches_python(example_output: dict[str, list[float]]) -> None:
    status, cx, cy, r = example_output["lp"]
    center, radius = chebyshev_center(CELL_H, CELL_THETA)
    assert status == 0
    np.testing.assert_allclose([cx, cy, r], [*center, radius], rtol=1e-12)


def test_c_example_qp_matches_python(example_output: dict[str, list[float]]) -> None:
    status, *u = example_output["qp"]
    center, _ = chebyshev_center(CELL_H, CELL_THETA)
    x0 = np.zeros(12)
    x0[:2] = (-4.0, 1.0)
    x_obj = np.zeros(12)
    x_obj[:2] = center
    sol = MpcSolver().solve(
        x0, x_obj, cell=(CELL_H, CELL_THETA), cell_center=center, lam=0.9, workspace=SQUARE
    )
    assert status == 0 and sol.ok
    np.testing.assert_allclose(u, sol.u, rtol=1e-9, atol=1e-14)


AGENTS = EXAMPLE.with_name("agent_main.c")
STARTS = ((-8, -8), (-7, -8.5), (-8.5, -6), (-6, -6.5), (-9, -9))


@pytest.fixture(scope="module")
def agent_example(tmp_path_factory: pytest.TempPathFactory) -> Path:
    exe = tmp_path_factory.mktemp("agents") / "agents"
    src = generated_dir()
    sources = sorted(str(p) for p in src.glob("*.c"))
    flags = ["-O2", "-g", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{src}"]
    subprocess.run([*compiler(), *flags, str(AGENTS), *sources, "-lm", "-o", str(exe)], check=True)
    return exe


def _final(run: subprocess.CompletedProcess) -> tuple[np.ndarray, list[str]]:
    rows = [line.split() for line in run.stdout.splitlines() if line.startswith("agent")]
    return np.array([[float(r[3]), float(r[4])] for r in rows]), [r[-1] for r in rows]


def test_agent_example_deploys_as_the_simulator(agent_example: Path) -> None:
    """examples/c/agent_main.c on a radio that loses nothing: five C agents and the plant,
    from main(); they converge, and the final positions are the simulator's for the same
    scenario (same C agent, same plant)."""
    run = subprocess.run([str(agent_example), "0"], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    final, fallbacks = _final(run)
    assert fallbacks == ["0"] * 5
    sc = Scenario("agents", Workspace.square(20.0), tuple(AgentSpec(p) for p in STARTS), 30.0)
    traj = simulate(sc, onboard=True)
    np.testing.assert_allclose(final, traj.x[-1, :, :2], atol=1e-8)


def test_agent_example_deploys_on_a_lossy_radio_with_its_neighbour_tables(
    agent_example: Path,
) -> None:
    """With 30 % of the messages lost (its default) each agent steps on what arrived and
    its table keeps the rest: they still converge, no closer than 1 m."""
    run = subprocess.run([str(agent_example)], capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr
    closest = float(run.stdout.split("closest")[1])
    assert closest > 1.0


def test_agent_example_reads_no_uninitialised_memory(agent_example: Path) -> None:
    """Under valgrind's memcheck: no read of uninitialised memory (the example once passed
    an uninitialised order array to uavmpc_plant_advance: memcheck reports it)."""
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind is not installed (Debian package valgrind)")
    cmd = ["valgrind", "-q", "--error-exitcode=9", str(agent_example), "0.3"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
