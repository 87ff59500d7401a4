"""The steps of many varying pieces at once: transitions and noise responses.

A piece of length h with the constant Magnus matrix F and lifted noise columns L_j = (I + D) G
e_j (one per unit input j) has the transition Phi = expm(F h) and, for each input, the
discrete noise Qd_j = int_0^h expm(F u) L_j L_j' expm(F u)' du. Gauss-Legendre quadrature
writes Qd_j = sum_i r_ij r_ij' with the responses r_ij = sqrt(w_i) expm(F u_i) L_j at the
nodes u_i: a factor of rank (nodes) per input, which later steps can carry forward as vectors
(n values per node) instead of n x n matrices.

All pieces are balanced with one set of power-of-two state scales (rad against m), their
steps split into 2^p equal parts of unit 1-norm so that one Taylor polynomial gives every
exponential (its remainder below 1e-17), and the parts
chained: the responses of part q are Phi_part^q times those of the first part (same F). The
pieces are processed in groups of equal p, as stacks: one batched product per Taylor term
instead of one small product per piece and term.

Where the noise input varies along a piece (a strapdown IMU's G turns with the body), the
columns are taken at every node instead, r_ij = sqrt(w_i) expm(F u_i) L_j(end - u_i): the
quadrature of the noise that enters at each time and is spread by F for the time left, exact
for the constant F of the piece as far as the quadrature is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.linalg import matrix_balance

NODES, NODE_WEIGHTS = np.polynomial.legendre.leggauss(8)
"""Gauss-Legendre nodes and weights on [-1, 1] (error ~ 1/16! at unit norm of F s)."""

DEGREE = 18
"""Largest degree of the Taylor polynomial (remainder below 1/19! at unit 1-norm); a group of
pieces whose 1-norms are all smaller takes the least degree whose remainder bound
norm^(d+1) / (d+1)! is below REMAINDER."""

REMAINDER = 1e-17
"""Bound on the Taylor remainder relative to the exponential [-]."""

NodeColumns = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""Lifted noise columns where they vary along the pieces: (piece indices (K,), fractions of
the pieces from their starts (c,)) -> (K, c, k, n)."""

CHUNK = 256
"""Pieces per stack (bounds the memory of the Taylor terms: CHUNK (DEGREE + 1) n² values)."""


@dataclass(frozen=True)
class PieceStep:
    """The step over one whole piece.

    phi : (n, n) transition; responses : (c, n, k) noise responses of the k unit inputs at
    the c quadrature nodes, each already weighted, so that Qd_j = sum_c r_cj r_cj'.
    """

    phi: np.ndarray
    responses: np.ndarray

    def unit_noises(self) -> np.ndarray:
        """Qd_j of every unit input (k, n, n)."""
        return noises_of(self.responses)

    def total_noise(self, intensities: np.ndarray) -> np.ndarray:
        """sum_j q_j Qd_j (n, n) for the input intensities q (k,)."""
        weighted = self.responses * np.sqrt(intensities)
        flat = np.swapaxes(weighted, 1, 2).reshape(-1, weighted.shape[1])
        return flat.T @ flat


def noises_of(responses: np.ndarray) -> np.ndarray:
    """Qd_j = sum_c r_cj r_cj' (k, n, n) from responses (c, n, k), one batched product."""
    columns = np.ascontiguousarray(np.transpose(responses, (2, 1, 0)))          # (k, n, c)
    return columns @ np.swapaxes(columns, 1, 2)


def piece_steps(F: np.ndarray, columns: np.ndarray | NodeColumns, lengths: np.ndarray
                ) -> list[PieceStep]:
    """Steps of K pieces: F (K, n, n) [1/s], lifted noise columns (K, k, n) or the function
    giving them at the nodes (``NodeColumns``), lengths (K,) [s]."""
    F = np.asarray(F, dtype=float)
    _, (scale, _) = matrix_balance(np.abs(F).max(axis=0), permute=False, separate=True)
    ratio = scale[None, :] / scale[:, None]
    balanced = F * ratio
    norms = np.abs(balanced).sum(axis=1).max(axis=1) * lengths                  # 1-norms
    powers = np.maximum(0, np.ceil(np.log2(np.maximum(norms, 1e-300)))).astype(int)
    out: list[PieceStep | None] = [None] * len(F)
    for p in np.unique(powers):
        chosen = np.flatnonzero(powers == p)
        for start in range(0, len(chosen), CHUNK):
            group = chosen[start:start + CHUNK]
            parts = 2 ** int(p)
            if callable(columns):
                at = _node_fractions(parts)
                chosen_columns = columns(group, at).reshape(len(group), parts, len(NODES),
                                                            -1, len(scale)) / scale
            else:
                chosen_columns = columns[group] / scale
            steps = _group(balanced[group], chosen_columns, lengths[group] / parts, parts)
            for index, (phi, responses) in zip(group.tolist(), steps):
                out[index] = PieceStep(phi / ratio, responses * scale[None, :, None])
    return out


def node_transports(F: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For steps of ``length`` [s] with the constant F (n, n) [1/s]: the transition Phi
    (n, n), the weighted transitions sqrt(w_i) expm(F u_i) from each quadrature node to the
    step's end (c, n, n), and the nodes' places as fractions of the step from its start
    (c,): a step's responses to columns L_j(t) at those places are the products of the two.
    Steps of one length on one piece share them, whatever their noise. They are the
    responses of ``piece_steps`` to the unit columns e_j."""
    F = np.asarray(F, dtype=float)
    step = piece_steps(F[None], np.eye(len(F))[None], np.array([float(length)]))[0]
    return step.phi, step.responses, _node_fractions(len(step.responses) // len(NODES))


def column_noises(F: np.ndarray, columns: np.ndarray, dt: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Transition and the discrete noise of each rank-one input, by quadrature.

    Qd_j = int_0^dt expm(F s) L_j L_j' expm(F s)' ds for the columns L_j (k, n), the same
    integral as the Van Loan step of the noise L_j L_j', from the exponentials of the
    balanced F at Gauss-Legendre nodes (instead of k exponentials of size 2n): one piece of
    ``piece_steps``.

    Returns Phi (n, n) and Qd (k, n, n).
    """
    step = piece_steps(np.asarray(F, dtype=float)[None], np.asarray(columns, dtype=float)[None],
                       np.array([float(dt)]))[0]
    return step.phi, step.unit_noises()


def _node_fractions(parts: int) -> np.ndarray:
    """Where the nodes of a piece of ``parts`` equal parts lie, as fractions of it from its
    start (parts * nodes,): part q counted back from the end, its nodes u back from its end."""
    back = (np.arange(parts)[:, None] + 0.5 * (NODES[None, :] + 1.0)) / parts
    return (1.0 - back).ravel()


def _degree(norm: float) -> int:
    """The least Taylor degree whose remainder bound at this 1-norm (at most 1) is below
    REMAINDER, at most DEGREE."""
    term = 1.0
    for d in range(1, DEGREE + 1):
        term *= norm / d
        if term * norm / (d + 1) < REMAINDER:
            return d
    return DEGREE


def _group(A: np.ndarray, columns: np.ndarray, h: np.ndarray, parts: int):
    """Balanced stacks: A (G, n, n), columns (G, k, n), or (G, parts, nodes, k, n) at every
    node (``_node_fractions``), part length h (G,), parts per piece."""
    G, n, _ = A.shape
    scaled = A * h[:, None, None]
    degree = _degree(float(np.abs(scaled).sum(axis=1).max()))
    terms = np.empty((degree + 1, G, n, n))
    terms[0] = np.eye(n)
    for d in range(1, degree + 1):
        terms[d] = terms[d - 1] @ scaled / d
    fractions = np.concatenate([0.5 * (NODES + 1.0), [1.0]])
    weights = fractions[:, None] ** np.arange(degree + 1)                          # (9, d+1)
    exps = np.tensordot(weights, terms, 1)                                          # (9, G, n, n)
    weight = np.sqrt(0.5 * h[None, :, None, None] * NODE_WEIGHTS[:, None, None, None])
    part = exps[-1]
    if columns.ndim == 3:                        # the same columns at every node and part
        response = (exps[:-1] @ np.swapaxes(columns, 1, 2)[None]) * weight     # (8, G, n, k)
        blocks = [response]
        power = part
        for _ in range(1, parts):
            blocks.append(power[None] @ response)
            power = power @ part
    else:
        at_nodes = np.moveaxis(np.swapaxes(columns, -1, -2), 2, 0)          # (8, G, p, n, k)
        power = np.broadcast_to(np.eye(n), part.shape)
        blocks = []
        for q in range(parts):
            blocks.append(power[None] @ ((exps[:-1] @ at_nodes[:, :, q]) * weight))
            power = power @ part
    responses = np.concatenate(blocks)                                              # (8p, G, n, k)
    return [(power[g], responses[:, g]) for g in range(G)]
