"""Writes the fuzz targets' seed corpus (fuzz/corpus/agent/, fuzz/corpus/solvers/) from
recorded simulations, in the byte formats documented at the top of fuzz/fuzz_agent.c and
fuzz/fuzz_solvers.c.

    python fuzz/make_corpus.py            # rewrites both directories (deterministic)

- agent/: windows of a few consecutive samples of one agent, recorded from the simulator's
  calls into the C agent (``uavmpc.mcu.agent.record_agent_samples``): the paper's deploy,
  a rotor fault (outgoing, avoid), agents joining W (direct, and the joining cells), several
  outgoing agents (the "regions" avoidance), a silent agent (neighbour timeouts), a shrinking
  and a hexagonal W, and the flight design; each written with its raw values (the config,
  times, states and messages as recorded; W as the compact square when it is the paper's),
  some also in the compact "plausible" encodings (quantised), and a few with bad values
  spliced in (NaN states, a broken W, out-of-range messages).
- solvers/: streams of consecutive QPs of one agent (the first parameter vector raw, the
  next ones as edits of the entries that changed) and recorded Chebyshev LP cells, from
  ``simulate(..., record=True).recorded`` of the paper's deploy and fault (``paper-*``,
  UAVMPC_NP = 131 reals) and of the flight design's deploy (``flight-*``, 143 reals). Both
  solver builds read all of them: the other design's files are just other inputs.

Every file is a few KB; the whole corpus well under 1 MB.
"""

from __future__ import annotations

import struct
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from uavmpc.mcu.agent import AgentSamples, record_agent_samples
from uavmpc.mcu.replay import instances_from
from uavmpc.scenarios import builtin
from uavmpc.sim.simulator import simulate

ROOT = Path(__file__).resolve().parent / "corpus"
#: most samples of one agent file (the target reads 1 + n % 8)
WINDOW = 4
SQUARE_V = np.array([-10.0, -10, 10, -10, 10, 10, -10, 10])
SQUARE_H = np.array([0.0, -1, 1, 0, 0, 1, -1, 0])
MSG_MEMBER = 1


# ---- the agent target's format (fuzz/fuzz_agent.c) ---------------------------------------
def raw_config(c: dict, agent: int, mode: int) -> bytes:
    return b"".join(
        [
            b"\x01",
            struct.pack("<ii", agent, mode),
            struct.pack("<4d", c["lam"], c["w"], c["kappa"], c["exit_radius"]),
            struct.pack("<id", c["max_iter"], c["time_budget_s"]),
            struct.pack("<id", c["avoidance"], c["corridor"]),
            struct.pack("<i", c["joining"]),
            struct.pack(
                "<6d",
                c["safety_distance"],
                c["side_margin"],
                c["neighbour_timeout"],
                c["prediction_limit"],
                c["hold_time"],
                c["gate"],
            ),
        ]
    )


def compact_config(c: dict, agent: int, mode: int) -> bytes:
    kind = (2 if mode == 3 else 0) | (4 if c["avoidance"] else 0) | (8 if c["joining"] else 0)
    kind |= {0: 0, 5: 1, 30: 2, 1000: 3}.get(c["max_iter"], 0) << 4
    lam = min(255, round(c["lam"] / 0.99 * 256))
    return bytes([kind, agent % 256, lam, min(255, round(c["safety_distance"] * 32))])


def is_square(row: np.void) -> bool:
    m = int(row["m_W"])
    return (
        m == 4
        and np.array_equal(row["W_v"][:8], SQUARE_V)
        and np.array_equal(row["W_H"][:8], SQUARE_H)
        and np.array_equal(row["W_theta"][:4], np.full(4, 10.0))
    )


def raw_message(m: np.void) -> bytes:
    reals = np.concatenate([m["position"], m["velocity"], m["site"], m["exit_target"]])
    head = struct.pack("<Bii2d", 1, int(m["id"]), int(m["flags"]), m["stamp"], m["fault_time"])
    return head + reals.astype("<f8").tobytes()


def q16(v: float, scale: float) -> int:
    return int(np.clip(round(v / scale * 32768), -32768, 32767))


def q8(v: float, scale: float) -> int:
    return int(np.clip(round(v / scale * 128), -128, 127))


def compact_message(m: np.void) -> bytes:
    """A plausible message (flags MEMBER, of the sample's time): quantised position."""
    px, py = (q16(v, 12) for v in m["position"])
    vx, vy = (q8(v, 2) for v in m["velocity"])
    return struct.pack("<BBBhhbb", 0, int(m["id"]) % 256, 0, px, py, vx, vy)


X_SCALE = (12, 12, 2, 0.3, 0.3, 0.3, 2, 2, 0.5, 0.5, 0.5, 0.5)


def sample_bytes(row: np.void, msgs: np.ndarray, compact: bool = False) -> bytes:
    """One sample: time raw; x, fault and messages raw (or compact); W the compact square
    when it is the paper's, else raw."""
    square = is_square(row)
    kind = 1 | (0 if compact else 2 | 8) | (0 if square else 4)
    parts = [bytes([kind]), struct.pack("<d", row["t"])]
    if compact:
        x = row["x"].copy()
        x[2] -= 1.0
        parts.append(struct.pack("<B12h", 0, *(q16(v, s) for v, s in zip(x, X_SCALE, strict=True))))
    else:
        parts.append(row["x"].astype("<f8").tobytes())
    if square:
        parts.append(bytes(3))
    else:
        parts.append(struct.pack("<i", int(row["m_W"])))
        parts += [row[k].astype("<f8").tobytes() for k in ("W_v", "W_H", "W_theta")]
    if compact:
        parts.append(bytes([32, 0, 0]))  # altitude NaN, no fault
    else:
        parts.append(struct.pack("<di", row["altitude"], int(row["fault"])))
        parts.append(np.concatenate([row["effectiveness"], row["exit_target"]]).tobytes())
    parts.append(bytes([len(msgs)]))
    parts += [(compact_message if compact else raw_message)(m) for m in msgs]
    return b"".join(parts)


def agent_file(smp: AgentSamples, agent: int, t0: float, n: int = WINDOW, compact=False) -> bytes:
    """Samples [t0, t0 + n Ts) of ``agent``, its workspace initialised at the first."""
    rows = np.flatnonzero((smp.inputs["agent"] == agent) & (smp.inputs["t"] >= t0 - 1e-9))[:n]
    if len(rows) == 0:
        raise ValueError(f"no samples of agent {agent} from t = {t0}")
    first = smp.inputs[rows[0]]
    mode = int(first["mode0"]) if t0 == 0 else int(smp.answers["mode"][rows[0] - 1])
    mode = mode if mode in (0, 3) else 0  # init takes DEPLOY or INCOMING
    config = (compact_config if compact else raw_config)(smp.config, agent, mode)
    body = [sample_bytes(smp.inputs[i], smp.messages[i], compact) for i in rows]
    return config + bytes([len(rows) - 1]) + b"".join(body)


def spliced(data: bytes, what: str) -> bytes:
    """A recorded file with bad values where the first sample's own state starts (raw)."""
    at = 117 + 1 + 1 + 8  # raw config, n, kind, t
    bad = {
        "nan-state": struct.pack("<d", float("nan")) * 12,
        "huge-state": struct.pack("<d", 1e30) * 12,
    }[what]
    return data[:at] + bad + data[at + len(bad) :]


def agent_corpus() -> dict[str, bytes]:
    files: dict[str, bytes] = {}
    short = {
        "deploy": builtin("deploy").with_overrides(duration=12.0),
        "outgoing": builtin("outgoing").with_overrides(duration=24.0),
        "incoming": builtin("incoming").with_overrides(duration=8.0),
        "cells": replace(builtin("incoming").with_overrides(duration=8.0), joining="cells"),
        "regions": builtin("multi-outgoing").with_overrides(duration=24.0),
        "silent": builtin("silent").with_overrides(duration=24.0),
        "shrinking": builtin("shrinking").with_overrides(duration=12.0),
        "hexagon": builtin("hexagon").with_overrides(duration=4.0),
        "flight": replace(builtin("deploy"), design="flight").with_overrides(duration=6.0),
    }
    windows = {  # (agent, first sample's time) of each file
        "deploy": [(0, 0.0), (3, 0.0), (5, 2.0), (1, 6.0), (6, 11.0)],
        "outgoing": [(4, 19.6), (4, 21.0), (2, 20.0), (0, 20.4)],
        "incoming": [(7, 0.0), (8, 3.0), (9, 6.0)],
        "cells": [(7, 0.0), (8, 5.0)],
        "regions": [(0, 19.8), (1, 20.2), (5, 20.4), (6, 22.0)],
        "silent": [(4, 19.4), (0, 21.6), (2, 22.4)],
        "shrinking": [(0, 5.0), (3, 10.0)],
        "hexagon": [(0, 0.0), (2, 2.0)],
        "flight": [(0, 0.0), (4, 3.0)],
    }
    for name, scenario in short.items():
        smp = record_agent_samples(scenario)
        for agent, t0 in windows[name]:
            files[f"{name}-a{agent}-t{t0:05.1f}.bin"] = agent_file(smp, agent, t0)
        if name == "deploy":
            for agent, t0 in [(2, 0.0), (4, 4.0)]:
                data = agent_file(smp, agent, t0, compact=True)
                files[f"{name}-compact-a{agent}-t{t0:05.1f}.bin"] = data
            base = agent_file(smp, 1, 0.0)
            for what in ("nan-state", "huge-state"):
                files[f"{name}-{what}.bin"] = spliced(base, what)
    return files


# ---- the solvers target's format (fuzz/fuzz_solvers.c) ------------------------------------
def qp_bytes(p: np.ndarray, last: np.ndarray | None) -> bytes:
    """A solve of p: raw, or as the edits from the last p where fewer bytes."""
    if last is None:
        return b"\x01" + p.astype("<f8").tobytes()
    changed = np.flatnonzero(~((p == last) | (np.isnan(p) & np.isnan(last))))
    if len(changed) > min(255, len(p) * 8 // 10):
        return b"\x01" + p.astype("<f8").tobytes()
    edits = b"".join(struct.pack("<BBd", int(i), 0, p[i]) for i in changed)
    return bytes([0, len(changed)]) + edits


def lp_bytes(m: int, H: np.ndarray, theta: np.ndarray) -> bytes:
    rows = np.column_stack([H[:m], theta[:m]]).astype("<f8")
    return struct.pack("<Bb", 1, m) + rows.tobytes()


def solver_file(inst, first: int, n_qp: int, lps: list[int]) -> bytes:
    head = bytes([(n_qp % 8) | (len(lps) % 8) << 3, 0])
    parts, last = [head], None
    for k in range(first, first + n_qp):
        p = inst.qp_params[k]
        parts.append(qp_bytes(p, last))
        last = p
    parts += [lp_bytes(int(inst.lp_nfaces[j]), inst.lp_H[j], inst.lp_theta[j]) for j in lps]
    return b"".join(parts)


def solver_corpus() -> dict[str, bytes]:
    files: dict[str, bytes] = {}
    runs = {
        "paper": builtin("deploy"),
        "paper-fault": builtin("outgoing").with_overrides(duration=24.0),
        "flight": replace(builtin("deploy"), design="flight"),
    }
    for name, scenario in runs.items():
        recorded = simulate(scenario, record=True).recorded
        inst = instances_from(recorded)
        starts = np.flatnonzero(np.r_[True, inst.qp_stream[1:] != inst.qp_stream[:-1]])
        faces = inst.lp_nfaces
        many = np.argsort(-faces, kind="stable")  # the cells with the most faces first
        picks = [(0, 0), (1, 10), (2, 50), (3, 100), (5, 150), (6, 199)]
        if name == "paper-fault":
            picks = [(4, 98), (4, 101), (2, 100), (3, 110)]
        for j, (agent, step) in enumerate(picks):
            a = min(agent, len(starts) - 1)
            end = starts[a + 1] if a + 1 < len(starts) else len(inst.qp_stream)
            first = int(min(starts[a] + step, end - 3))
            lps = [int(many[(3 * j + i) % len(many)]) for i in range(2)] + [first % len(faces)]
            files[f"{name}-a{agent}-s{step:03d}.bin"] = solver_file(inst, first, 3, lps)
        lps = [int(v) for v in many[:7]]
        files[f"{name}-lp-most-faces.bin"] = solver_file(inst, 0, 0, lps)
    return files


def main() -> int:
    for sub, files in (("agent", agent_corpus()), ("solvers", solver_corpus())):
        out = ROOT / sub
        out.mkdir(parents=True, exist_ok=True)
        for old in out.glob("*.bin"):
            old.unlink()
        for name, data in sorted(files.items()):
            (out / name).write_bytes(data)
        total = sum(len(d) for d in files.values())
        print(f"{out}: {len(files)} files, {total} bytes, largest {max(map(len, files.values()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
