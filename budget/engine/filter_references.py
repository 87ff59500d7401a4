"""The covariances the aided filter's pieces are judged against: a coarse run of the filter.

The subdivision judges a piece's errors relative to typical covariances of its stretch
(``budget.engine.pieces.piece_errors``). Without aiding a coarse propagation of P0
serves; with fixes the filter's P is far smaller in the states the fixes observe (a position
sigma of metres, not kilometres), and an error that couples a velocity into that position
weighs as much more as the position sigma is smaller. Judged against the unaided P, pieces
inside a turn with fixes at 0.7 Hz were accepted with errors of 1.8e-4 where the tolerance
is 1e-4. Here the coarse run has the fixes too.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from budget.engine.pieces import FSeries, References
from budget.engine.steps import coarse_step

LEAP = 32
"""Most equally spaced fixes the coarse run extrapolates over at once [fixes]."""

DRIFT = 0.05
"""Most a variance may change over a leap, at the rate of the fix before it, for the leap to
be taken as changing at that rate [-]: the covariance LEAP fixes on is then extrapolated
from one fix instead of stepped through them all (scales to judge pieces by need no more;
a filter near its steady state changes by far less)."""


def filter_references(F_series: FSeries, noise: np.ndarray, P0: np.ndarray, jumps: dict,
                      fixes: np.ndarray, stretch_rows, R: np.ndarray) -> References:
    """``References`` of the aided filter: per stretch (a, b) [s], F and the fix rows H at its
    middle and the noise ``noise`` (n, n) [state²/s] fixed, the covariance stepped exactly
    from fix to fix and updated at the ``fixes`` [s] (rows from ``stretch_rows``: stretches
    (K, 2) [s] -> (K, k, n) the rows at each middle, of the aids with a fix in it; variances R
    (k,)); ``jumps`` maps t [s] -> J. Per stretch: the covariance at a and at b, and just
    before and just after the fix nearest its middle (at a again where it has none)."""
    def references(bounds: np.ndarray) -> np.ndarray:
        P = np.array(P0, dtype=float)
        out = np.empty((len(bounds), 4, *P.shape))
        cache: dict = {}
        middles = bounds.mean(axis=1)
        rows = stretch_rows(bounds)
        for k, ((a, b), F) in enumerate(zip(bounds.tolist(), F_series(middles))):
            if a in jumps:
                P = jumps[a] @ P @ jumps[a].T
            out[k, 0] = P
            chosen = fixes[(fixes >= a) & (fixes < b)]
            if not len(chosen):
                out[k, 2:] = P
                P = coarse_step(P, F, noise, b - a, cache)
            else:
                P = _through_fixes(P, F, noise, chosen, 0.5 * (a + b), rows[k], R, a, out[k],
                                   cache)
                P = coarse_step(P, F, noise, b - chosen[-1], cache)
            out[k, 1] = P
        return out
    return references


def _through_fixes(P: np.ndarray, F: np.ndarray, noise: np.ndarray, fixes: np.ndarray,
                   middle: float, H: np.ndarray, R: np.ndarray, start: float,
                   out: np.ndarray, cache: dict) -> np.ndarray:
    """P just after the last of the ``fixes`` [s], from P at ``start`` [s]; stores P just
    before and just after the fix nearest ``middle`` [s] in out[2], out[3]; the steps go
    through ``coarse_step``'s ``cache``."""
    nearest = int(np.argmin(np.abs(fixes - middle)))
    gaps = np.diff(fixes)
    P = coarse_step(P, F, noise, fixes[0] - start, cache)
    i = 0
    while True:
        updated = _update(P, H, R)
        if i == nearest:
            out[2], out[3] = P, updated
        if i == len(fixes) - 1:
            return updated
        following = coarse_step(updated, F, noise, gaps[i], cache)
        uneven = np.flatnonzero(np.abs(gaps[i:] - gaps[i]) > 1e-9 * gaps[i])
        last = i + int(uneven[0]) if len(uneven) else len(fixes) - 1      # the run's last fix
        last = min(last, i + 1 + LEAP)
        change = following - P
        before = np.diagonal(P)
        if last > i + 1 and np.all((last - i - 1) * np.abs(np.diagonal(change))
                                   <= DRIFT * np.maximum(np.abs(before), 1e-300)):
            if i + 1 <= nearest < last:
                middle = following + (nearest - i - 1) * change
                out[2], out[3] = middle, _update(middle, H, R)
            P, i = following + (last - i - 1) * change, last
        else:
            P, i = following, i + 1


def _update(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P after a fix with rows H (k, n) and variances R (k,): P - K S K', K = P H' S^-1."""
    PHt = P @ H.T
    _, gain_t, info = lapack.dposv(H @ PHt + np.diag(R), PHt.T)       # S K' = H P, S SPD
    if info:
        raise ValueError("innovation covariance is not positive definite")
    P = P - PHt @ gain_t
    return 0.5 * (P + P.T)
