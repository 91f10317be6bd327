"""The one door to the generated C: the compiled library (:class:`SolverLibrary`,
:func:`load_library`), the ctypes signatures of its functions, and the thin wrappers the
rest of the package calls them through (:func:`call`, :class:`QpBatch`,
:func:`qp_solve_call`, :func:`clip_cells`, the LP buffers, the onboard agent's calls). No
other module of ``uavmpc`` imports ctypes.

The library is compiled from ``generated/`` on first use (see ``uavmpc._build``) and its
manifest is checked against the model and design the caller expects;
:func:`generated_manifest` reads a design's manifest without loading or compiling anything,
:func:`generated_sources_digest` hashes the sources it lists.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import threading
from functools import cache, cached_property
from pathlib import Path

import numpy as np

from uavmpc import _build
from uavmpc.airframe import AttitudeLoop
from uavmpc.design import MpcDesign
from uavmpc.forms import StandardForms
from uavmpc.geometry import EDGE_TOL, Workspace
from uavmpc.model import QuadrotorParams as _Params
from uavmpc.voronoi import Tessellation

_dbl_p = ctypes.POINTER(ctypes.c_double)
_int_p = ctypes.POINTER(ctypes.c_int)


class SolverError(RuntimeError):
    """A generated solver could not be loaded or did not solve."""


class StaleSolverError(SolverError):
    """The generated solver was built for another model, design or code version."""


class QpInfo(ctypes.Structure):
    """What the generated QP solve reports besides its status (``uavmpc_qp_info``)."""

    _fields_ = [
        ("status", ctypes.c_int),
        ("iterations", ctypes.c_int),
        ("n_active", ctypes.c_int),
        ("solve_time_s", ctypes.c_double),
    ]


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(_dbl_p)


def _iptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(_int_p)


# --- the library ---------------------------------------------------------------------------
class SolverLibrary:
    """A compiled copy of ``generated/`` and its manifest. Use :func:`load_library`."""

    def __init__(self, src: Path, precision: str = "double") -> None:
        manifest_path = src / "manifest.json"
        if not manifest_path.exists():
            raise StaleSolverError(f"{manifest_path} is missing; run `uavmpc-codegen`")
        self.manifest = json.loads(manifest_path.read_text())
        self.src = src
        #: "double", or "single": the onboard sources built in float
        self.precision = precision
        self.path = _build.build_library(src, precision=precision)
        self.lib = ctypes.CDLL(str(self.path))
        self._declare()
        digest = self.lib.uavmpc_design_digest().decode()
        if digest != self.manifest["design_digest"]:
            raise StaleSolverError(
                f"{self.path} was built for design {digest[:12]} but {manifest_path} "
                f"describes {self.manifest['design_digest'][:12]}; run `uavmpc-codegen`"
            )
        self.design = _design_from_manifest(self.manifest)
        if self.design.digest() != self.manifest["design_digest"]:
            raise StaleSolverError(
                f"{manifest_path} was written by another version of uavmpc (its design "
                "hashes differently here); run `uavmpc-codegen`"
            )
        self.params = {p["name"]: p for p in self.manifest["params"]}
        self.dims = self.manifest["dims"]

    def _declare(self) -> None:
        lib = self.lib
        lib.uavmpc_design_digest.restype = ctypes.c_char_p
        lib.uavmpc_qp_work_size.restype = ctypes.c_size_t
        lib.uavmpc_qp_scratch_size.restype = ctypes.c_size_t
        lib.uavmpc_qp_init.argtypes = [ctypes.c_void_p]
        lib.uavmpc_qp_reset.argtypes = [ctypes.c_void_p]
        lib.uavmpc_qp_solve.argtypes = [
            ctypes.c_void_p,
            _dbl_p,
            _dbl_p,
            _dbl_p,
            ctypes.POINTER(QpInfo),
        ]
        lib.uavmpc_qp_solve.restype = ctypes.c_int
        lib.uavmpc_qp_rows.argtypes = [ctypes.c_void_p] + [_dbl_p] * 4
        lib.uavmpc_qp_rows.restype = ctypes.c_int
        lib.uavmpc_chebyshev_center.argtypes = [
            _dbl_p,
            _dbl_p,
            ctypes.c_int,
            _dbl_p,
            _dbl_p,
            _int_p,
        ]
        lib.uavmpc_chebyshev_center.restype = ctypes.c_int
        lib.uavmpc_plant_rk4_batch.argtypes = [_dbl_p] * 3 + [ctypes.c_double, ctypes.c_int, _dbl_p]
        lib.uavmpc_plant_rk4_batch.restype = ctypes.c_int
        lib.uavmpc_voronoi_cells.argtypes = (
            [ctypes.c_int]
            + [_dbl_p] * 4
            + [ctypes.c_int, _int_p, _int_p, ctypes.c_double]
            + [_dbl_p] * 3
            + [_int_p] * 2
        )
        lib.uavmpc_chebyshev_batch.argtypes = [ctypes.c_int, _dbl_p, _dbl_p, _int_p]
        lib.uavmpc_chebyshev_batch.argtypes += [_dbl_p, _dbl_p, _int_p]
        lib.uavmpc_qp_solve_batch.argtypes = [ctypes.c_int, ctypes.c_void_p, _int_p]
        lib.uavmpc_qp_solve_batch.argtypes += [_dbl_p] * 3 + [ctypes.POINTER(QpInfo)]
        lib.uavmpc_plant_advance.argtypes = [ctypes.c_int] + [_dbl_p] * 3
        lib.uavmpc_plant_advance.argtypes += [ctypes.c_double, ctypes.c_int, _dbl_p, _dbl_p, _int_p]
        lib.uavmpc_plant_advance_disturbed.argtypes = [ctypes.c_int] + [_dbl_p] * 5
        lib.uavmpc_plant_advance_disturbed.argtypes += [ctypes.c_double] * 2 + [ctypes.c_int]
        lib.uavmpc_plant_advance_disturbed.argtypes += [_dbl_p, _dbl_p, _int_p]
        lib.uavmpc_plant_rk4_disturbed_batch.argtypes = [_dbl_p] * 5 + [ctypes.c_double] * 2
        lib.uavmpc_plant_rk4_disturbed_batch.argtypes += [ctypes.c_int, _dbl_p, _dbl_p]
        lib.uavmpc_plant_rk4_disturbed_batch.restype = ctypes.c_int
        batched = ("voronoi_cells", "chebyshev_batch", "qp_solve_batch", "plant_advance")
        for name in (*batched, "plant_advance_disturbed"):
            getattr(lib, f"uavmpc_{name}").restype = ctypes.c_int
        if "agent.c" in self.manifest.get("onboard", []):  # the onboard agent (agent.h)
            lib.uavmpc_agent_init.restype = ctypes.c_int
            lib.uavmpc_agent_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
            batch = [ctypes.c_int] + [ctypes.c_void_p] * 4
            lib.uavmpc_agent_broadcast_batch.argtypes = batch
            lib.uavmpc_agent_step_batch.argtypes = batch
            lib.uavmpc_agent_seen_batch.argtypes = [*batch[:4], ctypes.c_int, ctypes.c_void_p]
            lib.uavmpc_agent_seen_batch.restype = None
            for name in ("broadcast", "step"):  # one agent, as a flight computer calls it
                getattr(lib, f"uavmpc_agent_{name}").argtypes = [ctypes.c_void_p] * 3
                getattr(lib, f"uavmpc_agent_{name}").restype = ctypes.c_int
            lib.uavmpc_agent_qp_params.argtypes = [ctypes.c_void_p]
            c_real = ctypes.c_float if self.precision == "single" else ctypes.c_double
            lib.uavmpc_agent_qp_params.restype = ctypes.POINTER(c_real)

    @cached_property
    def forms(self) -> StandardForms:
        """The tables of the standard forms (``uavmpc_forms.json``), read on first use."""
        path = self.src / "uavmpc_forms.json"
        if not path.exists():
            raise StaleSolverError(f"{path} is missing; run `uavmpc-codegen`")
        forms = StandardForms(path)
        if forms.design_digest != self.manifest["design_digest"]:
            raise StaleSolverError(
                f"{path} describes design {forms.design_digest[:12]}, not the manifest's "
                f"{self.manifest['design_digest'][:12]}; run `uavmpc-codegen`"
            )
        return forms

    @cached_property
    def discrete_model(self) -> tuple[np.ndarray, np.ndarray]:
        """``(F, G)`` of the prediction (eq. 22, or the flight design's augmented model)."""
        return self.design.prediction_model()

    def check_model(self, params: _Params) -> None:
        """Refuse a library generated for other quadrotor parameters than ``params``."""
        if params.digest() != self.manifest["model_digest"]:
            built = self.manifest["design"]["params"]
            diff = {k: (built[k], v) for k, v in params.to_dict().items() if built.get(k) != v}
            detail = ", ".join(f"{k}: built {a}, wanted {b}" for k, (a, b) in diff.items())
            raise StaleSolverError(
                f"the generated solver in {self.src} was built for another model ({detail}); "
                "run `uavmpc-codegen` with the wanted parameters"
            )


def _design_from_manifest(manifest: dict) -> MpcDesign:
    d = dict(manifest["design"])
    d["params"] = _Params(**d["params"])
    if d.get("attitude_loop") is not None:  # the setpoint design's
        loop = {k: tuple(v) if isinstance(v, list) else v for k, v in d["attitude_loop"].items()}
        d["attitude_loop"] = AttitudeLoop(**loop)
    return MpcDesign(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


@cache
def _load(src: str, precision: str = "double") -> SolverLibrary:
    # cached for the life of the process: unloading a ctypes library is unsafe
    return SolverLibrary(Path(src), precision)


@cache
def _load_default(env: str | None, design: str, precision: str) -> SolverLibrary:
    # keyed on $UAVMPC_GENERATED_DIR: finding the packaged directory costs ~15 us per call
    return _load(str(_build.generated_dir(design)), precision)


def load_library(
    src: Path | str | None = None, design: str = "paper", precision: str = "double"
) -> SolverLibrary:
    """The compiled solvers of ``src`` (default: the packaged generated tree of ``design``,
    ``"paper"`` or ``"flight"``, or the one in ``$UAVMPC_GENERATED_DIR``).

    ``precision="single"`` builds the onboard sources in float (``UAVMPC_SINGLE_PRECISION``,
    as for a Cortex-M4F); only the onboard agent (``uavmpc.agent.onboard``) runs on that
    build, the plant stays double."""
    if precision not in _build.PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(_build.PRECISIONS)}, got {precision!r}")
    if src is None:
        return _load_default(os.environ.get("UAVMPC_GENERATED_DIR"), design, precision)
    return _load(str(Path(src)), precision)


@cache
def _manifest(path: str) -> dict:
    return json.loads(Path(path).read_text())


def generated_manifest(design: str = "paper") -> dict:
    """The ``manifest.json`` of a design's generated tree (``$UAVMPC_GENERATED_DIR`` or the
    packaged one), e.g. its ``dims`` and ``design`` limits, without loading the library."""
    path = _build.generated_dir(design) / "manifest.json"
    if not path.exists():
        raise StaleSolverError(f"{path} is missing; run `uavmpc-codegen`")
    return _manifest(str(path))


def generated_design(design: str = "paper") -> MpcDesign:
    """The :class:`~uavmpc.design.MpcDesign` a design's generated tree was made for (its
    ``max_faces``, ``max_workspace_edges``, ``Ts``, weights), from its manifest alone."""
    return _design_from_manifest(generated_manifest(design))


def generated_sources_digest(design: str = "paper") -> str:
    """sha256 (hex) of the C a design's library is compiled from: the ``.c`` files its
    manifest lists (``onboard``, ``host``, ``simulator``) and the headers beside them, by
    name and content. The manifest's ``design_digest`` is the design's, not the code's;
    unlike the build cache's key this leaves out the compiler, which is the machine's."""
    src, manifest = _build.generated_dir(design), generated_manifest(design)
    names = sorted({n for key in ("onboard", "host", "simulator") for n in manifest[key]})
    h = hashlib.sha256()
    for path in [src / n for n in names] + sorted(src.glob("*.h")):
        if not path.is_file():
            raise StaleSolverError(f"{path} (in its manifest) is missing; run `uavmpc-codegen`")
        h.update(path.name.encode() + b"\0" + hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()


def _arg(a: object) -> object:
    """A C argument: a float64 array as a double pointer, an ``intc`` array as an int
    pointer, anything else (numbers, ctypes objects) as it is."""
    if isinstance(a, np.ndarray):
        return _iptr(a) if a.dtype == np.intc else _ptr(a)
    return a


def call(library: SolverLibrary, name: str, *args: object) -> int:
    """Call the generated function ``uavmpc_<name>`` of ``library``; numpy arrays (float64 or
    ``intc``, C-contiguous: the caller's duty) are passed by pointer (:func:`_arg`)."""
    return getattr(library.lib, f"uavmpc_{name}")(*map(_arg, args))


class Address(int):
    """A memory address (an ``int``) that :func:`bind` passes as a pointer."""


def _c_value(a: object, keep: list) -> object:
    if isinstance(a, np.ndarray):
        keep.append(a)
        return ctypes.c_void_p(a.ctypes.data)
    if isinstance(a, Address):
        return ctypes.c_void_p(int(a))
    if isinstance(a, bool | int | np.integer):
        return ctypes.c_int(int(a))
    if isinstance(a, float | np.floating):
        return ctypes.c_double(float(a))
    raise TypeError(f"cannot pass a {type(a).__name__} to the generated C")


class Bound:
    """A generated function with its first arguments converted once (:func:`bind`); calling
    it with the remaining ones (converted per call, by the same rules) returns the C ``int``."""

    def __init__(self, library: SolverLibrary, name: str, args: tuple) -> None:
        self._keep: list[np.ndarray] = []  # the arrays whose addresses were taken
        self._fn = library.lib[f"uavmpc_{name}"]  # a new pointer: restype int, no argtypes
        self._args = tuple(_c_value(a, self._keep) for a in args)

    def __call__(self, *more: object) -> int:
        if not more:
            return self._fn(*self._args)
        return self._fn(*self._args, *(_c_value(a, []) for a in more))


def bind(library: SolverLibrary, name: str, *args: object) -> Bound:
    """``uavmpc_<name>`` with its first arguments ``args`` converted once: a per-sample call of
    a whole swarm then costs the bare foreign call, about 1 us less per argument than
    :func:`call`. Arguments: numpy arrays (by their data address; the binding keeps them
    alive, and they must not be reallocated), :class:`Address` (a pointer), ``int``
    (``int``) and ``float`` (``double``)."""
    return Bound(library, name, args)


# --- the Chebyshev LP ----------------------------------------------------------------------
class _LpBuffers(threading.local):
    """One thread's input and output arrays for the LP calls, with their ctypes pointers
    made once: making a pointer to a numpy array costs more than the LP itself (~0.3 us),
    and so does validating values that the C code checks anyway. The functions are called
    through their own pointers without ``argtypes`` (every argument is already a ctypes
    object or an int), which saves ctypes ~1 us of conversions per call."""

    def __init__(self, library: SolverLibrary) -> None:
        m = library.dims["max_faces"]
        self.fn = library.lib["uavmpc_chebyshev_center"]  # a new pointer: restype int
        self.batch_fn = library.lib["uavmpc_chebyshev_batch"]
        self.H, self.theta, self.out = np.zeros((m, 2)), np.zeros(m), np.zeros(3)
        self.iters = ctypes.c_int()
        self.args = (_ptr(self.H), _ptr(self.theta))
        radius = ctypes.cast(self.out.ctypes.data + 2 * self.out.itemsize, _dbl_p)
        self.out_args = (_ptr(self.out), radius, ctypes.byref(self.iters))
        self.capacity = 0
        self.max_faces = m

    def grow(self, n: int) -> None:
        """Make the batch arrays hold at least n polygons."""
        if n <= self.capacity:
            return
        cap, m = max(n, 2 * self.capacity, 16), self.max_faces
        self.bH, self.btheta = np.zeros((cap, m, 2)), np.zeros((cap, m))
        self.bnfaces = np.zeros(cap, dtype=np.intc)
        self.bcenter, self.bradius = np.zeros((cap, 2)), np.zeros(cap)
        self.bstatus = np.zeros(cap, dtype=np.intc)
        self.batch_args = (
            _ptr(self.bH),
            _ptr(self.btheta),
            _iptr(self.bnfaces),
            _ptr(self.bcenter),
            _ptr(self.bradius),
            _iptr(self.bstatus),
        )
        self.capacity = cap


@cache
def lp_buffers(library: SolverLibrary) -> _LpBuffers:
    """The calling thread's LP buffers for ``library`` (:class:`_LpBuffers`)."""
    return _LpBuffers(library)


# --- the Voronoi cells --------------------------------------------------------------------
def clip_cells(
    x: np.ndarray, workspace: Workspace, indptr: np.ndarray, nbr: np.ndarray, library
) -> Tessellation:
    """W clipped, for each site ``x[i]``, by its bisectors with ``x[nbr[indptr[i]:indptr[i+1]]]``,
    in one call of the generated code (``uavmpc_voronoi_cells``). A cell that needed more
    than ``max_faces`` rows has only its ``nfaces`` right: the caller checks them.

    Parameters
    ----------
    x : (n, 2) C-contiguous float array
    workspace : Workspace
    indptr, nbr : C-contiguous ``intc`` arrays
        The candidates of each site, CSR.
    library : SolverLibrary
    """
    n, m, W = len(x), library.dims["max_faces"], workspace
    H, V = np.empty((n, m, 2)), np.empty((n, m, 2))
    theta, owner, nfaces = np.empty((n, m)), np.empty((n, m), dtype=np.intc), np.empty(n, np.intc)
    Wv, WH, Wt = (np.ascontiguousarray(a, dtype=float) for a in (W.vertices, W.H, W.theta))
    call(
        library,
        "voronoi_cells",
        n,
        x,
        Wv,
        WH,
        Wt,
        len(Wt),
        indptr,
        nbr,
        EDGE_TOL * W.diameter,
        H,
        theta,
        V,
        owner,
        nfaces,
    )
    return Tessellation(H, theta, V, owner, nfaces)


# --- the QP -------------------------------------------------------------------------------
class QpBatch:
    """The QP workspaces and parameter rows of up to ``capacity`` agents, solved in one
    foreign call (:meth:`solve`).

    Every agent keeps its own workspace, hence its own warm start: each agent's QP is still
    its own (decentralized); the batch only saves the ctypes call per agent. Agents get
    their :class:`MpcSolver` with ``MpcSolver(batch=batch, slot=i)``.
    """

    def __init__(self, capacity: int, library: SolverLibrary | None = None) -> None:
        if not (isinstance(capacity, int | np.integer) and capacity >= 1):
            raise ValueError(f"QpBatch capacity must be an integer >= 1, got {capacity!r}")
        self.library = lib = library or load_library()
        self.capacity = int(capacity)
        self._size = lib.lib.uavmpc_qp_work_size()
        self._works = ctypes.create_string_buffer(self._size * self.capacity)
        for slot in range(self.capacity):
            lib.lib.uavmpc_qp_init(self.work(slot))
        d = lib.dims
        self.params = np.zeros((self.capacity, d["nparams"]))
        self.z = np.zeros((self.capacity, d["nz"]))
        self.y = np.zeros((self.capacity, d["nbasis"]))
        self.info = (QpInfo * self.capacity)()

    def work(self, slot: int) -> ctypes.c_void_p:
        """Address of the workspace of ``slot``."""
        return ctypes.c_void_p(ctypes.addressof(self._works) + slot * self._size)

    def solve(self, slots: np.ndarray) -> np.ndarray:
        """Solve the QPs of ``slots`` from their parameter rows (no validation: fill them with
        :meth:`MpcSolver.pack` or :meth:`MpcSolver.fill`); returns their ``QpStatus`` codes.

        Results are in row ``j`` of :attr:`z`, :attr:`y` and :attr:`info` for ``slots[j]``.
        """
        slots = np.ascontiguousarray(slots, dtype=np.intc)
        n = len(slots)
        if n and (slots.min() < 0 or slots.max() >= self.capacity):
            raise ValueError(f"slots must lie in [0, {self.capacity}), got {slots.tolist()}")
        p = np.ascontiguousarray(self.params[slots])
        self.library.lib.uavmpc_qp_solve_batch(
            n,
            ctypes.addressof(self._works),
            _iptr(slots),
            _ptr(p),
            _ptr(self.z),
            _ptr(self.y),
            self.info,
        )
        return np.array([self.info[j].status for j in range(n)])


def qp_solve_call(
    batch: QpBatch, slot: int, p: np.ndarray, z: np.ndarray, y: np.ndarray
) -> tuple[object, tuple, QpInfo]:
    """The single solve of ``slot``'s workspace, from the parameter row ``p`` into ``z`` and
    ``y``: ``(function, arguments, info)``, made once. Call ``function(*arguments)`` (the
    status) and read ``info``: the function is a pointer without ``argtypes``, called with
    ready ctypes arguments (making them per call cost ~10 us, three times the solve)."""
    info = QpInfo()
    fn = batch.library.lib["uavmpc_qp_solve"]
    return fn, (batch.work(slot), _ptr(p), _ptr(z), _ptr(y), ctypes.byref(info)), info


# --- the onboard agent --------------------------------------------------------------------
def agent_struct_sizes(library: SolverLibrary) -> list[int]:
    """``sizeof`` of agent.h's message, config, input and output, and of an agent's
    workspace, as the C compiler laid them out."""
    sizes = (ctypes.c_size_t * 5)()
    library.lib.uavmpc_agent_struct_sizes(sizes)
    return list(sizes)


def agent_limits(library: SolverLibrary) -> dict[str, int]:
    """The onboard agent's compiled limits: ``max_received`` (``UAVMPC_AGENT_MAX_RECEIVED``)
    and ``max_outgoing`` (``UAVMPC_AGENT_MAX_OUTGOING``, the outgoing agents it keeps clear
    of at once with the working regions)."""
    limits = (ctypes.c_int * 2)()
    library.lib.uavmpc_agent_limits(limits)
    return {"max_received": limits[0], "max_outgoing": limits[1]}


def agent_qp_params(library: SolverLibrary, work: int, n: int) -> np.ndarray:
    """A copy of the ``n`` parameters of the last QP of the agent whose workspace is at
    address ``work``."""
    p = library.lib.uavmpc_agent_qp_params(ctypes.c_void_p(work))
    return np.ctypeslib.as_array(p, (n,)).copy()
