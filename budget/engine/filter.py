"""Aided covariance analysis: an error-state Kalman filter, covariance only.

Between fixes the covariance of the spec's own error model is propagated exactly over steps of
constant coefficients (the pieces of ``budget.engine.pieces``, the steps of
``budget.engine.steps``): P <- Phi P Phi' + Qd. At each fix instant (the schedule of
``budget.model.aiding``: every aid on its own grid k / rate, outside the outages that remove
it) the rows of every aid that fixes then make one update: the gain K = P H' (H P H' + R)^-1,
in Joseph form P <- (I - K H) P (I - K H)' + K R K', valid for any gain and so kept symmetric
and positive. A row not taken at that instant is a zero row of H: its gain column is exactly
zero, so it leaves P and every source's covariance as they are.

The budget stays additive: the gains are those of the total, and every source's covariance P_s
goes through the same closed loop, P_s <- (I - K H) P_s (I - K H)' + K R_s K' at a fix and
P_s <- Phi P_s Phi' + Qd_s between, with R_s its part of R (a measurement-noise axis) and Qd_s
its part of Qd; both recursions are linear in (P0, Qd, R), so the per-source covariances add up
to the total at every time. Every output at a fix time is taken just BEFORE the fix is
processed. A fix and the step after it are one map, P <- M P M' + (Phi K) R (Phi K)' + Qd with
M = Phi (I - K H); the sources are brought up to date only where they are output, by folding the
chain of these maps backwards (``_SourceBlocks``, docs/aiding.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, lapack

from budget.engine.covariance import Propagation, check_covariance, mission_pieces
from budget.engine.filter_references import filter_references
from budget.engine.piece_steps import node_transports
from budget.engine.pieces import DEFAULT_TOLERANCE, MAX_PIECE, drift, inner_step_maps, sampled
from budget.engine.steps import MAX_STEP, sandwich, turning_pieces
from budget.model.aiding import Measurements
from budget.progress import Advance


@dataclass
class Trace:
    """The discrete system the filter ran, in order, for independent checks: ("step", Phi,
    Qd), ("jump", J, None), ("fix", H, R (k, k)) and ("output", index into the output
    times, None)."""

    operations: list


FACTOR_CUT = 1e-15
"""Eigenvalues of a unit input's discrete noise below this fraction of its largest (in
correlation scaling) are dropped from its factor: rounding, not noise [-]."""


STEP_BATCH = 256
"""Steps that depend on where they lie, computed together ahead of their use [steps]: each
has matrices of its own, so the batch bounds the memory they hold."""


class _Steps:
    """One step of a piece, cached by length: Phi, the total Qd and a factor L (n, J, r) of
    the discrete noise of every unit input j, Qd_j = L_j L_j' (Qd = sum_j q_j Qd_j).

    Two kinds of step depend on where they lie, not only on their length; they are computed
    STEP_BATCH at a time in the order they are asked for (``prepare``): those on a piece whose
    G varies along it (``turning_pieces``), taken by quadrature with G at every node, and
    those strictly inside a piece whose F varies, mapped by ``inner_step_maps`` so that the
    outputs and the fixes inside a piece lose the error of first order in F's variation (a fix
    inside a piece would otherwise restart that first-order error at every fix)."""

    def __init__(self, pieces, model):
        self.pieces = pieces
        self.F_series = model.F_series
        self.inputs = np.flatnonzero(np.diag(model.Qc) > 0)
        self.G = model.G
        self.G_series = model.G_series if model.varies_G else None
        self.turning = frozenset(turning_pieces(pieces, self.G_series)
                                 if len(self.inputs) else ())
        self.varies = frozenset(k for k, piece in enumerate(pieces) if piece.D.any())
        self.total = np.diag(model.Qc)[self.inputs]
        self.n = len(model.states)
        self.cache: dict = {}
        self.queue: list[tuple[int, float, float]] = []
        self.batch: dict = {}

    def _inside(self, k: int, t: float, dt: float) -> bool:
        """Whether the step of dt [s] from t [s] lies strictly inside piece k, whose F varies."""
        if k not in self.varies:
            return False
        piece = self.pieces[k]
        slack = 1e-9 * (piece.end - piece.start)
        return t > piece.start + slack or t + dt < piece.end - slack

    def _placed(self, k: int, t: float, dt: float) -> bool:
        """Whether the step of dt [s] from t [s] on piece k depends on where it lies."""
        return k in self.turning or self._inside(k, t, dt)

    def prepare(self, wanted: Sequence[tuple[int, float, float]]) -> None:
        """The steps (piece index, start [s], length [s]) that will be asked for, in order:
        those that depend on where they lie are computed from them, a batch at a time."""
        self.queue = [(k, t, dt) for k, t, dt in wanted if self._placed(k, t, dt)]
        self.queue.reverse()                                     # popped from the end

    def _next_batch(self) -> None:
        """The next STEP_BATCH placed steps: each one's plain step (``_turning_steps`` or the
        cache), then, inside a piece whose F varies, its ``inner_step_maps`` (on a turning
        piece the noise is mapped at each node of the quadrature instead)."""
        chunk = [self.queue.pop() for _ in range(min(STEP_BATCH, len(self.queue)))]
        inner = [step for step in chunk if self._inside(*step)]
        owners = sorted({k for k, _, _ in inner})
        pieces = [self.pieces[k] for k in owners]
        starts = np.array([piece.start for piece in pieces])
        lengths = np.array([piece.end - piece.start for piece in pieces])
        samples = dict(zip(owners, sampled(self.F_series, starts, lengths))) if owners else {}
        turning = [step for step in chunk if step[0] in self.turning]
        plain = self._turning_steps(turning, samples) if turning else {}
        self.batch = {}
        for k, t, dt in chunk:
            if not self._inside(k, t, dt):
                self.batch[self._key(k, dt, t)] = plain.get((k, t, dt)) or self._cached(k, dt)
        if not inner:
            return
        steps = [plain.get(step) or self._cached(step[0], step[2]) for step in inner]
        length = np.array([self.pieces[k].end - self.pieces[k].start for k, _, _ in inner])
        fractions = np.clip(np.array([(t - self.pieces[k].start, t + dt - self.pieces[k].start)
                                      for k, t, dt in inner]) / length[:, None], 0.0, 1.0)
        before, after, lift = inner_step_maps(np.array([samples[k] for k, _, _ in inner]),
                                              length,
                                              np.array([self.pieces[k].D for k, _, _ in inner]),
                                              fractions[:, 0], fractions[:, 1])
        phis = np.array([step[0] for step in steps])
        phis = np.swapaxes(np.linalg.solve(np.swapaxes(before, 1, 2),
                                           np.swapaxes(after @ phis, 1, 2)), 1, 2)
        mapped = [i for i, (k, _, _) in enumerate(inner) if k not in self.turning]
        noises = [step[2] for step in steps]
        factors = [step[3] for step in steps]
        if mapped:
            K = lift[mapped]
            qd = K @ np.array([noises[i] for i in mapped]) @ np.swapaxes(K, 1, 2)
            for i, noise in zip(mapped, 0.5 * (qd + np.swapaxes(qd, 1, 2))):
                noises[i] = noise
            shapes: dict = {}
            for i in mapped:
                shapes.setdefault(factors[i].shape, []).append(i)
            for shape, chosen in shapes.items():
                stack = np.array([factors[i].reshape(self.n, -1) for i in chosen])
                for i, factor in zip(chosen, (lift[chosen] @ stack).reshape(len(chosen), *shape)):
                    factors[i] = factor
        for (k, t, dt), phi, noise, factor in zip(inner, phis, noises, factors):
            self.batch[self._key(k, dt, t)] = (phi, np.ascontiguousarray(phi.T), noise, factor)

    def _turning_steps(self, chunk: list[tuple[int, float, float]], samples: dict) -> dict:
        """The steps (k, t, dt) on turning pieces: for each (piece, length) the transitions
        from the quadrature nodes to the step's end (``node_transports``), and for each step
        its responses r_ij = sqrt(w_i) expm(F u_i) L_i G(end - u_i) e_j, G at every node from
        one call of the series, with the lift L_i = I + D; for a step inside a piece whose F
        varies (its five ``samples`` given), (I + C(end)) expm(F u_i) (I + C(node))^-1 G e_j
        instead (``drift``): the noise that enters at a node, taken into the frame
        x = (I + C) y in which the piece's constant F holds, and back at the step's end, as
        ``inner_step_maps`` maps the state. The responses are also the factors of the unit
        inputs' noises. Returns {(k, t, dt): (Phi, Phi', Qd, factor)}."""
        lengths: dict = {}
        for k, t, dt in chunk:
            lengths.setdefault((k, round(dt, 9)), []).append((t, dt))
        groups = []
        for (k, _), steps in lengths.items():
            phi, transports, fractions = node_transports(self.pieces[k].F, steps[0][1])
            places = np.array([t for t, _ in steps])[:, None] + fractions * steps[0][1]
            groups.append((k, steps, phi, transports, places))
        G = self.G_series(np.concatenate([group[4].ravel() for group in groups]))
        G = G[:, :, self.inputs]
        out, at = {}, 0
        eye = np.eye(self.n)
        for k, steps, phi, transports, places in groups:
            count, nodes = places.shape
            piece = self.pieces[k]
            inputs = G[at:at + count * nodes].reshape(count, nodes, self.n, -1)
            at += count * nodes
            columns = (eye + piece.D) @ inputs
            inside = [i for i, (t, dt) in enumerate(steps) if self._inside(k, t, dt)]
            if inside:
                h = piece.end - piece.start
                ends = np.array([steps[i][0] + steps[i][1] for i in inside])
                at_places = np.concatenate([places[inside], ends[:, None]], axis=1)
                C = drift(np.repeat(samples[k][None], len(inside), axis=0),
                          np.full(len(inside), h), (at_places - piece.start) / h)
                columns[inside] = np.linalg.solve(eye + C[:, :-1], inputs[inside])
            responses = transports[None] @ columns                    # (count, c, n, J)
            if inside:
                responses[inside] = (eye + C[:, -1:]) @ responses[inside]
            flat = np.moveaxis(responses * np.sqrt(self.total), 3, 1).reshape(
                count, -1, self.n)                                      # (count, J c, n)
            qd = np.swapaxes(flat, 1, 2) @ flat
            phi_t = np.ascontiguousarray(phi.T)
            for (t, dt), noise, response in zip(steps, qd, responses):
                out[(k, t, dt)] = (phi, phi_t, 0.5 * (noise + noise.T),
                                   np.transpose(response, (1, 2, 0)))
        return out

    def _key(self, k: int, dt: float, t: float) -> tuple:
        if self._placed(k, t, dt):
            return (k, round(t, 9), round(dt, 9))
        return (k, round(dt, 9))

    def __call__(self, k: int, dt: float, t: float):
        """The step of ``dt`` [s] on piece k from ``t`` [s]."""
        if not self._placed(k, t, dt):
            return self._cached(k, dt)
        key = self._key(k, dt, t)
        if key not in self.batch:
            self._next_batch()
        if key not in self.batch:
            raise RuntimeError(f"the step at {t:g} s on piece {k} was not prepared")
        return self.batch[key]

    def _cached(self, k: int, dt: float):
        """The step of ``dt`` [s] on piece k with the piece's constant noise, by length."""
        key = (k, round(dt, 9))
        if key not in self.cache:
            piece = self.pieces[k]
            if len(self.inputs):                     # strapdown: G turns with the body
                phi, unit = piece.unit_noises(self.G, self.inputs, dt)
                qd = np.tensordot(self.total, unit, 1)
                factor = _factors(unit)
            else:
                phi = expm(piece.F * dt)
                qd = np.zeros((self.n, self.n))
                factor = np.zeros((self.n, 0, 0))
            self.cache[key] = (phi, np.ascontiguousarray(phi.T), qd, factor)
        return self.cache[key]


def _factors(unit: np.ndarray) -> np.ndarray:
    """L (n, J, r) with L[:, j] L[:, j]' = Qd_j for a stack of PSD matrices (J, n, n), from
    their eigen-decompositions in correlation scaling, eigenvalues below FACTOR_CUT dropped."""
    d = np.sqrt(np.clip(np.diagonal(unit, axis1=1, axis2=2), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    values, vectors = np.linalg.eigh(unit / d[:, :, None] / d[:, None, :])
    keep = values > FACTOR_CUT * values[:, -1:]
    rank = max(1, int(keep.sum(axis=1).max()))
    values, vectors = values[:, -rank:], vectors[:, :, -rank:]
    root = np.sqrt(np.where(keep[:, -rank:], values, 0.0))
    return np.ascontiguousarray(np.transpose(d[:, :, None] * vectors * root[:, None, :],
                                             (1, 0, 2)))


class _SourceBlocks:
    """Each source's covariance, brought up to date only where it is output.

    Between two outputs the closed loop is a sequence of steps x <- M_k x + noise_k (M = Phi,
    Phi (I - K H) after a fix, or a jump J), the same for every source. At an output the
    block is folded backwards: with W_k the product of the later M, the sources' covariance
    becomes Psi P_s Psi' + sum_j q_sj sum_k (W_k L_jk)(W_k L_jk)'
    + sum_a r_sa sum_k (W_k g_ak)(W_k g_ak)', with Psi = W_0, L_j the unit inputs' factors and
    g_a the columns of Phi K: one sandwich of the source stack per output, not one per fix.
    """

    def __init__(self, stack, weights, source_r):
        self.stack, self.weights, self.source_r = stack, weights, source_r
        self.steps: list = []   # (M, unit inputs' factor (n, J, r) or None, Phi K or None)

    def current(self) -> np.ndarray:
        """The sources' covariances now (S, n, n), every pending step folded in."""
        if not self.steps:
            return self.stack
        n = self.stack.shape[1]
        W = np.eye(n)
        shapes = {f.shape for _, f, _ in self.steps if f is not None and f.size}
        rank = max((shape[2] for shape in shapes), default=0)
        inputs = next(iter(shapes))[1] if shapes else 0
        process = np.zeros((len(self.steps), n, inputs * rank))       # W_k L_k, padded
        count = sum(1 for _, _, g in self.steps if g is not None)
        measured = np.empty((count, n, len(self.source_r[0]))) if count else None
        k = 0
        for index, (M, factor, gain) in enumerate(reversed(self.steps)):
            if factor is not None and factor.size:
                if factor.shape[2] == rank:
                    np.matmul(W, factor.reshape(n, -1), out=process[index])
                else:
                    part = (W @ factor.reshape(n, -1)).reshape(n, inputs, -1)
                    process[index].reshape(n, inputs, rank)[:, :, :factor.shape[2]] = part
            if gain is not None:
                np.matmul(W, gain, out=measured[k])
                k += 1
            W = W @ M
        total = sandwich(W, self.stack)
        flat = total.reshape(len(total), n * n)
        if rank:
            columns = process.reshape(len(process), n, inputs, rank).transpose(2, 1, 0, 3)
            columns = columns.reshape(inputs, n, -1)                     # (J, n, L r)
            unit = columns @ np.swapaxes(columns, 1, 2)                  # (J, n, n)
            flat = flat + self.weights @ unit.reshape(inputs, n * n)
        if count:
            columns = np.transpose(measured, (2, 1, 0))                  # (k, n, L)
            unit = columns @ np.swapaxes(columns, 1, 2)
            flat = flat + self.source_r @ unit.reshape(len(unit), n * n)
        total = flat.reshape(total.shape)
        self.stack = 0.5 * (total + np.swapaxes(total, 1, 2))
        self.steps.clear()
        return self.stack


def aided_propagate(aided: Measurements, times: np.ndarray,
                    source_times: np.ndarray, breakpoints: Sequence[float] = (),
                    jumps: Sequence[tuple[float, np.ndarray]] = (),
                    tolerance: float = DEFAULT_TOLERANCE, max_piece: float = MAX_PIECE,
                    advance: Advance | None = None, trace: Trace | None = None
                    ) -> Propagation:
    """The aided covariance on ``times`` and each source's on ``source_times`` [s].

    Parameters
    ----------
    aided : the aided model, its fix rows and their schedule (``aided.fixes``: the fix times
        [s], increasing; ``aided.fix_H(chosen)``: the rows taken at each, zero where one is
        not).
    times, source_times : output times [s], both from the same start to the same end.
    breakpoints : times where F may jump [s]; jumps : (t [s], J) with P <- J P J' at t, before
        the output at t. tolerance, max_piece : see ``constant_pieces``.
    trace : when given, the discrete operations are appended to it.

    Returns
    -------
    Propagation (the outputs just before the fixes at their times).
    """
    model = aided.model
    advance = advance or (lambda fraction: None)
    times = np.asarray(times, dtype=float)
    source_times = np.asarray(source_times, dtype=float)
    start, end = float(times[0]), float(times[-1])
    inside = (aided.fixes >= start) & (aided.fixes < end)
    fixes = aided.fixes[inside]
    jump_map = {float(t): np.asarray(J, dtype=float) for t, J in jumps if start < t < end}
    G_series = model.G_series if model.varies_G else None
    start_G = model.G if G_series is None else G_series(times[:1])[0]
    references = filter_references(model.F_series, start_G @ model.Qc @ start_G.T, model.P0,
                                   jump_map, fixes, aided.stretch_H, aided.R)
    pieces = mission_pieces(model.F_series, model.G, model.Qc, model.P0, times, source_times,
                            breakpoints, tuple(jump_map.items()), tolerance, max_piece,
                            G_series, references=references, restarts=fixes)
    source_qc = np.array([s.qc for s in model.sources]).reshape(len(model.sources), -1)
    cache = _Steps(pieces, model)

    events = np.unique(np.concatenate([times, source_times, fixes, list(jump_map)]))
    out_index = _index_of(events, times).tolist()
    share_index = _index_of(events, source_times).tolist()
    is_fix = np.isin(events, fixes)
    H_all = _FixRows(aided, np.flatnonzero(inside))
    fix_number = (np.cumsum(is_fix) - 1).tolist()
    is_fix = is_fix.tolist()
    R, r_diagonal = np.diag(aided.R), aided.R
    ends = np.array([p.end for p in pieces])

    routes = _timed(_routes(pieces, ends, events), events)
    cache.prepare([step for route in routes for step in route])
    P = np.array(model.P0, dtype=float)
    stack = np.array([s.P0 for s in model.sources]).reshape(len(model.sources), *P.shape)
    sources = _SourceBlocks(stack, source_qc[:, cache.inputs], aided.source_r)
    add = sources.steps.append
    P_out = np.empty((len(times), *P.shape))
    source_out = np.empty((len(source_times), *stack.shape))
    record = trace.operations.append if trace is not None else None
    solve = lapack.dposv                                       # S = H P H' + R is SPD
    last = len(events) - 1
    for i, t in enumerate(events.tolist()):
        if t in jump_map:
            P = sandwich(jump_map[t], P[None])[0]
            add((jump_map[t], None, None))
            if record:
                record(("jump", jump_map[t], None))
        if out_index[i] >= 0:
            P_out[out_index[i]] = 0.5 * (P + P.T)
            if record:
                record(("output", out_index[i], None))
        if share_index[i] >= 0:
            source_out[share_index[i]] = sources.current()
        if i == last:
            break
        for number, (phi, phi_t, qd, factor) in enumerate(cache(k, dt, t)
                                                          for k, t, dt in routes[i]):
            if number == 0 and is_fix[i]:
                # Joseph update and step at once: P <- M P M' + (Phi K) R (Phi K)' + Qd
                H = H_all[fix_number[i]]
                PHt = P @ H.T
                _, gain, info = solve(H @ PHt + R, PHt.T)
                if info:
                    raise ValueError("innovation covariance is not positive definite")
                gain = gain.T                                         # K = P H' S^-1
                kept = phi @ gain                                     # Phi K
                M = phi - kept @ H                                    # Phi (I - K H)
                P = M @ P @ M.T + (kept * r_diagonal) @ kept.T + qd
                add((M, factor, kept))
                if record:
                    record(("fix", H, R))
            else:
                P = phi @ P @ phi_t + qd
                add((phi, factor, None))
            if record:
                record(("step", phi, qd))
        if i % 256 == 0:
            advance(i / len(events))
    advance(1.0)
    check_covariance(P_out[:: max(1, len(times) // 128)])
    sample = source_out[:: max(1, len(source_times) // 32)]
    check_covariance(sample, scale=sample.sum(axis=1)[:, None])
    return Propagation(times, P_out, source_times, source_out, pieces)


FIX_CHUNK = 4096
"""Fixes whose rows are computed together, as the loop reaches them: the memory of the rows
is bounded by the chunk, not by the mission's number of fixes."""


class _FixRows:
    """The rows taken at each fix (``Measurements.fix_H``) by fix number, FIX_CHUNK at a time."""

    def __init__(self, aided: Measurements, chosen: np.ndarray):
        self.aided, self.chosen = aided, chosen
        self.start, self.rows = -1, None

    def __getitem__(self, number: int) -> np.ndarray:
        start = number - number % FIX_CHUNK
        if start != self.start:
            self.start = start
            self.rows = self.aided.fix_H(self.chosen[start:start + FIX_CHUNK])
        return self.rows[number - start]


def _routes(pieces, ends: np.ndarray, events: np.ndarray) -> list[list[tuple[int, float]]]:
    """The steps from each event to the next: (piece index, length [s]) each, found at once
    for the intervals inside one piece and at most MAX_STEP long."""
    last = len(pieces) - 1
    a, b = events[:-1], events[1:]
    first = np.minimum(np.searchsorted(ends, a, side="right"), last)
    simple = ((b <= ends[first]) | (first == last)) & (b - a <= MAX_STEP)
    lengths = (b - a).tolist()
    return [[(k, length)] if plain else _substeps(pieces, ends, float(t), float(u))
            for k, length, plain, t, u in zip(first.tolist(), lengths, simple.tolist(),
                                              a.tolist(), b.tolist())]


def _timed(routes: list[list[tuple[int, float]]], events: np.ndarray
           ) -> list[list[tuple[int, float, float]]]:
    """The routes' steps with their start times: (piece index, start [s], length [s])."""
    timed = []
    for route, t in zip(routes, events.tolist()):
        steps = []
        for k, dt in route:
            steps.append((k, t, dt))
            t += dt
        timed.append(steps)
    return timed


def _substeps(pieces, ends: np.ndarray, a: float, b: float) -> list[tuple[int, float]]:
    """(piece index, length [s]) of the steps from a to b: cut at piece ends, each at most
    MAX_STEP long."""
    last = len(pieces) - 1
    steps, t = [], a
    while t < b:
        k = min(int(np.searchsorted(ends, t, side="right")), last)
        stop = min(pieces[k].end, b) if k < last else b
        parts = int(np.ceil((stop - t) / MAX_STEP))
        steps += [(k, (stop - t) / parts)] * parts
        t = stop
    return steps


def _index_of(events: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """For each event, its index in ``wanted`` (a subset of the events), or -1."""
    index = np.full(len(events), -1)
    index[np.searchsorted(events, wanted)] = np.arange(len(wanted))
    return index
