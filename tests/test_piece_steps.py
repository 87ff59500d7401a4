"""The quadrature steps of pieces whose noise input turns along them, against the integral.

A piece of constant F whose noise columns L_j(t) vary has the discrete noise
Qd_j = int_0^h expm(F (h - s)) L_j(s) L_j(s)' expm(F (h - s))' ds. Here L_j turns about one
axis at a constant rate (a strapdown IMU's body-axis noise in a turn); the integral is taken
by ``scipy.integrate.quad_vec`` at tight tolerance, which shares nothing with the product's
Gauss-Legendre nodes, Taylor exponentials and chaining of parts.
"""

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

from budget.engine.piece_steps import node_transports, piece_steps

RATE = 0.05
"""How fast the columns turn [rad/s]."""


def turned(columns: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The columns (k, n) turned about the third axis by RATE t in their first two entries,
    at each time t (c,): (c, k, n)."""
    c, s = np.cos(RATE * t), np.sin(RATE * t)
    out = np.repeat(columns[None], len(t), axis=0)
    out[:, :, 0] = c[:, None] * columns[:, 0] - s[:, None] * columns[:, 1]
    out[:, :, 1] = s[:, None] * columns[:, 0] + c[:, None] * columns[:, 1]
    return out


@pytest.mark.parametrize("length", [3.0, 40.0, 400.0])
def test_noise_of_turning_columns_is_the_integral(length):
    # 400 s is 2.5 of the columns' turns in 16 parts of the piece (its 1-norm is 16 there)
    rng = np.random.default_rng(4)
    F = rng.normal(size=(4, 4)) * 0.02 - 0.005 * np.eye(4)
    columns = rng.normal(size=(2, 4)) * np.array([1.0, 0.3, 2.0, 0.5])
    start = 100.0

    def at_nodes(chosen, fractions):
        return turned(columns, start + fractions * length)[None]

    step = piece_steps(F[None], at_nodes, np.array([length]))[0]

    def integrand(s):
        L = turned(columns, np.array([start + s]))[0]                    # (k, n)
        spread = expm(F * (length - s)) @ L.T                            # (n, k)
        return np.einsum("ik,jk->kij", spread, spread)

    exact, _ = quad_vec(integrand, 0.0, length, epsrel=1e-13, epsabs=0.0)
    assert np.allclose(step.phi, expm(F * length), rtol=1e-12, atol=1e-14)
    assert np.allclose(step.unit_noises(), exact, rtol=1e-9, atol=1e-12 * np.abs(exact).max())
    still = piece_steps(F[None], columns[None], np.array([length]))[0].unit_noises()
    assert np.abs(still - exact).max() > 1e-3 * np.abs(exact).max()   # the turn matters
    # the aided filter's route: the nodes' transitions of the length, times the columns
    phi, transports, fractions = node_transports(F, length)
    responses = transports @ np.swapaxes(turned(columns, start + fractions * length), 1, 2)
    noises = np.einsum("cik,cjk->kij", responses, responses)
    assert np.allclose(phi, expm(F * length), rtol=1e-12, atol=1e-14)
    assert np.allclose(noises, exact, rtol=1e-9, atol=1e-12 * np.abs(exact).max())


def test_columns_that_do_not_turn_give_the_constant_step():
    rng = np.random.default_rng(5)
    F = rng.normal(size=(5, 5)) * 0.05
    columns = rng.normal(size=(3, 5))
    for length in (2.0, 90.0):
        constant = piece_steps(F[None], columns[None], np.array([length]))[0]
        nodes = piece_steps(F[None], lambda chosen, fractions: np.broadcast_to(
            columns, (1, len(fractions), *columns.shape)), np.array([length]))[0]
        assert np.allclose(nodes.phi, constant.phi, rtol=1e-14, atol=1e-15)
        assert np.allclose(nodes.unit_noises(), constant.unit_noises(), rtol=1e-12,
                           atol=1e-14 * np.abs(constant.unit_noises()).max())


@pytest.mark.parametrize("turn", [0.2, 0.5, 1.0])
def test_noise_error_estimate_follows_the_two_point_rule(turn):
    # The subdivision judges a turning noise by the two-point Gauss rule over a piece against
    # the rule over its halves; for a smooth noise that difference is 15/16 of the rule's own
    # error, which here comes from the integral itself (quad_vec).
    from budget.engine.pieces import G_POINTS, noise_errors

    length = 30.0
    rate = turn / length
    G = np.array([[1.0, 0.0], [0.0, 1.0], [0.3, 0.2]])
    Qc = np.diag([4.0, 1.0])

    def G_at(t):
        c, s = np.cos(rate * t), np.sin(rate * t)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return R @ G

    noise = lambda t: G_at(t) @ Qc @ G_at(t).T                              # noqa: E731
    exact, _ = quad_vec(noise, 0.0, length, epsrel=1e-14, epsabs=0.0)
    gauss = 0.5 + np.array([-0.5, 0.5]) / np.sqrt(3.0)
    rule = 0.5 * length * sum(noise(x * length) for x in gauss)
    g = np.array([G_at(x * length) for x in G_POINTS])[None]
    estimate = noise_errors(g, Qc, np.array([length]), np.eye(3)[None, None])[0]
    assert estimate == pytest.approx(np.abs(rule - exact).max() / 2 * 15 / 16, rel=0.02)
