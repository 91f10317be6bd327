"""The model of Section II against independent computations."""

import numpy as np
import pytest
import scipy.signal

from uavmpc.design import MpcDesign
from uavmpc.model import (
    NU,
    NX,
    QuadrotorParams,
    discretize,
    dynamics,
    hover_state,
    linearize,
    riccati_terminal_weight,
)

P = QuadrotorParams()


def _hover(eta=None):
    return hover_state(np.array([1.5, -2.0]), P), P.hover_input(eta)


@pytest.mark.parametrize("eta", [None, np.array([0.6, 1.0, 1.0, 1.0])])
def test_hover_is_an_equilibrium(eta):
    x, u = _hover(eta)
    assert np.max(np.abs(dynamics(x, u, P, eta))) < 1e-12


def test_faulty_hover_input_grows_by_two_thirds():
    u = P.hover_input(np.array([0.6, 1, 1, 1]))
    assert u[0] / u[1] == pytest.approx(1 / 0.6)
    assert u[1] == pytest.approx(P.m * P.g / (4 * P.K))


def test_linearisation_matches_finite_differences():
    x, u = _hover()
    A, B = linearize(P)
    h = 1e-6
    A_fd = np.column_stack(
        [(dynamics(x + h * e, u, P) - dynamics(x - h * e, u, P)) / (2 * h) for e in np.eye(NX)]
    )
    B_fd = np.column_stack(
        [(dynamics(x, u + h * e, P) - dynamics(x, u - h * e, P)) / (2 * h) for e in np.eye(NU)]
    )
    np.testing.assert_allclose(A, A_fd, atol=1e-6)
    np.testing.assert_allclose(B, B_fd, rtol=1e-7, atol=1e-6)


def test_rotor_layout_roll_pair_moves_along_y():
    # RECONSTRUCTION.md: rotors 1/2 are the roll pair, so T1 > T2 rolls and accelerates along -y
    A, B = linearize(P)
    assert B[9, 0] > 0 and B[9, 1] < 0 and B[10, 0] == 0
    assert A[7, 3] == pytest.approx(-P.g) and A[6, 4] == pytest.approx(P.g)


def test_dynamics_is_vectorised_over_agents():
    rng = np.random.default_rng(0)
    x = rng.normal(scale=0.1, size=(5, NX))
    u = rng.uniform(0.02, 0.04, size=(5, NU))
    eta = rng.uniform(0.5, 1.0, size=(5, NU))
    batch = dynamics(x, u, P, eta)
    for i in range(5):
        np.testing.assert_allclose(
            batch[i], dynamics(x[i], u[i], P, eta[i]), rtol=1e-13, atol=1e-13
        )


def test_discretisation_matches_scipy_cont2discrete():
    A, B = linearize(P)
    F, G = discretize(P)
    Fs, Gs, *_ = scipy.signal.cont2discrete((A, B, np.eye(NX), np.zeros((NX, NU))), P.Ts, "zoh")
    np.testing.assert_allclose(F, Fs, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(G, Gs, rtol=1e-12, atol=1e-13)


def test_terminal_weight_solves_riccati_equation_24():
    d = MpcDesign()
    F, G = discretize(d.params)
    Pt = riccati_terminal_weight(F, G, d.Q, d.R1)
    gain = np.linalg.solve(d.R1 + G.T @ Pt @ G, G.T @ Pt @ F)
    residual = F.T @ Pt @ F + d.Q - F.T @ Pt @ G @ gain - Pt
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(Pt))
    assert np.all(np.linalg.eigvalsh(Pt) > 0)


@pytest.mark.parametrize("field,value", [("m", -1.0), ("Ts", 0.0), ("K", float("nan"))])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"QuadrotorParams.{field}"):
        QuadrotorParams(**{field: value})
