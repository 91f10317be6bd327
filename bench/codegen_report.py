"""The code-generation section of ``bench/RESULTS.md`` (``test_bench_codegen.py``): sizes and
generate / compile times against Np and M, the first use's build, and their targets."""

from __future__ import annotations

from pathlib import Path

from tables import Target, target_table

#: (what, seconds allowed) for `uavmpc-codegen` end to end, by (Np, Ts, M)
CODEGEN_LIMITS = {(10, 0.2, 16): 30.0, (20, 0.1, 16): 60.0, (40, 0.05, 16): 180.0}
FIRST_USE_LIMIT_S = 10.0


def _cases(rs: list[dict]) -> list[dict]:
    found = [r for r in rs if r["group"] == "codegen" and "horizon" in r["extra"]]
    return sorted(found, key=lambda r: (r["extra"]["faces"], r["extra"]["horizon"]))


def _first_use(rs: list[dict]) -> dict | None:
    return next((r for r in rs if r["name"] == "test_first_use_build"), None)


def _kb(n: int) -> str:
    return f"{n / 1e3:.0f}"


def section(rs: list[dict], plot_name: str) -> list[str]:
    cases = _cases(rs)
    if not cases:
        return []
    lines = [
        "## Code generation: `uavmpc-codegen` against Np and M",
        "",
        "End to end = generate (CasADi, tables) + compile (`cc -O3`, both cores) into a fresh",
        "directory; the closed loop is `deploy` (seed 5) on that build, its QP time inside C.",
        "The standard forms for other solvers are tables (`uavmpc_forms.json`), never compiled.",
        "",
        "| Np | Ts [s] | M | generate [s] | compile [s] | end to end [s] | kernels C [kB] "
        "| tables C [kB] | forms JSON [kB] | library [kB] | deploy criteria | QP median / p99 "
        "[us] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in cases:
        e = r["extra"]
        lines.append(
            f"| {e['horizon']} | {e['ts']} | {e['faces']} | {e['generate_s']:.1f} "
            f"| {e['compile_s']:.1f} | {r['median_us'] / 1e6:.1f} | {_kb(e['kernels_c_bytes'])} "
            f"| {_kb(e['tables_c_bytes'])} | {_kb(e['forms_json_bytes'])} "
            f"| {_kb(e['library_bytes'])} | {'met' if e['deploy_criteria_met'] else 'NOT met'} "
            f"| {e['deploy_qp_median_us']:.1f} / {e['deploy_qp_p99_us']:.1f} |"
        )
    lines += ["", *target_table(targets(rs))]
    return [*lines, "", f"![code generation]({plot_name})", ""]


def targets(rs: list[dict]) -> list[Target]:
    out = []
    first = _first_use(rs)
    if first is not None:
        s = first["median_us"] / 1e6
        out.append(
            (
                "first use: build before the first step",
                f"<= {FIRST_USE_LIMIT_S:.0f} s",
                f"{s:.1f} s",
                s <= FIRST_USE_LIMIT_S,
            )
        )
    for r in _cases(rs):
        e = r["extra"]
        limit = CODEGEN_LIMITS.get((e["horizon"], e["ts"], e["faces"]))
        if limit is not None:
            s = r["median_us"] / 1e6
            out.append(
                (
                    f"uavmpc-codegen --horizon {e['horizon']} --ts {e['ts']}",
                    f"<= {limit:.0f} s",
                    f"{s:.1f} s",
                    s <= limit,
                )
            )
    out += [
        (
            f"deploy on the Np = {r['extra']['horizon']} build",
            "criteria met",
            f"QP median {r['extra']['deploy_qp_median_us']:.1f} us",
            r["extra"]["deploy_criteria_met"],
        )
        for r in _cases(rs)
        if r["extra"]["faces"] == 16 and r["extra"]["horizon"] == 20
    ]
    return out


def plot(rs: list[dict], path: Path) -> None:
    cases = _cases(rs)
    if not cases:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for faces, marker, color in ((16, "o", "C0"), (32, "s", "C1")):
        sel = [
            r["extra"] | {"total": r["median_us"] / 1e6}
            for r in cases
            if r["extra"]["faces"] == faces
        ]
        n = [e["horizon"] for e in sel]
        style = {"marker": marker, "color": color}
        a.plot(n, [e["total"] for e in sel], "-", **style, label=f"end to end, M = {faces}")
        a.plot(n, [e["compile_s"] for e in sel], ":", **style, label=f"compile, M = {faces}")
        b.plot(
            n,
            [e["all_c_bytes"] / 1e6 for e in sel],
            "-",
            **style,
            label=f"all C (code and tables), M = {faces}",
        )
        b.plot(
            n,
            [e["kernels_c_bytes"] / 1e6 for e in sel],
            ":",
            **style,
            label=f"kernels C (code only), M = {faces}",
        )
    a.set(xlabel="horizon Np", ylabel="[s]", title="uavmpc-codegen time", ylim=(0, None))
    b.set(xlabel="horizon Np", ylabel="[MB]", title="generated C size", ylim=(0, None))
    for ax in (a, b):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
