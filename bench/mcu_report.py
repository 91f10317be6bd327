"""The flight-MCU section of ``bench/RESULTS.md`` (``test_bench_mcu.py``): flash, RAM per
agent, instructions per QP and LP under QEMU with the time they estimate on the flight
chips, the host's float build against its double build, issue 11's MCU targets, and the
setpoint design's whole sample on the Cortex-M4F against its targets."""

from __future__ import annotations

from tables import Target, target_table

ASSUMPTIONS = [
    "*Instructions*: QEMU (TCG, `-icount shift=3`) advances its virtual clock 8 ns per",
    "executed guest instruction, so the board's 25 MHz CMSDK timer, read around each call,",
    "counts 5 instructions per tick (`tests/test_mcu.py` checks it on a loop of known length).",
    "Every instruction counts one, whatever it costs on silicon; the two timer reads add",
    "about 5 instructions.",
    "*Estimated time* = instructions / clock: one cycle per instruction, not a measurement.",
    "Not modelled: the M4's 2-cycle loads and 14-cycle VDIV/VSQRT and branch refills (which",
    "put it above one cycle per instruction), the M7's dual issue (which can put it below)",
    "and its multi-cycle double divides and square roots, flash wait states (5 on the F405",
    "at 168 MHz, mostly hidden for straight code by its ART accelerator; the H7 runs from",
    "its L1 caches or ITCM) and cache misses (the workspace fits the H7's 128 KB DTCM and",
    "the F405's 128 KB zero-wait SRAM).",
    "*Flash*: text + rodata + data (`arm-none-eabi-size`) of the objects of the manifest's",
    "onboard sources (`-O2`, every function of their API, before `--gc-sections`), and of the",
    "whole linked replay image (unused functions dropped; with startup, semihosting,",
    "newlib's memcpy/memset and libm). *RAM per agent*: `uavmpc_qp_work_size()` (solvers)",
    "and `uavmpc_agent_work_size()` (agent, the QP's included) on the target; the LP keeps",
    "its work on the stack. *Stack*: the painted stack's high-water mark over the whole",
    "replay (the calls and the replay's own input buffers).",
]


AGENT_TEXT = [
    "Every sample of every agent of the three scenarios, recorded from the simulator's calls",
    "into the C agent and replayed by `mcu/agent_replay.c` (`uavmpc.mcu.agent`): one agent",
    "workspace (`uavmpc_agent_work`, which holds the QP's), initialised per agent, then per",
    "sample `uavmpc_agent_broadcast` and `uavmpc_agent_step` on the recorded measurement, W,",
    "fault command and received messages; the instructions are those of both calls. The",
    "inputs come from the double-precision closed loop, so the float rows are open-loop: a",
    "failed float QP falls back (rest of the plan, then hover) and is counted, not flown.",
]


SETPOINT_TEXT = [
    "The setpoint design's agent (3 inputs: roll and pitch setpoints, thrust; 18-state",
    "prediction) replayed as above on the Cortex-M4F in float, from its airframe's tree:",
    "every sample of `crazyflie-deploy`, `crazyflie-incoming` and `crazyflie-outgoing`",
    "(horizon 20, Ts 0.05 s), and of `deploy`, `incoming` and `outgoing` with",
    '`design = "setpoint"` on the Qball-X4 (the packaged `generated/setpoint`: horizon 10,',
    "Ts 0.1 s); the share of Ts is the estimated time (one cycle per instruction at 168 MHz)",
    "over the sample period. A skipped QP is a sample without an accepted measurement",
    "(`UAVMPC_AGENT_QP_SKIPPED`: the agent holds its plan, then hovers).",
]
#: the setpoint design's targets on the M4F: median and maximum [% of Ts], RAM per agent
SETPOINT_MEDIAN_PCT, SETPOINT_MAX_PCT, SETPOINT_RAM_BYTES = 5.0, 25.0, 32 * 1024


def _kb(n: int) -> str:
    return f"{n / 1024:.1f}"


def _rows(rs: list[dict]) -> list[dict]:
    return [r["extra"] for r in rs if r["group"] == "mcu" and "target" in r["extra"]]


def _agents(rs: list[dict]) -> list[dict]:
    return [r["extra"] for r in rs if r["group"] == "mcu-agent"]


def _setpoints(rs: list[dict]) -> list[dict]:
    return [r["extra"] for r in rs if r["group"] == "mcu-setpoint"]


def _triple(s: dict, fmt: str) -> str:
    return " / ".join(format(s[k], fmt) for k in ("median", "p99", "max"))


def setpoint_table(sets: list[dict]) -> list[str]:
    """One row per scenario set of the setpoint design's replay on the M4F."""
    lines = [
        "| scenario set | Ts [s] | samples | RAM per agent: agent workspace [B] | stack peak [B] "
        "| instructions per sample: median / p99 / max | est. [ms]: median / p99 / max "
        "| % of Ts: median / p99 / max | max QP iterations | QP failed: solver / skipped "
        "| fallbacks "
        "| bitwise equal to host |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in sets:
        ms = {k: v / 1e3 for k, v in e["est_us"].items()}
        lines.append(
            f"| {e['scenario_set']} | {e['ts_s']:g} | {e['samples']} "
            f"| {e['agent_work_bytes']:,} | {e['stack_bytes']:,} "
            f"| {_triple(e['instructions'], ',.0f')} | {_triple(ms, '.3f')} "
            f"| {_triple(e['pct_of_ts'], '.2f')} | {e['max_qp_iterations']} "
            f"| {e['qp_solver_failed']} / {e['qp_failed'] - e['qp_solver_failed']} "
            f"| {e['fallbacks']} | {'yes' if e['equal_to_host'] else 'NO'} |"
        )
    return lines


def setpoint_targets(sets: list[dict]) -> list[Target]:
    """The setpoint design's targets on the M4F, per scenario set."""
    out = []
    for e in sets:
        name, pct, ram = e["scenario_set"], e["pct_of_ts"], e["agent_work_bytes"]
        out += [
            (f"{name}: median sample", f"<= {SETPOINT_MEDIAN_PCT:g} % of Ts",
             f"{pct['median']:.2f} %", pct["median"] <= SETPOINT_MEDIAN_PCT),
            (f"{name}: longest sample", f"<= {SETPOINT_MAX_PCT:g} % of Ts",
             f"{pct['max']:.2f} %", pct["max"] <= SETPOINT_MAX_PCT),
            (f"{name}: RAM per agent", f"<= {SETPOINT_RAM_BYTES // 1024} KB",
             f"{ram:,} B", ram <= SETPOINT_RAM_BYTES),
            (f"{name}: M4F equals the host float build", "bitwise",
             "equal" if e["equal_to_host"] else "differ", e["equal_to_host"]),
        ]  # fmt: skip
    return out


def _agent_table(agents: list[dict]) -> list[str]:
    lines = [
        "| target | flight chip | precision | samples | RAM per agent: agent workspace [KB] "
        "| stack peak [KB] | instructions per sample: median / p99 / max | est. [us]: median / "
        "p99 / max | max QP iterations | QP failed | fallbacks | bitwise equal to host |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in agents:
        i, t = e["instructions"], e["est_us"]
        lines.append(
            f"| {e['target']} | {e['chip']} @ {e['clock_mhz']:.0f} MHz | {e['precision']} "
            f"| {e['samples']} | {_kb(e['agent_work_bytes'])} | {_kb(e['stack_bytes'])} "
            f"| {i['median']:,.0f} / {i['p99']:,.0f} / {i['max']:,.0f} "
            f"| {t['median']:.1f} / {t['p99']:.1f} / {t['max']:.1f} | {e['max_qp_iterations']} "
            f"| {e['qp_failed']} | {e['fallbacks']} | {'yes' if e['equal_to_host'] else 'NO'} |"
        )
    return lines


def _host(rs: list[dict]) -> dict | None:
    return next((r["extra"] for r in rs if r["group"] == "mcu-host"), None)


def _size_table(mcu: list[dict]) -> list[str]:
    lines = [
        "| target (QEMU) | flight chip | precision | flash, onboard [KB] | flash, image [KB] "
        "| RAM per agent: QP workspace [KB] | stack peak [KB] |",
        "|---|---|---|---|---|---|---|",
    ]
    for e in mcu:
        lines.append(
            f"| {e['target']} ({e['machine']}) | {e['chip']} @ {e['clock_mhz']:.0f} MHz "
            f"| {e['precision']} | {_kb(e['flash_onboard_bytes'])} "
            f"| {_kb(e['flash_image_bytes'])} | {_kb(e['qp_work_bytes'])} "
            f"| {_kb(e['stack_bytes'])} |"
        )
    return lines


def _time_table(mcu: list[dict]) -> list[str]:
    lines = [
        "| target | QPs / LPs | instructions per QP: median / p99 / max | per LP: median / max "
        "| est. QP [us]: median / p99 / max | est. LP [us]: median / max | max iterations "
        "QP / LP | failed QP / LP | bitwise equal to host |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for e in mcu:
        q, lp, qt, lt = e["qp_instructions"], e["lp_instructions"], e["qp_est_us"], e["lp_est_us"]
        lines.append(
            f"| {e['target']} | {e['qps']} / {e['lps']} "
            f"| {q['median']:,.0f} / {q['p99']:,.0f} / {q['max']:,.0f} "
            f"| {lp['median']:,.0f} / {lp['max']:,.0f} "
            f"| {qt['median']:.1f} / {qt['p99']:.1f} / {qt['max']:.1f} "
            f"| {lt['median']:.2f} / {lt['max']:.2f} "
            f"| {e['max_qp_iterations']} / {e['max_lp_iterations']} "
            f"| {e['qp_failed']} / {e['lp_failed']} | {'yes' if e['equal_to_host'] else 'NO'} |"
        )
    return lines


def _host_lines(h: dict) -> list[str]:
    return [
        f"On the host (gcc -O2, the replay's CLOCK_MONOTONIC around each call, {h['rounds']} "
        f"alternated rounds of the {h['qps']} QPs and {h['lps']} LPs; QP times over the "
        f"{h['qps_both_solved']} QPs both precisions solve): QP median "
        f"{h['qp_float_us']['median']:.2f} us in float against {h['qp_double_us']['median']:.2f}"
        f" us in double (float / double = {h['qp_float_over_double']:.2f}x; p99 "
        f"{h['qp_float_us']['p99']:.1f} / {h['qp_double_us']['p99']:.1f} us), LP median "
        f"{h['lp_float_us']['median']:.3f} / {h['lp_double_us']['median']:.3f} us "
        f"({h['lp_float_over_double']:.2f}x). Scalar SSE arithmetic costs about the same in",
        "float and double on x86-64 (division and square root a little less in float); float",
        "halves the workspace, hence the memory traffic.",
    ]


def targets(mcu: list[dict], agents: list[dict]) -> list[Target]:
    names = ", ".join(e["target"] for e in mcu)
    out = [
        (
            "onboard sources build with -Werror for both MCU targets",
            "cortex-m4f and cortex-m7",
            f"built: {names}",
            {e["target"] for e in mcu} == {"cortex-m4f", "cortex-m7"},
        ),
        (
            "QEMU runs match the host build of the same precision",
            "bitwise",
            ", ".join(f"{e['target']}: {'equal' if e['equal_to_host'] else 'differ'}" for e in mcu),
            all(e["equal_to_host"] for e in mcu),
        ),
    ]
    if agents:
        out.append(
            (
                "the agent step under QEMU matches the host build (>= 100 recorded steps)",
                "bitwise",
                ", ".join(
                    f"{e['target']}: {e['samples']} samples "
                    f"{'equal' if e['equal_to_host'] else 'differ'}"
                    for e in agents
                ),
                all(e["equal_to_host"] and e["samples"] >= 100 for e in agents),
            )
        )
    return out


def section(rs: list[dict]) -> list[str]:
    mcu, agents, host, sets = _rows(rs), _agents(rs), _host(rs), _setpoints(rs)
    if not mcu and not agents and host is None and not sets:
        return []
    lines = [
        "## The onboard C on flight MCUs, under QEMU (issue 11)",
        "",
        "Every recorded QP and LP of the three scenarios replayed by `mcu/replay.c` (one",
        "workspace, hot-started along each agent's stream, reset for the next agent), built",
        "with `-std=c99 -Wall -Wextra -Werror -O2 -ffp-contract=off` (`uavmpc.mcu`,",
        "`bench/test_bench_mcu.py`); the linker scripts cut the QEMU boards' RAM to the flight",
        "chips' (STM32F405: 1 MB flash, 128 KB SRAM; STM32H743: 2 MB, 512 KB AXI SRAM), so",
        "each image fits its chip.",
        "",
    ]
    if mcu:
        lines += ["### The solvers: every QP and LP", "", *_size_table(mcu), "", *_time_table(mcu)]
        lines.append("")
    if agents:
        lines += ["### The agent's whole sample (agent.h: broadcast + step)", "", *AGENT_TEXT]
        lines += ["", *_agent_table(agents), ""]
    if sets:
        lines += ["### The setpoint design's sample on the Cortex-M4F", "", *SETPOINT_TEXT]
        lines += ["", *setpoint_table(sets), "", *target_table(setpoint_targets(sets)), ""]
    if mcu or agents or sets:
        lines += [*ASSUMPTIONS, ""]
    if host is not None:
        lines += [*_host_lines(host), ""]
    if mcu:
        lines += ["### Targets of issue 11 (MCU)", "", *target_table(targets(mcu, agents)), ""]
    return lines
