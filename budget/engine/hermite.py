"""The covariance inside a piece, by Hermite interpolation of its ends.

Over a piece [a, b] of length h the covariance obeys dP/dt = F P + P F' + N with F and N
smooth (quartics through the piece's five samples). In the piece's own time s = (t - a) / h
[-], its derivatives at either end follow from P there by the recursion (Leibniz rule)

    P1 = A0 P + P A0' + M0
    P2 = A1 P + A0 P1 + (A1 P + A0 P1)' + M1
    P3 = A2 P + 2 A1 P1 + A0 P2 + (...)' + M2
    P4 = A3 P + 3 A2 P1 + 3 A1 P2 + A0 P3 + (...)' + M3

with A_d = d^d/ds^d (h F) and M_d = d^d/ds^d (h N) at that end. The polynomial of degree 7 that
takes P and its first three derivatives at both ends (septic Hermite) gives P at the outputs
inside the piece. Its error is estimated against another Hermite polynomial: the quintic
(through two derivatives) costs nothing more and overstates the septic's error by orders of
magnitude; where that estimate exceeds the tolerance, the degree-9 polynomial (through four
derivatives) differs from the septic by about the septic's own error. P at both ends is exact
(the piece's transition), so the interpolation never accumulates: its error stays inside the
piece.
"""

from __future__ import annotations

import math

import numpy as np

ORDER = 3
"""Highest derivative of P taken at each end for the values (septic Hermite) [-]."""

ESTIMATE_ORDERS = {ORDER + 1: ORDER - 1, ORDER + 2: ORDER + 1}
"""The Hermite polynomial the septic is judged against, by how many rows of data each end
gives (P and its derivatives, P itself included) -> the highest derivative that polynomial
takes: four rows -> 2 (the quintic), five rows -> 4 (degree 9)."""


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


_BASES = {order: _hermite_basis(order) for order in (ORDER, *ESTIMATE_ORDERS.values())}


def basis_weights(s: np.ndarray, order: int = ORDER) -> np.ndarray:
    """Weights (len(s), 2, order + 1) of P^(d) at the start and end for P at fractions s."""
    basis = _BASES[order]
    powers = np.asarray(s, dtype=float)[:, None] ** np.arange(basis.shape[1])
    return (powers @ basis.T).reshape(len(powers), 2, order + 1)


def end_weights(samples_at: np.ndarray) -> np.ndarray:
    """Weights (2, 4, 5): value and s-derivatives up to the third at s = 0 and s = 1 of the
    quartic through five samples at the fractions ``samples_at`` (5,)."""
    weights = np.empty((2, 4, len(samples_at)))
    for i in range(len(samples_at)):
        coefficients = np.polynomial.polynomial.polyfit(samples_at, np.eye(len(samples_at))[i],
                                                        len(samples_at) - 1)
        for d in range(4):
            derivative = np.polynomial.polynomial.polyder(coefficients, d)
            for end, at in enumerate((0.0, 1.0)):
                weights[end, d, i] = np.polynomial.polynomial.polyval(at, derivative)
    return weights


def derivatives(P: np.ndarray, A: np.ndarray, M: np.ndarray) -> np.ndarray:
    """P and its first D s-derivatives (D + 1, ..., n, n) from P (..., n, n), A = (A0, ...,
    A_{D-1}) and M = (M0, ..., M_{D-1}), each (D, ..., n, n), by the recursion of the module
    docstring."""
    count = len(A)
    out = np.empty((count + 1, *P.shape))
    out[0] = P
    for k in range(1, count + 1):
        term = sum(math.comb(k - 1, i) * (A[i] @ out[k - 1 - i]) for i in range(k))
        out[k] = term + np.swapaxes(term, -1, -2) + M[k - 1]
    return out


def interpolate(start: np.ndarray, end: np.ndarray, s: np.ndarray,
                kept: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """P at fractions ``s`` of pieces from the derivatives at their ends.

    start, end : (D, n, n), or (D, K, n, n) for K pieces, P and its derivatives, D = 4 or 5
    (``ESTIMATE_ORDERS``); s : (m,), or (K, m) with the same number m of outputs in each
    piece; kept : the states (k,) whose block of P is returned (default all). Returns the
    septic values (m, k, k) or (K, m, k, k) and, per output, the largest relative difference
    of a variance of any state from the Hermite polynomial it is judged against,
    |dP_ii| / P_ii, (m,) or (K, m) [-] (states whose variance is zero at both ends do not
    count; a variance is judged against at least 1e-6 of its larger end value)."""
    single = start.ndim == 3
    if single:
        start, end, s = start[:, None], end[:, None], np.asarray(s, dtype=float)[None]
    s = np.asarray(s, dtype=float)
    count, m = s.shape
    n = start.shape[-1]
    size = len(start)
    ends = np.stack([start, end], axis=1)                                  # (d, 2, K, n, n)
    data = np.moveaxis(ends, 2, 0).reshape(count, 2 * size, n * n)         # (K, (d, e), n²)

    def weights(order: int) -> np.ndarray:
        out = np.zeros((count, m, size, 2))                                  # (d, e) as data
        out[..., :order + 1, :] = np.swapaxes(
            basis_weights(s.ravel(), order), 1, 2).reshape(count, m, order + 1, 2)
        return out.reshape(count, m, 2 * size)

    septic, other = weights(ORDER), weights(ESTIMATE_ORDERS[size])
    diagonal = data.reshape(count, 2 * size, n, n)[:, :, np.arange(n), np.arange(n)]
    if kept is None:
        values = (septic @ data).reshape(count, m, n, n)
        fitted = np.diagonal(values, axis1=-2, axis2=-1)
    else:
        block = np.moveaxis(ends[..., kept[:, None], kept], 2, 0).reshape(count, 2 * size, -1)
        values = (septic @ block).reshape(count, m, len(kept), len(kept))
        fitted = septic @ diagonal                                          # (K, m, n)
    difference = np.abs((septic - other) @ diagonal)                        # (K, m, n)
    scale = np.maximum(diagonal[:, 0], diagonal[:, 1])[:, None, :]         # P at both ends
    variance = np.maximum(fitted, 1e-6 * scale)
    relative = np.where(scale > 0, difference / np.where(variance > 0, variance, 1.0), 0.0)
    error = relative.max(axis=-1)
    return (values[0], error[0]) if single else (values, error)
