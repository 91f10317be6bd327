"""The limits and settings baked into the generated solvers, read from their manifest
(``uavmpc.native.generated_design``) without loading or compiling the library: the largest
workspace a QP takes, and Ts, the horizon and the weights, which a scenario may only
restate; and the design a scenario's airframe flies (:func:`design_for`)."""

from __future__ import annotations

from typing import Any

from uavmpc.airframe import Airframe
from uavmpc.design import MpcDesign
from uavmpc.native import generated_design
from uavmpc.scenarios.specs import ScenarioError
from uavmpc.tuning import tuned


def max_workspace_edges() -> int:
    """The most edges of a workspace polygon the generated QP takes (23d)."""
    return generated_design().max_workspace_edges


def design_for(design: str, airframe: Airframe) -> MpcDesign:
    """The design ``design`` (``"paper"``, ``"flight"``, ``"setpoint"``) for ``airframe``,
    with the packaged tree's limits, Ts and horizon: the packaged design itself for its own
    airframe. The setpoint design has no packaged tree: its own Ts and horizon, the paper
    tree's limits (its trees are made in the cache, ``uavmpc.trees``)."""
    if design == "setpoint":
        base = generated_design("paper")
        limits = ("max_faces", "max_workspace_edges", "max_agents")
        return MpcDesign.setpoint(airframe, **{k: getattr(base, k) for k in limits})
    base = generated_design(design)
    limits = ("horizon", "max_faces", "max_workspace_edges", "max_agents", "params")
    made = MpcDesign.for_airframe(airframe, design, **{k: getattr(base, k) for k in limits})
    return tuned(made) if design == "flight" else made


def generated_settings(design: str = "paper") -> dict[str, Any]:
    """Ts, horizon and weights of a design's generated solver, under their TOML keys (the
    setpoint design's: the default airframe's)."""
    if design == "setpoint":
        from uavmpc.airframe import DEFAULT_AIRFRAME, builtin_airframe

        design = design_for(design, builtin_airframe(DEFAULT_AIRFRAME))
    else:
        design = generated_design(design)
    return {
        "ts": design.params.Ts,
        "horizon": design.horizon,
        "q_diag": list(design.q_diag),
        "r1": design.r1,
        "r2": design.r2,
    }


def check_generated(source: str, key: str, value: Any, label: str, design: str = "paper") -> None:
    """Accept a setting baked into the generated solver only with its generated value.

    Parameters
    ----------
    source : str
        Where the setting came from (a file, "command line").
    key : str
        One of ``ts``, ``horizon``, ``q_diag``, ``r1``, ``r2``.
    value
        The requested value.
    label : str
        The key as the user wrote it (``controller.ts``, ``--ts``).
    design : str
        The controller design whose generated solver decides.

    Raises
    ------
    ScenarioError
        The value differs from the generated one; says how to regenerate.
    """
    built = generated_settings(design)[key]
    if value == built:
        return
    if key in ("ts", "horizon"):
        what, option = ("Ts", "--ts") if key == "ts" else ("the horizon Np", "--horizon")
        raise ScenarioError(
            source,
            label,
            f"the generated solver is built for {key} = {built}; {what} is not overridable at "
            f"run time: run `uavmpc-codegen {option} {value}` first",
        )
    raise ScenarioError(
        source,
        label,
        f"the generated solver is built for {key} = {built}; the weights Q, R1, R2 are baked "
        "into it (its Hessian is factorised at code generation) and are not overridable at run "
        "time: edit MpcDesign in uavmpc/design.py and run `uavmpc-codegen`",
    )
