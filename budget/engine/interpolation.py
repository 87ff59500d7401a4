"""The total covariance at the output times: marched exactly between piece ends, interpolated inside.

P [state²] is marched by the exact steps of ``budget.engine.steps``, output to output where F
is constant and from piece end to piece end where it varies; the outputs inside such a piece are
interpolated from P and its first three derivatives at the piece's two ends (septic Hermite,
``budget.engine.hermite``), the derivatives from the quartics of F and of the noise through the
piece's five samples. Where the interpolation's error estimate exceeds ``tolerance`` (relative
to the state sigmas [-]) the piece is halved, at most MAX_HALVINGS times. A run of K >= BATCH
equal steps is marched at every ceil(sqrt(K))-th step only, the outputs between filled in
batches; each output keeps the block of the states the outputs read, and the whole P is kept
only where the interpolation or the check of positive semi-definiteness needs it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from budget.engine import hermite
from budget.engine.pieces import G_POINTS, SAMPLES, FSeries, Piece, magnus_pieces, sampled
from budget.engine.steps import BATCH, Jumps, StepCache, Steps, elementary_steps, sandwich, turning_pieces
from budget.progress import Advance

CHECKED_OUTPUTS = 128
"""Marched outputs whose whole P is checked for positive semi-definiteness [-]."""

MAX_HALVINGS = 12
"""Most halvings of a piece whose interpolation error estimate exceeds the tolerance [-]."""

INTERPOLATION_CHUNK = 256
"""Pieces whose outputs are interpolated together (bounds the memory of their derivatives)."""


def _runs(steps: Steps) -> list[tuple[int, int]]:
    """(first, count) of each run of equal steps that all reach an output, no jump inside."""
    same = ((steps.piece[1:] == steps.piece[:-1]) & (steps.length[1:] == steps.length[:-1])
            & (steps.reached[1:] >= 0) & (steps.reached[:-1] >= 0) & (steps.jump[:-1] < 0))
    starts = np.concatenate([[0], np.flatnonzero(~same) + 1])
    return list(zip(starts.tolist(), np.diff(np.append(starts, len(steps.piece))).tolist()))


class _Outputs:
    """P where the march reaches a row: ``block`` (outputs, k, k) holds the block of the
    ``kept`` states (all where None) at the output rows (those below ``outputs``), ``whole``
    the whole P by row at the rows ``needed`` (the ends of the pieces whose outputs are
    interpolated)."""

    def __init__(self, outputs: int, n: int, kept: np.ndarray | None, needed: set[int]):
        self.outputs, self.kept, self.needed = outputs, kept, needed
        size = n if kept is None else len(kept)
        self.block = np.empty((outputs, size, size))
        self.whole: dict[int, np.ndarray] = {}

    def put(self, row: int, P: np.ndarray) -> None:
        """Store the symmetric P (n, n) at ``row``."""
        if row < self.outputs:
            self.block[row] = P if self.kept is None else P[np.ix_(self.kept, self.kept)]
        if row in self.needed:
            self.whole[row] = P.copy()

    def put_run(self, rows: slice, phi: np.ndarray, anchors: np.ndarray, qd: np.ndarray
                ) -> None:
        """Store Phi A Phi' + Qd at the output ``rows`` for the anchors A (K, n, n)."""
        for index, row in enumerate(range(rows.start, rows.stop, rows.step)):
            if row in self.needed:
                self.whole[row] = sandwich(phi, anchors[index:index + 1])[0] + qd
        if self.kept is not None:
            phi, qd = phi[self.kept], qd[np.ix_(self.kept, self.kept)]
        self.block[rows] = sandwich(phi, anchors) + qd


def _march_total(cache: StepCache, steps: Steps, P: _Outputs, P0: np.ndarray, jumps: Jumps,
                 advance: Advance, before: dict | None = None) -> None:
    """Fill the store P from the symmetric P0 (stored at row 0) by P <- Phi P Phi' + Qd over
    the steps, jumps applied; every stored P is symmetrised. ``before`` (if given) receives,
    by row, P just before each jump at an output time.

    In a run of K >= BATCH equal steps from P(0), P is marched only at every M-th step,
    M = ceil(sqrt(K)), and the outputs between are filled for all anchors j at once:
    P(j M + r) = Phi_r P(j M) Phi_r' + Qd_r, one batched product per r.
    """
    current = np.array(P0, dtype=float)
    P.put(0, current)
    work = np.empty_like(current)
    for done, (first, count) in enumerate(_runs(steps)):
        k, dt = int(steps.piece[first]), float(steps.length[first])
        if count < BATCH or steps.reached[first + count - 1] - steps.reached[first] != count - 1:
            phi, phi_t, qd = cache.total_step(k, dt)
            for step in range(first, first + count):
                np.matmul(phi, current, out=work)
                np.matmul(work, phi_t, out=current)
                current += qd
                if steps.reached[step] >= 0:
                    P.put(int(steps.reached[step]), 0.5 * (current + current.T))
        else:
            size = int(np.ceil(np.sqrt(count)))
            phis, qds = cache.total_table(k, dt, size)
            anchors = np.empty(((count - 1) // size + 1, *current.shape))
            anchors[0] = current
            for j in range(1, len(anchors)):
                anchor = phis[-1] @ anchors[j - 1] @ phis[-1].T + qds[-1]
                anchors[j] = 0.5 * (anchor + anchor.T)
            base = int(steps.reached[first]) - 1
            for r in range(1, size + 1):
                reach = slice(base + r, base + count + 1, size)
                some = len(range(reach.start, reach.stop, size))
                P.put_run(reach, phis[r - 1], anchors[:some], qds[r - 1])
            if P.kept is None:
                current = P.block[base + count].copy()
            else:                                              # the run's last P, whole
                j = (count - 1) // size
                r = count - j * size
                current = sandwich(phis[r - 1], anchors[j:j + 1])[0] + qds[r - 1]
            if base + count in P.needed:
                P.whole[base + count] = current.copy()
        last = first + count - 1
        if steps.jump[last] >= 0:
            J = jumps[steps.jump[last]][1]
            if before is not None and steps.reached[last] >= 0:
                before[int(steps.reached[last])] = 0.5 * (current + current.T)
            current = sandwich(J, current[None])[0]
            if steps.reached[last] >= 0:
                P.put(int(steps.reached[last]), current)
        current = 0.5 * (current + current.T)
        if done % 64 == 0:
            advance(0.7 * first / len(steps.piece))


def fill_interpolated(cache: StepCache, pieces: Sequence[Piece], times: np.ndarray,
                      P0: np.ndarray, jumps: Jumps, advance: Advance, F_series: FSeries,
                      G_series: FSeries | None, tolerance: float,
                      kept: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """P (T, k, k) at ``times`` [s] from P0, the block of the ``kept`` states (all where
    None): marched from piece end to piece end where F varies (the outputs inside such a
    piece interpolated, ``budget.engine.hermite``), and output to output where it is constant
    (exact there). Returns P, the mask (T,) of the interpolated outputs (their variances are
    within the tolerance, but an interpolated P is not positive semi-definite by
    construction: where P is nearly singular, an eigenvalue may go below zero by about the
    tolerance times its scale) and the whole P at up to CHECKED_OUTPUTS of the other
    outputs, evenly spread, for the check of positive semi-definiteness.

    The march keeps the whole P only at the ends of the interpolated pieces (``_Outputs``):
    a 24 h flight on a 1 s grid holds 504 MB of P in 27 states, 56 MB in the 9 that its
    outputs read."""
    varying = [k for k, piece in enumerate(pieces) if piece.samples is not None]
    starts = np.array([pieces[k].start for k in varying])
    ends = np.array([pieces[k].end for k in varying])
    first = np.searchsorted(times, starts, side="right")
    last = np.searchsorted(times, ends, side="left")
    inner = [(k, a, b) for k, a, b in zip(varying, first.tolist(), last.tolist()) if b > a]
    skipped = np.zeros(len(times), dtype=bool)
    for _, a, b in inner:
        skipped[a:b] = True
    bounds = [t for k, _, _ in inner for t in (pieces[k].start, pieces[k].end)]
    march_times = np.union1d(times[~skipped], bounds)
    output = np.minimum(np.searchsorted(times, march_times), len(times) - 1)
    is_output = times[output] == march_times
    row = np.where(is_output, output, len(times) + np.cumsum(~is_output) - 1)
    ends_at = set(row[np.searchsorted(march_times, bounds)].tolist())
    plain = np.flatnonzero(~skipped)
    checked = plain[:: max(1, len(plain) // CHECKED_OUTPUTS)].tolist()
    marched = _Outputs(len(times), len(P0), kept, ends_at | set(checked))
    steps = elementary_steps(pieces, march_times, [t for t, _ in jumps],
                             frozenset(turning_pieces(pieces, G_series)))
    steps.reached[:] = np.where(steps.reached >= 0, row[steps.reached], -1)
    before: dict = {}
    _march_total(cache, steps, marched, P0, jumps, advance, before)
    P = marched.block
    noise = cache.noise
    weights = hermite.end_weights(SAMPLES)
    by_count: dict[int, list] = {}
    for k, a, b in inner:
        by_count.setdefault(b - a, []).append((k, a, b))
    for group in by_count.values():
        for first in range(0, len(group), INTERPOLATION_CHUNK):
            chunk = group[first:first + INTERPOLATION_CHUNK]
            chosen = [pieces[k] for k, _, _ in chunk]
            at_start = row[np.searchsorted(march_times, [p.start for p in chosen])]
            at_end = row[np.searchsorted(march_times, [p.end for p in chosen])]
            P_start = np.array([marched.whole[int(i)] for i in at_start])
            P_end = np.array([before.get(int(i), marched.whole[int(i)]) for i in at_end])
            A, M = _derivative_data(chosen, weights[:, :hermite.ORDER], noise, cache.Qc)
            ends = [hermite.derivatives(P_x, A[:, e], M[:, e])
                    for e, P_x in enumerate((P_start, P_end))]
            at = np.array([times[a:b] for _, a, b in chunk])
            starts = np.array([[p.start] for p in chosen])
            fractions = (at - starts) / (np.array([[p.end] for p in chosen]) - starts)
            values, error = hermite.interpolate(ends[0], ends[1], fractions, kept)
            for j, (k, a, b) in enumerate(chunk):
                if error[j].max() <= tolerance:
                    P[a:b] = values[j]
                else:
                    P[a:b] = _interpolate_piece(pieces[k], P_start[j], P_end[j], times[a:b],
                                                weights, noise, cache, F_series, G_series,
                                                tolerance, kept)
    return P, skipped, np.array([marched.whole[i] for i in checked])


def _derivative_data(pieces: Sequence[Piece], weights: np.ndarray, noise: np.ndarray,
                     Qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_d = d^d/ds^d (h F) and M_d = d^d/ds^d (h N) at both ends of each piece, from the
    quartics through its samples: (D, 2, K, n, n) each, indexed (d, end, piece), for the D
    derivatives d = 0..D-1 that the end ``weights`` (2, D, 5) give. ``noise`` is
    G Qc G' of the model's G, for pieces without their own G."""
    h = np.array([p.end - p.start for p in pieces])[None, None, :, None, None]
    samples = np.array([p.F[None].repeat(len(SAMPLES), 0) if p.samples is None  # F constant
                        else p.samples for p in pieces])                  # (K, 5, n, n)
    A = h * np.einsum("eds,ksij->dekij", weights, samples)
    if all(p.g_samples is None and p.G is None for p in pieces):     # the model's G: constant
        M = np.zeros((len(A), 1, 1, *noise.shape))
        M[0] = noise
        return A, np.broadcast_to(M * h, A.shape)
    M = np.zeros_like(A)
    for j, piece in enumerate(pieces):
        if piece.g_samples is not None:                  # G varies over the piece
            g = piece.g_samples
            M[:, :, j] = np.einsum("eds,sij->deij", weights, g @ Qc @ np.swapaxes(g, 1, 2))
        else:                                            # the model's G, or the piece's own
            M[0, :, j] = piece.input_noise(noise, Qc)
    return A, M * h


def _interpolate_piece(piece: Piece, P_start: np.ndarray, P_end: np.ndarray,
                       at: np.ndarray, weights: np.ndarray, noise: np.ndarray,
                       cache: StepCache, F_series: FSeries, G_series: FSeries | None,
                       tolerance: float, kept: np.ndarray | None = None, depth: int = 0
                       ) -> np.ndarray:
    """P at the times ``at`` [s] inside a piece whose F (or G) varies, from P at its ends
    (the block of the ``kept`` states): septic Hermite interpolation, its error estimated
    against the degree-9 polynomial (all four derivatives of the end ``weights``); where that
    estimate exceeds ``tolerance`` the piece is halved (its middle from a step of the first
    half) and each half interpolated."""
    h = piece.end - piece.start
    A, M = _derivative_data([piece], weights, noise, cache.Qc)
    ends = [hermite.derivatives(P_x, A[:, e, 0], M[:, e, 0])
            for e, P_x in enumerate((P_start, P_end))]
    values, error = hermite.interpolate(ends[0], ends[1], (at - piece.start) / h, kept)
    if error.max() <= tolerance or depth >= MAX_HALVINGS:
        return values
    middle = 0.5 * (piece.start + piece.end)
    starts = np.array([piece.start, middle])
    lengths = np.array([middle - piece.start, piece.end - middle])
    halves = magnus_pieces(((piece.start, middle), (middle, piece.end)),
                           sampled(F_series, starts, lengths),
                           None if G_series is None
                           else sampled(G_series, starts, lengths, G_POINTS),
                           keep_samples=True)
    phi, phi_t, qd = cache.whole_step_of(halves[0], G_series)
    P_middle = phi @ P_start @ phi_t + qd
    P_middle = 0.5 * (P_middle + P_middle.T)
    out = np.empty((len(at), *values.shape[1:]))
    split = int(np.searchsorted(at, middle))
    exact = split < len(at) and at[split] == middle
    if exact:
        out[split] = P_middle if kept is None else P_middle[np.ix_(kept, kept)]
    for (lo, hi), half, (P_a, P_b) in zip(((0, split), (split + exact, len(at))), halves,
                                           ((P_start, P_middle), (P_middle, P_end))):
        if hi > lo:
            out[lo:hi] = _interpolate_piece(half, P_a, P_b, at[lo:hi], weights, noise, cache,
                                            F_series, G_series, tolerance, kept, depth + 1)
    return out
