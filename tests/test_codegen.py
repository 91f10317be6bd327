"""The code generator and the compiled library: reproducible, self-contained, checked."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import casadi
import numpy as np
import pytest
from uavmpc_codegen.emit import generate

from uavmpc import MpcSolver, QuadrotorParams, StaleSolverError, load_library
from uavmpc._build import generated_dir
from uavmpc.design import MpcDesign

NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
ALLOCATORS = {"malloc", "calloc", "realloc", "free", "aligned_alloc", "posix_memalign"}


def _assert_same_text(a: str, b: str, name: str) -> None:
    """Equal text, numbers equal to 1e-12: the constants come from LAPACK/BLAS, whose last
    bits may differ between processors."""
    words_a, words_b = NUMBER.split(a), NUMBER.split(b)
    assert words_a == words_b, f"{name}: text differs"
    nums_a = np.array([float(x) for x in NUMBER.findall(a)])
    nums_b = np.array([float(x) for x in NUMBER.findall(b)])
    np.testing.assert_allclose(nums_a, nums_b, rtol=1e-12, atol=1e-14, err_msg=name)


@pytest.mark.parametrize("design", [MpcDesign(), MpcDesign.flight()], ids=lambda d: d.name)
def test_regenerating_reproduces_the_committed_sources(tmp_path: Path, design: MpcDesign) -> None:
    committed = generated_dir(design.name)
    manifest = json.loads((committed / "manifest.json").read_text())
    assert casadi.__version__ == manifest["casadi_version"], (
        f"generated/ was made with casadi {manifest['casadi_version']}; "
        f"install that version to compare (found {casadi.__version__})"
    )
    generate(design, tmp_path)
    names = sorted(p.name for p in committed.iterdir() if p.suffix in (".c", ".h", ".json"))
    assert names == sorted(p.name for p in tmp_path.iterdir())
    for name in names:
        _assert_same_text((committed / name).read_text(), (tmp_path / name).read_text(), name)


def _undefined_symbols(lib: Path) -> list[tuple[str, str]]:
    out = subprocess.run(
        ["nm", "-D", "--undefined-only", str(lib)], capture_output=True, text=True, check=True
    )
    rows = [line.split() for line in out.stdout.splitlines() if line.strip()]
    return [(r[0], r[1]) for r in rows]


def test_library_needs_only_libc_and_libm_and_never_allocates() -> None:
    lib = load_library().path
    symbols = _undefined_symbols(lib)
    strong = [name for kind, name in symbols if kind == "U"]
    assert strong, "nm found no undefined symbols at all: check the test"
    for name in strong:
        assert "@GLIBC_" in name, f"{name} is not from libc/libm"
    assert not {name.split("@")[0] for name in strong} & ALLOCATORS, (
        "the solvers must not use the heap"
    )


def test_model_mismatch_is_refused_with_the_fix() -> None:
    with pytest.raises(StaleSolverError, match=r"Ts: built 0.2, wanted 0.1.*uavmpc-codegen"):
        MpcSolver(params=QuadrotorParams(Ts=0.1))


def _copy_generated(tmp_path: Path) -> Path:
    dst = tmp_path / "generated"
    shutil.copytree(generated_dir(), dst)
    return dst


def test_edited_manifest_is_refused(tmp_path: Path) -> None:
    src = _copy_generated(tmp_path)
    manifest = json.loads((src / "manifest.json").read_text())
    manifest["design"]["params"]["m"] = 2.0  # digest no longer matches the design it describes
    (src / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(StaleSolverError, match="run `uavmpc-codegen`"):
        load_library(src)


def test_missing_manifest_is_refused(tmp_path: Path) -> None:
    src = _copy_generated(tmp_path)
    (src / "manifest.json").unlink()
    with pytest.raises(StaleSolverError, match="manifest.json is missing"):
        load_library(src)


def test_manifest_states_the_limits() -> None:
    lib = load_library()
    dims = lib.manifest["dims"]
    assert dims["max_faces"] == lib.design.max_faces == 16
    assert dims["max_workspace_edges"] == lib.design.max_workspace_edges == 8
    config = (generated_dir() / "uavmpc_config.h").read_text()
    assert "#define UAVMPC_MAX_FACES 16" in config
