"""The TOML / dict schema of a scenario (the package docstring shows it): a reader that
checks every key and value and names the offending one (:class:`ScenarioError`)."""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from uavmpc.agent.settings import DESIGNS
from uavmpc.airframe import (
    AIRFRAME_FIELDS,
    DEFAULT_AIRFRAME,
    Airframe,
    AirframeError,
    airframe_from_dict,
    load_airframe,
)
from uavmpc.geometry import Workspace, WorkspaceSchedule
from uavmpc.realism import REALISM_RULES, ROTOR_TAU, Realism
from uavmpc.scenarios.limits import check_generated, max_workspace_edges
from uavmpc.scenarios.specs import (
    DEFAULT_SEED,
    PLANT_ENGINES,
    AgentSpec,
    FaultSpec,
    PlantSpec,
    ScenarioError,
    random_positions,
)


def read_toml(path: Path) -> dict[str, Any]:
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ScenarioError(str(path), "(file)", f"cannot read it: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise ScenarioError(
            str(path), "(file)", f"not UTF-8 text (byte {err.start}); a TOML file is UTF-8"
        ) from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(str(path), "(syntax)", f"not valid TOML: {err}") from None
    data.setdefault("name", path.stem)
    return data


# --- the TOML / dict schema ----------------------------------------------------------------
_TOP_KEYS = ("name", "duration", "seed", "workspace", "random_agents", "agents", "faults")
_TOP_KEYS += ("controller", "realism", "altitude", "airframe", "plant")
_WORKSPACE_KEYS = ("vertices", "H", "theta", "keyframes")
_KEYFRAME_KEYS = ("time", "vertices", "H", "theta")
_RANDOM_KEYS = ("count", "min_separation", "margin")
_AGENT_KEYS = ("position", "velocity", "join_time")
_FAULT_KEYS = ("kind", "agent", "rotor", "effectiveness", "time", "exit_target", "duration")
#: the keys each kind of fault takes (``FaultSpec``)
_KIND_KEYS = {
    "rotor": ("kind", "agent", "rotor", "effectiveness", "time", "exit_target"),
    "silent": ("kind", "agent", "time"),
    "lost_link": ("kind", "agent", "time", "duration"),
}
_SETTING_KEYS = ("lam", "w", "kappa", "exit_radius", "avoidance", "corridor", "joining")
_SETTING_KEYS += ("design", "side_margin", "safety_distance", "substeps")
_SETTING_KEYS += ("neighbour_timeout", "prediction_limit", "hold_time", "gate")
_STRING_SETTINGS = ("avoidance", "joining", "design")
_REALISM_KEYS = tuple(REALISM_RULES)
#: ``aero`` switches RotorPy's aerodynamics on (the coefficients are the airframe's)
_PLANT_SETTINGS = ("engine", "aero", "wind_mean", "wind_sigma", "substeps")
#: the truth's fields: not the belief's identified loop or an autopilot's command curve
_BELIEF_ONLY = ("aero", "name", "source", "attitude_loop", "thrust_curve")
_PLANT_CHANGES = tuple(k for k in AIRFRAME_FIELDS if k not in _BELIEF_ONLY)
_PLANT_KEYS = _PLANT_SETTINGS + _PLANT_CHANGES
#: Settings baked into the generated solver: allowed only with the generated value.
_GENERATED_KEYS = ("ts", "horizon", "q_diag", "r1", "r2")
_REQUIRED = object()


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


class Reader:
    """Checks the schema of a scenario dict and names the offending key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> None:
        raise ScenarioError(self.source, key, problem)

    def table(self, value: Any, path: str, allowed: tuple[str, ...]) -> dict[str, Any]:
        if not isinstance(value, dict):
            self.fail(path or "(top level)", f"must be a table with keys {', '.join(allowed)}")
        for k in value:
            if k not in allowed:
                self.fail(_join(path, k), f"unknown key; allowed: {', '.join(allowed)}")
        return value

    def get(self, d: dict, key: str, path: str, read, default: Any = _REQUIRED) -> Any:
        full = _join(path, key)
        if key not in d:
            if default is _REQUIRED:
                self.fail(full, "missing (required)")
            return default
        return read(d[key], full)

    def number(self, value: Any, key: str, ok=np.isfinite, allowed: str = "a number") -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not ok(value):
            self.fail(key, f"got {value!r}; allowed: {allowed}")
        return float(value)

    def integer(self, value: Any, key: str, lo: int, hi: int | None = None) -> int:
        span = f"an integer >= {lo}" if hi is None else f"an integer from {lo} to {hi}"
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"got {value!r}; allowed: {span}")
        if value < lo or (hi is not None and value > hi):
            self.fail(key, f"got {value!r}; allowed: {span}")
        return value

    def point(self, value: Any, key: str, current: bool = False) -> tuple:
        allowed = "[x, y], numbers" + (' or "current"' if current else "")
        if not (isinstance(value, list) and len(value) == 2):
            self.fail(key, f"got {value!r}; allowed: {allowed}")
        if current:
            return tuple(
                None if c == "current" else self.number(c, key, allowed=allowed) for c in value
            )
        return tuple(self.number(c, key, allowed=allowed) for c in value)

    def tables(
        self, d: dict, key: str, allowed: tuple[str, ...], path: str = ""
    ) -> list[tuple[str, dict]]:
        full = _join(path, key)
        items = d.get(key, [])
        if not isinstance(items, list):
            self.fail(full, f"must be an array of tables [[{full}]]")
        return [
            (f"{full}[{k + 1}]", self.table(t, f"{full}[{k + 1}]", allowed))
            for k, t in enumerate(items)
        ]

    # --- sections ------------------------------------------------------------------------
    def scenario(self, d: dict, make: Callable[..., Any]) -> Any:
        """The scenario of ``d``, made by ``make`` (``Scenario``) from its checked values."""
        self.table(d, "", _TOP_KEYS)
        positive = "a positive number"
        name = self.get(d, "name", "", self.string, "scenario")
        duration = self.get(d, "duration", "", lambda v, k: self.number(v, k, _pos, positive))
        seed = self.get(d, "seed", "", lambda v, k: self.integer(v, k, 0), DEFAULT_SEED)
        W, schedule = self.workspace(d)
        randoms = self.random_agents(d, W, seed)
        agents = randoms + [self.agent(t, key) for key, t in self.tables(d, "agents", _AGENT_KEYS)]
        faults = [self.fault(t, key) for key, t in self.tables(d, "faults", _FAULT_KEYS)]
        settings = self.controller(d)
        airframe = read_airframe(self, d.get("airframe", DEFAULT_AIRFRAME))
        realism = self.realism(d, airframe)
        plant = read_plant(self, d.get("plant", {}), airframe)
        altitude = self.get(d, "altitude", "", self.altitude, ())
        try:
            return make(
                name,
                W,
                tuple(agents),
                duration,
                tuple(faults),
                seed,
                **settings,
                workspace_schedule=schedule,
                realism=realism,
                altitude=altitude,
                airframe=airframe,
                plant=plant,
            )
        except ScenarioError as err:
            key = self.agent_key(err.key, len(randoms))
            raise ScenarioError(self.source, key, err.problem) from None

    def string(self, value: Any, key: str) -> str:
        if not (isinstance(value, str) and value):
            self.fail(key, f"got {value!r}; allowed: a non-empty string")
        return value

    @staticmethod
    def agent_key(key: str, n_random: int) -> str:
        """Map ``agents[n]`` (agent number n) onto the table that made the agent."""
        if not key.startswith("agents["):
            return key
        n, rest = key[len("agents[") :].split("]", 1)
        n = int(n)
        return f"random_agents{rest}" if n <= n_random else f"agents[{n - n_random}]{rest}"

    def workspace(self, d: dict) -> tuple[Workspace, WorkspaceSchedule | None]:
        """W, or W(0) and the schedule of ``[[workspace.keyframes]]``."""
        ws = self.get(d, "workspace", "", lambda v, k: v)
        ws = self.table(ws, "workspace", _WORKSPACE_KEYS)
        if "keyframes" not in ws:
            return self.polygon(ws, "workspace"), None
        if len(ws) > 1:
            self.fail("workspace", "give either keyframes or vertices, or H and theta, not both")
        frames: list[tuple[float, Workspace]] = []
        for key, t in self.tables(ws, "keyframes", _KEYFRAME_KEYS, "workspace"):
            time = self.get(
                t, "time", key, lambda v, k: self.number(v, k, _nonneg, "a number >= 0")
            )
            if frames and time <= frames[-1][0]:
                previous = frames[-1][0]
                self.fail(
                    f"{key}.time",
                    f"got {time!r}; allowed: a time after the previous keyframe's ({previous!r})",
                )
            frames.append((time, self.polygon(t, key)))
        if not frames:
            self.fail("workspace.keyframes", "empty; allowed: at least one keyframe table")
        try:
            schedule = WorkspaceSchedule(tuple(frames), max_edges=max_workspace_edges())
        except ValueError as err:
            self.fail("workspace.keyframes", str(err))
        return schedule.at(0.0), schedule

    def polygon(self, t: dict, path: str) -> Workspace:
        """A convex polygon from the ``vertices``, or the ``H`` and ``theta``, of table ``t``."""
        halfspaces = "H" in t or "theta" in t
        if halfspaces and "vertices" in t:
            self.fail(path, "give either vertices or H and theta, not both")
        if halfspaces:
            key = _join(path, "H")
            H = self.get(t, "H", path, self.rows)
            theta = self.get(t, "theta", path, self.offsets)
            if len(theta) != len(H):
                self.fail(
                    _join(path, "theta"),
                    f"got {len(theta)} offsets; allowed: one per row of H ({len(H)})",
                )
            make, args = Workspace.from_halfspaces, (H, theta)
        else:
            key = _join(path, "vertices")
            make, args = Workspace.from_vertices, (self.get(t, "vertices", path, self.vertex_list),)
        try:
            W = make(*args)
        except ValueError as err:
            self.fail(key, str(err))
        limit = max_workspace_edges()
        if len(W.theta) > limit:
            self.fail(
                key,
                f"W has {len(W.theta)} edges but the generated solver allows at most {limit}; "
                f"run `uavmpc-codegen --max-workspace-edges {len(W.theta)}` first",
            )
        return W

    def rows(self, value: Any, key: str) -> list[tuple]:
        if not (isinstance(value, list) and len(value) >= 3):
            self.fail(key, "allowed: a list of at least 3 rows [a, b] of H, W = {x : H x <= theta}")
        return [self.point(v, key) for v in value]

    def offsets(self, value: Any, key: str) -> list[float]:
        if not isinstance(value, list):
            self.fail(key, f"got {value!r}; allowed: a list of numbers, one per row of H")
        return [self.number(v, key) for v in value]

    def vertex_list(self, value: Any, key: str) -> list[tuple]:
        if not (isinstance(value, list) and len(value) >= 3):
            self.fail(key, "allowed: a list of at least 3 [x, y] corners of a convex polygon")
        return [self.point(v, key) for v in value]

    def random_agents(self, d: dict, W: Workspace, seed: int) -> list[AgentSpec]:
        if "random_agents" not in d:
            return []
        ra = self.table(d["random_agents"], "random_agents", _RANDOM_KEYS)
        count = self.get(ra, "count", "random_agents", lambda v, k: self.integer(v, k, 1))
        opts = {
            key: self.get(
                ra,
                key,
                "random_agents",
                lambda v, k: self.number(v, k, _nonneg, "a number >= 0"),
                default,
            )
            for key, default in (("min_separation", 2.0), ("margin", 1.0))
        }
        try:
            return [AgentSpec(tuple(p)) for p in random_positions(W, count, seed, **opts).tolist()]
        except ValueError as err:
            self.fail("random_agents", str(err))

    def agent(self, t: dict, key: str) -> AgentSpec:
        position = self.get(t, "position", key, self.point)
        velocity = self.get(t, "velocity", key, self.point, (0.0, 0.0))
        join = self.get(
            t, "join_time", key, lambda v, k: self.number(v, k, _nonneg, "a number >= 0"), 0.0
        )
        return AgentSpec(position, velocity, join)

    def fault(self, t: dict, key: str) -> FaultSpec:
        kind = t.get("kind", "rotor")
        if kind not in _KIND_KEYS:
            allowed = ", ".join(f'"{k}"' for k in _KIND_KEYS)
            self.fail(f"{key}.kind", f"got {kind!r}; allowed: {allowed}")
        for k in t:
            if k not in _KIND_KEYS[kind]:
                allowed = ", ".join(_KIND_KEYS[kind])
                self.fail(
                    f"{key}.{k}", f'not a key of a fault of kind "{kind}"; allowed: {allowed}'
                )
        agent = self.get(t, "agent", key, lambda v, k: self.integer(v, k, 1))
        time = self.get(t, "time", key, lambda v, k: self.number(v, k, _nonneg, "a number >= 0"))
        if kind == "silent":
            return FaultSpec.silent(agent - 1, time)
        if kind == "lost_link":
            positive = (lambda v: v > 0, "a number of seconds > 0")
            duration = self.get(t, "duration", key, lambda v, k: self.number(v, k, *positive))
            return FaultSpec.lost_link(agent - 1, time, duration)
        rotor = self.get(t, "rotor", key, lambda v, k: self.integer(v, k, 1, 4))
        eta = self.get(
            t, "effectiveness", key, lambda v, k: self.number(v, k, _unit, "a number in [0.01, 1)")
        )
        target = self.get(t, "exit_target", key, lambda v, k: self.point(v, k, current=True))
        if target == (None, None):
            self.fail(f"{key}.exit_target", 'at most one coordinate may be "current"')
        return FaultSpec(agent - 1, rotor - 1, eta, time, target)

    def controller(self, d: dict) -> dict[str, Any]:
        c = self.table(d.get("controller", {}), "controller", _SETTING_KEYS + _GENERATED_KEYS)
        settings = {
            k: self.get(c, k, "controller", lambda v, key: self.number(v, key, allowed="a number"))
            for k in _SETTING_KEYS
            if k in c and k not in ("substeps", *_STRING_SETTINGS)
        }
        if "substeps" in c:
            settings["substeps"] = self.integer(c["substeps"], "controller.substeps", 1)
        for k in _STRING_SETTINGS:  # checked with the settings by Scenario
            if k in c:
                settings[k] = c[k]
        design = c.get("design") if c.get("design") in DESIGNS else "paper"
        for k in _GENERATED_KEYS:
            if k in c:
                check_generated(self.source, k, c[k], f"controller.{k}", design)
        return settings

    def altitude(self, value: Any, key: str) -> tuple[tuple[float, float], ...]:
        """``altitude = [[time, z], ...]``."""
        if not isinstance(value, list):
            self.fail(key, f"got {value!r}; allowed: a list of [time, z] pairs")
        steps = []
        for n, step in enumerate(value):
            if not (isinstance(step, list) and len(step) == 2):
                self.fail(f"{key}[{n + 1}]", f"got {step!r}; allowed: [time, z]")
            steps.append(tuple(self.number(v, f"{key}[{n + 1}]") for v in step))
        return tuple(steps)

    def realism(self, d: dict, airframe: Airframe | None = None) -> Realism:
        """The ``[realism]`` table; ``rotor_tau = true`` is the airframe's own motor time
        constant (the Qball-X4's ``ROTOR_TAU``)."""
        r = self.table(d.get("realism", {}), "realism", _REALISM_KEYS)
        values = {}
        for k in _REALISM_KEYS:
            if k not in r:
                continue
            v = r[k]
            if k == "rotor_tau" and v is True:
                v = ROTOR_TAU if airframe is None else airframe.motor_time_constant
            ok, allowed = REALISM_RULES[k]
            if isinstance(v, bool) or not ok(v):
                self.fail(f"realism.{k}", f"got {v!r}; allowed: {allowed}")
            values[k] = tuple(v) if k == "wind_mean" else float(v)
        return Realism(**values)


def load_realism(path: Path, airframe: Airframe | None = None) -> Realism:
    """The ``[realism]`` table of a TOML file (``uavmpc-sweep --realism``); the file's other
    tables, if any, are ignored (a scenario file may serve). ``rotor_tau = true`` is the
    ``airframe``'s motor time constant (default: the Qball-X4's)."""
    data = read_toml(Path(path))
    if "realism" not in data:
        raise ScenarioError(str(path), "realism", "missing; allowed: a [realism] table")
    return Reader(str(path)).realism(data, airframe)


def load_plant(path: Path, airframe: Airframe) -> PlantSpec:
    """The ``[plant]`` table of a TOML file (``--plant``), for agents of ``airframe``; the
    file's other tables, if any, are ignored."""
    data = read_toml(Path(path))
    if "plant" not in data:
        raise ScenarioError(str(path), "plant", "missing; allowed: a [plant] table")
    return read_plant(Reader(str(path)), data["plant"], airframe)


def _pos(v: float) -> bool:
    return bool(np.isfinite(v) and v > 0)


def _nonneg(v: float) -> bool:
    return bool(np.isfinite(v) and v >= 0)


def _unit(v: float) -> bool:
    return 0 < v < 1


# --- the vehicle: [airframe] and [plant] ---------------------------------------------------
def read_airframe(reader: Reader, value: Any) -> Airframe:
    """``airframe = "NAME"`` (a built-in), ``"FILE.toml"`` (beside the scenario file) or
    an ``[airframe]`` table."""
    try:
        if isinstance(value, dict):
            return airframe_from_dict(value, f"{reader.source}: airframe")
        if not isinstance(value, str):
            reader.fail("airframe", f"got {value!r}; allowed: a built-in name, a TOML file "
                      "or an [airframe] table")  # fmt: skip
        path = Path(reader.source).parent / value
        return load_airframe(path if value.endswith(".toml") else value)
    except AirframeError as err:
        key = f"airframe ({err.source}): {err.key}"
        raise ScenarioError(reader.source, key, err.problem) from None


def read_plant(reader: Reader, value: Any, airframe: Airframe) -> PlantSpec:
    """The ``[plant]`` table: the engine, RotorPy's aero and wind, and the airframe
    fields in which the simulated vehicle differs from the generated one."""
    t = reader.table(value, "plant", _PLANT_KEYS)
    engine = t.get("engine", "builtin")
    if engine not in PLANT_ENGINES:
        reader.fail("plant.engine", f"got {engine!r}; allowed: {', '.join(PLANT_ENGINES)}")
    aero = t.get("aero", False)
    if not isinstance(aero, bool):
        reader.fail("plant.aero", f"got {aero!r}; allowed: true or false")
    wind = {k: _triple(reader, t, k) for k in ("wind_mean", "wind_sigma") if k in t}
    if "wind_sigma" in wind and min(wind["wind_sigma"]) < 0:
        reader.fail("plant.wind_sigma", f"got {list(wind['wind_sigma'])}; allowed: >= 0")
    if engine == "builtin" and (aero or any(map(any, wind.values()))):
        key = "plant.aero" if aero else f"plant.{next(iter(wind))}"
        reader.fail(key, "RotorPy's only (engine = \"rotorpy\"); the builtin plant's wind "
                  "is [realism] wind_mean, an acceleration")  # fmt: skip
    changes = tuple((k, t[k]) for k in _PLANT_CHANGES if k in t)
    substeps = reader.integer(t["substeps"], "plant.substeps", 1) if "substeps" in t else None
    spec = PlantSpec(engine, changes, aero, **wind, substeps=substeps)
    try:
        spec.truth(airframe)
    except AirframeError as err:
        reader.fail(f"plant.{err.key}", err.problem)
    return spec


def _triple(reader: Reader, t: dict, key: str) -> tuple[float, float, float]:
    v = t[key]
    ok = isinstance(v, list) and len(v) == 3
    if not (ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)):
        reader.fail(f"plant.{key}", f"got {v!r}; allowed: 3 numbers [m/s]")
    if not all(np.isfinite(v)):
        reader.fail(f"plant.{key}", f"got {v!r}; allowed: 3 finite numbers [m/s]")
    return tuple(float(x) for x in v)
