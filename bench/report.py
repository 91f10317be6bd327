"""Run the benchmarks and write the report: ``python bench/report.py [extra pytest args]``.

Writes ``bench/results.json`` (raw pytest-benchmark data, every timing), ``bench/RESULTS.md``
(machine, versions, medians, p99, ratios to the references measured in the same run,
accuracy, the issue's targets) and ``bench/scaling.png``. Timings of one run only: these
machines are noisy, so ratios are taken within the run.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from importlib.metadata import version
from pathlib import Path

import codegen_report
import flight_report
import mcu_report
import numpy as np
import onboard_report
from tables import target_table

HERE = Path(__file__).resolve().parent
RESULTS_JSON = HERE / "results.json"
RESULTS_MD = HERE / "RESULTS.md"
SCALING_PNG = HERE / "scaling.png"
CODEGEN_PNG = HERE / "codegen.png"
COMMAND = "python bench/report.py"
LIBRARIES = ("numpy", "scipy", "piqp", "casadi", "pytest-benchmark", "uavmpc")


def rows(benchmarks: list[dict]) -> list[dict]:
    """One row per benchmark: per-item median and p99 [us], and the ratio of every
    reference of its group (``extra_info["reference"]``) to it, all from this run."""
    out = []
    for b in benchmarks:
        per = b["extra_info"].get("divide_by", 1)
        data = np.asarray(b["stats"].get("data") or [b["stats"]["median"]]) / per
        out.append(
            {
                "group": b["group"],
                "name": b["name"],
                "median_us": float(np.median(data) * 1e6),
                "p99_us": float(np.percentile(data, 99) * 1e6),
                "rounds": len(data),
                "reference": bool(b["extra_info"].get("reference")),
                "extra": b["extra_info"],
            }
        )
    for r in out:
        refs = [q for q in out if q["group"] == r["group"] and q["reference"]]
        r["ratios"] = {q["name"]: q["median_us"] / r["median_us"] for q in refs if q is not r}
    return out


def _extra_text(extra: dict) -> str:
    skip = {"reference", "divide_by", "phases_s", "per_qp", "by_family"}
    return ", ".join(f"{k}={v}" for k, v in extra.items() if k not in skip)


def _table(rs: list[dict]) -> list[str]:
    refs = sorted(
        {name for r in rs for name in r["ratios"]} | {r["name"] for r in rs if r["reference"]}
    )
    head = [
        "benchmark",
        "median [us]",
        "p99 [us]",
        *[f"x vs {n.removeprefix('test_')}" for n in refs],
        "notes",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in sorted(rs, key=lambda r: r["median_us"]):
        ratio = [f"{r['ratios'][n]:.1f}x" if n in r["ratios"] else "" for n in refs]
        cells = [
            r["name"].removeprefix("test_"),
            f"{r['median_us']:.2f}",
            f"{r['p99_us']:.2f}",
            *ratio,
            _extra_text(r["extra"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _find(rs: list[dict], name: str) -> dict:
    return next(r for r in rs if r["name"].startswith(name))


#: the solver's own tail: the C replay, each QP's least time over its rounds
TAIL = "test_qp_replay_tail"


def _p99_target(what: str, t: dict) -> tuple[str, str, str, bool]:
    m, p99 = t["median_us"], t["p99_us"]
    measured = f"{p99:.1f} / {m:.2f} us = {p99 / m:.1f}x (C replay, each QP's least of its runs)"
    return (what, "<= 3x median", measured, p99 <= 3 * m)


def targets(rs: list[dict]) -> list[tuple[str, str, str, bool]]:
    """(target, goal, measured, met) for the targets of issue 4."""
    qp = _find(rs, "test_qp_generated_ctypes")
    c = qp["extra"]["inside_c"]
    piqp = _find(rs, "test_qp_piqp_sparse_update_solve")["median_us"]
    lp = _find(rs, "test_lp_generated_ctypes_raw")
    lp_piqp, lp_highs = (
        _find(rs, "test_lp_piqp_dense")["median_us"],
        _find(rs, "test_lp_scipy_highs")["median_us"],
    )
    rt = _find(rs, "test_scenario_end_to_end[incoming]")["extra"]["real_time_factor"]
    scaling = sorted(
        (r for r in rs if r["group"] == "scaling"), key=lambda r: r["extra"]["n_agents"]
    )
    per_agent = [r["extra"]["us_per_agent_step"] for r in scaling]
    big = scaling[-1]["extra"]
    return [
        (
            "QP median, generated C",
            "<= 10 us",
            f"{c['median_us']:.2f} us inside C, {qp['median_us']:.2f} us through ctypes",
            c["median_us"] <= 10,
        ),
        (
            "QP vs PIQP sparse update + solve",
            ">= 30x",
            f"{piqp / qp['median_us']:.0f}x through ctypes, {piqp / c['median_us']:.0f}x inside C",
            piqp / qp["median_us"] >= 30,
        ),
        _p99_target("QP p99", _find(rs, TAIL)["extra"]["all"]),
        ("LP median", "<= 2 us", f"{lp['median_us']:.2f} us", lp["median_us"] <= 2),
        (
            "LP vs PIQP dense",
            ">= 10x",
            f"{lp_piqp / lp['median_us']:.0f}x",
            lp_piqp / lp["median_us"] >= 10,
        ),
        (
            "LP vs scipy HiGHS",
            ">= 500x",
            f"{lp_highs / lp['median_us']:.0f}x",
            lp_highs / lp["median_us"] >= 500,
        ),
        ("incoming scenario (10 agents)", ">= 200x real time", f"{rt:.0f}x", rt >= 200),
        (
            "per-agent cost per step, N = 10..1000",
            "within 2x",
            f"{min(per_agent):.0f}-{max(per_agent):.0f} us "
            f"({max(per_agent) / min(per_agent):.2f}x)",
            max(per_agent) <= 2 * min(per_agent),
        ),
        (
            f"N = {big['n_agents']} agents",
            "faster than real time",
            f"{big['real_time_factor']:.1f}x real time "
            f"({big['ms_per_step']:.0f} ms per 200 ms step)",
            big["real_time_factor"] > 1,
        ),
    ]


def machine() -> list[str]:
    cpu = (
        next(
            (
                line.split(":", 1)[1].strip()
                for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")
            ),
            platform.processor(),
        )
        if Path("/proc/cpuinfo").exists()
        else platform.processor()
    )
    cc = subprocess.run(
        [os.environ.get("CC", "cc"), "--version"], capture_output=True, text=True
    ).stdout.splitlines()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE
    ).stdout.strip()
    libs = ", ".join(f"{n} {version(n)}" for n in LIBRARIES)
    return [
        f"- machine: {cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"load average {os.getloadavg()[0]:.2f} at the end",
        f"- Python {platform.python_version()}; {libs}; compiler: {cc[0] if cc else 'unknown'}",
        f"- commit {commit or 'unknown'}, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC",
    ]


def scaling_plot(rs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = sorted((r for r in rs if r["group"] == "scaling"), key=lambda r: r["extra"]["n_agents"])
    n = np.array([r["extra"]["n_agents"] for r in sc])
    step = np.array([r["extra"]["ms_per_step"] for r in sc])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.loglog(n, step, "o-", label="one sampling step")
    a.axhline(200.0, color="r", ls="--", label="real time (Ts = 200 ms)")
    a.set(xlabel="agents N", ylabel="wall time per step [ms]", title="Swarm step")
    a.legend()
    b.semilogx(n, 1e3 * step / n, "o-")
    b.set(
        xlabel="agents N", ylabel="per agent [us]", title="Per-agent cost per step", ylim=(0, None)
    )
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(data: dict) -> str:
    rs = rows(data["benchmarks"])
    lines = [
        "# Benchmark results",
        "",
        f"Regenerate with `{COMMAND}` (a few minutes); raw data in `results.json`. Ratios are",
        "to the references measured in the same run (these machines are noisy). p99 is over",
        "every timed round. Each QP is replayed in closed-loop order with its agent's own solver.",
        "",
        *machine(),
        "",
        "## Targets",
        "",
        *target_table(targets(rs)),
        "",
    ]
    titles = {
        "qp": "MPC QP (23), per solve",
        "lp": "Chebyshev LP (21), per solve",
        "scenario": "The paper's scenarios end to end",
        "scaling": "Scaling (deploying swarm, paper's density)",
    }
    for group, title in titles.items():
        lines += [f"## {title}", "", *_table([r for r in rs if r["group"] == group]), ""]
    lines += [
        "The QP's tail, its targets and what sets it are in the issue-13 section below "
        "(the C replay, without the Python harness's noise).",
        "",
    ]
    lines += ["", "![scaling](scaling.png)", ""]
    lines += peer_section(rs)
    lines += flight_report.section(rs)
    lines += codegen_report.section(rs, CODEGEN_PNG.name)
    lines += mcu_report.section(rs)
    lines += onboard_report.section(rs)
    return "\n".join(lines)


# ---- issue 13: peers on the same QPs, and its targets --------------------------------------
PEER_LABELS = {
    "test_peer_generated": "generated (this project)",
    "test_peer_daqp_update_solve": "DAQP C, hot start, daqp_update_ldp + daqp_solve",
    "test_peer_daqp_changed_rows": "DAQP C, hot start, only changed rows of M (harness)",
    "test_peer_piqp_dense": "PIQP dense (condensed form)",
    "test_peer_piqp_sparse": "PIQP sparse (sparse form)",
    "test_peer_osqp[defaults]": "OSQP sparse, warm, defaults",
    "test_peer_osqp[tuned]": "OSQP sparse, warm, tuned",
    "test_peer_proxqp_dense[defaults]": "ProxQP dense, warm, defaults",
    "test_peer_proxqp_dense[tuned]": "ProxQP dense, warm, tuned",
}


#: Solver ideas of issue 13, measured while developing (a C driver replaying the 6024 recorded
#: QPs in order, medians of several alternated runs; not timings of this report's run).
IDEAS_MEASURED = [
    "### Ideas tried on the QP solver (issue 13), measured during development",
    "",
    "A C driver replaying all recorded QPs in order, old and new build alternated (not this "
    "run's timings):",
    "",
    "| idea | effect | kept |",
    "|---|---|---|",
    "| dot products with four partial sums (the products by R^-1 and Kz were chains of "
    "dependent adds) | median -12 % | yes |",
    "| violation check on y0 + dy against lo/hi, working-set bounds shifted lazily, every row "
    "checked without a live-row list | median -8 % | yes |",
    "| hot start from the working set shifted by one stage (always, or after a solve that "
    "changed it; with or without keeping last-stage rows) | active-set changes -23 to -28 % in "
    "all, deploying p99 17 -> 15 us, barycenter p99 60 -> 34 us, but leaving 8 -> 14 changes "
    "at the median, overall p99 not lower | no |",
    "| reuse of the previous LDL' when working-set rows change | the hot start refactorises in "
    "72 of 18,000 solves (0.1 us per solve): nothing to gain | not built |",
    "| skip rows whose last slack exceeds the drift of y since (max-norm bound) | slower | no |",
    "| fixed responses of slack-only working sets (no R^-1, no simulation in 93 % of the "
    "checks) | median -3 %, +7.9 KB per workspace | no |",
    "| branch-free input checks | not measurable | no |",
    "| violation check by generated blocks of rows (shared basis values loaded once, no "
    "structurally zero terms, one-sided rows without their -inf side), lo <= hi only on the "
    "two-sided rows, constant rows' norms kept across solves (issue 13, second round) | "
    "Cortex-M7 median 47.5k -> 35.7k instructions (-25 %), p99 245k -> 217k; host -15 %; "
    "bitwise the same | yes |",
    "| z*: the set points' share of Kz p kept until one changes, Kz's zero slack rows and "
    "R^-1's zero slack block skipped | M7 median 35.7k -> 32.7k (-8 %); host -7 % | yes |",
    "| basis values of z* + w simulated from x0 in one pass instead of y0 + dy | M7 median "
    "32.5k -> 31.5k (-3 %), host unchanged, -1.6 KB workspace | yes |",
    "| hot start shifted by one stage only where the last solution was nearer the working set "
    "before it shifted than as it was (per agent, at the end of each solve; also with a 2x "
    "margin, and with the last stage's rows kept) | active-set changes -24 % (-31 % with the "
    "margin), deploying p99 3.5x -> 2.2-2.8x its median, but joining p99 42 -> 43-51 us, "
    "leaving 43 -> 57-65 us, overall p99 16.6 -> 16.4 us (issue 13, third round) | no |",
    "| 16 candidates kept per full check instead of 8 | median the same, joining and leaving "
    "p99 +25-35 % | no |",
    "| the 244 constant rows' coefficients a table of the generated code instead of stores "
    "of every solve (the kernel computes the 96 that depend on p) | host median -6 to -8 %, "
    "Cortex-M7 31.4k -> 29.7k instructions, bitwise the same | yes |",
    "| likewise the one-sided rows' lower bounds (-inf, 296 stores) | the same time with the "
    "scratch's layout kept, +12 to +70 % with the array shrunk (the arrays' placement moves: "
    "this host is that sensitive to it) | no |",
    "| hot start: the better, QP by QP, of the last working set and the same shifted by one "
    "stage with the last stage's rows kept (`bench/qp_ab.py --best-of`, 7 rounds; an oracle, "
    "so a bound on any rule that picks one of the two) | p99/median overall 6.3x -> 5.1x, "
    "barycenter 7.4x -> 7.0x, deploying 3.6x -> 2.5x, joining 2.8x -> 3.7x, leaving 3.2x -> "
    "3.6x (their medians fall more than their p99s; shifted alone: median +13 %, the shifted "
    "rows need a new factorisation) (issue 13, fourth round) | no: no such rule reaches 3x |",
    "| the row that enters W: the most violated by its absolute violation instead of its "
    "distance (violation / norm of its row of M); the violated row of the earliest stage "
    "among the candidates (issue 13, fourth round) | absolute: changes +6 %, leaving "
    "3.3x -> 2.8x, barycenter 7.6x -> 8.3x, overall 6.4x -> 6.5x; earliest stage: changes "
    "+33 %, every family worse (overall 7.3x) | no |",
    "| the same source built with -march=native (AVX2, FMA; `qp_ab.py --b-flags`) | all "
    "times -7 to -15 %, p99/median overall 6.3x -> 5.8x, per family within 0.1x | no (the "
    "library is built for the baseline ISA) |",
]


def tail_section(rs: list[dict]) -> list[str]:
    """The generated QP's tail per family, from the C replay (TAIL), and what sets it."""
    tail = next((r["extra"] for r in rs if r["name"] == TAIL), None)
    if tail is None:
        return []
    a, fixed, per = tail["all"], tail["fixed_us"], tail["us_per_change"]
    allowed = (3 * a["median_us"] - fixed) / a["changes_p99"]
    lines = [
        "",
        f"### The generated QP's tail per family (the C replay, each QP's least of "
        f"{tail['rounds']} runs)",
        "",
        f"All {tail['qps']} recorded QPs replayed in order by `mcu/replay.c` (one hot-started "
        "workspace per stream, the library's flags), each QP timed inside C; the solve is "
        "deterministic, so its least time over the runs is its cost. A hot-started solve "
        f"costs a fixed part ({fixed:.2f} us, the median of the solves that keep the working "
        f"set, {100 * a['no_change']:.1f} % of them) plus about {per} us per active-set change; "
        "what sets each family's p99 and worst case is how many changes its QPs need:",
        "",
        "| family | QPs | median [us] | p99 [us] | p99 / median | worst [us] | changes "
        "at worst | changes median / p99 | no change |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for f, t in {"all": a, **tail["by_family"]}.items():
        m, p99 = t["median_us"], t["p99_us"]
        lines.append(
            f"| {f} | {t['qps']} | {m} | {p99} | {p99 / m:.1f}x | {t['max_us']} | "
            f"{t['changes_at_max']} | {t['changes_median']:.0f} / {t['changes_p99']:.0f} | "
            f"{100 * t['no_change']:.1f} % |"
        )
    lines += [
        "",
        "The changes come from transients: a fault, an agent joining or leaving W, the first "
        "seconds of a deployment, when the target or the cell jumps and the predicted "
        "attitude and speed ride their bounds over many stages. With the fixed part as it "
        f"is, a p99 of 3x the median leaves {allowed:.2f} us for each of the p99 solve's "
        f"{a['changes_p99']:.0f} changes, {per / allowed:.1f}x less than they cost now. A "
        "better first working set does not close that gap: the better of the last one and the "
        "same shifted by one stage, chosen QP by QP with hindsight, still leaves the overall "
        "p99 at 5.1x and barycenter's at 7.0x (ideas below). DAQP's own tail is longer (its "
        "solve alone in the rotated rounds above). On the flight computer the tail is a "
        "question of the sample period instead; see the MCU section's worst cases.",
    ]
    return lines


#: the generated solver and DAQP's solve alone, QP by QP in turn (the targets' ratio)
IN_TURN = "test_peer_generated_and_daqp_in_turn"


def _peer_rows(rs: list[dict]) -> list[tuple[str, float, float, dict, dict]]:
    """(label, Python-level median, p99, internal percentiles, extra) of the peer runs."""
    out = []
    for r in rs:
        if r["group"] == "peers" and r["name"] != IN_TURN:
            label = PEER_LABELS.get(r["name"], r["name"].removeprefix("test_"))
            out.append((label, r["median_us"], r["p99_us"], r["extra"]["internal"], r["extra"]))
            if r["name"] == "test_peer_daqp_update_solve":
                alone = r["extra"]["daqp_solve_alone"]
                out.append(("DAQP C, daqp_solve alone (LDP ready-made)", None, None, alone, {}))
    return sorted(out, key=lambda row: row[3]["median_us"])


def issue13_targets(rs: list[dict]) -> list[tuple[str, str, str, bool]]:
    """(target, goal, measured, met) for the targets of issue 13 that this run measured."""
    names = {r["name"]: r for r in rs}
    out = []
    gen, turn = names.get("test_peer_generated"), names.get(IN_TURN)
    if gen and turn:  # the ratios from the rotated rounds (the same drift on all), accuracy
        t = turn["extra"]
        g, alone = t["generated"]["median_us"], t["daqp_solve_alone"]["median_us"]
        best = min(t["daqp_update_solve"]["median_us"], t["daqp_changed_rows"]["median_us"])
        out += [
            (
                "QP median vs DAQP's hot-started solve alone (rotated rounds)",
                "<= 0.7x",
                f"{g:.2f} / {alone:.2f} us = {g / alone:.2f}x",
                g <= 0.7 * alone,
            ),
            (
                "QP median vs the best DAQP wiring (rotated rounds)",
                "<= 0.3x",
                f"{g:.2f} / {best:.2f} us = {g / best:.2f}x",
                g <= 0.3 * best,
            ),
            (
                "QP accuracy vs the tight reference",
                "<= 1e-6",
                f"{gen['extra']['max_err']} (failed {gen['extra']['failed']})",
                float(gen["extra"]["max_err"]) <= 1e-6 and gen["extra"]["failed"] == 0,
            ),
        ]
    tail = names.get(TAIL)
    if tail:
        out.append(_p99_target("QP p99 overall", tail["extra"]["all"]))
        out += [_p99_target(f"QP p99, {f}", v) for f, v in tail["extra"]["by_family"].items()]
    inside = names.get("test_lp_generated_inside_c")
    raw = names.get("test_lp_generated_ctypes_raw")
    batch = names.get("test_lp_generated_batch")
    if inside:
        m = inside["extra"]["inside_c"]["median_us"]
        out.append(("LP median raw, inside C", "<= 1 us", f"{m:.3f} us", m <= 1.0))
    if raw and batch:
        a, b = raw["median_us"], batch["median_us"]
        out.append(("LP batch per LP vs raw ctypes call", "<= 1x", f"{b:.2f} / {a:.2f} us", b <= a))
    turn = names.get("test_lp_python_api_and_raw_in_turn")
    if turn:  # in turn, call by call: the same drift on both
        a, b = turn["extra"]["raw_us"], turn["extra"]["api_us"]
        out.append(
            (
                "LP Python API vs raw ctypes call (in turn, LP by LP)",
                "<= 5x",
                f"{b:.2f} / {a:.2f} us = {b / a:.1f}x",
                b <= 5 * a,
            )
        )
    return out


def _peer_versions() -> str:
    from importlib.metadata import PackageNotFoundError

    from peers import DAQP_VERSION

    out = [f"DAQP {DAQP_VERSION} (C sources)"]
    for name in ("osqp", "proxsuite", "piqp"):
        try:
            out.append(f"{name} {version(name)}")
        except PackageNotFoundError:
            out.append(f"{name} not installed")
    return ", ".join(out)


def peer_section(rs: list[dict]) -> list[str]:
    """The peers table (issue 13) and its targets; empty if the run had no peers."""
    peers = _peer_rows(rs)
    if not peers:
        return []
    gen = next((p for p in peers if p[0] == PEER_LABELS["test_peer_generated"]), None)
    n = gen[4].get("instances", "?") if gen else "?"
    lines = [
        "## Peers on the same QPs (issue 13)",
        "",
        f"Whole closed-loop streams ({n} QPs, every family; `bench/test_bench_peers.py`),",
        "replayed in order with one solver per agent, each warm- or hot-started as in control.",
        "*internal*: the solver's own time (DAQP and the generated solver: CLOCK_MONOTONIC",
        "inside C; PIQP, OSQP, ProxQP: their reported run time, update included); *Python*:",
        "the call from Python, timed by pytest-benchmark. *wrong*: reported solved but farther",
        "than 1e-6 from the tight reference (PIQP, eps 1e-9, sparse form); *max err* over the",
        "solved QPs. *gen / this*: the generated solver's internal median over this one's.",
        "DAQP 0.11.0 is built from its source distribution with its own flags (-O3",
        "-fassociative-math -fno-signed-zeros -fno-trapping-math), the generated C with",
        "uavmpc's (-O3). Peers whose defaults fail were tuned once (settings in the notes);",
        "ProxQP with its defaults takes about 0.5 s per QP here, so it runs on the first 60.",
        f"Peer versions: {_peer_versions()}.",
        "",
        "| solver | internal median [us] | internal p99 [us] | Python median [us] | "
        "Python p99 [us] | QPs | failed | wrong | max err | gen / this | notes |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    skip = {"internal", "instances", "failed", "wrong", "max_err", "internal_by_family"}
    for label, py_med, py_p99, internal, extra in peers:
        ratio = f"{gen[3]['median_us'] / internal['median_us']:.3g}x" if gen else ""
        notes = ", ".join(f"{k}={v}" for k, v in extra.items() if k not in skip)
        cells = [
            label,
            f"{internal['median_us']:.2f}",
            f"{internal['p99_us']:.2f}",
            "" if py_med is None else f"{py_med:.2f}",
            "" if py_p99 is None else f"{py_p99:.2f}",
            str(extra.get("instances", "")),
            str(extra.get("failed", "")),
            str(extra.get("wrong", "")),
            str(extra.get("max_err", "")),
            ratio,
            notes,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    turn = next((r["extra"] for r in rs if r["name"] == IN_TURN), None)
    if turn:
        lines += [
            "",
            "The same QPs again, the generated solver and DAQP in both wirings in rotated",
            f"rounds ({turn['rounds']}, each QP's least time: the machine's drift over the",
            "minutes between the runs above falls on all alike; the targets take these):",
            "",
            "| solver, in rotated rounds | internal median [us] | internal p99 [us] | gen / this |",
            "|---|---|---|---|",
        ]
        g = turn["generated"]["median_us"]
        for key, label in (
            ("generated", "generated"),
            ("daqp_solve_alone", "DAQP, daqp_solve alone"),
            ("daqp_changed_rows", "DAQP, only changed rows of M, update + solve"),
            ("daqp_update_solve", "DAQP, daqp_update_ldp + daqp_solve"),
        ):
            m = turn[key]
            lines.append(
                f"| {label} | {m['median_us']:.2f} | {m['p99_us']:.2f} | "
                f"{g / m['median_us']:.3g}x |"
            )
    lines += tail_section(rs)
    lines += ["", *IDEAS_MEASURED]
    lines += [
        "",
        "### Targets of issue 13",
        "",
        *target_table(issue13_targets(rs)),
        "",
    ]
    return lines


def main(argv: list[str]) -> int:
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        str(HERE),
        "-p",
        "no:cacheprovider",
        f"--benchmark-json={RESULTS_JSON}",
        *argv,
    ]
    run = subprocess.run(cmd, cwd=HERE.parent)
    if run.returncode != 0:
        return run.returncode
    data = json.loads(RESULTS_JSON.read_text())
    RESULTS_MD.write_text(write_report(data))
    scaling_plot(rows(data["benchmarks"]), SCALING_PNG)
    codegen_report.plot(rows(data["benchmarks"]), CODEGEN_PNG)
    print(f"wrote {RESULTS_MD}, {SCALING_PNG}, {CODEGEN_PNG} and {RESULTS_JSON}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
