"""The onboard C is portable: C99, clean under -Wall -Wextra -Werror with gcc and clang in
both precisions, and it needs nothing beyond memcpy/memset/memmove, libm and the time
hook (``uavmpc_platform.h``)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from uavmpc._build import DESIGN_DIRS, generated_dir

FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic")
PRECISIONS = {"double": (), "single": ("-DUAVMPC_SINGLE_PRECISION",)}
#: what an onboard object may leave undefined: the three memory calls, the time hook, libm
ALLOWED = {"memcpy", "memset", "memmove", "uavmpc_clock_s"}
LIBM = {"sqrt", "fabs", "fmax", "fmin", "hypot", "sin", "cos", "exp", "atan2", "floor", "ceil"}
ALLOWED |= LIBM | {f"{name}f" for name in LIBM}


def manifest(design: str) -> dict:
    return json.loads((generated_dir(design) / "manifest.json").read_text())


def compilers() -> list[str]:
    found = [cc for cc in ("gcc", "clang") if shutil.which(cc)]
    if not found:
        pytest.skip("neither gcc nor clang is installed")
    return found


def compile_onboard(cc: str, design: str, flags: tuple[str, ...], out: Path) -> Path:
    """Compile the design's onboard sources into one relocatable object ``out``."""
    src = generated_dir(design)
    objs = []
    for name in manifest(design)["onboard"]:
        obj = out.with_name(f"{out.stem}-{Path(name).stem}.o")
        cmd = [cc, *FLAGS, *flags, f"-I{src}", "-c", str(src / name), "-o", str(obj)]
        run = subprocess.run(cmd, capture_output=True, text=True)
        assert run.returncode == 0, f"{' '.join(cmd)}\n{run.stderr[-3000:]}"
        objs.append(str(obj))
    subprocess.run(["ld", "-r", "-o", str(out), *objs], check=True)
    return out


def undefined(obj: Path) -> set[str]:
    run = subprocess.run(["nm", "-u", str(obj)], capture_output=True, text=True, check=True)
    return {line.split()[-1] for line in run.stdout.splitlines() if line.strip()}


def test_manifest_lists_onboard_sources_apart_from_the_simulator() -> None:
    for design in DESIGN_DIRS:
        m = manifest(design)
        on, host, sim = set(m["onboard"]), set(m["host"]), set(m["simulator"])
        assert {"qp_solver.c", "chebyshev_lp.c", "voronoi_cell.c", "uavmpc_kernels.c"} <= on
        assert "plant.c" in sim and "uavmpc_plant.c" in sim and "clock_host.c" in host
        assert not on & (host | sim)
        listed = on | host | sim
        assert listed == {p.name for p in generated_dir(design).glob("*.c")}


@pytest.mark.parametrize("precision", sorted(PRECISIONS))
@pytest.mark.parametrize("design", sorted(DESIGN_DIRS))
def test_onboard_sources_build_clean_and_need_only_libc_memory_and_libm(
    design: str, precision: str, tmp_path: Path
) -> None:
    for cc in compilers():
        obj = compile_onboard(cc, design, PRECISIONS[precision], tmp_path / f"{cc}.o")
        extra = undefined(obj) - ALLOWED
        assert not extra, f"{cc} {precision}: onboard code needs {sorted(extra)}"


def test_single_precision_build_does_float_arithmetic(tmp_path: Path) -> None:
    """In float the solver's hot loops must not fall back to double (on a Cortex-M4F that
    would be software emulation): its object calls no double libm function."""
    cc = compilers()[0]
    obj = compile_onboard(cc, "paper", PRECISIONS["single"], tmp_path / "single.o")
    assert not undefined(obj) & LIBM, sorted(undefined(obj) & LIBM)
    assert undefined(obj) & {f"{name}f" for name in ("sqrt", "fmax")}


def test_hand_written_c_is_clang_formatted() -> None:
    if shutil.which("clang-format") is None:
        pytest.skip("clang-format is not installed (Debian package clang-format)")
    root = Path(__file__).resolve().parents[1]
    files = sorted(
        str(p) for d in ("codegen/csrc", "examples/c") for p in (root / d).glob("*.[ch]")
    )
    run = subprocess.run(
        ["clang-format", "--dry-run", "--Werror", *files], capture_output=True, text=True
    )
    assert run.returncode == 0, f"run `clang-format -i` on them:\n{run.stderr[-3000:]}"
