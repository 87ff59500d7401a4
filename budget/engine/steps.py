"""The exact steps over the pieces: transitions Phi [-] and discrete noises Qd [state²].

Over a step of dt [s] with constant F [1/s] and noise G Qc G' [state²/s], Van Loan's matrix
exponential gives Phi and Qd exactly (``van_loan``), and P <- Phi P Phi' + Qd (``coarse_step``;
``sandwich`` for a stack of P); the discrete noises Qd_j of the unit inputs j, of which every
source's Qd is a weighted sum, come by quadrature (``budget.engine.piece_steps``). The output
times are cut into elementary steps at the ends of pieces and into parts of at most MAX_STEP
[s] (``elementary_steps``), and each distinct step, a piece and a length, is computed once and
shared by the total's march and the sources' (``StepCache``); the steps over the whole pieces
whose F varies are computed all at once (``whole_steps``), with the noise taken at every
quadrature node on a piece whose G turns along it (``turning_pieces``, ``node_columns``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, matrix_balance

from budget.engine.piece_steps import PieceStep, piece_steps
from budget.engine.pieces import FSeries, Piece

MAX_STEP = 60.0
"""Longest single Van Loan step [s]; longer ones are cut into equal parts. Long steps lose
accuracy to rounding in the near-singular directions of a single source's covariance."""

Jumps = Sequence[tuple[float, np.ndarray]]
"""Instantaneous linear maps of the state: (time [s], J (n, n)), x <- J x at that time."""

BATCH = 8
"""Shortest run of equal steps whose outputs the marches fill in a batch [steps] (the total's,
``budget.engine.interpolation``, and the sources', ``budget.engine.sources``)."""


def van_loan(F: np.ndarray, noise: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Transition and discrete noise of one step with constant F.

    Parameters
    ----------
    F : (n, n) system matrix [1/s]; noise : (n, n) G Qc G' [state²/s], or a stack (k, n, n)
        of such matrices sharing F; dt : step [s].

    Returns
    -------
    Phi : (n, n) = expm(F dt); Qd : (n, n) or (k, n, n), the integral of
        Phi(s) noise Phi(s)' over the step [state²].

    The states are first rescaled by powers of two that balance F (states in rad and in m
    differ by 1e7), and each noise matrix by a factor that brings it to the size of F dt (the
    upper-right block of the exponential is linear in it), so that the exponential is taken
    at the accuracy of F alone. Phi is expm(F dt) itself, identical for every noise.
    """
    n = F.shape[0]
    noise = np.asarray(noise, dtype=float)
    _, (scale, _) = matrix_balance(F, permute=False, separate=True)
    ratio = scale[None, :] / scale[:, None]
    balanced = F * ratio * dt
    stack = noise.reshape((-1, n, n)) / np.outer(scale, scale) * dt
    size = np.abs(stack).max(axis=(1, 2))
    factor = np.where(size > 0, max(np.abs(balanced).max(), 1.0) / np.where(size > 0, size, 1.0),
                      1.0)
    block = np.zeros((stack.shape[0], 2 * n, 2 * n))
    block[:, :n, :n] = -balanced
    block[:, :n, n:] = stack * factor[:, None, None]
    block[:, n:, n:] = balanced.T
    upper = expm(block)[:, :n, n:] / factor[:, None, None]
    phi = expm(balanced)
    qd = phi @ upper
    qd = 0.5 * (qd + np.swapaxes(qd, -1, -2)) * np.outer(scale, scale)
    return phi / ratio, qd.reshape(noise.shape)


def unit_noises(G: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """G e_j e_j' G' for the unit inputs j listed in ``inputs``: (k, n, n) [state²/s per q]."""
    columns = G[:, inputs].T
    return columns[:, :, None] * columns[:, None, :]


def coarse_step(P: np.ndarray, F: np.ndarray, noise: np.ndarray, dt: float, cache: dict
                ) -> np.ndarray:
    """P (n, n) after dt [s] with constant F [1/s] and noise (n, n) [state²/s], one Van Loan
    step; steps of the same F and length are computed once, in ``cache``."""
    if dt <= 0:
        return P
    key = (F.tobytes(), round(dt, 9))
    if key not in cache:
        cache[key] = van_loan(F, noise, dt)
    phi, qd = cache[key]
    P = phi @ P @ phi.T + qd
    return 0.5 * (P + P.T)


def sandwich(phi: np.ndarray, stack: np.ndarray) -> np.ndarray:
    """phi X phi' (J, k, k) for every symmetric X of a stack (J, n, n) and phi (k, n),
    symmetrised, as two products of all J n rows with phi' (two large matrix products
    instead of 2 J small ones)."""
    count, n, _ = stack.shape
    k = len(phi)
    half = (stack.reshape(count * n, n) @ phi.T).reshape(count, n, k)          # X phi'
    full = (np.swapaxes(half, 1, 2).reshape(count * k, n) @ phi.T).reshape(count, k, k)
    return 0.5 * (full + np.swapaxes(full, 1, 2))


@dataclass(frozen=True)
class Steps:
    """Elementary steps from each time to the next, cut at the ends of pieces, as arrays.

    piece : (N,) piece index; length : (N,) [s]; reached : (N,) index of the time the step
    reaches, or -1 inside an interval; jump : (N,) index of the jump applied at the step's end,
    or -1.
    """

    piece: np.ndarray
    length: np.ndarray
    reached: np.ndarray
    jump: np.ndarray


def elementary_steps(pieces: Sequence[Piece], times: np.ndarray, jump_times: Sequence[float] = (),
                     whole: frozenset[int] = frozenset()) -> Steps:
    """The elementary steps over increasing ``times`` [s]; ``jump_times`` [s] are piece ends.

    An interval inside one piece and at most MAX_STEP long is one step (found for all such
    intervals at once); the others are cut at piece ends and into parts of at most MAX_STEP,
    except the pieces listed in ``whole``, which are one step of their own whatever their
    length (their steps are taken by quadrature, ``piece_steps``, not by Van Loan).
    """
    times = np.asarray(times, dtype=float)
    if np.any(np.diff(times) <= 0):
        raise ValueError("times must strictly increase")
    jump_times = np.asarray(sorted(jump_times), dtype=float)

    def jump_at(t):
        """Index in jump_times of each t, or -1."""
        t = np.asarray(t, dtype=float)
        if not len(jump_times):
            return np.full(t.shape, -1)
        index = np.minimum(np.searchsorted(jump_times, t), len(jump_times) - 1)
        return np.where(jump_times[index] == t, index, -1)

    ends = np.array([p.end for p in pieces])
    last = len(pieces) - 1
    start, target = times[:-1], times[1:]
    first = np.minimum(np.searchsorted(ends, start, side="right"), last)
    starts = np.array([p.start for p in pieces])
    entire = (np.isin(first, list(whole)) & (start == starts[first])
              & (target == ends[first]))
    simple = (((target <= ends[first]) | (first == last))
              & ((target - start <= MAX_STEP) | entire))
    rows: dict[int, list[tuple[int, float, int, int]]] = {}
    for index in np.flatnonzero(~simple):
        t, stop, cut = float(start[index]), float(target[index]), []
        while t < stop:
            k = min(int(np.searchsorted(ends, t, side="right")), last)
            end = min(pieces[k].end, stop) if k < last else stop
            entire = k in whole and t == pieces[k].start and end == pieces[k].end
            parts = 1 if entire else int(np.ceil((end - t) / MAX_STEP))
            cut += [(k, (end - t) / parts, -1, -1)] * (parts - 1)
            cut.append((k, (end - t) / parts, -1, int(jump_at(end))))
            t = end
        cut[-1] = (*cut[-1][:2], index + 1, cut[-1][3])
        rows[index] = cut
    count = np.ones(len(start), dtype=int)
    count[list(rows)] = [len(r) for r in rows.values()]
    at = np.cumsum(count) - count
    steps = Steps(np.empty(count.sum(), dtype=int), np.empty(count.sum()),
                   np.empty(count.sum(), dtype=int), np.empty(count.sum(), dtype=int))
    steps.piece[at[simple]] = first[simple]
    steps.length[at[simple]] = (target - start)[simple]
    steps.reached[at[simple]] = np.flatnonzero(simple) + 1
    steps.jump[at[simple]] = jump_at(target[simple])
    for index, cut in rows.items():
        where = slice(at[index], at[index] + len(cut))
        steps.piece[where], steps.length[where], steps.reached[where], steps.jump[where] = \
            np.array(cut).T
    return steps


class StepCache:
    """Steps per (piece, length), computed once and shared by both passes: the total by Van
    Loan, the unit inputs by quadrature (``budget.engine.piece_steps.column_noises``)."""

    def __init__(self, pieces, G, Qc, inputs):
        self.pieces, self.G, self.inputs, self.Qc = pieces, G, inputs, Qc
        self.noise = G @ Qc @ G.T
        self.unit = unit_noises(G, inputs)
        self.columns = G[:, inputs].T
        self.total: dict = {}
        self.split: dict = {}
        self.tables: dict = {}

    def total_step(self, k: int, dt: float):
        key = (k, round(dt, 9))
        if key not in self.total:
            self.total[key] = self.step_of(self.pieces[k], dt)
        return self.total[key]

    def step_of(self, piece: Piece, dt: float):
        """Phi, Phi' and Qd of a step of ``dt`` [s] on any piece (not cached)."""
        phi, qd = van_loan(piece.F, piece.noise(piece.input_noise(self.noise, self.Qc)), dt)
        return phi, np.ascontiguousarray(phi.T), qd

    def whole_step_of(self, piece: Piece, G_series: FSeries | None):
        """Phi, Phi' and Qd over the whole of any piece (not cached): where its G turns along
        it, by quadrature with G from ``G_series`` at every node, as ``whole_steps``."""
        if not turning_pieces([piece], G_series) or not len(self.inputs):
            return self.step_of(piece, piece.end - piece.start)
        step = piece_steps(piece.F[None], node_columns([piece], G_series, self.inputs),
                           np.array([piece.end - piece.start]))[0]
        qd = step.total_noise(np.diag(self.Qc)[self.inputs])
        return step.phi, np.ascontiguousarray(step.phi.T), 0.5 * (qd + qd.T)

    def total_table(self, k: int, dt: float, count: int):
        """Phi_r, Qd_r of r = 1..count equal steps (count, n, n) each, by the recursion."""
        key = (k, round(dt, 9), count)
        if key not in self.tables:
            phi, phi_t, qd = self.total_step(k, dt)
            table = np.empty((2, count, *phi.shape))
            table[:, 0] = phi, qd
            for r in range(1, count):
                table[0, r] = phi @ table[0, r - 1]
                table[1, r] = phi @ table[1, r - 1] @ phi_t + qd
            self.tables[key] = table
        return self.tables[key]

    def unit_step(self, k: int, dt: float):
        key = (k, round(dt, 9))
        if key not in self.split:
            if len(self.inputs):
                self.split[key] = self.pieces[k].unit_noises(self.G, self.inputs, dt)
            else:
                self.split[key] = (self.total_step(k, dt)[0], self.unit)
        return self.split[key]


def turning_pieces(pieces: Sequence[Piece], G_series: FSeries | None) -> list[int]:
    """The indices of the pieces whose G varies along them (their own G differs between its
    Gauss points), where G comes from ``G_series``: their steps take the noise at every
    quadrature node (``piece_steps``)."""
    if G_series is None:
        return []
    return [k for k, piece in enumerate(pieces)
            if piece.G is not None and not np.array_equal(piece.G[0], piece.G[1])]


def whole_steps(cache: StepCache, pieces: Sequence[Piece], inputs: np.ndarray,
                G_series: FSeries | None = None) -> dict:
    """The steps over each whole piece whose F varies, all at once (``piece_steps``: one call
    for the pieces on the model's G, one for those with their own, one for those whose G
    varies along them, taken from ``G_series`` at every node), by piece index; each also
    enters the cache as the total step of its length. A piece with r columns per input has
    r times the quadrature nodes' responses of each input."""
    varying = [k for k, piece in enumerate(pieces) if piece.samples is not None]
    turning = turning_pieces(pieces, G_series)
    by_rows: dict[int, list[int]] = {}
    columns = {k: pieces[k].input_columns(cache.G, inputs)                   # (r, k, n)
               for k in sorted(set(varying) - set(turning))}
    for k in columns:
        by_rows.setdefault(len(columns[k]), []).append(k)
    intensities = np.diag(cache.Qc)[inputs]
    whole = {}
    groups = [(rows, chosen, None) for rows, chosen in by_rows.items()]
    if turning:
        groups.append((1, turning, node_columns([pieces[k] for k in turning], G_series,
                                                 inputs)))
    for rows, chosen, at_nodes in groups:
        lengths = np.array([pieces[k].end - pieces[k].start for k in chosen])
        stacked = at_nodes if at_nodes is not None else np.array(
            [columns[k].reshape(-1, columns[k].shape[-1]) for k in chosen])
        steps = piece_steps(np.array([pieces[k].F for k in chosen]), stacked, lengths)
        for k, h, step in zip(chosen, lengths.tolist(), steps):
            if rows > 1:                  # (c, n, r k) -> (r c, n, k): each row one more node
                c, n, _ = step.responses.shape
                step = PieceStep(step.phi, np.moveaxis(
                    step.responses.reshape(c, n, rows, -1), 2, 0).reshape(rows * c, n, -1))
            total = step.total_noise(intensities)
            cache.total[(k, round(h, 9))] = (step.phi, np.ascontiguousarray(step.phi.T),
                                             0.5 * (total + total.T))
            whole[(k, round(h, 9))] = step
    return whole


def node_columns(pieces: Sequence[Piece], G_series: FSeries, inputs: np.ndarray
                  ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The lifted noise columns (I + D) G(t) e_j of the unit ``inputs`` at fractions of the
    ``pieces``, G from ``G_series`` (``budget.engine.piece_steps.NodeColumns``)."""
    def at_nodes(chosen: np.ndarray, fractions: np.ndarray) -> np.ndarray:
        starts = np.array([pieces[k].start for k in chosen.tolist()])
        lengths = np.array([pieces[k].end - pieces[k].start for k in chosen.tolist()])
        G = G_series((starts[:, None] + fractions[None, :] * lengths[:, None]).ravel())
        G = G[:, :, inputs].reshape(len(chosen), len(fractions), G.shape[1], len(inputs))
        lift = np.eye(G.shape[2]) + np.array([pieces[k].D for k in chosen.tolist()])
        return np.swapaxes(lift[:, None] @ G, -1, -2)                    # (K, c, k, n)
    return at_nodes
