"""Compiles the committed generated C into a shared library, once, into a cache keyed by
the hash of the sources and the compiler command (so a stale library is never loaded)."""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

LIBRARY_NAME = "libuavmpc.so"
#: -fno-math-errno: the C never reads errno, so sqrt is one instruction, without the branch
#: that would call libm to set errno for a negative argument (the values are the same)
CFLAGS = ("-O3", "-fPIC", "-std=c99", "-Wall", "-fno-math-errno")
#: extra flags of each precision of the onboard sources (uavmpc_platform.h)
PRECISIONS = {"double": (), "single": ("-DUAVMPC_SINGLE_PRECISION",)}


class BuildError(RuntimeError):
    """The generated C could not be compiled."""


#: where each controller design's generated tree lives, inside the generated directory
DESIGN_DIRS = {"paper": ".", "flight": "flight", "setpoint": "setpoint"}


def generated_dir(design: str = "paper") -> Path:
    """Directory of a design's generated sources: ``$UAVMPC_GENERATED_DIR`` or the packaged
    copy, and its ``flight/`` subdirectory for the flight design."""
    if design not in DESIGN_DIRS:
        raise ValueError(f"design must be one of {sorted(DESIGN_DIRS)}, got {design!r}")
    env = os.environ.get("UAVMPC_GENERATED_DIR")
    if env:
        return (Path(env) / DESIGN_DIRS[design]).resolve()
    import uavmpc_generated  # a namespace package (no __init__), mapped onto generated/

    for entry in uavmpc_generated.__path__:
        if (Path(entry) / "manifest.json").is_file():
            return (Path(entry) / DESIGN_DIRS[design]).resolve()
    raise BuildError("the packaged generated/ directory has no manifest.json; run `uavmpc-codegen`")


def cache_root() -> Path:
    env = os.environ.get("UAVMPC_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "uavmpc"


def compiler() -> list[str]:
    cc = shlex.split(os.environ.get("CC", "cc"))
    if shutil.which(cc[0]) is None:
        raise BuildError(
            f"no C compiler found (tried {cc[0]!r}); install gcc or clang, or set CC "
            "to build the generated solvers"
        )
    return cc


def _sources(src: Path) -> list[Path]:
    files = sorted(src.glob("*.c"))
    if not files:
        raise BuildError(f"no generated C sources in {src}; run `uavmpc-codegen`")
    return files


def source_digest(src: Path, precision: str = "double") -> str:
    """Hash of every generated C file, the manifest and the compiler command (not of the
    forms' tables, which Python reads and nothing compiles)."""
    h = hashlib.sha256(" ".join(compiler() + list(CFLAGS + PRECISIONS[precision])).encode())
    for path in sorted(src.glob("*.[ch]")) + sorted(src.glob("manifest.json")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:24]


def _compile(cc: list[str], source: Path, obj: Path, flags: tuple[str, ...]) -> None:
    cmd = [*cc, *CFLAGS, *flags, "-c", str(source), "-o", str(obj)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise BuildError(f"compiling {source} failed:\n{shlex.join(cmd)}\n{run.stderr[-4000:]}")


def build_library(
    src: Path | None = None, out_dir: Path | None = None, precision: str = "double"
) -> Path:
    """Compile ``src`` (default: :func:`generated_dir`) into ``out_dir`` (default: the cache
    entry for the sources' hash) and return the library path; reuses a cached build.
    ``precision`` selects :data:`PRECISIONS`' flags."""
    src = generated_dir() if src is None else Path(src)
    flags = PRECISIONS[precision]
    out_dir = cache_root() / source_digest(src, precision) if out_dir is None else Path(out_dir)
    lib = out_dir / LIBRARY_NAME
    if lib.exists():
        return lib
    cc = compiler()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        objs = [Path(tmp) / (s.stem + ".o") for s in _sources(src)]
        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            pairs = zip(_sources(src), objs, strict=True)
            list(pool.map(lambda so: _compile(cc, *so, flags), pairs))
        tmp_lib = Path(tmp) / LIBRARY_NAME
        cmd = [*cc, "-shared", "-o", str(tmp_lib), *map(str, objs), "-lm"]
        run = subprocess.run(cmd, capture_output=True, text=True)
        if run.returncode != 0:
            raise BuildError(f"linking failed:\n{shlex.join(cmd)}\n{run.stderr[-4000:]}")
        os.replace(tmp_lib, lib)  # atomic: concurrent builders never see a partial file
    return lib
