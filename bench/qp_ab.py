"""A/B of two versions of the QP solver (``codegen/csrc/qp_solver.[ch]``) on every recorded
closed-loop QP of the three scenarios, each agent's stream replayed in order with one hot-
started workspace (``mcu/replay.c``), the time of each solve taken inside C.

These machines are noisy and shared: the two builds run alternately (A, B, B, A, ...) and
each QP's time is its minimum over the rounds. ``--mcu`` adds the Cortex-M7 (double) under
QEMU ``-icount``, whose instruction counts are exact and need one run each.

    python bench/qp_ab.py --base main            # main's solver against the working tree
    python bench/qp_ab.py --base main --mcu --rounds 9
    python bench/qp_ab.py --base main --b-flags=-march=native   # same source, other flags

``--best-of`` adds what a perfect choice between A and B, QP by QP, would reach (each QP's
least time of the two: a bound on any rule that picks one of them per solve, e.g. two hot
starts; not a buildable solver).

Both versions use the working tree's generated tables (``generated/``): only the solver
sources differ, so the base revision must read the same tables; ``--whole-tree`` takes the
base revision's whole committed ``generated/`` instead (a change of the tables too).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
from instances import scenario_replay_qps

from uavmpc import mcu
from uavmpc._build import generated_dir

ROOT = Path(__file__).resolve().parent.parent
SOLVER = ("qp_solver.c", "qp_solver.h")
#: the host replay built as the library is
HOST_O3 = mcu.host_target("gcc", optimized=True)
FAMILIES = ("barycenter", "deploying", "joining", "leaving", "left")


def committed_tree(rev: str, out: Path) -> Path:
    """The paper's generated tree as committed at git revision ``rev``."""
    out.mkdir(parents=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "generated"], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out / "generated"


def solver_tree(rev: str | None, out: Path) -> Path:
    """The paper's generated tree with the solver of git revision ``rev`` (None: the working
    tree's codegen/csrc)."""
    shutil.copytree(generated_dir(), out)
    for name in SOLVER:
        if rev is None:
            text = (ROOT / "codegen" / "csrc" / name).read_text()
        else:
            show = ["git", "-C", str(ROOT), "show", f"{rev}:codegen/csrc/{name}"]
            text = subprocess.run(show, capture_output=True, text=True, check=True).stdout
        (out / name).write_text(text)
    return out


def summary(cost: np.ndarray, family: np.ndarray) -> dict[str, tuple[float, float]]:
    """(median, p99) overall and per family."""
    out = {"all": (float(np.median(cost)), float(np.percentile(cost, 99)))}
    for f in FAMILIES:
        c = cost[family == f]
        out[f] = (float(np.median(c)), float(np.percentile(c, 99)))
    return out


def table(title: str, unit: str, results: dict[str, dict[str, tuple[float, float]]]) -> str:
    names = list(results)
    head = f"| {title} | " + " | ".join(f"{n}: median / p99 [{unit}], p99/median" for n in names)
    lines = [head + " |", "|---" * (len(names) + 1) + "|"]
    for group in ("all", *FAMILIES):
        cells = []
        for n in names:
            med, p99 = results[n][group]
            cells.append(f"{med:.3g} / {p99:.3g}, {p99 / med:.2f}x")
        lines.append(f"| {group} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="main", help="git revision of version A (default: main)")
    ap.add_argument("--rounds", type=int, default=7, help="alternated runs per version")
    ap.add_argument("--mcu", action="store_true", help="also count instructions on a Cortex-M7")
    ap.add_argument(
        "--whole-tree", action="store_true", help="version A: the base's whole generated/"
    )
    ap.add_argument("--b-flags", default="", help="extra compiler flags of version B's build")
    ap.add_argument("--best-of", action="store_true", help="also the better of A and B per QP")
    args = ap.parse_args(argv)

    inst, family = scenario_replay_qps()
    versions = {f"A ({args.base})": args.base, "B (working tree)": None}
    with tempfile.TemporaryDirectory(prefix="uavmpc-qp-ab-") as tmp:
        trees = {n: solver_tree(rev, Path(tmp) / f"tree{k}") for k, (n, rev) in
                 enumerate(versions.items())}  # fmt: skip
        if args.whole_tree:
            trees[f"A ({args.base})"] = committed_tree(args.base, Path(tmp) / "base")
        targets = {n: HOST_O3 for n in trees}
        if args.b_flags:
            flags = HOST_O3.flags + tuple(args.b_flags.split())
            targets["B (working tree)"] = replace(HOST_O3, flags=flags)
        progs = {n: mcu.build(targets[n], Path(tmp) / f"host{k}", trees[n])
                 for k, n in enumerate(trees)}  # fmt: skip
        ticks: dict[str, list[np.ndarray]] = {n: [] for n in trees}
        runs: dict[str, mcu.ReplayResult] = {}
        order = list(trees)
        for r in range(args.rounds):
            for n in order if r % 2 == 0 else order[::-1]:
                runs[n] = mcu.run(progs[n], inst, trees[n], timeout=600)
                ticks[n].append(runs[n].qp["ticks"].astype(np.float64))
        least = {n: np.min(ticks[n], axis=0) / 1e3 for n in trees}
        timed = {n: summary(least[n], family) for n in trees}
        if args.best_of:
            timed["better of A and B, per QP"] = summary(np.minimum(*least.values()), family)
        a, b = (runs[n].qp for n in order)
        ok = (a["status"] == 0) & (b["status"] == 0)
        print(f"{len(family)} QPs, {args.rounds} alternated rounds per version")
        for n in order:
            q = runs[n].qp
            print(f"  {n}: not optimal {int((q['status'] != 0).sum())}, active-set changes "
                  f"{int(q['iterations'].sum())} (max {int(q['iterations'].max())})")  # fmt: skip
        print(f"  max |z_B - z_A| = {np.abs(a['z'][ok] - b['z'][ok]).max():.1e}\n")
        print(table("inside C, host", "us", timed))
        if args.mcu:
            counted = {}
            for k, n in enumerate(order):
                prog = mcu.build(mcu.M7, Path(tmp) / f"m7{k}", trees[n])
                res = mcu.run(prog, inst, trees[n], timeout=1200)
                counted[n] = summary(mcu.instructions(res.qp["ticks"]) / 1e3, family)
            print()
            print(table("Cortex-M7, double", "k instructions", counted))


if __name__ == "__main__":
    main()
