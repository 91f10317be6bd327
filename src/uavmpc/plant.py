"""The simulated quadrotors: eqs. (3)-(14) integrated by fixed-step RK4 in generated C
(``generated/plant.c``, built in CasADi from ``uavmpc.model.state_rates``)."""

from __future__ import annotations

import ctypes

import numpy as np

from uavmpc.model import NU, NX
from uavmpc.solvers import SolverLibrary, load_library

_dbl_p = ctypes.POINTER(ctypes.c_double)


class Plant:
    """One RK4 step for many agents at once, for the model the library was generated for.

    Parameters
    ----------
    library : SolverLibrary, optional
        Default: the packaged generated code.
    """

    def __init__(self, library: SolverLibrary | None = None) -> None:
        self.library = library or load_library()
        self.params = self.library.design.params
        self._fn = self.library.lib.uavmpc_plant_rk4_batch

    def rk4_step(
        self, x: np.ndarray, u: np.ndarray, effectiveness: np.ndarray, h: float
    ) -> np.ndarray:
        """States after one RK4 step of length ``h`` with the inputs held.

        Parameters
        ----------
        x : (n, 12) array
            Absolute states.
        u : (n, 4) array
            Absolute rotor inputs.
        effectiveness : (n, 4) array
            Rotor effectiveness of each agent's plant.
        h : float
            Step [s].

        Returns
        -------
        (n, 12) array
            The states after the step; a diverged agent's come back non-finite, for the
            caller to report.
        """
        x = np.ascontiguousarray(x, dtype=float)
        n = x.shape[0]
        u = np.ascontiguousarray(u, dtype=float)
        eta = np.ascontiguousarray(effectiveness, dtype=float)
        if x.shape != (n, NX) or u.shape != (n, NU) or eta.shape != (n, NU):
            raise ValueError(
                "x, u, effectiveness must be (n, 12), (n, 4), (n, 4); "
                f"got {x.shape}, {u.shape}, {eta.shape}"
            )
        out = np.empty_like(x)
        ptr = lambda a: a.ctypes.data_as(_dbl_p)  # noqa: E731
        self._fn(ptr(x), ptr(u), ptr(eta), float(h), n, ptr(out))
        return out
