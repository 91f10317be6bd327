"""``uavmpc-codegen``: regenerate the C solvers into ``generated/`` and compile them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from uavmpc_codegen.emit import generate

from uavmpc import _build
from uavmpc.design import MpcDesign
from uavmpc.model import QuadrotorParams

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "generated"


def _parser() -> argparse.ArgumentParser:
    d, p = MpcDesign(), QuadrotorParams()
    ap = argparse.ArgumentParser(
        prog="uavmpc-codegen",
        description="Build the MPC QP (23) and the Chebyshev LP (21) in CasADi and emit "
        "self-contained C solvers with a manifest.",
    )
    ap.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="output directory (default: %(default)s)"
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
        "--horizon",
        type=int,
        default=d.horizon,
        help="prediction horizon Np (default: %(default)s)",
    )
    ap.add_argument(
        "--ts", type=float, default=p.Ts, help="sampling time [s] (default: %(default)s)"
    )
    ap.add_argument("--no-compile", action="store_true", help="only write the sources")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        design = MpcDesign(
            horizon=args.horizon,
            max_faces=args.max_faces,
            max_workspace_edges=args.max_workspace_edges,
            params=QuadrotorParams(Ts=args.ts),
        )
    except ValueError as err:
        print(f"uavmpc-codegen: {err}", file=sys.stderr)
        return 2
    paths = generate(design, args.out)
    print(f"wrote {len(paths)} files to {args.out}")
    if not args.no_compile:
        print(f"compiled {_build.build_library(args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
