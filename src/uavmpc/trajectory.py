"""What a run produces: the :class:`Trajectory`, its :class:`Event` log and
:class:`RecordedInstances`, and the run directory written by :meth:`Trajectory.save`
(``trajectory.npz``, ``summary.json``) and read back by :meth:`SavedRun.load`.

A data module: the simulator (``uavmpc.sim``) makes trajectories, the metrics
(``uavmpc.sim.metrics``) and the figures (``uavmpc.plots``) read them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uavmpc.agent.settings import MODE_NAMES
from uavmpc.geometry import Workspace

if TYPE_CHECKING:
    from uavmpc.model import QuadrotorParams
    from uavmpc.scenarios import Scenario

EVENT_KINDS = ("join", "fault", "mode", "enter_w", "exit_w", "qp_failure", "lp_failure")


@dataclass(frozen=True)
class Event:
    """An entry of the event log.

    Attributes
    ----------
    time : float
        Sample time [s].
    agent : int
        Agent index (0-based, as in the arrays).
    kind : str
        One of ``EVENT_KINDS``.
    detail : str
        Human-readable detail (e.g. ``"DEPLOY -> AVOID"``).
    """

    time: float
    agent: int
    kind: str
    detail: str

    def to_dict(self) -> dict:
        """JSON form, with the paper's 1-based agent number."""
        return {
            "time": self.time,
            "agent": self.agent + 1,
            "kind": self.kind,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class RecordedInstances:
    """Every QP (23) and Chebyshev LP (21) a run solved, in order, to replay them (e.g. in
    ``bench/``) with the generated solvers or others (``MpcSolver.qp_data``).

    Attributes
    ----------
    qp_params : (M, nparams) array
        Parameter vectors of the generated QP, as written by ``MpcSolver.fill``.
    qp_agent, qp_step : (M,) int arrays
        Agent (0-based) and sample index of each QP; an agent's QPs come in time order.
    qp_mode : (M,) int array
        ``Mode`` of the agent.
    qp_effectiveness : (M, 4) array
        Rotor effectiveness the QP was built for.
    lp_H, lp_theta, lp_nfaces : arrays (L, max_faces, 2), (L, max_faces), (L,)
        The cells whose Chebyshev centers were computed (padded as in ``Tessellation``).
    """

    qp_params: np.ndarray
    qp_agent: np.ndarray
    qp_step: np.ndarray
    qp_mode: np.ndarray
    qp_effectiveness: np.ndarray
    lp_H: np.ndarray
    lp_theta: np.ndarray
    lp_nfaces: np.ndarray


@dataclass(frozen=True, eq=False)
class Samples:
    """The sampled arrays of a run, T samples of N agents (rows of absent agents are NaN):
    what a :class:`Trajectory` holds and a :class:`SavedRun` reads back.

    Attributes
    ----------
    t : (T,) array
        Sample times ``k Ts``.
    x : (T, N, 12) array
        Absolute states ``[x y z phi theta psi vx vy vz wx wy wz]``.
    u : (T, N, 4) array
        Absolute rotor inputs applied from ``t[k]`` to ``t[k+1]``.
    u_bar : (T, N, 4) array
        Hover input in effect (``m g / (4 K eta)``, changes for a faulty agent).
    target : (T, N, 2) array
        Position of each agent's QP objective.
    cell_center : (T, N, 2) array
        Chebyshev center of the agent's cell; NaN when it owns no cell.
    mode : (T, N) int8 array
        ``Mode`` values (indices into ``MODE_NAMES``); -1 while absent.
    active : (T, N) bool array
        Agent present.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_bar: np.ndarray
    target: np.ndarray
    cell_center: np.ndarray
    mode: np.ndarray
    active: np.ndarray

    @property
    def n_agents(self) -> int:
        return self.x.shape[1]

    @property
    def positions(self) -> np.ndarray:
        """(T, N, 2) horizontal positions."""
        return self.x[..., :2]

    @property
    def u_tilde(self) -> np.ndarray:
        """(T, N, 4) rotor input deviations ``u - u_bar``."""
        return self.u - self.u_bar

    def arrays(self) -> dict[str, np.ndarray]:
        """The sampled arrays by name (``trajectory.npz`` holds them)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(Samples)}


@dataclass(frozen=True)
class Trajectory(Samples):
    """The result of a run: the sampled arrays of :class:`Samples`, the event log and the
    solver statistics.

    Attributes
    ----------
    scenario : Scenario
    params : QuadrotorParams
        Model of the plant and of the generated solver.
    input_bound : (nu,) array
        Nominal bound on each input's ``|u_tilde|`` of the generated solver
        (``MpcDesign.input_bounds``).
    hover : (nu,) array
        The healthy hover input (``MpcDesign.hover_input()``).
    state_bounds : (6,) array
        Bounds on phi, theta, psi, vx, vy, vz (16)-(17).
    t, x, u, u_bar, target, cell_center, mode, active : arrays
        As in :class:`Samples`.
    events : tuple of Event
    qp_times, lp_times : arrays
        Seconds per QP solve (the C solver's timer) and per LP solve (wall time around the
        ctypes call: the LP reports no timer).
    qp_failures : (N,) int array
        QP solves that did not return OPTIMAL.
    fallbacks : (N, 2) int array
        Steps applying the shifted plan / hovering (``Fallback``).
    slack_counts : (N, 3) int array
        Solves that relaxed each soft constraint (``SLACK_NAMES``).
    lp_failures : int
    closest : (float, float, (int, int))
        Closest approach of two present agents over the run, checked at every RK4 sub-step
        and sample: distance [m], time [s] and the pair (0-based).
    peak : (N, 12) array
        Largest ``|x|`` of each agent over the RK4 sub-steps, i.e. between the samples too.
    phase_times : dict
        Wall seconds spent in each part of the loop: ``events_modes``, ``geometry``,
        ``lp``, ``qp``, ``integrate``; with the onboard C agents, ``agents`` is the time
        inside their two calls per sample (cells, LPs, QPs: ``lp`` is part of it) and
        ``qp`` the harness's time around them.
    wall_time : float
        Wall seconds of the whole run.
    recorded : RecordedInstances or None
        The solved instances, with ``simulate(..., record=True)``.
    realism : RealismRecord or None
        What the scenario's realism options did (measurements, rotor inputs, wind, the
        positions each agent used); None when they are all off.
    """

    scenario: Scenario
    params: QuadrotorParams
    input_bound: np.ndarray
    hover: np.ndarray
    state_bounds: np.ndarray
    events: tuple[Event, ...]
    qp_times: np.ndarray
    lp_times: np.ndarray
    qp_failures: np.ndarray
    fallbacks: np.ndarray
    slack_counts: np.ndarray
    lp_failures: int
    closest: tuple[float, float, tuple[int, int]]
    peak: np.ndarray
    phase_times: dict[str, float] = field(default_factory=dict)
    wall_time: float = 0.0
    recorded: RecordedInstances | None = None
    realism: RealismRecord | None = None

    @property
    def u_limit(self) -> np.ndarray:
        """(T, N, nu) bound on ``|u_tilde|`` in effect: ``input_bound / eta`` (``eta``: the
        input's effectiveness, the healthy hover input over ``u_bar``; 1 where that is 0)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(self.hover != 0, self.u_bar / self.hover, 1.0)
        return self.input_bound * ratio

    def save(self, run_dir: str | Path, summary: dict) -> tuple[Path, Path]:
        """Write ``trajectory.npz`` and ``summary.json`` (``summary``, e.g.
        :func:`uavmpc.sim.metrics.summarize` of this trajectory) into ``run_dir`` (created);
        :meth:`SavedRun.load` reads them back."""
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        npz = run_dir / "trajectory.npz"
        np.savez_compressed(
            npz,
            **self.arrays(),
            mode_names=np.array(MODE_NAMES),
            workspace=self.scenario.workspace_at(float(self.t[-1])).vertices,  # final W
            workspace_start=self.scenario.workspace.vertices,
            safety_distance=np.float64(self.scenario.safety_distance),
        )
        path = run_dir / "summary.json"
        path.write_text(json.dumps(json_safe(summary), indent=2) + "\n")
        return npz, path


@dataclass(frozen=True)
class RealismRecord:
    """What the realism options did during a run (``Trajectory.realism``); None for an
    option that was off. Arrays are sampled like the trajectory's (T samples, N agents).

    Attributes
    ----------
    measured : (T, N, 12) array or None
        The states each agent measured (sensor noise).
    rotor : (T, N, 4) array or None
        The applied rotor inputs at the samples (rotor lag or wind: the disturbed plant).
    wind : (T, N, 2) array or None
        The wind acceleration held from ``t[k]`` to ``t[k+1]``.
    seen : (T, N, N, 2) array or None
        ``seen[k, r, s]``: the position of agent s in receiver r's tessellation at sample k
        (its own for s = r), NaN if s was not in it (delay or loss).
    attempted, delivered : (T, N, N) bool arrays or None
        Broadcasts of s that reached / were received by r at sample k.
    """

    measured: np.ndarray | None = None
    rotor: np.ndarray | None = None
    wind: np.ndarray | None = None
    seen: np.ndarray | None = None
    attempted: np.ndarray | None = None
    delivered: np.ndarray | None = None

    @property
    def loss_rate(self) -> float:
        """Fraction of the broadcasts that reached a receiver and were lost (NaN if none)."""
        if self.attempted is None or not self.attempted.any():
            return float("nan")
        return 1.0 - float(self.delivered.sum()) / float(self.attempted.sum())


def json_safe(value: Any) -> Any:
    """NaN and infinities become null (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


# --- reading a run directory back ---------------------------------------------------
SAVED_ARRAYS = {  # name -> shape after the time axis; "N" is the number of agents
    "t": (),
    "x": ("N", 12),
    "u": ("N", 4),
    "u_bar": ("N", 4),
    "target": ("N", 2),
    "cell_center": ("N", 2),
    "mode": ("N",),
    "active": ("N",),
}


@dataclass(frozen=True, eq=False)
class SavedRun(Samples):
    """One simulator run as :meth:`Trajectory.save` wrote it to a run directory (what the
    figures and the animation of ``uavmpc.plots`` draw).

    Attributes
    ----------
    run_dir : Path
    scenario : str
        ``summary.json["scenario"]["name"]``.
    t, x, u, u_bar, target, cell_center, mode, active : arrays
        As in :class:`Samples`; ``mode`` indexes ``mode_names``.
    mode_names : tuple of str
    workspace : Workspace
        W at the end of the run (the final cells lie in it).
    safety_distance : float
    corridor : float or None
        Half-width of the corridors around the outgoing agents' paths with the ``"regions"``
        avoidance (``uavmpc.agent.regions``); None with the barycenter rule.
    workspace_start : Workspace or None
        W at t = 0 when it differs from ``workspace`` (a time-varying W), else None.
    """

    run_dir: Path
    scenario: str
    mode_names: tuple[str, ...]
    workspace: Workspace
    safety_distance: float
    corridor: float | None = None
    workspace_start: Workspace | None = None

    @classmethod
    def load(cls, run_dir: Path | str) -> SavedRun:
        """Read ``trajectory.npz`` and ``summary.json`` of ``run_dir``.

        Raises
        ------
        FileNotFoundError
            A file is missing (the message names it).
        ValueError
            A file is corrupt, or an array is missing or has the wrong shape (the message
            names the file).
        """
        run_dir = Path(run_dir)
        npz = run_dir / "trajectory.npz"
        a = _read_npz(npz)
        try:
            workspace = Workspace.from_vertices(a["workspace"])
            start = a.get("workspace_start")
            moved = start is not None and not np.array_equal(start, a["workspace"])
            workspace_start = Workspace.from_vertices(start) if moved else None
        except ValueError as exc:
            raise ValueError(f"{npz}: bad 'workspace': {exc}") from exc
        scenario = _read_scenario(run_dir / "summary.json")
        controller = scenario.get("controller", {})
        regions = controller.get("avoidance") == "regions"
        return cls(
            run_dir=run_dir,
            scenario=str(scenario["name"]),
            **{name: a[name] for name in SAVED_ARRAYS},
            mode_names=tuple(str(s).upper() for s in a["mode_names"]),
            workspace=workspace,
            safety_distance=float(a["safety_distance"]),
            corridor=float(controller["corridor"]) if regions else None,
            workspace_start=workspace_start,
        )

    def in_mode(self, name: str) -> np.ndarray:
        """(T, N) mask of the present agents in mode ``name`` (all False if unknown)."""
        if name not in self.mode_names:
            return np.zeros_like(self.active)
        return self.active & (self.mode == self.mode_names.index(name))

    def agents_in_mode(self, name: str) -> np.ndarray:
        """Agents ever in mode ``name``, by the time they first enter it."""
        mask = self.in_mode(name)
        agents = np.flatnonzero(mask.any(axis=0))
        return agents[np.argsort(mask[:, agents].argmax(axis=0), kind="stable")]

    def mode_changes(self, agent: int) -> list[tuple[int, str]]:
        """Samples ``k`` where ``agent`` enters a new mode, with the mode's name."""
        m, on = self.mode[:, agent], self.active[:, agent]
        ks = np.flatnonzero(on[1:] & on[:-1] & (m[1:] != m[:-1])) + 1
        return [(int(k), self.mode_names[m[k]]) for k in ks]


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a run directory needs trajectory.npz)")
    try:
        with path.open("rb") as f, np.load(f, allow_pickle=False) as npz:  # f: closed on error
            arrays = {name: npz[name] for name in npz.files}
    except (OSError, ValueError, EOFError, AttributeError, zipfile.BadZipFile, zlib.error) as e:
        # a file that is not an .npz archive comes back as an array, without __enter__
        raise ValueError(f"{path}: not a readable .npz archive ({e})") from e
    missing = sorted({*SAVED_ARRAYS, "mode_names", "workspace", "safety_distance"} - set(arrays))
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    T = arrays["t"].shape[0] if arrays["t"].ndim == 1 else -1
    N = arrays["x"].shape[1] if arrays["x"].ndim == 3 else -1
    for name, tail in SAVED_ARRAYS.items():
        want = (T, *(N if d == "N" else d for d in tail))
        if arrays[name].shape != want or T < 1:
            raise ValueError(f"{path}: '{name}' has shape {arrays[name].shape}, expected {want}")
    arrays["active"] = arrays["active"].astype(bool)
    K = len(arrays["mode_names"])
    mode = arrays["mode"][arrays["active"]]
    if np.any((mode < 0) | (mode >= K)):
        raise ValueError(f"{path}: 'mode' of a present agent is not an index of 'mode_names'")
    return arrays


def _read_scenario(path: Path) -> dict:
    """The ``scenario`` table of a run summary (it has a ``name``)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (a run directory needs summary.json)")
    try:
        scenario = json.loads(path.read_text())["scenario"]
        return {**scenario, "name": str(scenario["name"])}
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a run summary with scenario.name ({exc!r})") from exc
