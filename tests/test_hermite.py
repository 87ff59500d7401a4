"""The Hermite interpolation inside a piece: exact for polynomials of its degree, and the
derivative recursion against the derivatives of the closed-form covariance."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from budget.engine import hermite


def test_septic_reproduces_a_polynomial_of_degree_seven_and_flags_the_quintic():
    rng = np.random.default_rng(1)
    coefficients = rng.standard_normal((8, 3, 3))
    coefficients = coefficients + np.swapaxes(coefficients, 1, 2)

    def derivative(s, d):
        return sum(c * math.factorial(p) / math.factorial(p - d) * s ** (p - d)
                   for p, c in enumerate(coefficients) if p >= d)

    start = np.array([derivative(0.0, d) for d in range(4)])
    end = np.array([derivative(1.0, d) for d in range(4)])
    start[0] += 10 * np.eye(3)      # positive variances, so that the error is relative
    end[0] += 10 * np.eye(3)
    s = np.linspace(0.05, 0.95, 7)
    values, error = hermite.interpolate(start, end, s)
    expected = np.array([derivative(x, 0) + 10 * np.eye(3) for x in s])
    assert np.allclose(values, expected, rtol=0, atol=1e-12)
    assert error.max() > 1e-3        # a degree-7 term is beyond the quintic
    # a quintic polynomial: both agree, so the error estimate vanishes; and a stack of two
    # pieces gives each piece's own values
    coefficients[6:] = 0.0
    offset = 10 * np.eye(3) * (np.arange(4) == 0)[:, None, None]
    start = np.array([derivative(0.0, d) for d in range(4)]) + offset
    end = np.array([derivative(1.0, d) for d in range(4)]) + offset
    quintic_values, quintic_error = hermite.interpolate(start, end, s)
    assert quintic_error.max() < 1e-12
    stacked, stacked_error = hermite.interpolate(np.stack([start, start], 1),
                                                 np.stack([end, end], 1), np.stack([s, s]))
    assert np.allclose(stacked[1], quintic_values, rtol=0, atol=1e-13)
    assert stacked_error.max() < 1e-12


def test_derivatives_follow_the_closed_form_covariance():
    # constant F and noise: P(t) = e^(Ft) P0 e^(F't) + int_0^t e^(Fu) N e^(F'u) du; its
    # derivatives at t = 0 by central differences of the closed form (Van Loan)
    F = np.array([[-0.3, 1.0], [-0.5, -0.1]])
    N = np.diag([0.2, 0.7])
    P0 = np.array([[2.0, 0.3], [0.3, 1.0]])

    def closed(t):
        block = expm(np.block([[-F, N], [np.zeros((2, 2)), F.T]]) * t)
        phi = block[2:, 2:].T
        return phi @ P0 @ phi.T + phi @ block[:2, 2:]

    h = 2e-3
    samples = np.array([closed(k * h) for k in range(-3, 4)])
    finite = [samples[3],
              (samples[4] - samples[2]) / (2 * h),
              (samples[4] - 2 * samples[3] + samples[2]) / h**2,
              (samples[5] - 2 * samples[4] + 2 * samples[2] - samples[1]) / (2 * h**3)]
    A = np.array([F, np.zeros_like(F), np.zeros_like(F)])
    M = np.array([N, np.zeros_like(N), np.zeros_like(N)])
    ours = hermite.derivatives(P0, A, M)
    for d in range(4):
        assert np.allclose(ours[d], finite[d], rtol=1e-3, atol=1e-6)


def test_with_four_derivatives_the_estimate_is_the_septics_own_error():
    # P a polynomial of degree 9: the degree-9 Hermite through four derivatives at each end
    # is exact, so the estimate (septic against it) is exactly the septic's error, which is
    # orders of magnitude below the quintic's estimate of the same septic.
    rng = np.random.default_rng(2)
    coefficients = rng.standard_normal((10, 3, 3))
    coefficients = coefficients + np.swapaxes(coefficients, 1, 2)
    coefficients[0] += 40 * np.eye(3)          # positive variances

    def derivative(s, d):
        return sum(c * math.factorial(p) / math.factorial(p - d) * s ** (p - d)
                   for p, c in enumerate(coefficients) if p >= d)

    start = np.array([derivative(0.0, d) for d in range(5)])
    end = np.array([derivative(1.0, d) for d in range(5)])
    s = np.linspace(0.05, 0.95, 9)
    values, estimate = hermite.interpolate(start, end, s)
    truth = np.array([derivative(x, 0) for x in s])
    diagonal = np.arange(3)
    septic_error = np.abs(values[:, diagonal, diagonal] - truth[:, diagonal, diagonal])
    expected = (septic_error / np.maximum(values[:, diagonal, diagonal], 40e-6)).max(axis=1)
    assert np.allclose(estimate, expected, rtol=1e-6, atol=0)
    assert estimate.max() > 1e-6
    _, quintic_estimate = hermite.interpolate(start[:4], end[:4], s)
    assert np.all(quintic_estimate > estimate)
