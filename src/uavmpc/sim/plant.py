"""The simulated quadrotors: eqs. (3)-(14) integrated by fixed-step RK4 in generated C
(``generated/plant.c``, built in CasADi from ``uavmpc.model.state_rates``), either the
paper's plant or the disturbed one of ``uavmpc.realism`` (first-order rotors with time
constant ``rotor_tau``, a horizontal disturbance acceleration ``accel``)."""

from __future__ import annotations

import numpy as np

from uavmpc.model import NU, NX
from uavmpc.native import SolverLibrary, bind, call, load_library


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

    def advance(
        self,
        x: np.ndarray,
        u: np.ndarray,
        effectiveness: np.ndarray,
        h: float,
        substeps: int,
        peak: np.ndarray,
        closest: np.ndarray,
        *,
        rotor: np.ndarray | None = None,
        accel: np.ndarray | None = None,
        rotor_tau: float = 0.0,
    ) -> int:
        """``substeps`` RK4 steps of length ``h`` in one foreign call, watching every sub-step.

        Without ``rotor`` and ``accel`` this is the paper's plant; with either, the disturbed
        plant (``uavmpc_plant_advance_disturbed``).

        Parameters
        ----------
        x : (n, 12) float array, C-contiguous
            Absolute states, updated in place.
        u, effectiveness : (n, 4) arrays
            Absolute rotor inputs (held) and rotor effectiveness.
        h : float
        substeps : int
        peak : (n, 12) float array, C-contiguous
            Largest ``|x|`` seen so far per agent (NaN: none yet), updated in place.
        closest : (4,) float array
            ``[distance, sub-step, row a, row b]`` of the closest two agents seen so far,
            replaced in place when two come closer at a sub-step (sub-steps from 1).
        rotor : (n, 4) float array, C-contiguous, optional
            Applied rotor inputs, following ``u`` with time constant ``rotor_tau``; updated in
            place. Default (with ``accel``): no lag.
        accel : (n, 2) array, optional
            Horizontal disturbance acceleration [m/s^2], held. Default (with ``rotor``): 0.
        rotor_tau : float
            Rotor time constant [s]; 0: no lag (then ``rotor`` ends equal to ``u``).

        Returns
        -------
        int
            -1, or the row of the first agent whose state stopped being finite.
        """
        n = len(x)
        for name, a, shape in (
            ("x", x, (n, NX)),
            ("peak", peak, (n, NX)),
            ("closest", closest, (4,)),
        ):
            if a.shape != shape or a.dtype != float or not a.flags.c_contiguous:
                raise ValueError(f"{name} must be a C-contiguous float array of shape {shape}")
        u = np.ascontiguousarray(u, dtype=float)
        eta = np.ascontiguousarray(effectiveness, dtype=float)
        if u.shape != (n, NU) or eta.shape != (n, NU):
            raise ValueError(f"u and effectiveness must be ({n}, 4), got {u.shape}, {eta.shape}")
        order = np.arange(n, dtype=np.intc)  # the C sorts it by x
        if rotor is not None or accel is not None:
            rotor, accel = self._disturbance(n, u, rotor, accel, rotor_tau)
            bad = call(
                self.library,
                "plant_advance_disturbed",
                n,
                x,
                rotor,
                u,
                eta,
                accel,
                float(rotor_tau),
                float(h),
                int(substeps),
                peak,
                closest,
                order,
            )
            return bad - 1
        bad = call(
            self.library,
            "plant_advance",
            n,
            x,
            u,
            eta,
            float(h),
            int(substeps),
            peak,
            closest,
            order,
        )
        return bad - 1

    @staticmethod
    def _disturbance(
        n: int,
        u: np.ndarray,
        rotor: np.ndarray | None,
        accel: np.ndarray | None,
        rotor_tau: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Checked ``rotor`` (default: a copy of ``u``) and ``accel`` (default: zeros)."""
        if not (np.isfinite(rotor_tau) and rotor_tau >= 0):
            raise ValueError(f"rotor_tau must be a number >= 0, got {rotor_tau!r}")
        if rotor is None:
            if rotor_tau > 0:
                raise ValueError("rotor_tau > 0 needs the rotor states (rotor=...)")
            rotor = u.copy()
        ok = rotor.shape == (n, NU) and rotor.dtype == float and rotor.flags.c_contiguous
        if not ok:
            raise ValueError(f"rotor must be a C-contiguous float array of shape {(n, NU)}")
        accel = np.zeros((n, 2)) if accel is None else np.ascontiguousarray(accel, dtype=float)
        if accel.shape != (n, 2):
            raise ValueError(f"accel must be ({n}, 2), got {accel.shape}")
        return rotor, accel

    def rk4_step(
        self,
        x: np.ndarray,
        u: np.ndarray,
        effectiveness: np.ndarray,
        h: float,
        *,
        rotor: np.ndarray | None = None,
        accel: np.ndarray | None = None,
        rotor_tau: float = 0.0,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """States after one RK4 step of length ``h`` with the inputs held.

        With ``rotor`` or ``accel`` (as for :meth:`advance`) the disturbed plant's step;
        it then returns the states and the applied rotor inputs after the step.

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
        if rotor is not None or accel is not None:
            if rotor is not None:
                rotor = np.ascontiguousarray(rotor, dtype=float)
            rotor, accel = self._disturbance(n, u, rotor, accel, rotor_tau)
            r_out = np.empty_like(rotor)
            call(
                self.library,
                "plant_rk4_disturbed_batch",
                x,
                rotor,
                u,
                eta,
                accel,
                float(h),
                float(rotor_tau),
                n,
                out,
                r_out,
            )
            return out, r_out
        call(self.library, "plant_rk4_batch", x, u, eta, float(h), n, out)
        return out


class PlantStep:
    """:meth:`Plant.advance` of a fixed set of agents, its C call bound once (the simulator's
    per-sample call: validating and converting its arguments anew cost more than ten
    agents' RK4).

    Parameters
    ----------
    plant : Plant
    rows : slice or int array
        The agents' rows of ``x``, ``peak`` and ``effectiveness`` (a slice: worked on in
        place; an index array: gathered and scattered around every call).
    x, peak : (N, 12) C-contiguous float arrays
        Every agent's state and largest ``|x|``, updated at ``rows`` by :meth:`advance`.
    effectiveness : (N, 4) C-contiguous float array
        Read at every call (a fault changes it in place).
    h : float
    substeps : int
    disturbed : bool
        The disturbed plant (``rotor``, ``accel`` and ``rotor_tau`` of :meth:`advance`).
    rotor_tau : float
    """

    def __init__(
        self,
        plant: Plant,
        rows: slice | np.ndarray,
        x: np.ndarray,
        peak: np.ndarray,
        effectiveness: np.ndarray,
        h: float,
        substeps: int,
        disturbed: bool = False,
        rotor_tau: float = 0.0,
    ) -> None:
        self.rows, self._all, self.disturbed = rows, (x, peak, effectiveness), disturbed
        self.x, self.peak, self.eta = x[rows], peak[rows], effectiveness[rows]
        for name, a in (("x", self.x), ("peak", self.peak), ("effectiveness", self.eta)):
            if a.dtype != float or not a.flags.c_contiguous:
                raise ValueError(f"PlantStep: {name} must be C-contiguous float rows")
        n = len(self.x)
        self.u, self.closest = np.zeros((n, NU)), np.zeros(4)
        self.rotor, self.accel = np.zeros((n, NU)), np.zeros((n, 2))
        order, lib = np.arange(n, dtype=np.intc), plant.library  # kept sorted by the C
        common = (float(h), int(substeps), self.peak, self.closest, order)
        if disturbed:
            Plant._disturbance(n, self.u, self.rotor, self.accel, rotor_tau)
            self._call = bind(lib, "plant_advance_disturbed", n, self.x, self.rotor, self.u,
                              self.eta, self.accel, float(rotor_tau), *common)  # fmt: skip
        else:
            self._call = bind(lib, "plant_advance", n, self.x, self.u, self.eta, *common)

    def advance(self, u: np.ndarray, closest: float) -> int:
        """Move the agents with inputs ``u`` (n, 4) held, from ``closest`` the closest approach
        so far: -1, or the row of the first agent whose state stopped being finite.
        :attr:`closest` then holds ``[distance, sub-step, row a, row b]`` (rows -1: none
        closer); the disturbed plant reads and updates :attr:`rotor` and reads :attr:`accel`."""
        np.copyto(self.u, u)
        c = self.closest
        c[0], c[1], c[2], c[3] = closest, 0.0, -1.0, -1.0  # by element: a slice costs 1 us
        gathered = not isinstance(self.rows, slice)
        if gathered:
            x, peak, eta = self._all
            np.take(x, self.rows, axis=0, out=self.x)
            np.take(peak, self.rows, axis=0, out=self.peak)
            np.take(eta, self.rows, axis=0, out=self.eta)
        bad = self._call() - 1
        if gathered:
            x[self.rows], peak[self.rows] = self.x, self.peak
        return bad
