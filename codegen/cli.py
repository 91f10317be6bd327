"""``uavmpc-codegen``: regenerate the C solvers into ``generated/`` and compile them."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from uavmpc_codegen.emit import generate

from uavmpc import _build
from uavmpc.airframe import BUILTIN_AIRFRAMES, DEFAULT_AIRFRAME, load_airframe
from uavmpc.design import DESIGNS, MpcDesign
from uavmpc.model import QuadrotorParams
from uavmpc.trees import cache_tree
from uavmpc.tuning import tuned

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "generated"


def _parser() -> argparse.ArgumentParser:
    d, p = MpcDesign(), QuadrotorParams()
    ap = argparse.ArgumentParser(
        prog="uavmpc-codegen",
        description="Build the MPC QP (23) and the Chebyshev LP (21) in CasADi and emit "
        "self-contained C solvers with a manifest.",
    )
    ap.add_argument(
        "--out",
        type=Path,
        help=f"output directory (default: {DEFAULT_OUT} for the default airframe, the cache "
        "tree the simulator reads for another: uavmpc.trees)",
    )
    ap.add_argument(
        "--airframe",
        default=DEFAULT_AIRFRAME,
        help=f"a built-in airframe ({', '.join(BUILTIN_AIRFRAMES)}) or a TOML file "
        "(default: %(default)s)",
    )
    ap.add_argument(
        "--max-faces",
        type=int,
        default=d.max_faces,
        help="maximum faces M of a cell (default: %(default)s)",
    )
    ap.add_argument(
        "--max-workspace-edges",
        type=int,
        default=d.max_workspace_edges,
        help="maximum edges of the workspace polygon (default: %(default)s)",
    )
    ap.add_argument(
        "--max-agents",
        type=int,
        default=d.max_agents,
        help="maximum agents of a swarm: the onboard agent's neighbour table, ids in "
        "[0, N) (default: %(default)s)",
    )
    ap.add_argument(
        "--horizon",
        type=int,
        help=f"prediction horizon Np (default: the design's, {d.horizon})",
    )
    ap.add_argument(
        "--ts",
        type=float,
        help=f"sampling time [s] (default: the design's, {p.Ts} but the setpoint design's "
        "by its airframe's attitude loop: uavmpc.design.setpoint_rate)",
    )
    ap.add_argument(
        "--design",
        choices=("all", *DESIGNS),
        default="all",
        help="which controller design: the paper's into OUT, the flight design (motor lag "
        "and disturbance in the model) into OUT/flight, the setpoint design (attitude "
        "setpoints to the vehicle's own attitude loop) into OUT/setpoint; all: the three "
        "(default)",
    )
    ap.add_argument("--no-compile", action="store_true", help="only write the sources")
    return ap


@contextmanager
def _timed(name: str) -> Iterator[None]:
    print(f"  {name} ...", end="", flush=True)
    t0 = time.perf_counter()
    yield
    print(f" {time.perf_counter() - t0:.1f} s", flush=True)


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 1e6:.2f} MB" if n_bytes >= 1e6 else f"{n_bytes / 1e3:.1f} kB"


def _generate_one(design: MpcDesign, out: Path, compile_it: bool) -> None:
    print(
        f"generating the {design.name} design (Np = {design.horizon}, Ts = "
        f"{design.params.Ts} s, {design.max_faces} cell faces, {design.max_workspace_edges} "
        f"workspace edges, {design.max_agents} agents)"
    )
    paths = generate(design, out, _timed)
    total = sum(p.stat().st_size for p in paths)
    print(f"wrote {len(paths)} files ({_size(total)}) to {out.resolve()}:")
    for path in sorted(paths, key=lambda p: -p.stat().st_size)[:4]:
        print(f"  {path.name:<20} {_size(path.stat().st_size)}")
    if not compile_it:
        return
    sources = sorted(p.name for p in paths if p.suffix == ".c")
    cached = _build.cache_root() / _build.source_digest(out) / _build.LIBRARY_NAME
    if cached.exists():
        print(f"these sources are compiled already: {cached}")
        return
    cmd = " ".join(_build.compiler() + list(_build.CFLAGS))
    with _timed(f"compiling {len(sources)} C sources ({cmd})"):
        lib = _build.build_library(out)
    print(f"compiled {', '.join(sources)}\n  into {lib}")


def _designs(args: argparse.Namespace) -> dict[str, MpcDesign]:
    """The designs to generate, from the command line's airframe, horizon, Ts and limits."""
    airframe = load_airframe(args.airframe)
    limits = {
        "max_faces": args.max_faces,
        "max_workspace_edges": args.max_workspace_edges,
        "max_agents": args.max_agents,
    }
    if args.horizon is not None:
        limits["horizon"] = args.horizon
    names = DESIGNS if args.design == "all" else (args.design,)
    if args.ts is not None:
        limits["params"] = QuadrotorParams(Ts=args.ts)
    designs = {name: MpcDesign.for_airframe(airframe, name, **limits) for name in names}
    if "flight" in designs:  # its weights and governor from the airframe (uavmpc.tuning)
        designs["flight"] = tuned(designs["flight"])
    return designs


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        designs = _designs(args)
    except ValueError as err:
        print(f"uavmpc-codegen: {err}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    for name, design in designs.items():
        if args.out is not None:  # the paper's into OUT, the flight's into OUT/flight
            out = args.out / _build.DESIGN_DIRS[name]
        elif design.airframe == DEFAULT_AIRFRAME:
            out = DEFAULT_OUT / _build.DESIGN_DIRS[name]
        else:
            out = cache_tree(design)
        _generate_one(design, out, not args.no_compile)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
