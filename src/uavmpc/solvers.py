"""The generated solvers from Python: the MPC QP of eq. (23) (:class:`MpcSolver`) and the
Chebyshev LP of eq. (21) (:func:`solve_chebyshev`, :func:`chebyshev_centers`), with
their argument checks and results; the calls themselves go through ``uavmpc.native``.
"""

from __future__ import annotations

import reprlib
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from uavmpc.forms import FORMS, QpData
from uavmpc.model import NU, rotor_effectiveness
from uavmpc.model import QuadrotorParams as _Params
from uavmpc.native import (
    QpBatch,
    QpInfo,
    SolverError,
    SolverLibrary,
    call,
    load_library,
    lp_buffers,
    qp_solve_call,
)


class QpStatus(IntEnum):
    #: no QP was solved: the agent had no measurement to act on (it hovers)
    SKIPPED = -1
    OPTIMAL = 0
    INFEASIBLE = 1
    MAX_ITER = 2
    INVALID = 3
    NUMERICAL = 4
    TIME_LIMIT = 5


class LpStatus(IntEnum):
    OPTIMAL = 0
    INFEASIBLE = 1
    UNBOUNDED = 2
    INVALID = 3


# --- the Chebyshev LP ----------------------------------------------------------------------
@dataclass(frozen=True)
class ChebyshevResult:
    """Result of the Chebyshev LP (21).

    Attributes
    ----------
    center : (2,) array
        Chebyshev center (NaN unless optimal).
    radius : float
        Radius of the largest inscribed ball (NaN unless optimal).
    status : LpStatus
    iterations : int
        Work done by the LP solver.
    """

    center: np.ndarray
    radius: float
    status: LpStatus
    iterations: int

    @property
    def ok(self) -> bool:
        return self.status == LpStatus.OPTIMAL


def _float_array(name: str, value) -> np.ndarray:
    """``value`` as a float array; non-numeric and complex input are refused by name."""
    if type(value) is np.ndarray and value.dtype == np.float64:  # the common case, fast
        return value
    if np.iscomplexobj(value):
        raise ValueError(f"{name} must be real numbers, got complex values")
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {reprlib.repr(value)}") from None


def _pair(name: str, value, what: str) -> tuple:
    if not (isinstance(value, tuple | list) and len(value) == 2):
        raise ValueError(f"{name} must be a pair {what}, got {reprlib.repr(value)}")
    return tuple(value)


def _polygon_shape(H: np.ndarray, theta: np.ndarray, limit: int, option: str, what: str):
    """``(H, theta)`` as float arrays of shapes (m, 2) and (m,) with m <= ``limit``."""
    H, theta = _float_array(f"{what}: H", H), _float_array(f"{what}: theta", theta)
    if H.ndim != 2 or H.shape[1] != 2 or theta.shape != (H.shape[0],):
        raise ValueError(
            f"{what}: H must have shape (m, 2) and theta shape (m,), "
            f"got {H.shape} and {theta.shape}"
        )
    if H.shape[0] > limit:
        raise ValueError(
            f"{what} has {H.shape[0]} rows but the generated solver allows at most {limit}; "
            f"regenerate with `uavmpc-codegen {option} {H.shape[0]}`"
        )
    return H, theta


def _polygon_values(H: np.ndarray, theta: np.ndarray, what: str) -> None:
    if not np.all(np.isfinite(H)) or np.any(np.isnan(theta)) or np.any(theta == -np.inf):
        raise ValueError(f"{what}: H must be finite and theta finite or +inf")


def _polygon(H: np.ndarray, theta: np.ndarray, limit: int, option: str, what: str):
    H, theta = _polygon_shape(H, theta, limit, option, what)
    _polygon_values(H, theta, what)
    return np.ascontiguousarray(H), np.ascontiguousarray(theta)


_LP_STATUSES = tuple(LpStatus)


def solve_chebyshev(
    H: np.ndarray, theta: np.ndarray, library: SolverLibrary | None = None
) -> ChebyshevResult:
    """Solve eq. (21) for the polygon ``{w : H w <= theta}`` and report the status."""
    lib = library or load_library()
    H, theta = _polygon_shape(H, theta, lib.dims["max_faces"], "--max-faces", "the polygon")
    io, m = lp_buffers(lib), H.shape[0]
    io.H[:m], io.theta[:m] = H, theta
    status = io.fn(*io.args, m, *io.out_args)
    if status == LpStatus.INVALID:  # the C code rejects NaN and inf: name the culprit
        _polygon_values(H, theta, "the polygon")
    return ChebyshevResult(
        io.out[:2].copy(), float(io.out[2]), _LP_STATUSES[status], io.iters.value
    )


def chebyshev_center(H: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, float]:
    """Chebyshev center and radius of the 2-D polygon ``{w : H w <= theta}`` (eq. 21).

    Raises
    ------
    ValueError
        Bad shapes, NaN, or more rows than the generated solver's ``max_faces``.
    SolverError
        The polygon is empty or unbounded.
    """
    res = solve_chebyshev(H, theta)
    if not res.ok:
        raise SolverError(f"Chebyshev LP: {_LP_FAILURES[res.status]}")
    return res.center, res.radius


def chebyshev_centers(
    H: np.ndarray, theta: np.ndarray, nfaces: np.ndarray, library: SolverLibrary | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (21) for n polygons at once, in one foreign call.

    Parameters
    ----------
    H : (n, max_faces, 2) array
    theta : (n, max_faces) array
        Polygon i is ``{w : H[i, :k] w <= theta[i, :k]}`` with ``k = nfaces[i]``, as in a
        :class:`~uavmpc.voronoi.Tessellation`.
    nfaces : (n,) int array

    Returns
    -------
    centers : (n, 2) array
    radii : (n,) array
        NaN where not optimal.
    status : (n,) int array
        ``LpStatus`` values.
    """
    lib = library or load_library()
    m = lib.dims["max_faces"]
    n = len(nfaces)
    H, theta = np.asarray(H, dtype=float), np.asarray(theta, dtype=float)
    if H.shape != (n, m, 2) or theta.shape != (n, m):
        _batch_error(H, theta, nfaces, m)
    io = lp_buffers(lib)
    io.grow(n)
    io.bH[:n], io.btheta[:n], io.bnfaces[:n] = H, theta, nfaces
    if io.batch_fn(n, *io.batch_args) and np.any(io.bstatus[:n] == LpStatus.INVALID):
        if np.any((io.bnfaces[:n] < 0) | (io.bnfaces[:n] > m)):
            _batch_error(H, theta, nfaces, m)
    return io.bcenter[:n].copy(), io.bradius[:n].copy(), io.bstatus[:n].copy()


def _batch_error(H: np.ndarray, theta: np.ndarray, nfaces, m: int):
    raise ValueError(
        f"chebyshev_centers: need H (n, {m}, 2), theta (n, {m}) and 0 <= nfaces <= {m}, "
        f"got {np.shape(H)}, {np.shape(theta)} and nfaces {np.asarray(nfaces).tolist()}"
    )


_LP_FAILURES = {
    LpStatus.INFEASIBLE: "the polygon {w : H w <= theta} is empty",
    LpStatus.UNBOUNDED: "the polygon {w : H w <= theta} is unbounded, so it has no largest ball",
    LpStatus.INVALID: "the solver rejected the input (this is a bug: please report it)",
}


# --- the MPC QP ----------------------------------------------------------------------------
@dataclass(frozen=True)
class MpcSolution:
    """Result of one MPC solve.

    Attributes
    ----------
    u : (4,) array
        First rotor input deviation ``u_tilde(k)`` to apply (NaN unless optimal).
    inputs : (Np, 4) array
        Predicted rotor input deviations ``u_tilde(k) .. u_tilde(k+Np-1)``.
    states : (Np, 12) array
        Predicted states ``x(k+1) .. x(k+Np)`` in model coordinates (position absolute,
        altitude relative to ``z_bar``).
    slacks : (4,) array
        Soft-constraint slacks (``design.SLACK_GROUPS``: attitude, velocity, workspace,
        terminal cell); zero when the hard constraints hold.
    status : QpStatus
    iterations : int
        Active-set changes.
    n_active : int
        Size of the final working set.
    solve_time : float
        Seconds spent inside the C solve.
    """

    u: np.ndarray
    inputs: np.ndarray
    states: np.ndarray
    slacks: np.ndarray
    status: QpStatus
    iterations: int
    n_active: int
    solve_time: float

    @property
    def ok(self) -> bool:
        return self.status == QpStatus.OPTIMAL


def _vector(name: str, value, n: int, default: float | None = None) -> np.ndarray:
    """``value`` as n finite floats (``default`` everywhere when None and a default exists)."""
    if value is None and default is not None:
        return np.full(n, default)
    arr = _float_array(name, value)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {value!r}")
    return arr


def _bounds(name: str, pair, bound: np.ndarray, finite: bool = False):
    """``(lo, hi)`` of the shape of ``bound`` with lo <= hi (default ``(-bound, bound)``)."""
    if pair is None:
        return -bound, bound
    lo, hi = (_float_array(name, b) for b in _pair(name, pair, "(lo, hi)"))
    ok = (
        lo.shape == bound.shape
        and hi.shape == bound.shape
        and not np.any(np.isnan(lo) | np.isnan(hi))
    )
    if not ok or (finite and not np.all(np.isfinite(lo) & np.isfinite(hi))) or np.any(lo > hi):
        kind = "finite " if finite else ""
        raise ValueError(
            f"{name} must be two {kind}{bound.shape} arrays with lo <= hi, got {pair!r}"
        )
    return lo, hi


class MpcSolver:
    """The generated MPC QP (23) for one agent, with its own warm-start memory.

    Parameters
    ----------
    library : SolverLibrary, optional
        Default: the packaged generated solvers (or the batch's).
    params : QuadrotorParams, optional
        The model the caller simulates; refused if the library was built for another.
    batch : QpBatch, optional
        Keep the workspace and the parameter row in ``batch`` at ``slot``, so that the
        whole swarm is solved in one call (:meth:`QpBatch.solve`).
    slot : int

    Notes
    -----
    States and inputs are deviations from hover (eq. 2), except that positions are absolute:
    ``x_model = x - [0, 0, z_bar, 0, ..., 0]``. The objective ``x_obj`` must be an
    equilibrium with ``u_obj`` (eq. 23b); hover states with ``u_obj = 0`` are. A faulty agent
    passes its rotor ``effectiveness``; the solver then works on the effective inputs
    ``eta * u_tilde`` (eq. 23c with the modified G), so R1 and R2 weigh effective thrust.
    """

    def __init__(
        self,
        library: SolverLibrary | None = None,
        params: _Params | None = None,
        *,
        batch: QpBatch | None = None,
        slot: int = 0,
    ) -> None:
        if batch is None:
            batch = QpBatch(1, library)
        elif library is not None and library is not batch.library:
            raise ValueError("MpcSolver: library and batch.library differ")
        if not 0 <= slot < batch.capacity:
            raise ValueError(f"slot must lie in [0, {batch.capacity}), got {slot!r}")
        self.library = lib = batch.library
        if params is not None:
            lib.check_model(params)
        self.design = lib.design
        self.horizon = lib.dims["horizon"]
        self.F, self.G = lib.discrete_model
        self._batch, self._work, self._p = batch, batch.work(slot), batch.params[slot]
        self._z = np.zeros(lib.dims["nz"])
        self._y = np.zeros(lib.dims["nbasis"])
        self._p_in = np.zeros_like(self._p)
        self._solve_fn, self._solve_args, self._info = qp_solve_call(
            batch, slot, self._p_in, self._z, self._y
        )
        self.nu = nu = self.design.nu
        self._eta = np.ones(nu)
        self._views = {
            name: self._p[e["offset"] : e["offset"] + int(np.prod(e["shape"]))].reshape(e["shape"])
            for name, e in lib.params.items()
        }
        self._x_bounds = _bounds("x_bounds", None, np.asarray(self.design.state_bounds))

    def reset(self) -> None:
        """Forget the warm-start working set."""
        call(self.library, "qp_reset", self._work)

    # --- parameters ----------------------------------------------------------------------
    def _fill_polygon(self, name: str, polygon: tuple[np.ndarray, np.ndarray] | None) -> None:
        H_view, th_view = self._views[f"{name}_H"], self._views[f"{name}_theta"]
        k = 0 if polygon is None else len(polygon[0])
        if k:
            H_view[:k], th_view[:k] = polygon
        H_view[k:], th_view[k:] = 0.0, np.inf  # disabled rows

    def fill(
        self,
        x0: np.ndarray,
        x_obj: np.ndarray,
        *,
        u_prev: np.ndarray,
        u_bounds: tuple[np.ndarray, np.ndarray],
        effectiveness: np.ndarray,
        lam: float,
        cell: tuple[np.ndarray, np.ndarray] | None = None,
        cell_center: np.ndarray | None = None,
        workspace: tuple[np.ndarray, np.ndarray] | None = None,
        u_obj: np.ndarray | None = None,
        x_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        soft: bool = True,
    ) -> None:
        """Write the parameters without validating them (arguments as in :meth:`pack`, with
        ``u_prev``, ``u_bounds`` and ``effectiveness`` required, this one the inputs'
        effectiveness (nu,), ``MpcDesign.input_effectiveness``): for callers whose
        arguments are valid by construction, like the simulator. Polygons may be padded
        with ``H = 0, theta = inf`` rows."""
        v, eta = self._views, effectiveness
        v["x0"][...], v["x_obj"][...] = x0, x_obj
        v["u_prev"][...] = eta * u_prev
        v["u_obj"][...] = 0.0 if u_obj is None else eta * u_obj
        v["u_min"][...], v["u_max"][...] = eta * u_bounds[0], eta * u_bounds[1]
        v["x_min"][...], v["x_max"][...] = self._x_bounds if x_bounds is None else x_bounds
        self._fill_polygon("workspace", workspace)
        self._fill_polygon("cell", cell)
        v["cell_center"][...] = 0.0 if cell is None else cell_center
        v["lam"][0] = lam
        v["slack_max"][...] = np.inf if soft else 0.0
        self._eta = eta

    def pack(
        self,
        x0: np.ndarray,
        x_obj: np.ndarray,
        *,
        u_prev: np.ndarray | None = None,
        u_obj: np.ndarray | None = None,
        cell: tuple[np.ndarray, np.ndarray] | None = None,
        cell_center: np.ndarray | None = None,
        lam: float = 0.9,
        workspace: tuple[np.ndarray, np.ndarray] | None = None,
        u_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        x_bounds: tuple[np.ndarray, np.ndarray] | None = None,
        effectiveness: np.ndarray | None = None,
        soft: bool = True,
    ) -> np.ndarray:
        """Validate the arguments of :meth:`solve` and return the flat parameter vector.

        Parameters
        ----------
        x0, x_obj : (nx,) arrays
            Current state and objective state (model coordinates, see the class notes):
            12 values for the paper's design; the flight design appends the four rotors'
            effective inputs and the disturbance estimate (``MpcDesign.nx``).
        u_prev : (nu,) array, optional
            Input deviation applied at the previous step (R2 term); default 0. The inputs
            are the 4 rotors, or the setpoint design's roll and pitch setpoints and thrust.
        u_obj : (4,) array, optional
            Objective input deviation; default 0.
        cell : (H, theta), optional
            The agent's cell ``{w : H w <= theta}`` for the terminal constraint (23f), at
            most ``max_faces`` rows. None: no terminal constraint (Sections IV-B, IV-C).
        cell_center : (2,) array
            Chebyshev center of the cell (the contraction center of V_lambda); required
            with ``cell``.
        lam : float
            Contraction factor of V_lambda, ``0 <= lam < 1``.
        workspace : (H, theta), optional
            Workspace polygon W for (23d), at most ``max_workspace_edges`` rows. None: W is
            replaced by X (Sections IV-B, IV-C).
        u_bounds : (lo, hi), optional
            Bounds on the input deviations; default ``+-MpcDesign.input_bounds``.
        x_bounds : (lo, hi), optional
            Bounds on phi, theta, psi, vx, vy, vz (16-17); default ``+-state_bounds``.
        effectiveness : (4,) array, optional
            Rotor effectiveness in [0.01, 1]; default 1 (the inputs' is
            ``MpcDesign.input_effectiveness`` of it).
        soft : bool
            Soft state, workspace and terminal constraints (exact penalty); False makes
            them hard, which can be infeasible.
        """
        rotors = rotor_effectiveness(_vector("effectiveness", effectiveness, NU, default=1.0))
        eta = self.design.input_effectiveness(rotors)
        nx, nu = self.design.nx, self.nu
        x0, x_obj = _vector("x0", x0, nx), _vector("x_obj", x_obj, nx)
        u_prev, u_obj = _vector("u_prev", u_prev, nu, 0.0), _vector("u_obj", u_obj, nu, 0.0)
        if np.max(np.abs(self.F @ x_obj + self.G @ (eta * u_obj) - x_obj)) > 1e-9 * (
            1 + np.max(np.abs(x_obj))
        ):
            raise ValueError(
                "x_obj and u_obj must be an equilibrium: x_obj = F x_obj + G u_obj (23b)"
            )
        ub = self.design.input_bounds
        u_bounds = _bounds("u_bounds", u_bounds, ub, finite=True)
        x_bounds = _bounds(
            "x_bounds (phi, theta, psi, vx, vy, vz)", x_bounds, np.asarray(self.design.state_bounds)
        )
        workspace = self._polygon(workspace, "workspace", "--max-workspace-edges", "the workspace")
        cell = self._polygon(cell, "cell", "--max-faces", "the cell")
        if cell is not None and cell_center is None:
            raise ValueError("cell_center (the cell's Chebyshev center) is required with cell")
        if cell is not None:
            cell_center = _vector("cell_center", cell_center, 2)
        if not (isinstance(lam, int | float | np.floating | np.integer) and 0.0 <= lam < 1.0):
            raise ValueError(f"lam must satisfy 0 <= lam < 1, got {lam!r}")
        if not isinstance(soft, bool | np.bool_):
            raise ValueError(f"soft must be True or False, got {soft!r}")
        self.fill(
            x0,
            x_obj,
            u_prev=u_prev,
            u_obj=u_obj,
            u_bounds=u_bounds,
            x_bounds=x_bounds,
            effectiveness=eta,
            cell=cell,
            cell_center=cell_center,
            lam=float(lam),
            workspace=workspace,
            soft=soft,
        )
        return self._p.copy()

    def _polygon(self, polygon, name: str, option: str, what: str):
        if polygon is None:
            return None
        H, theta = _pair(name, polygon, "(H, theta)")
        H, theta = _polygon(H, theta, self._views[f"{name}_H"].shape[0], option, what)
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"{what}: theta must be finite")
        return H, theta

    # --- solving ---------------------------------------------------------------------------
    def solve(self, x0: np.ndarray, x_obj: np.ndarray, **kwargs) -> MpcSolution:
        """Solve the QP (23); arguments as in :meth:`pack`."""
        self.pack(x0, x_obj, **kwargs)
        return self.solve_packed(self._p, self._eta)

    def solve_filled(self) -> MpcSolution:
        """Solve for the parameters last written by :meth:`pack` or :meth:`fill`."""
        return self.solve_packed(self._p, self._eta)

    def solve_packed(self, p: np.ndarray, effectiveness: np.ndarray | None = None) -> MpcSolution:
        """Solve for a parameter vector from :meth:`pack` (no validation of its values)."""
        self._p_in[...] = p  # a copy into the solver's own input row (wrong lengths raise)
        status = self._solve_fn(*self._solve_args)
        return self.solution(status, self._z, self._y, self._info, effectiveness)

    def solution(
        self,
        status: int,
        z: np.ndarray,
        y: np.ndarray,
        info: QpInfo,
        effectiveness: np.ndarray | None = None,
    ) -> MpcSolution:
        """The :class:`MpcSolution` of a solve's raw outputs (e.g. a row of a
        :class:`QpBatch`); ``effectiveness`` defaults to the last filled one."""
        N = self.horizon
        eta = self._eta if effectiveness is None else effectiveness
        status = QpStatus(status)
        nu = self.nu
        if status == QpStatus.OPTIMAL:
            inputs = z[: nu * N].reshape(N, nu) / eta
            states = y[: self.design.nx * N].reshape(N, self.design.nx).copy()
            slacks = z[nu * N :].copy()
        else:
            inputs = np.full((N, nu), np.nan)
            states = np.full((N, self.design.nx), np.nan)
            slacks = np.full(z.size - nu * N, np.nan)
        return MpcSolution(
            inputs[0].copy(),
            inputs,
            states,
            slacks,
            status,
            info.iterations,
            info.n_active,
            info.solve_time_s,
        )

    def qp_data(
        self, x0: np.ndarray, x_obj: np.ndarray, *, form: str = "sparse", **kwargs
    ) -> QpData:
        """The QP that :meth:`solve` solves for the same arguments, in standard form.

        ``form="sparse"``: variables ``[v_0, x_1, ..., v_{Np-1}, x_Np, s]`` with the dynamics
        as equality rows; ``form="condensed"``: ``[v_0, ..., v_{Np-1}, s]``, the problem the
        generated code solves. ``v`` are effective inputs ``effectiveness * u_tilde``.
        """
        if form not in FORMS:
            raise ValueError(f"form must be 'sparse' or 'condensed', got {form!r}")
        return self.qp_data_packed(self.pack(x0, x_obj, **kwargs), form)

    def qp_data_packed(self, p: np.ndarray, form: str = "sparse") -> QpData:
        """:meth:`qp_data` for a parameter vector (from :meth:`pack`, or recorded by
        ``simulate(..., record=True)``)."""
        if form not in FORMS:
            raise ValueError(f"form must be 'sparse' or 'condensed', got {form!r}")
        p = np.ascontiguousarray(p, dtype=float)
        if p.shape != self._p.shape:
            raise ValueError(f"p must have shape {self._p.shape}, got {p.shape}")
        dims = self.library.dims
        coef = np.empty(dims["nrows"] * self.library.forms.row_basis.shape[1])
        lo, hi = np.empty(dims["nrows"]), np.empty(dims["nrows"])
        if call(self.library, "qp_rows", self._work, p, coef, lo, hi):
            raise SolverError("the generated row kernel failed")
        return self.library.forms.assemble(form, p, coef, lo, hi)
