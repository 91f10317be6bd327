"""The QP and LP replay (``mcu/replay.c``): recorded closed-loop QPs and Chebyshev LPs in,
statuses, iterations, solutions and counted ticks out; see :mod:`uavmpc.mcu`."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uavmpc._build import generated_dir
from uavmpc.mcu.build import Build, McuError, _dims, _real, execute

MAGIC, VERSION = 0x43504D55, 1


# ---- the replay's files (their layout is documented in mcu/replay.c) --------------------
@dataclass(frozen=True)
class Instances:
    """Recorded QPs and LPs to replay.

    Attributes
    ----------
    qp_stream : (M,) int array
        One number per agent: consecutive QPs of a stream share the hot start.
    qp_params : (M, nparams) array
    lp_nfaces : (L,) int array
    lp_H : (L, max_faces, 2) array
    lp_theta : (L, max_faces) array
    """

    qp_stream: np.ndarray
    qp_params: np.ndarray
    lp_nfaces: np.ndarray
    lp_H: np.ndarray
    lp_theta: np.ndarray


def instances_from(recorded, streams: int | None = None, max_lp: int | None = None) -> Instances:
    """The QPs of ``recorded`` (``Trajectory.recorded``) grouped by agent, each agent's in
    time order, as its flight computer solves them; the first ``streams`` agents only
    (default: all), and the first ``max_lp`` cells (default: all)."""
    order = np.argsort(recorded.qp_agent, kind="stable")
    if streams is not None:
        agents = recorded.qp_agent[order]
        order = order[np.isin(agents, np.unique(agents)[:streams])]
    lp = slice(None, max_lp)
    return Instances(
        recorded.qp_agent[order].astype(np.int32),
        recorded.qp_params[order],
        recorded.lp_nfaces[lp].astype(np.int32),
        recorded.lp_H[lp],
        recorded.lp_theta[lp],
    )


@dataclass(frozen=True)
class Guard:
    """The QP solver's worst-case guard for every solve of a replay.

    Attributes
    ----------
    max_iter : int
        Iteration cap (<= 0: the solver's default).
    time_budget_us : int
        Time budget per solve [us] of ``uavmpc_clock_s()`` (<= 0: none). On an MCU under
        QEMU that clock is the board timer in virtual time: 2^ICOUNT_SHIFT ns per
        instruction.
    """

    max_iter: int = 0
    time_budget_us: int = 0


def write_input(
    path: Path, inst: Instances, single: bool, src: Path, guard: Guard = Guard()
) -> None:
    """Write ``inst`` and ``guard`` in the replay's input format, in the build's precision."""
    d, real = _dims(src), _real(single)
    m, np_ = d["max_faces"], d["nparams"]
    qp = np.zeros(len(inst.qp_stream), [("stream", "<i4"), ("p", real, (np_,))])
    qp["stream"], qp["p"] = inst.qp_stream, inst.qp_params
    lp = np.zeros(len(inst.lp_nfaces), [("m", "<i4"), ("H", real, (2 * m,)), ("t", real, (m,))])
    lp["m"], lp["H"], lp["t"] = inst.lp_nfaces, inst.lp_H.reshape(-1, 2 * m), inst.lp_theta
    head = [MAGIC, VERSION, len(qp), len(lp), np_, m, real.itemsize, 0]
    head = np.array([*head, guard.max_iter, guard.time_budget_us], "<i4")
    path.write_bytes(head.tobytes() + qp.tobytes() + lp.tobytes())


@dataclass(frozen=True)
class ReplayResult:
    """What a replay wrote.

    Attributes
    ----------
    qp : structured array
        Per QP: ``status``, ``iterations``, ``n_active``, ``ticks``, ``z`` (zero on failure).
    lp : structured array
        Per LP: ``status``, ``iterations``, ``ticks``, ``center``, ``radius``.
    work_size : int
        ``uavmpc_qp_work_size()`` on the target [bytes].
    max_qp_iterations, max_lp_iterations : int
        The replay's own worst-case readings.
    stack_used : int
        The stack's high-water mark [bytes], -1 on the host (not measured).
    console : str
        What the program printed.
    """

    qp: np.ndarray
    lp: np.ndarray
    work_size: int
    max_qp_iterations: int
    max_lp_iterations: int
    stack_used: int
    console: str


def read_output(path: Path, single: bool, src: Path, console: str = "") -> ReplayResult:
    """Parse the replay's output file (its layout: ``mcu/replay.c``)."""
    raw, real, nz = path.read_bytes(), _real(single), _dims(src)["nz"]
    head = np.frombuffer(raw[:32], "<i4")
    if head[0] != MAGIC or head[1] != VERSION or head[4] != nz or head[5] != real.itemsize:
        raise McuError(f"{path}: not a replay output for nz = {nz}, {real.itemsize}-byte reals")
    qp_t = np.dtype([("status", "<i4"), ("iterations", "<i4"), ("n_active", "<i4"),
                     ("ticks", "<u4"), ("z", real, (nz,))])  # fmt: skip
    lp_t = np.dtype([("status", "<i4"), ("iterations", "<i4"), ("ticks", "<u4"),
                     ("pad", "<i4"), ("center", real, (2,)), ("radius", real)])  # fmt: skip
    n_qp, n_lp = int(head[2]), int(head[3])
    end_qp = 32 + n_qp * qp_t.itemsize
    end_lp = end_qp + n_lp * lp_t.itemsize
    if len(raw) != end_lp + 16:
        raise McuError(f"{path}: {len(raw)} bytes, expected {end_lp + 16}")
    trailer = np.frombuffer(raw[end_lp:], "<i4")
    return ReplayResult(
        np.frombuffer(raw[32:end_qp], qp_t),
        np.frombuffer(raw[end_qp:end_lp], lp_t),
        int(head[6]),
        int(trailer[0]),
        int(trailer[1]),
        int(trailer[2]),
        console,
    )


def run(
    prog: Build,
    inst: Instances,
    src: Path | None = None,
    timeout: float = 120.0,
    guard: Guard = Guard(),
) -> ReplayResult:
    """Replay ``inst`` with ``prog`` (under QEMU for an MCU), every QP solved with ``guard``.

    Parameters
    ----------
    prog : Build
    inst : Instances
    src : Path, optional
        The generated tree ``prog`` was built from (its sizes; default: the paper's).
    timeout : float
        Seconds before the run counts as hung.
    guard : Guard
        Iteration cap and time budget of every solve (default: the solver's own).

    Returns
    -------
    ReplayResult

    Raises
    ------
    McuError
        If the program fails, times out or writes a malformed output.
    """
    src = generated_dir() if src is None else Path(src)
    single = prog.target.single
    with tempfile.TemporaryDirectory(prefix="uavmpc-replay-") as tmp:
        work = Path(tmp)
        write_input(work / "replay.in", inst, single, src, guard)
        console = execute(prog, work, "replay", timeout)
        return read_output(work / "replay.out", single, src, console)
