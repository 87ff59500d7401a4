"""Each source's covariance at the share times, marched for all sources at once.

The covariance driven by one source alone (its part of P0, its part of Qc) obeys the same
linear equation as the total, so the sources are marched together as a stack (S, n, n)
[state²], output to output: each step takes the transition of ``budget.engine.steps`` and adds
each source's noise as a weighted sum of the discrete noises Qd_j of the unit inputs j, the
weights (S, k) [input²·s] being the sources' parts of diag(Qc). Between two outputs the steps
are chained backwards into one transition and one noise per unit input; a long run of equal
steps is filled in batches; and where each source's covariance is kept only as seen through
output rows R (p, n), R P_s R' (``seen_through``), a run with constant F and R takes the row
products R Phi^i alone.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from budget.engine.piece_steps import noises_of
from budget.engine.steps import BATCH, Jumps, StepCache, Steps, sandwich
from budget.progress import Advance


def seen_through(R: np.ndarray, P: np.ndarray) -> np.ndarray:
    """R P R' for rows R (p, n) or (K, p, n) and covariances P (..., n, n), symmetrised."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 2:
        Y = R @ P @ R.T
    else:
        Y = np.einsum("kan,k...nm,kbm->k...ab", R, P, R)
    return 0.5 * (Y + np.swapaxes(Y, -1, -2))


def march_sources(cache: StepCache, steps: Steps, stack: np.ndarray, source_P: np.ndarray,
                  weights: np.ndarray, jumps: Jumps, whole: dict, advance: Advance,
                  rows: np.ndarray | None = None) -> None:
    """Fill source_P (K, S, n, n), or (K, S, p, p) seen through ``rows`` (K, p, n), from the
    source stack (S, n, n) at the first time, output to output over the steps.

    Between two outputs the steps are chained backwards from the later one: M, the
    transition from a step's end to the output, carries each whole varying piece's noise
    responses forward as vectors (``piece_steps``), and the other steps' unit noises as
    M Qd_j M'; then the source stack takes one product with the interval's transition and
    adds its noise, weights @ Qd_j."""
    n = stack.shape[-1]
    ends = np.flatnonzero(steps.reached >= 0).tolist()

    def store(at: int, value: np.ndarray) -> None:
        source_P[at] = value if rows is None else seen_through(rows[at], value)

    def step_key(step: int) -> tuple[int, float]:
        return int(steps.piece[step]), round(float(steps.length[step]), 9)

    def plain(step: int) -> bool:
        """A step that is an interval of its own, without a jump, on a constant piece."""
        return steps.jump[step] < 0 and step_key(step) not in whole

    begin = index = 0
    while index < len(ends):
        end = ends[index]
        if end == begin and plain(end):
            run = 1
            while (index + run < len(ends) and ends[index + run] == end + run
                   and plain(end + run) and step_key(end + run) == step_key(end)):
                run += 1
            if run >= BATCH:
                reached = steps.reached[end:end + run]
                if rows is not None and np.all(rows[reached] == rows[reached[0]]):
                    stack = _project_source_run(cache.unit_step(*step_key(end)), stack,
                                                weights, source_P, reached, rows[reached[0]])
                else:
                    stack = _march_source_run(cache.unit_step(*step_key(end)), stack,
                                              weights, store, reached)
                begin, index = end + run, index + run
                advance(0.7 + 0.3 * end / len(steps.piece))
                continue
        interval = range(begin, end + 1)
        begin, index, done = end + 1, index + 1, index
        M = np.eye(n)
        unit = np.zeros((weights.shape[1], n, n))
        carried = []
        for step in reversed(interval):
            if steps.jump[step] >= 0:
                M = M @ jumps[steps.jump[step]][1]
            key = step_key(step)
            if key in whole:
                carried.append(M @ whole[key].responses)                     # (c, n, k)
                M = M @ whole[key].phi
            else:
                phi, noise = cache.unit_step(*key)
                if len(interval) == 1 and steps.jump[step] < 0:
                    M, unit = phi, noise
                    continue
                if len(noise):
                    unit += sandwich(M, noise)
                M = M @ phi
        if carried:
            unit += noises_of(np.concatenate(carried))
        noise = weights @ unit.reshape(len(unit), n * n)
        stack = sandwich(M, stack) + noise.reshape(stack.shape)
        store(int(steps.reached[end]), stack)
        if done % 16 == 0:
            advance(0.7 + 0.3 * end / len(steps.piece))


def _march_source_run(step: tuple[np.ndarray, np.ndarray], stack: np.ndarray,
                      weights: np.ndarray, store: Callable, reached: np.ndarray
                      ) -> np.ndarray:
    """A run of K >= BATCH equal steps (Phi, unit noises Qd_j), one per output: the source
    stack is marched at every M-th output only, M = ceil(sqrt(K)), and the outputs between
    filled for all those anchors at once, P(j M + r) = Phi_r P(j M) Phi_r' + weights @ Qd_j,r,
    as in the total's march (``budget.engine.interpolation``). Returns the stack at the last output."""
    phi, unit = step
    count, (sources, n, _) = len(reached), stack.shape
    size = int(np.ceil(np.sqrt(count)))
    phis, units = [phi], [unit]
    for _ in range(1, size):
        phis.append(phi @ phis[-1])
        units.append(sandwich(phi, units[-1]) + unit if len(unit) else unit)
    noises = [(weights @ u.reshape(len(u), n * n)).reshape(sources, n, n) for u in units]
    anchors = np.empty(((count - 1) // size + 1, sources, n, n))
    anchors[0] = stack
    for j in range(1, len(anchors)):
        anchors[j] = sandwich(phis[-1], anchors[j - 1]) + noises[-1]
    last = None
    for r in range(1, size + 1):
        targets = reached[r - 1::size]
        some = len(targets)
        values = (sandwich(phis[r - 1], anchors[:some].reshape(-1, n, n))
                  .reshape(some, sources, n, n) + noises[r - 1])
        store(targets, values)
        if targets[-1] == reached[-1]:
            last = values[-1]
    return last


def _project_source_run(step: tuple[np.ndarray, np.ndarray], stack: np.ndarray,
                        weights: np.ndarray, source_P: np.ndarray, reached: np.ndarray,
                        R: np.ndarray) -> np.ndarray:
    """A run of K equal steps (Phi, unit noises Qd_j) whose outputs are all seen through the
    same rows R (p, n): R P_s(r) R' = (R Phi^r) P_s(0) (R Phi^r)' + sum_j w_sj sum_{i<r}
    (R Phi^i) Qd_j (R Phi^i)', from the K row products R Phi^i alone (p x n each), without
    the n x n covariances in between. Returns the full stack at the run's end (Phi^K and the
    unit noises of K steps by doubling)."""
    phi, unit = step
    count, (sources, n, _), p = len(reached), stack.shape, len(R)
    seen = np.empty((count + 1, p, n))
    seen[0] = R
    for i in range(count):
        seen[i + 1] = seen[i] @ phi
    values = _seen_sandwiches(seen[1:], stack)                                 # (K, S, p, p)
    if len(unit):
        parts = np.cumsum(_seen_sandwiches(seen[:-1], unit), axis=0)           # (K, J, p, p)
        flat = weights @ np.moveaxis(parts, 1, 0).reshape(len(unit), -1)          # (S, K p p)
        values += np.moveaxis(flat.reshape(sources, count, p, p), 0, 1)
    source_P[reached] = 0.5 * (values + np.swapaxes(values, -1, -2))
    power, total = _doubled(phi, unit, count)
    noise = (weights @ total.reshape(len(total), n * n)).reshape(stack.shape)
    return sandwich(power, stack) + noise


def _seen_sandwiches(seen: np.ndarray, stack: np.ndarray) -> np.ndarray:
    """A_r X_s A_r' (K, S, p, p) for the rows A_r (K, p, n) and the matrices X_s (S, n, n),
    as matrix products only."""
    (count, p, n), sources = seen.shape, len(stack)
    start = np.swapaxes(stack, 0, 1).reshape(n, sources * n)                  # (n, S n)
    half = (seen.reshape(-1, n) @ start).reshape(count, p * sources, n)      # A_r X_s
    return np.swapaxes((half @ np.swapaxes(seen, 1, 2)).reshape(count, p, sources, p), 1, 2)


def _doubled(phi: np.ndarray, unit: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Phi^count and the unit noises of ``count`` equal steps, by repeated doubling."""
    power, total = np.eye(len(phi)), np.zeros_like(unit)
    step_phi, step_unit = phi, unit
    while count:
        if count & 1:
            total = sandwich(step_phi, total) + step_unit if len(unit) else total
            power = step_phi @ power
        count >>= 1
        if count:
            step_unit = sandwich(step_phi, step_unit) + step_unit if len(unit) else step_unit
            step_phi = step_phi @ step_phi
    return power, total
