"""The onboard agent's samples recorded from a simulation and replayed by
``mcu/agent_replay.c`` on a flight MCU under QEMU or on the host (``uavmpc.mcu``).

A sample of one agent is what its flight computer gets (its measured state, W, a fault
command, the messages it received) and what it answers (mode, commands: rotor inputs or the
setpoint design's setpoints, cell centre, statuses). :func:`record_agent_samples` takes them
from the simulator's calls into the C agents (``uavmpc.agent.onboard.OnboardSwarm.sample``,
wrapped while it runs), so the replay can be checked against the simulator's own answers as
well as across builds. The samples are of the scenario's design and airframe, whose generated
tree (:attr:`AgentSamples.tree`) the replay must be built from.
"""

from __future__ import annotations

import tempfile
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uavmpc.agent.onboard import AVOIDANCE_CODES, JOINING_CODES, SETPOINT_FIELDS, OnboardSwarm
from uavmpc.mcu.build import Build, McuError, _real, design_digest, execute
from uavmpc.model import NX
from uavmpc.native import SolverLibrary
from uavmpc.sim.simulator import simulate
from uavmpc.trees import library_for

MAGIC, VERSION = 0x47414D55, 5
#: the config's reals, in the replay's order (mcu/agent_replay.c)
CONFIG_REALS = (
    "lam", "w", "kappa", "exit_radius", "time_budget_s", "corridor", "safety_distance",
    "side_margin", "neighbour_timeout", "prediction_limit", "hold_time", "gate",
)  # fmt: skip
#: what the simulator's answers and the replay's outputs both hold
OUTPUT_FIELDS = ("mode", "flags", "qp_status", "fallback", "has_cell", "lp_status")


@dataclass(frozen=True)
class AgentSamples:
    """Samples of the onboard agent, grouped by agent, each agent's in time order.

    Attributes
    ----------
    config : dict
        ``lam``, ``w``, ``kappa``, ``exit_radius``, ``max_iter``, ``time_budget_s``, and the
        rules: ``avoidance`` and ``joining`` (their ``agent.h`` codes), ``corridor``,
        ``safety_distance``, ``side_margin``, and how it takes bad data and silent
        neighbours: ``neighbour_timeout``, ``prediction_limit``, ``hold_time``, ``gate``.
    inputs : structured array
        Per sample: ``agent``, ``mode0`` (its initial mode), ``fault``, ``m_W``, ``t``,
        ``x``, ``W_v``, ``W_H``, ``W_theta``, ``altitude``, ``effectiveness``,
        ``exit_target`` (W padded to the generated edges).
    messages : list of structured arrays
        Per sample, the messages that arrived since its last sample
        (``uavmpc.agent.onboard.layouts``' ``message``).
    answers : structured array
        Per sample, the simulator's ``uavmpc_agent_output``.
    tree : Path
        The generated tree of the agent that answered (its design's ``library.src``).
    """

    config: dict
    inputs: np.ndarray
    messages: list[np.ndarray]
    answers: np.ndarray
    tree: Path

    @property
    def nu(self) -> int:
        """The design's inputs (``UAVMPC_NU``)."""
        return int(self.answers["u"].shape[1])


def _input_type(nx: int, edges: int) -> np.dtype:
    return np.dtype(
        [("agent", "i4"), ("mode0", "i4"), ("fault", "i4"), ("m_W", "i4"), ("t", "f8"),
         ("x", "f8", nx), ("W_v", "f8", 2 * edges), ("W_H", "f8", 2 * edges),
         ("W_theta", "f8", edges), ("altitude", "f8"), ("effectiveness", "f8", 4),
         ("exit_target", "f8", 2)]
    )  # fmt: skip


class _Recorder:
    """What every ``OnboardSwarm.sample`` call gave the C agents and what they answered."""

    def __init__(self, edges: int) -> None:
        self.type, self.edges = _input_type(NX, edges), edges
        self.modes: dict[int, int] = {}
        self.rows: list[np.ndarray] = []
        self.messages: list[np.ndarray] = []
        self.answers: list[np.ndarray] = []
        self.swarm: OnboardSwarm | None = None

    def faults(self, agents) -> list[tuple]:
        """The fault commands ``sample`` is about to pass on (it clears them)."""
        return [(a.fault_pending, a.effectiveness, a.exit_target) for a in agents]

    def sample(self, swarm, t, x, agents, W, altitude, faults, msgs, outs) -> None:
        self.swarm = swarm
        m = len(W.theta)
        rows = np.zeros(len(agents), self.type)
        rows["agent"] = [a.slot for a in agents]
        rows["mode0"] = [self.modes[a.slot] for a in agents]
        rows["m_W"], rows["t"], rows["x"] = m, t, x
        rows["W_v"][:, : 2 * m] = np.ravel(W.vertices)
        rows["W_H"][:, : 2 * m] = np.ravel(W.H)
        rows["W_theta"][:, :m] = W.theta
        rows["altitude"] = np.nan if altitude is None else altitude
        for row, (pending, eta, target) in zip(rows, faults, strict=True):
            if pending:
                row["fault"], row["effectiveness"], row["exit_target"] = 1, eta, target
        self.rows.append(rows)
        # a perfect network: each hears every other agent that had something to send
        heard = ~np.eye(len(agents), dtype=bool) & (msgs["stamp"] > -np.inf)[None, :]
        self.messages += [msgs[heard[j]].copy() for j in range(len(agents))]
        self.answers.append(outs.copy())


@contextmanager
def _recording(rec: _Recorder):
    sample, init = OnboardSwarm.sample, OnboardSwarm.init

    def recorded_sample(self, t, x, agents, workspace, altitude=None, deliver=None, copy=True):
        if deliver is not None:  # the replay's inbox is the sample's messages, all of them
            raise ValueError("agent samples are recorded on the perfect network only")
        faults = rec.faults(agents)
        msgs, outs = sample(self, t, x, agents, workspace, altitude)  # copies, as rec keeps them
        rec.sample(self, t, x, agents, workspace, altitude, faults, msgs, outs)
        return msgs, outs

    def recorded_init(self, slot, mode):
        rec.modes[int(slot)] = int(mode)
        return init(self, slot, mode)

    OnboardSwarm.sample, OnboardSwarm.init = recorded_sample, recorded_init
    try:
        yield rec
    finally:
        OnboardSwarm.sample, OnboardSwarm.init = sample, init


def record_agent_samples(scenario, library: SolverLibrary | None = None) -> AgentSamples:
    """Run ``scenario`` with the onboard C agent and keep every agent's samples (what the
    simulator passed to ``OnboardSwarm.sample`` and what it returned; the agent's own
    modes come from ``OnboardSwarm.init``).

    Parameters
    ----------
    scenario : Scenario
        In the onboard agent's scope (``uavmpc.sim.onboard.onboard_scope``).
    library : SolverLibrary, optional
        The generated solvers of the scenario's design and airframe (default:
        ``uavmpc.trees.library_for(scenario.mpc_design)``, as the simulator takes them).

    Returns
    -------
    AgentSamples
    """
    library = library_for(scenario.mpc_design) if library is None else library
    rec = _Recorder(library.dims["max_workspace_edges"])
    with _recording(rec):
        simulate(scenario, library=library, onboard=True)
    inputs = np.concatenate(rec.rows)
    order = np.argsort(inputs["agent"], kind="stable")
    s, (max_iter, budget) = rec.swarm.settings, rec.swarm.limits
    config = dict(
        lam=s.lam, w=s.w, kappa=s.kappa, exit_radius=s.exit_radius,
        max_iter=max_iter, time_budget_s=budget,
        avoidance=AVOIDANCE_CODES[s.avoidance], joining=JOINING_CODES[s.joining],
        corridor=s.corridor, safety_distance=rec.swarm.safety_distance,
        side_margin=s.side_margin, neighbour_timeout=s.neighbour_timeout,
        prediction_limit=s.prediction_limit, hold_time=s.hold_time, gate=s.gate,
    )  # fmt: skip
    answers = np.concatenate(rec.answers)[order]
    messages = [rec.messages[i] for i in order]
    return AgentSamples(config, inputs[order], messages, answers, Path(library.src).resolve())


# ---- the replay's files (layout: mcu/agent_replay.c) -------------------------------------
def write_agent_input(path: Path, smp: AgentSamples, single: bool) -> None:
    """Write ``smp`` in ``agent_replay``'s input format, in the build's precision."""
    real, inp = _real(single), smp.inputs
    nx, edges = inp["x"].shape[1], inp["W_theta"].shape[1]
    c = smp.config
    parts = [
        np.array([MAGIC, VERSION, len(inp), nx, edges, real.itemsize, smp.nu, 0], "<i4").tobytes(),
        np.array([c[k] for k in CONFIG_REALS], "<f8").tobytes(),
        np.array([c["max_iter"], c["avoidance"], c["joining"], 0], "<i4").tobytes(),
    ]
    for row, msgs in zip(inp, smp.messages, strict=True):
        head = [row["agent"], row["mode0"], row["fault"], row["m_W"], len(msgs), 0]
        tail = np.concatenate([[row["altitude"]], row["effectiveness"], row["exit_target"]])
        arrays = [row["x"], row["W_v"], row["W_H"], row["W_theta"], tail]
        parts += [np.array(head, "<i4").tobytes(), np.float64(row["t"]).tobytes()]
        parts.append(np.concatenate(arrays).astype(real).tobytes())
        parts += [_message_bytes(m, real) for m in msgs]
    path.write_bytes(b"".join(parts))


def _message_bytes(m: np.void, real: np.dtype) -> bytes:
    v = np.concatenate([m["position"], m["velocity"], m["site"], m["exit_target"]]).astype(real)
    ids = np.array([m["id"], m["flags"]], "<i4").tobytes()
    return ids + np.array([m["stamp"], m["fault_time"]], "<f8").tobytes() + v.tobytes()


@dataclass(frozen=True)
class AgentReplay:
    """What ``agent_replay`` wrote.

    Attributes
    ----------
    out : structured array
        Per sample: ``mode``, ``flags``, ``qp_status``, ``fallback``, ``has_cell``,
        ``lp_status``, ``iterations``, ``ticks``, ``u``, ``u_tilde`` (the design's
        ``UAVMPC_NU`` each), ``target``, ``center``, ``radius``, ``setpoint`` (the
        ``uavmpc_setpoint`` record's reals in ``SETPOINT_FIELDS`` order; NaN but in the
        setpoint design).
    work_size : int
        ``uavmpc_agent_work_size()`` on the target [bytes].
    max_qp_iterations : int
    stack_used : int
        The stack's high-water mark [bytes], -1 on the host.
    """

    out: np.ndarray
    work_size: int
    max_qp_iterations: int
    stack_used: int


def _output_type(real: np.dtype, nu: int) -> np.dtype:
    ints = [(name, "<i4") for name in (*OUTPUT_FIELDS, "iterations")] + [("ticks", "<u4")]
    reals = [("u", real, nu), ("u_tilde", real, nu), ("target", real, 2), ("center", real, 2)]
    return np.dtype([*ints, *reals, ("radius", real), ("setpoint", real, len(SETPOINT_FIELDS))])


def read_agent_output(path: Path, single: bool) -> AgentReplay:
    """Parse ``agent_replay``'s output file (of any design: it names its ``UAVMPC_NU``)."""
    raw, real = path.read_bytes(), _real(single)
    head = np.frombuffer(raw[:32], "<i4")
    if head[0] != MAGIC or head[1] != VERSION or head[3] != real.itemsize or head[5] < 1:
        raise McuError(f"{path}: not an agent_replay output with {real.itemsize}-byte reals")
    rec_t = _output_type(real, int(head[5]))
    n = int(head[2])
    end = 32 + n * rec_t.itemsize
    if len(raw) != end + 16:
        raise McuError(f"{path}: {len(raw)} bytes, expected {end + 16}")
    trailer = np.frombuffer(raw[end:], "<i4")
    return AgentReplay(np.frombuffer(raw[32:end], rec_t), int(head[4]), *map(int, trailer[:2]))


def run_agent(prog: Build, smp: AgentSamples, timeout: float = 120.0) -> AgentReplay:
    """Replay ``smp`` with an ``agent_replay`` build (``uavmpc.mcu.build(...,
    program="agent_replay")``) of the samples' tree (``build(..., src=smp.tree)``), under
    QEMU for an MCU.

    Raises
    ------
    McuError
        If ``prog`` was built from a tree of another design, or the replay failed.
    """
    if prog.src is not None and design_digest(prog.src) != design_digest(smp.tree):
        raise McuError(
            f"the samples are of the design of {smp.tree}, but {prog.program.name} was built "
            f"from {prog.src}: build(..., src=samples.tree)"
        )
    single = prog.target.single
    with tempfile.TemporaryDirectory(prefix="uavmpc-agent-") as tmp:
        work = Path(tmp)
        write_agent_input(work / "agent.in", smp, single)
        execute(prog, work, "agent", timeout)
        return read_agent_output(work / "agent.out", single)
