"""What a retune costs: ``uavmpc-codegen`` (generate, then compile) against the horizon Np
and the cell's faces M, the generated sizes, the first use's build, and the closed loop of
each build (``deploy``: its success criteria and its QP time inside C)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from uavmpc_codegen.emit import generate

from uavmpc import _build, load_library
from uavmpc.design import MpcDesign
from uavmpc.model import QuadrotorParams
from uavmpc.scenarios import builtin
from uavmpc.sim.metrics import check_success, summarize
from uavmpc.sim.simulator import simulate

#: (Np, Ts, M): the horizon stays 2 s long, as a retune to a faster rate would keep it
CASES = [(10, 0.2, 16), (20, 0.1, 16), (40, 0.05, 16), (10, 0.2, 32), (20, 0.1, 32), (40, 0.05, 32)]


def _sizes(out: Path) -> dict[str, int]:
    def size(pattern: str) -> int:
        return sum(p.stat().st_size for p in out.glob(pattern))

    return {
        "kernels_c_bytes": size("uavmpc_kernels.c"),
        "tables_c_bytes": size("uavmpc_qp_data.c"),
        "all_c_bytes": size("*.c"),
        "forms_json_bytes": size("uavmpc_forms.json"),
    }


@pytest.mark.parametrize(("horizon", "ts", "faces"), CASES, ids=lambda v: str(v))
def test_codegen_end_to_end(benchmark, tmp_path: Path, horizon: int, ts: float, faces: int):
    design = MpcDesign(horizon=horizon, max_faces=faces, params=QuadrotorParams(Ts=ts))
    out, build = tmp_path / "generated", tmp_path / "build"
    phases: dict[str, float] = {}

    def run() -> Path:
        t0 = time.perf_counter()
        generate(design, out)
        phases["generate_s"] = time.perf_counter() - t0
        lib = _build.build_library(out, out_dir=build)
        phases["compile_s"] = time.perf_counter() - t0 - phases["generate_s"]
        return lib

    benchmark.group = "codegen"
    lib = benchmark.pedantic(run, rounds=1, iterations=1)
    traj = simulate(builtin("deploy"), library=load_library(out))
    qp = summarize(traj)["timings"]["qp"]
    benchmark.extra_info.update(
        horizon=horizon,
        ts=ts,
        faces=faces,
        **{k: round(v, 2) for k, v in phases.items()},
        **_sizes(out),
        library_bytes=lib.stat().st_size,
        deploy_criteria_met=not check_success(traj),
        deploy_qp_median_us=round(qp["median_us"], 2),
        deploy_qp_p99_us=round(qp["p99_us"], 2),
    )


def test_first_use_build(benchmark, tmp_path: Path) -> None:
    """The build before the first step of a fresh install (``uavmpc-sim`` on an empty cache)."""
    benchmark.group = "codegen"
    src = _build.generated_dir()
    lib = benchmark.pedantic(
        _build.build_library, args=(src,), kwargs={"out_dir": tmp_path}, rounds=1, iterations=1
    )
    benchmark.extra_info.update(
        sources=len(list(src.glob("*.c"))), library_bytes=lib.stat().st_size
    )
