"""Generated trees beyond the packaged ones: the C for a design that the packaged
``generated/`` was not made for (more agents, other limits) is generated on demand into the
cache, once per design, by ``uavmpc-codegen``'s generator (which needs CasADi:
``pip install 'uavmpc[codegen]'``), and compiled like the packaged one on first use."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
from functools import cache
from pathlib import Path

from uavmpc import _build
from uavmpc.design import MpcDesign
from uavmpc.native import SolverError, SolverLibrary, load_library


def tree_for(design: MpcDesign) -> Path:
    """The generated tree of ``design``: the packaged one of its name if it was made for
    this design, else one in the cache (``$UAVMPC_CACHE_DIR/trees``), generated now if
    there is none yet (a few seconds)."""
    packaged = _build.generated_dir(design.name)
    manifest = packaged / "manifest.json"
    digest = design.digest()
    if manifest.exists() and json.loads(manifest.read_text())["design_digest"] == digest:
        return packaged
    out = cache_tree(design)
    if (out / "manifest.json").exists():
        return out
    try:
        from uavmpc_codegen.emit import generate
    except ImportError as err:
        raise SolverError(
            f"the {design.name} design with these limits has no generated tree yet, and "
            f"generating one needs CasADi ({err}): pip install 'uavmpc[codegen]'"
        ) from None
    tmp = out.with_name(f"{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    generate(design, tmp)
    try:
        os.replace(tmp, out)  # atomic: a concurrent generator's copy is as good
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
    return out


def cache_tree(design: MpcDesign) -> Path:
    """Where :func:`tree_for` keeps ``design``'s tree in the cache: keyed by the design and
    by the generator's code (the generated tables also hold the estimator's and the
    agent's settings, which the design does not name)."""
    key = hashlib.sha256((design.digest() + generator_digest()).encode()).hexdigest()
    return _build.cache_root() / "trees" / key[:24]


@cache
def generator_digest() -> str:
    """SHA-256 of the sources that make a tree: ``uavmpc_codegen`` (its Python and the
    static C it copies) and the ``uavmpc`` modules it reads settings from (all of them)."""
    h = hashlib.sha256()
    spec = importlib.util.find_spec("uavmpc_codegen")  # found, not imported (CasADi)
    roots = [Path(next(iter(spec.submodule_search_locations)))] if spec else []
    roots.append(Path(__file__).resolve().parent)
    for root in roots:
        for path in sorted(root.rglob("*")):
            if path.suffix in (".py", ".c", ".h") and "__pycache__" not in path.parts:
                h.update(path.relative_to(root).as_posix().encode())
                h.update(path.read_bytes())
    return h.hexdigest()


def library_for(design: MpcDesign, precision: str = "double") -> SolverLibrary:
    """The compiled solvers of ``design`` (:func:`tree_for`), in ``precision``."""
    return load_library(tree_for(design), precision=precision)
