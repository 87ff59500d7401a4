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
    """P and its first three s-derivatives (4, ..., n, n) from P (..., n, n), A = (A0, A1, A2)
    and M = (M0, M1, M2), each (3, ..., n, n), by the recursion of the module docstring."""
    out = np.empty((4, *P.shape))
    out[0] = P
    for k in range(1, 4):
        term = sum(math.comb(k - 1, i) * (A[i] @ out[k - 1 - i]) for i in range(k))
        out[k] = term + np.swapaxes(term, -1, -2) + M[k - 1]
    return out


def interpolate(start: np.ndarray, end: np.ndarray, s: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """P at fractions ``s`` of pieces from the derivatives at their ends.

    start, end : (4, n, n), or (4, K, n, n) for K pieces; s : (m,), or (K, m) with the same
    number m of outputs in each piece. Returns the septic values (m, n, n) or (K, m, n, n)
    and, per output, the largest relative error of a variance the quintic makes against the
    septic, |dP_ii| / P_ii, (m,) or (K, m) [-] (states whose variance is zero at both ends do
    not count; a variance is judged against at least 1e-6 of its larger end value)."""
    single = start.ndim == 3
    if single:
        start, end, s = start[:, None], end[:, None], np.asarray(s, dtype=float)[None]
    s = np.asarray(s, dtype=float)
    count, m = s.shape
    n = start.shape[-1]
    ends = np.stack([start, end], axis=1)                                  # (4, 2, K, n, n)
    data = np.moveaxis(ends, 2, 0).reshape(count, 8, n * n)                # (K, 8, n²)
    septic = basis_weights(s.ravel(), 3).reshape(count, m, 8)
    quintic = np.zeros((count, m, 4, 2))                                   # (d, e) as data
    quintic[..., :3, :] = np.swapaxes(basis_weights(s.ravel(), 2), 1, 2).reshape(count, m, 3, 2)
    quintic = quintic.reshape(count, m, 8)
    septic = np.swapaxes(septic.reshape(count, m, 2, 4), 2, 3).reshape(count, m, 8)
    values = (septic @ data).reshape(count, m, n, n)
    diagonal = data.reshape(count, 8, n, n)[:, :, np.arange(n), np.arange(n)]   # (K, 8, n)
    difference = np.abs((septic - quintic) @ diagonal)                    # (K, m, n)
    scale = np.maximum(diagonal[:, 0], diagonal[:, 1])[:, None, :]         # (K, 1, n)
    variance = np.maximum(np.diagonal(values, axis1=-2, axis2=-1), 1e-6 * scale)
    relative = np.where(scale > 0, difference / np.where(variance > 0, variance, 1.0), 0.0)
    error = relative.max(axis=-1)
    return (values[0], error[0]) if single else (values, error)
