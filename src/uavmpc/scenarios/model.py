"""A :class:`Scenario`: everything a run depends on, checked when it is made, and its
TOML / dict form (:meth:`Scenario.to_dict`, :meth:`Scenario.from_dict`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from uavmpc.agent.settings import ENTER_TOL, SETTING_RULES, ControllerSettings
from uavmpc.airframe import DEFAULT_AIRFRAME, Airframe, builtin_airframe
from uavmpc.design import MpcDesign
from uavmpc.geometry import Workspace, WorkspaceSchedule, is_finite_real
from uavmpc.model import MIN_EFFECTIVENESS
from uavmpc.realism import Realism
from uavmpc.scenarios.limits import design_for, generated_settings, max_workspace_edges
from uavmpc.scenarios.reader import _SETTING_KEYS, _STRING_SETTINGS, Reader, read_toml
from uavmpc.scenarios.specs import (
    DEFAULT_SAFETY_DISTANCE,
    DEFAULT_SEED,
    FAULT_KINDS,
    AgentSpec,
    FaultSpec,
    PlantSpec,
    ScenarioError,
    is_index,
)


@dataclass(frozen=True)
class Scenario:
    """Everything a run depends on.

    Attributes
    ----------
    name : str
    workspace : Workspace
        W, or W(0) when ``workspace_schedule`` is given.
    agents : tuple of AgentSpec
    duration : float
        Simulated time [s].
    faults : tuple of FaultSpec
    seed : int
        Seed of the random starts (recorded even when every start is explicit).
    lam, w, kappa, exit_radius, corridor, side_margin : float
        Controller settings (:class:`~uavmpc.agent.controller.ControllerSettings`).
    neighbour_timeout, prediction_limit, hold_time, gate : float
        How the agents take bad data and silent neighbours (``ControllerSettings``).
    avoidance : str
        ``"barycenter"`` (IV-B) or ``"regions"`` (``ControllerSettings.avoidance``).
    joining : str
        ``"direct"`` (IV-C) or ``"cells"`` (``ControllerSettings.joining``).
    design : str
        ``"paper"`` or ``"flight"`` (``ControllerSettings.design``).
    safety_distance : float
        Minimum allowed distance between two agents [m] (success criterion).
    substeps : int
        RK4 steps per sampling period.
    workspace_schedule : WorkspaceSchedule or None
        A time-varying W (``workspace`` must then be its ``at(0.0)``); None: W is constant.
    realism : Realism
        Rotor lag, sensor noise, delayed and lost broadcasts, wind (``uavmpc.realism``);
        the default switches all off.
    altitude : tuple of (time, z) pairs
        Flight altitude of every agent from each time on [s, m] (the objective's z in
        (23); the climb stays within the vz bound of X); empty: ``z_bar`` throughout.
    airframe : Airframe
        The quadrotors (``uavmpc.airframe``), whose generated solvers the agents run
        (:attr:`mpc_design`); default the Qball-X4.
    plant : PlantSpec
        The simulated vehicle: its engine and where it differs from ``airframe``.
    """

    name: str
    workspace: Workspace
    agents: tuple[AgentSpec, ...]
    duration: float
    faults: tuple[FaultSpec, ...] = ()
    seed: int = DEFAULT_SEED
    lam: float = ControllerSettings.lam
    w: float = ControllerSettings.w
    kappa: float = ControllerSettings.kappa
    exit_radius: float = ControllerSettings.exit_radius
    avoidance: str = ControllerSettings.avoidance
    corridor: float = ControllerSettings.corridor
    joining: str = ControllerSettings.joining
    design: str = ControllerSettings.design
    side_margin: float = ControllerSettings.side_margin
    neighbour_timeout: float = ControllerSettings.neighbour_timeout
    prediction_limit: float = ControllerSettings.prediction_limit
    hold_time: float = ControllerSettings.hold_time
    gate: float = ControllerSettings.gate
    safety_distance: float = DEFAULT_SAFETY_DISTANCE
    substeps: int = 10
    workspace_schedule: WorkspaceSchedule | None = None
    realism: Realism = Realism()
    altitude: tuple[tuple[float, float], ...] = ()
    airframe: Airframe = field(default_factory=lambda: _DEFAULT)
    plant: PlantSpec = PlantSpec()

    def __post_init__(self) -> None:
        src = f"scenario {self.name!r}"
        _check_values(self, src)
        _check_altitude(self, src)
        _check_plant(self, src)
        if not isinstance(self.realism, Realism):
            raise ScenarioError(
                src, "realism", f"got {type(self.realism).__name__}; allowed: a Realism"
            )
        if self.workspace_schedule is not None:
            W0 = self.workspace_schedule.at(0.0)
            if not all(
                np.array_equal(getattr(self.workspace, k), getattr(W0, k))
                for k in ("H", "theta", "vertices")
            ):
                raise ScenarioError(
                    src, "workspace", "differs from W(0); allowed: workspace_schedule.at(0.0)"
                )
        for name, (ok, allowed) in SETTING_RULES.items():
            value = getattr(self, name)
            if not ok(value):
                raise ScenarioError(src, f"controller.{name}", f"got {value!r}; allowed: {allowed}")
        if not self.agents:
            raise ScenarioError(src, "agents", "none given; allowed: at least one agent")
        if not self.duration > 0:
            raise ScenarioError(src, "duration", f"got {self.duration!r}; allowed: > 0")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise ScenarioError(
                src, "controller.substeps", f"got {self.substeps!r}; allowed: an integer >= 1"
            )
        if not self.safety_distance > 0:
            raise ScenarioError(
                src, "controller.safety_distance", f"got {self.safety_distance!r}; allowed: > 0"
            )
        for k, a in enumerate(self.agents):
            if not 0 <= a.join_time < self.duration:
                raise ScenarioError(
                    src,
                    f"agents[{k + 1}].join_time",
                    f"got {a.join_time!r}; allowed: [0, duration)",
                )
        for k, f in enumerate(self.faults):
            self._check_fault(src, f"faults[{k + 1}]", f)

    def _check_fault(self, src: str, key: str, f: FaultSpec) -> None:
        if not 0 <= f.agent < len(self.agents):
            raise ScenarioError(
                src, f"{key}.agent", f"got {f.agent + 1}; allowed: 1..{len(self.agents)}"
            )
        if not self.agents[f.agent].join_time <= f.time < self.duration:
            raise ScenarioError(
                src, f"{key}.time", f"got {f.time!r}; allowed: [the agent's join_time, duration)"
            )
        if f.kind == "lost_link" and not f.duration > 0:
            raise ScenarioError(
                src, f"{key}.duration", f"got {f.duration!r}; allowed: a number of seconds > 0"
            )
        if f.kind == "rotor":
            self._check_rotor_fault(src, key, f)

    def _check_rotor_fault(self, src: str, key: str, f: FaultSpec) -> None:
        if not 0 <= f.rotor < 4:
            raise ScenarioError(src, f"{key}.rotor", f"got {f.rotor + 1}; allowed: 1..4")
        if not MIN_EFFECTIVENESS <= f.effectiveness < 1:
            raise ScenarioError(
                src,
                f"{key}.effectiveness",
                f"got {f.effectiveness!r}; allowed: [{MIN_EFFECTIVENESS}, 1)",
            )
        W = self.workspace
        if self.workspace_schedule is not None:
            W = self.workspace_schedule.envelope(f.time)
        if not _outside(W, f.exit_target):
            raise ScenarioError(
                src,
                f"{key}.exit_target",
                f"got {list(f.exit_target)}; allowed: a point outside W (with a 'current' "
                "coordinate, the other one must be outside W's extent along its axis)"
                + ("" if W is self.workspace else ", at every time from the fault on"),
            )

    @cached_property
    def mpc_design(self) -> MpcDesign:
        """The generated design the agents run: the packaged tree's design (its limits, Ts
        and horizon) for the scenario's airframe."""
        return design_for(self.design, self.airframe)

    @cached_property
    def plant_airframe(self) -> Airframe:
        """The airframe of the simulated vehicle (the truth)."""
        return self.plant.truth(self.airframe)

    @cached_property
    def plant_realism(self) -> Realism:
        """The realism the plant flies: ``realism``, with the rotor lag of the ``[plant]``'s
        ``motor_time_constant`` where it sets one."""
        if "motor_time_constant" not in dict(self.plant.changes):
            return self.realism
        return dataclasses.replace(self.realism, rotor_tau=self.plant_airframe.motor_time_constant)

    @property
    def plant_substeps(self) -> int:
        """RK4 sub-steps per sampling period: the ``[plant]``'s, else ``substeps``, and more
        where the builtin plant's rotor lag needs them (``Realism.plant_substeps``)."""
        base = self.substeps if self.plant.substeps is None else self.plant.substeps
        return self.plant_realism.plant_substeps(self.mpc_design.params.Ts, base)

    @property
    def plant_motor_lag(self) -> float:
        """The simulated rotors' time constant [s] (0: they follow their command at once)."""
        if self.plant.simulates_rotors:
            return self.plant_airframe.motor_time_constant
        return self.plant_realism.rotor_tau if self.plant_realism.rotor_lag else 0.0

    @cached_property  # made once: its checks cost a run's set-up more than a sample
    def controller_settings(self) -> ControllerSettings:
        return ControllerSettings(
            self.lam,
            self.w,
            self.kappa,
            self.exit_radius,
            self.avoidance,
            self.corridor,
            self.joining,
            self.design,
            self.side_margin,
            self.neighbour_timeout,
            self.prediction_limit,
            self.hold_time,
            self.gate,
        )

    @property
    def joining_agents(self) -> tuple[int, ...]:
        """The agents that appear outside W (IV-C's joining agents, INCOMING from the start),
        by the simulator's rule: farther out than ``ENTER_TOL`` from W at their join time."""
        return tuple(
            i
            for i, a in enumerate(self.agents)
            if not bool(self.workspace_at(a.join_time).contains(a.position, ENTER_TOL))
        )

    def altitude_at(self, t: float) -> float | None:
        """The flight altitude in effect at ``t`` [m]; None: ``z_bar``."""
        z = None
        for start, value in self.altitude:
            if start <= t + 1e-9:
                z = value
        return z

    def workspace_at(self, t: float) -> Workspace:
        """W at time ``t`` [s]; the same object as long as W does not change."""
        if self.workspace_schedule is None:
            return self.workspace
        return self.workspace_schedule.at(t)

    def to_dict(self) -> dict[str, Any]:
        """The TOML schema (1-based numbers), which :meth:`from_dict` reads back.

        It also records the generated solver's Ts, horizon and weights, so that reading it
        back with another generated solver fails with a message naming ``uavmpc-codegen``.
        """
        return (
            {
                "name": self.name,
                "duration": self.duration,
                "seed": self.seed,
                "workspace": _workspace_dict(self.workspace, self.workspace_schedule),
                "agents": [
                    {
                        "position": list(a.position),
                        "velocity": list(a.velocity),
                        "join_time": a.join_time,
                    }
                    for a in self.agents
                ],
                "faults": [_fault_dict(f) for f in self.faults],
                "controller": {
                    **{k: getattr(self, k) for k in _SETTING_KEYS},
                    **generated_settings(self.design),
                },
            }
            | ({"realism": self.realism.to_dict()} if self.realism.enabled else {})
            | ({"altitude": [list(step) for step in self.altitude]} if self.altitude else {})
            | ({} if self.airframe == _DEFAULT else {"airframe": self.airframe.to_dict()})
            | ({} if self.plant.default else {"plant": self.plant.to_dict()})
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "<dict>") -> Scenario:
        """Read the TOML schema (module docstring); errors name ``source``."""
        return Reader(source).scenario(data, cls)

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Read a user scenario; a wrong key or value raises :class:`ScenarioError`."""
        return cls.from_dict(read_toml(Path(path)), source=str(path))

    def with_overrides(
        self,
        *,
        duration: float | None = None,
        lam: float | None = None,
        design: str | None = None,
        airframe: Airframe | None = None,
        plant: PlantSpec | None = None,
    ) -> Scenario:
        """A copy with a new duration, lambda, controller design, airframe and/or plant (the
        run-time overridable settings)."""
        pairs = (("duration", duration), ("lam", lam), ("design", design))
        pairs += (("airframe", airframe), ("plant", plant))
        return dataclasses.replace(self, **{k: v for k, v in pairs if v is not None})


_DEFAULT = builtin_airframe(DEFAULT_AIRFRAME)


def _workspace_dict(W: Workspace, schedule: WorkspaceSchedule | None) -> dict[str, Any]:
    if schedule is None:
        return {"vertices": W.vertices.tolist()}
    frames = [{"time": t, "vertices": Wk.vertices.tolist()} for t, Wk in schedule.keyframes]
    return {"keyframes": frames}


def _check_plant(sc: Scenario, src: str) -> None:
    """RotorPy's vehicle has its own rotors and wind: the builtin plant's realism lag and
    wind acceleration do not apply to it."""
    if not isinstance(sc.plant, PlantSpec) or not isinstance(sc.airframe, Airframe):
        raise ScenarioError(src, "plant", "allowed: a PlantSpec and an Airframe")
    if sc.plant.engine != "rotorpy":
        return
    r = sc.realism
    own = {"rotor_tau": r.rotor_tau, "wind_mean": any(r.wind_mean), "wind_gust": r.wind_gust}
    for key, value in own.items():
        if value:
            raise ScenarioError(
                src, f"realism.{key}", "RotorPy's vehicle has its own rotors (the airframe's "
                "motor_time_constant) and wind ([plant] wind_mean, wind_sigma): with "
                "engine = \"rotorpy\" set it to 0"
            )  # fmt: skip


def _check_altitude(sc: Scenario, src: str) -> None:
    steps = sc.altitude
    ok = isinstance(steps, tuple) and all(
        isinstance(p, tuple) and len(p) == 2 and all(is_finite_real(v) for v in p) for p in steps
    )
    times = [p[0] for p in steps] if ok else []
    if not ok or any(not 0 <= t < sc.duration for t in times) or times != sorted(set(times)):
        raise ScenarioError(
            src,
            "altitude",
            f"got {steps!r}; allowed: (time, z) pairs with increasing times in [0, duration)",
        )
    if any(z <= 0 for _, z in steps):
        raise ScenarioError(src, "altitude", f"got {steps!r}; allowed: altitudes z > 0 [m]")


def _check_values(sc: Scenario, src: str) -> None:
    """The types and finiteness of a :class:`Scenario`'s fields (the dataclasses do not
    check them; the TOML reader does), before the range checks of ``__post_init__``."""
    if not isinstance(sc.workspace, Workspace):
        raise ScenarioError(
            src, "workspace", f"got {type(sc.workspace).__name__}; allowed: a Workspace"
        )
    edges, limit = len(sc.workspace.theta), max_workspace_edges()
    if edges > limit:
        raise ScenarioError(
            src,
            "workspace",
            f"W has {edges} edges but the generated solver allows at most {limit}; run "
            f"`uavmpc-codegen --max-workspace-edges {edges}` first",
        )
    if not is_finite_real(sc.duration):
        raise ScenarioError(src, "duration", f"got {sc.duration!r}; allowed: a finite number > 0")
    if not (is_index(sc.seed) and sc.seed >= 0):
        raise ScenarioError(src, "seed", f"got {sc.seed!r}; allowed: an integer >= 0")
    rules = {n: allowed for n, (_, allowed) in SETTING_RULES.items() if n not in _STRING_SETTINGS}
    rules["safety_distance"] = "a finite number > 0"
    for name, allowed in rules.items():
        if not is_finite_real(getattr(sc, name)):
            raise ScenarioError(
                src, f"controller.{name}", f"got {getattr(sc, name)!r}; allowed: {allowed}"
            )
    if isinstance(sc.substeps, bool):
        raise ScenarioError(
            src, "controller.substeps", f"got {sc.substeps!r}; allowed: an integer >= 1"
        )
    pair = "(x, y), two finite numbers"
    for k, a in enumerate(sc.agents):
        key = f"agents[{k + 1}]"
        if not isinstance(a, AgentSpec):
            raise ScenarioError(src, key, f"got {type(a).__name__}; allowed: an AgentSpec")
        for name in ("position", "velocity"):
            v = getattr(a, name)
            ok = isinstance(v, tuple | list | np.ndarray) and np.ndim(v) == 1 and len(v) == 2
            if not (ok and all(map(is_finite_real, v))):
                raise ScenarioError(src, f"{key}.{name}", f"got {v!r}; allowed: {pair}")
        if not is_finite_real(a.join_time):
            raise ScenarioError(
                src, f"{key}.join_time", f"got {a.join_time!r}; allowed: [0, duration)"
            )
    for k, f in enumerate(sc.faults):
        key = f"faults[{k + 1}]"
        if not isinstance(f, FaultSpec):
            raise ScenarioError(src, key, f"got {type(f).__name__}; allowed: a FaultSpec")
        if f.kind not in FAULT_KINDS:
            allowed = ", ".join(map(repr, FAULT_KINDS))
            raise ScenarioError(src, f"{key}.kind", f"got {f.kind!r}; allowed: {allowed}")
        checks = [
            ("agent", is_index, "an agent index"),
            ("time", is_finite_real, "a finite number >= 0"),
        ]
        if f.kind == "rotor":
            checks += [("rotor", is_index, "a rotor index 0..3")]
            checks += [("effectiveness", is_finite_real, f"[{MIN_EFFECTIVENESS}, 1)")]
        if f.kind == "lost_link":
            checks += [("duration", is_finite_real, "a number of seconds > 0")]
        for name, ok, allowed in checks:
            if not ok(getattr(f, name)):
                raise ScenarioError(
                    src, f"{key}.{name}", f"got {getattr(f, name)!r}; allowed: {allowed}"
                )
        if f.kind != "rotor":
            continue
        t = f.exit_target
        ok = isinstance(t, tuple | list) and len(t) == 2
        if not (ok and all(c is None or is_finite_real(c) for c in t) and list(t).count(None) < 2):
            raise ScenarioError(
                src,
                f"{key}.exit_target",
                f"got {t!r}; allowed: (x, y), finite numbers, at most one None ('current')",
            )


def _fault_dict(f: FaultSpec) -> dict[str, Any]:
    """A fault's ``[[faults]]`` table (1-based numbers; ``kind`` only where not "rotor")."""
    if f.kind == "silent":
        return {"kind": f.kind, "agent": f.agent + 1, "time": f.time}
    if f.kind == "lost_link":
        return {"kind": f.kind, "agent": f.agent + 1, "time": f.time, "duration": f.duration}
    return {
        "agent": f.agent + 1,
        "rotor": f.rotor + 1,
        "effectiveness": f.effectiveness,
        "time": f.time,
        "exit_target": ["current" if c is None else c for c in f.exit_target],
    }


def _outside(W: Workspace, target: tuple[float | None, float | None]) -> bool:
    lo, hi = W.vertices.min(axis=0), W.vertices.max(axis=0)
    if None in target:
        axis = 0 if target[1] is None else 1
        return not lo[axis] <= target[axis] <= hi[axis]
    return not bool(W.contains(np.asarray(target, dtype=float), tol=0.0))
