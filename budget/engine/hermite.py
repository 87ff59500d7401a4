"""The covariance inside a piece, by Hermite interpolation of its ends.

Over a piece [a, b] of length h the covariance obeys dP/dt = F P + P F' + N with F and N
smooth (quartics through the piece's five samples). In the piece's own time s = (t - a) / h
[-], its derivatives at either end follow from P there by the recursion (Leibniz rule)

    P1 = A0 P + P A0' + M0
    P2 = A1 P + A0 P1 + (A1 P + A0 P1)' + M1
    P3 = A2 P + 2 A1 P1 + A0 P2 + (...)' + M2

with A_d = d^d/ds^d (h F) and M_d = d^d/ds^d (h N) at that end. The polynomial of degree 7 that
takes P and its first three derivatives at both ends (septic Hermite) gives P at the outputs
inside the piece; the one of degree 5 through P and two derivatives (quintic) differs from it
by about the quintic's own error, an estimate that overstates the septic's error by orders of
magnitude. P at both ends is exact (the piece's transition), so the interpolation never
accumulates: its error stays inside the piece.
"""

from __future__ import annotations

import math

import numpy as np

ORDER = 3
"""Highest derivative of P taken at each end (septic Hermite) [-]."""


def _hermite_basis(order: int) -> np.ndarray:
    """Monomial coefficients (2 (order + 1), 2 (order + 1)) of the Hermite basis on [0, 1]: row
    (end e, derivative d) at index e (order + 1) + d, column the power of s."""
    size = 2 * (order + 1)
    conditions = np.zeros((size, size))
    for end, at in enumerate((0.0, 1.0)):
        for d in range(order + 1):
            for power in range(d, size):
                conditions[end * (order + 1) + d, power] = (
                    math.factorial(power) / math.factorial(power - d) * at ** (power - d))
    return np.linalg.inv(conditions).T


_SEPTIC = _hermite_basis(3)
_QUINTIC = _hermite_basis(2)


def basis_weights(s: np.ndarray, order: int = ORDER) -> np.ndarray:
    """Weights (len(s), 2, order + 1) of P^(d) at the start and end for P at fractions s."""
    basis = _SEPTIC if order == 3 else _QUINTIC
    powers = np.asarray(s, dtype=float)[:, None] ** np.arange(basis.shape[1])
    return (powers @ basis.T).reshape(len(powers), 2, order + 1)


def end_weights(samples_at: np.ndarray) -> np.ndarray:
    """Weights (2, 3, 5): value, first and second s-derivative at s = 0 and s = 1 of the
    quartic through five samples at the fractions ``samples_at`` (5,)."""
    weights = np.empty((2, 3, len(samples_at)))
    for i in range(len(samples_at)):
        coefficients = np.polynomial.polynomial.polyfit(samples_at, np.eye(len(samples_at))[i],
                                                        len(samples_at) - 1)
        for d in range(3):
            derivative = np.polynomial.polynomial.polyder(coefficients, d)
            for end, at in enumerate((0.0, 1.0)):
                weights[end, d, i] = np.polynomial.polynomial.polyval(at, derivative)
    return weights


def derivatives(P: np.ndarray, A: np.ndarray, M: np.ndarray) -> np.ndarray:
    """P and its first three s-derivatives (4, n, n) from P (n, n), A = (A0, A1, A2) and
    M = (M0, M1, M2), each (3, n, n), by the recursion of the module docstring."""
    out = np.empty((4, *P.shape))
    out[0] = P
    for k in range(1, 4):
        term = sum(math.comb(k - 1, i) * (A[i] @ out[k - 1 - i]) for i in range(k))
        out[k] = term + term.T + M[k - 1]
    return out


def interpolate(start: np.ndarray, end: np.ndarray, s: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """P at fractions ``s`` (m,) of a piece from the derivatives (4, n, n) at its ends.

    Returns the septic values (m, n, n) and, per output, the largest relative error of a
    variance the quintic makes against the septic, |dP_ii| / P_ii (m,) [-] (states whose
    variance is zero at both ends do not count; a variance is judged against at least 1e-6
    of its larger end value)."""
    ends = np.stack([start, end])                                          # (2, 4, n, n)
    septic = np.tensordot(basis_weights(s, 3), ends, ((1, 2), (0, 1)))
    quintic = np.tensordot(basis_weights(s, 2), ends[:, :3], ((1, 2), (0, 1)))
    scale = np.maximum(np.diagonal(start[0]), np.diagonal(end[0]))         # (n,)
    variance = np.diagonal(septic, axis1=1, axis2=2)
    floor = np.maximum(variance, 1e-6 * scale)
    difference = np.abs(np.diagonal(septic - quintic, axis1=1, axis2=2))
    relative = np.where(scale > 0, difference / np.where(floor > 0, floor, 1.0), 0.0)
    return septic, relative.max(axis=1)
