"""QP and LP instances recorded from closed-loop runs, for the benchmarks."""

from __future__ import annotations

import numpy as np

from uavmpc import MpcSolver
from uavmpc.geometry import Workspace, voronoi_cells

SQUARE = Workspace.square(20.0)


def single_agent_loop(n_runs: int = 10, steps: int = 100, seed: int = 1) -> list[dict]:
    """Solver arguments of a deploying agent flying to a cell's Chebyshev center on the
    linear model, from hover at random starts (transients and steady state)."""
    rng = np.random.default_rng(seed)
    solver = MpcSolver()
    workspace = (SQUARE.H, SQUARE.theta)
    cases = []
    for _ in range(n_runs):
        x = np.zeros(12)
        x[:2] = rng.uniform(-9, 9, 2)
        c = rng.uniform(-7, 7, 2)
        x_obj = np.zeros(12)
        x_obj[:2] = c
        half = rng.uniform(1.0, 3.0, 2)
        cell = (
            SQUARE.H,
            np.array([c[0] + half[0], half[0] - c[0], c[1] + half[1], half[1] - c[1]]),
        )
        u = np.zeros(4)
        for _ in range(steps):
            kw = dict(u_prev=u, cell=cell, cell_center=c, lam=0.9, workspace=workspace)
            cases.append({"x0": x.copy(), "x_obj": x_obj, **kw})
            sol = solver.solve(x, x_obj, **kw)
            u = sol.u
            x = solver.F @ x + solver.G @ u
    return cases


def voronoi_polygons(
    n_agents: int = 30, n_swarms: int = 40, seed: int = 2
) -> list[tuple[np.ndarray, np.ndarray]]:
    """H-representations of the Voronoi cells of random swarms in the 20 m square."""
    rng = np.random.default_rng(seed)
    cells = []
    for _ in range(n_swarms):
        for cell in voronoi_cells(rng.uniform(-9.5, 9.5, (n_agents, 2)), SQUARE):
            cells.append((np.array(cell.H), np.array(cell.theta)))
    return cells
