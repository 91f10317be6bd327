"""Random MPC QP instances for the four uses of the solver (Sections IV-A to IV-C), built
so that input, state, workspace and terminal-cell constraints are active in many of them."""

from __future__ import annotations

import numpy as np

from uavmpc.design import MpcDesign

FAMILIES = ("deploy", "barycenter", "outgoing", "incoming")
SQUARE = (np.array([[1.0, 0], [-1, 0], [0, 1], [0, -1]]), np.full(4, 10.0))
FAULT = np.array([0.6, 1.0, 1.0, 1.0])


def random_polygon(rng: np.random.Generator, center: np.ndarray, max_faces: int):
    """A convex polygon around ``center`` (inside it) with 3..max_faces random faces."""
    m = int(rng.integers(3, max_faces + 1))
    angles = np.sort(rng.uniform(0, 2 * np.pi, m))
    angles[0] = 0.0
    angles = angles + np.linspace(0, 2 * np.pi, m, endpoint=False) * 0.5  # spread the normals
    H = np.column_stack([np.cos(angles), np.sin(angles)])
    theta = H @ center + rng.uniform(0.3, 4.0, m)
    return H, theta


def _state(
    rng: np.random.Generator, position: np.ndarray, design: MpcDesign, wild: float
) -> np.ndarray:
    """A state at ``position`` with angles, speeds and rates up to ``wild`` times their bounds."""
    b = np.asarray(design.state_bounds)
    x = np.zeros(12)
    x[:2] = position
    x[2] = rng.uniform(-0.2, 0.2)
    x[3:9] = rng.uniform(-wild, wild, 6) * b
    x[9:12] = rng.uniform(-1.0, 1.0, 3) * np.array([2.0, 2.0, 0.05])
    return x


def instance(
    family: str, rng: np.random.Generator, design: MpcDesign
) -> tuple[np.ndarray, np.ndarray, dict]:
    """``(x0, x_obj, kwargs)`` for ``MpcSolver.solve`` of one random instance of ``family``."""
    wild = rng.choice([0.0, 0.5, 0.95])
    x_obj = np.zeros(12)
    u = design.input_bound
    kwargs: dict = {"u_prev": rng.uniform(-u, u, 4), "lam": float(rng.uniform(0.0, 0.95))}
    if family in ("deploy", "barycenter"):
        c = rng.uniform(-8, 8, 2)
        near_edge = rng.random() < 0.3
        start = (
            rng.uniform(8.5, 9.8, 2) * rng.choice([-1, 1], 2)
            if near_edge
            else rng.uniform(-9.5, 9.5, 2)
        )
        x0 = _state(rng, start, design, wild)
        if near_edge:  # flying towards the border of W: the workspace rows bite
            x0[6:8] = np.sign(start) * rng.uniform(2.0, 4.5, 2)
        H, theta = random_polygon(rng, c, design.max_faces)
        kwargs.update(cell=(H, theta), cell_center=c, workspace=SQUARE)
        x_obj[:2] = c if family == "deploy" else c + rng.uniform(-1, 1, 2)
    elif family == "outgoing":
        x0 = _state(rng, rng.uniform(-9, 9, 2), design, wild)
        x_obj[:2] = (40.0, x0[1])
        lo = -u * np.ones(4) / FAULT
        kwargs.update(effectiveness=FAULT, u_bounds=(lo, -lo), u_prev=kwargs["u_prev"] / FAULT)
    elif family == "incoming":
        start = np.array([rng.uniform(-12, 12), rng.uniform(10.5, 30)])
        x0 = _state(rng, start, design, wild)
        x_obj[:2] = (np.clip(start[0], -10, 10), 10.0)
    else:
        raise ValueError(f"unknown family {family!r}; allowed: {FAMILIES}")
    return x0, x_obj, kwargs
