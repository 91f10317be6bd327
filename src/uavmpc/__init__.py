"""uavmpc: Voronoi-based decentralized MPC for UAV swarms (Chevet et al., ICUAS 2018),
with generated, self-contained C solvers."""

from uavmpc.design import MpcDesign
from uavmpc.forms import QpData
from uavmpc.model import QuadrotorParams
from uavmpc.native import SolverError, StaleSolverError, load_library
from uavmpc.solvers import (
    ChebyshevResult,
    LpStatus,
    MpcSolution,
    MpcSolver,
    QpStatus,
    chebyshev_center,
    solve_chebyshev,
)

__all__ = [
    "ChebyshevResult",
    "LpStatus",
    "MpcDesign",
    "MpcSolution",
    "MpcSolver",
    "QpData",
    "QpStatus",
    "QuadrotorParams",
    "SolverError",
    "StaleSolverError",
    "chebyshev_center",
    "load_library",
    "solve_chebyshev",
]
