"""Covariance propagation of a linear error model, exact by Van Loan's method: the entry.

The error state x [n] obeys x' = F(t) x + G w with white noise w of two-sided intensity Qc
(diagonal, [m, m]); its covariance obeys dP/dt = F P + P F' + G Qc G'. ``propagate`` cuts the
mission into pieces of constant coefficients judged against a coarse propagation
(``mission_pieces``, ``covariance_references``; the cut is ``budget.engine.pieces``), takes the
exact steps over them (``budget.engine.steps``), the total covariance at the output times
(``budget.engine.interpolation``) and each source's at the share times
(``budget.engine.sources``), checks both (``check_covariance``) and returns them as a
``Propagation``; the aided filter (``budget.engine.filter``) cuts its pieces with
``mission_pieces`` too. The reference routes the tests and benchmarks compare against
(``propagate_ode``, an ODE integration; ``sample_linear``, a Monte Carlo of the same linear
model) and the stationary variance of a Gauss-Markov state (``stationary_variance``) are here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from budget.engine.interpolation import fill_interpolated
from budget.engine.pieces import (
    DEFAULT_TOLERANCE,
    MAX_PIECE,
    FSeries,
    Piece,
    References,
    constant_pieces,
    cut_at,
)
from budget.engine.sources import march_sources, seen_through
from budget.engine.steps import Jumps, StepCache, coarse_step, elementary_steps, turning_pieces, whole_steps
from budget.progress import Advance


@dataclass(frozen=True)
class Propagation:
    """Propagated covariances.

    times : (T,) [s]; P : (T, n, n) total covariance at ``times``, or (T, k, k) its block of
    the ``output_states`` given to ``propagate``;
    source_times : (K,) [s]; source_P : (K, S, n, n) covariance driven by each source alone,
    or (K, S, p, p) the same seen through the output rows R (p, n) given to ``propagate``,
    R P_s R'; pieces : the constant-F pieces used.
    """

    times: np.ndarray
    P: np.ndarray
    source_times: np.ndarray
    source_P: np.ndarray
    pieces: tuple[Piece, ...]


def covariance_references(F_series: FSeries, noise: np.ndarray, P0: np.ndarray,
                          jumps: Jumps = ()) -> References:
    """The total covariance at the start and end of each stretch, from a coarse propagation:
    one Van Loan step per stretch with F at its middle (identical steps, as with a constant
    F, computed once). Jumps (time [s], J) are applied where stretches start, which they do.
    """
    maps = {float(t): np.asarray(J, dtype=float) for t, J in jumps}

    def references(bounds: np.ndarray) -> np.ndarray:
        P = np.array(P0, dtype=float)
        cache: dict = {}
        out = np.empty((len(bounds), 2, *P.shape))
        for k, ((a, b), F) in enumerate(zip(bounds.tolist(), F_series(bounds.mean(axis=1)))):
            if a in maps:
                P = maps[a] @ P @ maps[a].T
            out[k, 0] = P
            P = coarse_step(P, F, noise, b - a, cache)
            out[k, 1] = P
        return out
    return references


def mission_pieces(F_series: FSeries, G: np.ndarray, Qc: np.ndarray, P0: np.ndarray,
                   times: np.ndarray, source_times: np.ndarray,
                   breakpoints: Sequence[float] = (), jumps: Jumps = (),
                   tolerance: float = DEFAULT_TOLERANCE, max_piece: float = MAX_PIECE,
                   G_series: FSeries | None = None, interpolated: bool = False,
                   references: References | None = None, restarts: Sequence[float] = ()
                   ) -> tuple[Piece, ...]:
    """The pieces ``propagate`` (and the aided filter) cuts [times[0], times[-1]] [s] into:
    judged against the ``references`` (default: a coarse propagation of P0 with the noise
    G Qc G' where the route starts, ``covariance_references``; the aided filter passes a
    coarse run of itself, ``budget.engine.filter_references``, and its fix times as
    ``restarts`` [s], judged like outputs); cut at the ``breakpoints`` and the ``jumps``
    (t [s], J) strictly inside. The aided filter
    judges every output of ``times`` and ``source_times`` inside a piece too; ``propagate``
    (``interpolated``) interpolates those of ``times`` instead and cuts at every one of
    ``source_times``, so that each source is propagated from piece end to piece end."""
    times = np.asarray(times, dtype=float)
    source_times = np.asarray(source_times, dtype=float)
    jumps = tuple(sorted(((float(t), np.asarray(J, dtype=float)) for t, J in jumps
                          if times[0] < t < times[-1]), key=lambda jump: jump[0]))
    jump_times = [t for t, _ in jumps]
    if references is None:
        start_G = G if G_series is None else G_series(times[:1])[0]
        references = covariance_references(F_series, start_G @ Qc @ start_G.T, P0, jumps)
    step = float(np.min(np.diff(times)))
    pieces = constant_pieces(F_series, float(times[0]), float(times[-1]),
                             (*breakpoints, *jump_times), tolerance, max_piece, short=step,
                             grid=(step, float(np.median(np.diff(source_times)))),
                             keep=jump_times,
                             outputs=np.union1d(np.union1d(times, source_times), restarts),
                             references=references,
                             G_series=G_series, interpolated=interpolated, Qc=Qc)
    return cut_at(pieces, source_times, F_series, G_series) if interpolated else pieces


def propagate(F_series: FSeries, G: np.ndarray, Qc: np.ndarray, P0: np.ndarray,
              source_p0: np.ndarray, source_qc: np.ndarray, times: np.ndarray,
              source_times: np.ndarray, breakpoints: Sequence[float] = (),
              tolerance: float = DEFAULT_TOLERANCE, max_piece: float = MAX_PIECE,
              advance: Advance | None = None, jumps: Jumps = (),
              G_series: FSeries | None = None,
              source_rows: FSeries | None = None,
              output_states: np.ndarray | None = None) -> Propagation:
    """Propagate the total covariance on ``times`` and each source's on ``source_times``.

    Parameters
    ----------
    F_series : times (N,) [s] -> F (N, n, n) [1/s]; G : (n, m); Qc : (m, m) diagonal [input²·s]; P0 : (n, n).
    source_p0 : (S, n) each source's part of diag(P0), or (S, n, n) its part of P0;
    source_qc : (S, m) its part of diag(Qc).
    times, source_times : increasing [s], both starting at the same time, both ending at the
        same time. breakpoints : times where F may jump [s]. tolerance, max_piece : see
        constant_pieces (a smaller max_piece makes outputs between piece ends exact too).
    advance : progress callback taking the fraction done.
    jumps : (time [s], J (n, n)) at times strictly inside the span: P <- J P J' there (and
        each source's), before the output at that time is recorded.
    G_series : times (N,) [s] -> G (N, n, m) where G varies along the route (a strapdown
        IMU's noises turn with the body); G is then only its shape.
    source_rows : times (K,) [s] -> rows R (K, p, n): each source's covariance is kept as
        R P_s R' only (p x p), e.g. the position outputs; where F and R stay constant over
        many source times, those are then found without the full matrices in between.
    output_states : the states (k,) whose block of P is kept at ``times`` (default all): the
        ones the outputs read, so that P at every output takes k² values, not n².

    Returns
    -------
    Propagation
    """
    times = np.asarray(times, dtype=float)
    source_times = np.asarray(source_times, dtype=float)
    advance = advance or (lambda fraction: None)
    jumps = tuple((float(t), np.asarray(J, dtype=float)) for t, J in jumps)
    if any(not times[0] < t < times[-1] for t, _ in jumps):
        raise ValueError("jumps must lie strictly inside the propagated span")
    jumps = tuple(sorted(jumps, key=lambda jump: jump[0]))
    jump_times = [t for t, _ in jumps]
    pieces = mission_pieces(F_series, G, Qc, P0, times, source_times, breakpoints, jumps,
                            tolerance, max_piece, G_series, interpolated=True)
    inputs = np.flatnonzero(np.any(source_qc > 0, axis=0) | (np.diag(Qc) > 0))
    cache = StepCache(pieces, G, Qc, inputs)

    whole = whole_steps(cache, pieces, inputs, G_series)
    read = None if output_states is None else np.asarray(output_states, dtype=int)
    P, _, total = fill_interpolated(cache, pieces, times, np.array(P0, dtype=float), jumps,
                                    advance, F_series, G_series, tolerance, read)

    weights = source_qc[:, inputs]
    source_p0 = np.asarray(source_p0, dtype=float)
    if source_p0.ndim == 3:
        stack = source_p0.copy()
    else:
        stack = np.zeros((len(source_p0), *P0.shape))
        diagonal = np.arange(P0.shape[0])
        stack[:, diagonal, diagonal] = source_p0
    rows = None if source_rows is None else np.asarray(source_rows(source_times), dtype=float)
    kept = stack.shape if rows is None else (len(stack), rows.shape[1], rows.shape[1])
    source_P = np.empty((len(source_times), *kept))
    source_P[0] = stack if rows is None else seen_through(rows[0], stack)
    march_sources(cache, elementary_steps(pieces, source_times, jump_times,
                                          frozenset(turning_pieces(pieces, G_series))),
                  stack, source_P, weights,
                  jumps, whole, advance, rows)
    advance(1.0)
    peak = np.diag(np.diagonal(total, axis1=-2, axis2=-1).max(axis=0))
    check_covariance(total, scale=peak)
    sample = source_P[:: max(1, len(source_times) // 32)]
    if rows is None:
        check_covariance(sample, scale=np.maximum(sample.sum(axis=1)[:, None], peak))
    else:
        summed = sample.sum(axis=1)
        seen_peak = np.diag(np.diagonal(summed, axis1=-2, axis2=-1).max(axis=0))
        check_covariance(sample, scale=np.maximum(summed[:, None], seen_peak))
    return Propagation(times, P, source_times, source_P, pieces)


def check_covariance(P: np.ndarray, scale: np.ndarray | None = None,
                     tolerance: float = 1e-8) -> None:
    """Raise ValueError unless every P of a stack (..., n, n) is symmetric and PSD to rounding.

    The test is on D^-1/2 P D^-1/2 with D the diagonal of ``scale`` (default P itself, which
    makes it the correlation matrix), whose eigenvalues must be >= -tolerance, so that states
    of very different sizes are judged alike. ``propagate`` judges each state against its
    largest variance over the run (a state passing near zero, as a position error can in a
    turn, holds rounding noise of its usual size then), and a source's covariance against
    the total's diagonal: a state it does not reach holds rounding noise only.
    """
    P = np.asarray(P, dtype=float)
    if P.size == 0:          # no sources at all: nothing to check
        return
    reference = P if scale is None else np.broadcast_to(scale, P.shape)
    d = np.sqrt(np.clip(np.diagonal(reference, axis1=-2, axis2=-1), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    scaled = P / d[..., :, None] / d[..., None, :]
    if np.abs(scaled - np.swapaxes(scaled, -1, -2)).max() > tolerance:
        raise ValueError("covariance is not symmetric")
    lowest = np.linalg.eigvalsh(scaled).min()
    if lowest < -tolerance:
        raise ValueError(f"covariance is not positive semi-definite: eigenvalue {lowest:.3g}")


REFERENCE_EDGE = 1e-12
"""How far before the end of a stretch [relative to its end time] ``propagate_ode`` takes F
and the noise when the integrator asks for them at the end itself: there the later segment
applies, and a jump of F at the very last step stalls DOP853 (-)."""


def propagate_ode(F_series: FSeries, noise: np.ndarray | FSeries, P0: np.ndarray,
                  times: np.ndarray, rtol: float = 1e-10, atol: float = 1e-12,
                  breakpoints: Sequence[float] = (), jumps: Jumps = ()) -> np.ndarray:
    """Reference route: integrate dP/dt = F P + P F' + noise with ``solve_ivp`` (slow).

    noise : (n, n) G Qc G', or times (N,) [s] -> (N, n, n) where G varies along the route;
    breakpoints : times where F jumps [s], where the integration restarts; jumps : (time
    [s], J) where P <- J P J', the output at that time after it.
    Returns P at ``times``: (T, n, n).
    """
    from scipy.integrate import solve_ivp

    n = P0.shape[0]

    def rhs(t, y, end):
        at = np.array([min(t, end - REFERENCE_EDGE * max(1.0, abs(end)))])
        F = F_series(at)[0]
        M = y.reshape(n, n)
        N = noise(at)[0] if callable(noise) else noise
        return (F @ M + M @ F.T + N).ravel()

    times = np.asarray(times, dtype=float)
    maps = {float(t): np.asarray(J, dtype=float) for t, J in jumps}
    edges = sorted({times[0], times[-1],
                    *(b for b in (*breakpoints, *maps) if times[0] < b < times[-1])})
    out = np.empty((len(times), n, n))
    state = np.array(P0, dtype=float).ravel()
    for a, b in zip(edges[:-1], edges[1:]):
        if a in maps:
            state = (maps[a] @ state.reshape(n, n) @ maps[a].T).ravel()
        inside = (times >= a) & (times <= b)
        at = np.union1d(times[inside], [b])      # the end too: it starts the next stretch
        solution = solve_ivp(rhs, (a, b), state, method="DOP853", t_eval=at, rtol=rtol,
                             atol=atol, args=(b,))
        if solution.status != 0:
            raise RuntimeError(f"reference integration failed at {solution.t[-1]:g} s: "
                               f"{solution.message}")
        values = solution.y.T.reshape((-1, n, n))
        out[inside] = values[np.searchsorted(at, times[inside])]
        state = solution.y[:, -1]
    return out


def sample_linear(pieces: Sequence[Piece], G: np.ndarray, Qc: np.ndarray, P0: np.ndarray,
                  times: np.ndarray, runs: int, seed: int, jumps: Jumps = ()) -> np.ndarray:
    """Monte Carlo of the same linear model by exact discrete sampling with Phi and Qd, for a
    model whose G is constant (each piece's noise as one of constant coefficients).

    Draws x0 ~ N(0, P0) and, over each step, x <- Phi x + w with w ~ N(0, Qd), for ``runs``
    runs at once; x <- J x at each jump (time [s], J), whose time must be a piece end.
    Returns the states at ``times``: (T, runs, n).
    """
    rng = np.random.default_rng(seed)
    cache = StepCache(tuple(pieces), G, Qc, np.array([], dtype=int))
    x = rng.standard_normal((runs, P0.shape[0])) @ _root(P0).T
    out = np.empty((len(times), runs, P0.shape[0]))
    out[0] = x
    roots: dict = {}
    steps = elementary_steps(pieces, np.asarray(times, dtype=float), [t for t, _ in jumps])
    for k, dt, reached, jump in zip(steps.piece.tolist(), steps.length.tolist(),
                                    steps.reached.tolist(), steps.jump.tolist()):
        phi, _, qd = cache.total_step(k, dt)
        key = (k, round(dt, 9))
        if key not in roots:
            roots[key] = _root(qd)
        x = x @ phi.T + rng.standard_normal(x.shape) @ roots[key].T
        if jump >= 0:
            x = x @ np.asarray(jumps[jump][1]).T
        if reached >= 0:
            out[reached] = x
    return out


def _root(M: np.ndarray) -> np.ndarray:
    """A matrix L with L L' = M for a symmetric PSD M (eigen-decomposition, zero-safe)."""
    values, vectors = np.linalg.eigh(0.5 * (M + M.T))
    return vectors * np.sqrt(np.clip(values, 0.0, None))


def stationary_variance(a: float, q: float) -> float:
    """Stationary variance of x' = -a x + w, w of intensity q, from ``control.lyap`` [x²].

    For a first-order Gauss-Markov process (a = 1/tau, q = 2 sigma²/tau) it is sigma². The
    full INS model has no such solution (its Schuler pairs sum to zero); this applies to the
    stable shaping states only.
    """
    import control

    return float(control.lyap(np.array([[-a]]), np.array([[q]]))[0, 0])
