"""Peer QP solvers for the benchmarks, on the same recorded QPs as the generated solver.

DAQP (the same dual active-set method as the generated solver, in C) is built at benchmark
time from the C sources in its source distribution on the package index, fetched once with
``pip download`` into the uavmpc cache (``$UAVMPC_CACHE_DIR``), never committed, and driven
through ``bench/daqp_harness.c``, which times it inside C. OSQP, ProxQP (proxsuite) and PIQP
are used through their Python APIs, which also report each solver's own run time.
"""

from __future__ import annotations

import ctypes
import hashlib
import shlex
import subprocess
import sys
import tarfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uavmpc import _build
from uavmpc.forms import QpData

HERE = Path(__file__).resolve().parent
DAQP_VERSION = "0.11.0"
#: DAQP's own flags (its setup.py); PROFILING only adds its internal timer.
DAQP_CFLAGS = (
    "-O3",
    "-fPIC",
    "-DPROFILING",
    "-fassociative-math",
    "-fno-signed-zeros",
    "-fno-trapping-math",
)
DAQP_INF = 1e30
#: Wirings of bench/daqp_harness.c.
DAQP_UPDATE, DAQP_CHANGED = 0, 1

_dbl = ctypes.POINTER(ctypes.c_double)
_int = ctypes.POINTER(ctypes.c_int)


class PeerUnavailable(RuntimeError):
    """A peer could not be fetched or built (no network, no compiler)."""


def _daqp_sources(root: Path) -> Path:
    """``csrc`` of DAQP's source distribution, downloaded and unpacked under ``root``."""
    csrc = root / f"daqp-{DAQP_VERSION}" / "csrc"
    if csrc.is_dir():
        return csrc
    root.mkdir(parents=True, exist_ok=True)
    sdist = root / f"daqp-{DAQP_VERSION}.tar.gz"
    if not sdist.exists():
        # only daqp itself from source (its build requirements as wheels: much faster)
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", "daqp"]
        cmd += ["-d", str(root), f"daqp=={DAQP_VERSION}"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0 or not sdist.exists():
            raise PeerUnavailable(f"{shlex.join(cmd)} failed:\n{run.stderr[-2000:]}")
    with tarfile.open(sdist) as tar:
        members = [m for m in tar.getmembers() if "/csrc/" in m.name]
        tar.extractall(root, members=members, filter="data")
    return csrc


def build_shared(name: str, sources: list[Path], cflags: tuple[str, ...], hashed=()) -> Path:
    """Compile ``sources`` into a shared library in the cache (keyed by the content of the
    ``hashed`` files and the command); returns its path."""
    cc = _build.compiler()
    key = hashlib.sha256(" ".join(cc + list(cflags)).encode())
    for path in hashed:
        key.update(Path(path).read_bytes())
    root = _build.cache_root() / "peers"
    lib = root / f"{name}-{key.hexdigest()[:16]}.so"
    if not lib.exists():
        root.mkdir(parents=True, exist_ok=True)
        tmp = lib.with_suffix(".tmp.so")
        cmd = [*cc, *cflags, "-shared", *map(str, sources), "-o", str(tmp), "-lm"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise PeerUnavailable(
                f"building {name} failed:\n{shlex.join(cmd)}\n{run.stderr[-3000:]}"
            )
        tmp.replace(lib)
    return lib


def daqp_library() -> ctypes.CDLL:
    """DAQP's C sources and the harness compiled into one shared library (cached)."""
    harness = HERE / "daqp_harness.c"
    csrc = _daqp_sources(_build.cache_root() / "peers")
    sources = sorted((csrc / "src").glob("*.c")) + [harness]
    flags = (*DAQP_CFLAGS, f"-I{csrc / 'include'}")
    dll = ctypes.CDLL(str(build_shared(f"daqp-{DAQP_VERSION}", sources, flags, [harness])))
    dll.dqb_new.restype = ctypes.c_void_p
    dll.dqb_new.argtypes = [ctypes.c_int] * 3 + [_dbl] * 5 + [ctypes.c_double]
    dll.dqb_step.restype = ctypes.c_int
    dll.dqb_step.argtypes = [ctypes.c_void_p, ctypes.c_int] + [_dbl] * 7 + [_int] * 2
    dll.dqb_free.argtypes = [ctypes.c_void_p]
    return dll


def lp_timing_library() -> ctypes.CDLL:
    """``bench/lp_timing.c``: times the generated LP one call at a time inside C."""
    src = HERE / "lp_timing.c"
    dll = ctypes.CDLL(str(build_shared("lp_timing", [src], ("-O2", "-fPIC"), hashed=[src])))
    dll.time_lps.restype = ctypes.c_int
    dll.time_lps.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, _dbl, _dbl, _int]
    dll.time_lps.argtypes += [_dbl, _dbl]
    return dll


@dataclass(frozen=True)
class LdpArrays:
    """One condensed QP as DAQP takes it: ``min 1/2 z'Hz + f'z``, ``bl <= [z; A z] <= bu``
    (the first ``ms`` rows of the condensed form are the simple bounds on z), infinite
    bounds as +-1e30, all C-contiguous."""

    H: np.ndarray
    f: np.ndarray
    A: np.ndarray
    bu: np.ndarray
    bl: np.ndarray
    ms: int

    @classmethod
    def from_qp(cls, data: QpData) -> LdpArrays:
        A = data.A.toarray()
        n = A.shape[1]
        if not np.array_equal(A[:n], np.eye(n)):
            raise ValueError("the condensed form must start with the simple bounds on z")

        def bound(b):
            return np.ascontiguousarray(np.clip(b, -DAQP_INF, DAQP_INF))

        return cls(
            np.ascontiguousarray(data.P.toarray()),
            np.ascontiguousarray(data.q),
            np.ascontiguousarray(A[n:]),
            bound(data.u),
            bound(data.l),
            n,
        )


class DaqpStream:
    """One hot-started DAQP workspace for a stream of condensed QPs of constant H."""

    def __init__(self, lib: ctypes.CDLL, first: LdpArrays, primal_tol: float = 0.0) -> None:
        self.lib = lib
        n, m = first.f.size, first.bu.size
        self.n = n
        self.handle = lib.dqb_new(
            n,
            m,
            first.ms,
            *(_p(a) for a in (first.H, first.f, first.A, first.bu, first.bl)),
            primal_tol,
        )
        if not self.handle:
            raise PeerUnavailable("DAQP's setup failed on the first QP of the stream")
        self.x = np.zeros(n)
        self._t = (ctypes.c_double(), ctypes.c_double())
        self._i = (ctypes.c_int(), ctypes.c_int())

    def step(self, qp: LdpArrays, wiring: int) -> tuple[int, float, float, int, int]:
        """Solve the next QP: ``(exitflag, update_s, solve_s, iterations, changed_rows)``;
        the solution is in :attr:`x`."""
        flag = self.lib.dqb_step(
            self.handle,
            wiring,
            *(_p(a) for a in (qp.f, qp.A, qp.bu, qp.bl, self.x)),
            *(ctypes.byref(t) for t in self._t),
            *(ctypes.byref(i) for i in self._i),
        )
        return flag, self._t[0].value, self._t[1].value, self._i[0].value, self._i[1].value

    def close(self) -> None:
        if self.handle:
            self.lib.dqb_free(self.handle)
            self.handle = None


def _p(a: np.ndarray):
    return a.ctypes.data_as(_dbl)
