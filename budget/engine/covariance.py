"""Covariance propagation of a linear error model, exact by Van Loan's method.

The error state x [n] obeys x' = F(t) x + G w with white noise w of two-sided intensity Qc
(diagonal, [m, m]); its covariance obeys dP/dt = F P + P F' + G Qc G'. Over a step where F is
constant, Van Loan's matrix exponential gives the transition Phi and the discrete noise Qd
exactly: P <- Phi P Phi' + Qd.

Where F varies (turns, climbs, north legs) the mission is cut into pieces with constant
coefficients from fourth-order Magnus (F at the two Gauss points and their commutator); a
piece is halved until the error it causes, estimated on its transition matrix and judged
against the covariance it acts on, is within ``tolerance`` of the state sigmas
(``docs/covariance.md``).

The per-source split uses linearity: the covariance driven by one source alone (its part of P0,
its part of Qc) is propagated for all sources at once as a stack (S, n, n). Qd is linear in Qc,
so every source's Qd is a weighted sum of the discrete noises Qd_j of the unit inputs j, all
from one stacked matrix exponential per step.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, matrix_balance

from budget.engine.piece_steps import PieceStep, noises_of, piece_steps
from budget.progress import Advance

FSeries = Callable[[np.ndarray], np.ndarray]
"""F at many times: (N,) [s] -> (N, n, n) [1/s]."""

NoiseInput = tuple[FSeries, np.ndarray] | None
"""Where G varies along the route: (G_series, Qc), G at many times (N,) [s] -> (N, n, m) and
the input intensities (m, m); else None."""

DEFAULT_TOLERANCE = 1e-4
"""Largest error a piece may cause, as a relative error of the state sigmas [-]
(see constant_pieces)."""

HORIZON = 3600.0
"""Time over which the end errors of consecutive pieces may add up to the tolerance [s]."""

NIL_VARIANCE = 1e-12
"""A state's variance in one reference below this fraction of its largest in the stretch's
references is nil there (rounding of a covariance that is zero): the state is judged against
its largest instead, as one whose variance is zero [-]."""

MIN_PIECE = 1e-3
"""Shortest piece the subdivision goes down to, at a jump of F [s]."""

MAX_CANDIDATES = 2**31
"""Most bytes of F samples one level of candidate pieces may take [B] (2 GiB: about 70 000
candidates of 27 states, nearly three times the 25 935 that 72 h of a 3 deg/s spiral judges
at once); beyond it the subdivision is not converging, and it stops with an error instead of
exhausting memory."""

PARTS_MARGIN = 1.15
"""Margin on the predicted number of parts of a piece whose end error is too large [-]."""

MAX_PARTS = 64
"""Most parts a piece is cut into at once, from its own error [-]."""

MAX_PROBED_PARTS = 1024
"""Most parts a stretch is cut into at once, from probes of its parts [-]."""

PROBE_STRIDE = 4
"""Every how many parts of a probed piece one is probed at its own length [-]."""

PROBE_MARGIN = 1.15
"""Margin by which the probes of a stretch's parts must meet the allowance for the parts
between them to be taken unjudged [-]: between two probes four parts apart the error was
found 5 % above the worse of them."""

PROBE_ROUNDS = 2
"""Rounds of probing a piece's parts before they are left to be judged one by one [-]."""

PROBE_PARTS = 4
"""Predicted parts from which a stretch's parts are probed before it is cut [-]: far from
the asymptotic h^5 regime (long pieces, fast turns) the prediction from the whole stretch is
too optimistic, and a level of halving would be spent on parts that fail again. Only the
stretches are probed; the parts that still fail are cut by their own errors."""

MAX_PIECE = 600.0
"""Longest piece the subdivision starts from, so that a periodic F cannot hide [s]."""

MAX_STRETCH_TURN = np.pi
"""Most heading a stretch the subdivision starts from may turn [rad] (the callers cut turns
at ``Trajectory.breakpoints``): F varies with the heading, and five samples a quarter of a
stretch apart see a turn of a multiple of 4 x 360 deg over it as no variation at all (an
8 min standard-rate orbit, 3 deg/s, was once taken as one piece, its sigmas 0.9 to 2.5 times
off, by the output grid). At
180 deg the samples are 45 deg of heading apart: F holds the heading's first and second
harmonics (a strapdown IMU's scale factors and misalignments pass C_bn twice), which such
samples cannot mistake for none; only an eighth harmonic could alias. A limit of 90 deg
cost the 1 deg/s spiral 15 % more time, 180 deg nothing measurable."""

_SAMPLES = np.linspace(0.0, 1.0, 5) * np.array([1, 1, 1, 1, 1 - 1e-9])
"""Where a piece is sampled, as fractions of it: the last one just inside, since at a segment
boundary the later segment applies."""

MAX_STEP = 60.0
"""Longest single Van Loan step [s]; longer ones are cut into equal parts. Long steps lose
accuracy to rounding in the near-singular directions of a single source's covariance."""


def _lagrange(points: np.ndarray) -> np.ndarray:
    """Weights (len(points), 5) giving F at ``points`` (fractions of a piece) from its five
    samples (the quartic through them)."""
    return np.array([[np.prod([(x - _SAMPLES[j]) / (_SAMPLES[i] - _SAMPLES[j])
                               for j in range(len(_SAMPLES)) if j != i])
                      for i in range(len(_SAMPLES))] for x in points])


_GAUSS = 0.5 + np.array([-1.0, 1.0]) / (2.0 * np.sqrt(3.0))
_TO_GAUSS = _lagrange(_GAUSS)
"""Weights giving F at the two Gauss points of a piece from its five samples (quartic fit)."""

_TO_HALVES = _lagrange(np.concatenate([0.5 * _GAUSS, 0.5 + 0.5 * _GAUSS]))
"""The same for the Gauss points of the two halves of a piece."""

MAGNUS = np.sqrt(3.0) / 12.0


def _drift_polynomials() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coefficients (lowest first, (7, 5)) of W_i(x) = int_0^x l_i - x int_0^1 l_i and of its
    antiderivative, for the Lagrange basis l_i of the five samples: C(x) = h sum_i W_i(x) F_i
    is the integral of F - mean(F) from a piece's start to the fraction x of it; and the
    int_0^1 l_i (5,), mean(F) = sum_i F_i int_0^1 l_i."""
    basis = [np.polynomial.polynomial.polyfit(_SAMPLES, np.eye(5)[i], 4) for i in range(5)]
    drift, means = np.zeros((7, 5)), np.zeros(5)
    for i, coefficients in enumerate(basis):
        integral = np.polynomial.polynomial.polyint(coefficients)
        means[i] = np.polynomial.polynomial.polyval(1.0, integral)
        integral[1] -= means[i]
        drift[:len(integral), i] = integral
    area = np.array([np.polynomial.polynomial.polyint(drift[:6, i]) for i in range(5)]).T
    return drift, area, means


_DRIFT, _DRIFT_AREA, _MEAN = _drift_polynomials()
"""W_i, its antiderivative, and the weights (5,) giving the mean of F over a piece from its
five samples."""

_RESIDUAL_NODES = np.concatenate([quarter + 0.25 * _GAUSS
                                  for quarter in (0.0, 0.25, 0.5, 0.75)])
"""Two Gauss points in each quarter of a piece, as fractions of it: the residual error of an
inner step is integrated over them, quarter by quarter."""

_TO_RESIDUAL = _lagrange(_RESIDUAL_NODES)
_DRIFT_AT_RESIDUAL = np.polynomial.polynomial.polyval(_RESIDUAL_NODES, _DRIFT).T   # (8, 5)


def _weighted(samples: np.ndarray, lengths: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """h sum_i w_i F_i (N, m, n, n) for F at each piece's five samples (N, 5, n, n), the
    lengths h (N,) and the weights (N, m, 5) of m combinations per piece."""
    count, n = len(samples), samples.shape[-1]
    flat = samples.reshape(count, 5, n * n) * lengths[:, None, None]
    return (weights @ flat).reshape(count, -1, n, n)


def drift(samples: np.ndarray, lengths: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """C(x) = the integral of F - mean(F) from each piece's start to the ``fractions`` x of
    it (N, m) [-], from F at its five samples (N, 5, n, n) [1/s] and the lengths (N,) [s]
    (the quartic through the samples): (N, m, n, n) [-]."""
    weights = np.polynomial.polynomial.polyval(fractions, _DRIFT)           # (5, N, m)
    return _weighted(samples, lengths, np.moveaxis(weights, 0, -1))


def inner_step_maps(samples: np.ndarray, lengths: np.ndarray, D: np.ndarray,
                    start: np.ndarray, end: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The maps that remove the first-order error of a step inside a piece.

    A piece takes F as its constant Magnus value; the transition from its start to a time
    inside it is then wrong by the integral of F - mean(F) up to there, C(x) (to first
    order), the noise taken in by the mean of C over the step instead. With x = (I + C) y,
    y follows the piece's constant F up to the terms [mean(F), C] + (F - mean(F)) C, which
    are of second order where h F is small too (``piece_errors`` judges them as the inner
    error: where h F is not small they are of first order), so the step from the fraction
    x1 to x2 of the piece is Phi' = (I + C(x2)) Phi (I + C(x1))^-1 and its noise
    Qd' = K Qd K' with K = I + C(x2) - mean_step(C) - D (the piece's noise lift D already
    in Qd); such steps chain to the piece's own transition, C vanishing at both ends.

    samples : (N, 5, n, n) F at each piece's five samples [1/s]; lengths : (N,) the
    pieces' [s]; D : (N, n, n) their noise lifts; start, end : (N,) the step's fractions of
    its piece [-]. Returns (I + C(x1), I + C(x2), K), each (N, n, n).
    """
    poly = np.polynomial.polynomial.polyval
    C1, C2 = np.moveaxis(drift(samples, lengths, np.stack([start, end], axis=1)), 1, 0)
    width = np.where(end > start, end - start, 1.0)
    weights = (poly(end, _DRIFT_AREA) - poly(start, _DRIFT_AREA)) / width           # (5, N)
    mean = _weighted(samples, lengths, weights.T[:, None, :])[:, 0]        # mean of C over it
    eye = np.eye(samples.shape[-1])
    return eye + C1, eye + C2, eye + C2 - mean - D

_G_POINTS = np.concatenate([_SAMPLES, _GAUSS, 0.5 * _GAUSS, 0.5 + 0.5 * _GAUSS])
"""Where G is sampled on a piece whose G varies, as fractions of it: the five samples of F,
the two Gauss points (the piece's own G, taken there exactly) and the Gauss points of its two
halves (the quadrature error of its noise, ``noise_errors``)."""


@dataclass(frozen=True)
class Piece:
    """A stretch [start, end] [s] over which the covariance equation has constant coefficients.

    With F1, F2 the values of F at the two Gauss points and h the length, fourth-order Magnus
    on the Van Loan system gives F = (F1 + F2)/2 - MAGNUS h [F1, F2] [n, n] and the noise
    G Qc G' = N replaced by (I + D) N (I + D)' with D = MAGNUS h (F2 - F1) [-]: the Magnus
    term N + D N + N D' plus D N D', which is of the order neglected and keeps the noise
    positive semi-definite (``docs/covariance.md``).
    """

    start: float
    end: float
    F: np.ndarray
    D: np.ndarray
    G: np.ndarray | None = None
    """The piece's own noise input matrices (2, n, m) where G varies along the route: G at
    its two Gauss points (from the route's G there), whose noises G Qc G' the piece takes the
    mean of (the mean of the two G would shrink a noise that turns: by cos^2 of half their
    angle), the error of which the subdivision judges (``noise_errors``); else None (the
    model's constant G)."""
    samples: np.ndarray | None = None
    """F at the five samples of the piece (5, n, n) where it varies and the outputs inside are
    interpolated (``budget.engine.hermite``), else None."""
    g_samples: np.ndarray | None = None
    """G at the same samples (5, n, m) where G varies too, else None."""

    def noise(self, noise: np.ndarray) -> np.ndarray:
        """The piece's effective noise matrix for G Qc G' (n, n) or a stack (k, n, n)."""
        lift = np.eye(len(self.D)) + self.D
        return lift @ noise @ lift.T

    def input_noise(self, noise: np.ndarray, Qc: np.ndarray) -> np.ndarray:
        """G Qc G' over the piece (n, n): ``noise``, the model's, or the mean of the piece's
        own."""
        if self.G is None:
            return noise
        return np.mean(self.G @ Qc @ np.swapaxes(self.G, 1, 2), axis=0)

    def input_columns(self, G: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """The lifted noise columns (I + D) L of the unit ``inputs``: (r, k, n), r columns per
        input (one of the model's G (n, m), or one per Gauss point of the piece's own, scaled
        by 1/sqrt(r)) whose outer products add up to that input's G e_j e_j' G'."""
        own = G[None] if self.G is None else self.G / np.sqrt(len(self.G))
        columns = np.swapaxes(own[:, :, inputs], 1, 2)
        return columns + columns @ self.D.T

    def unit_noises(self, G: np.ndarray, inputs: np.ndarray, dt: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Transition (n, n) and discrete noise of each unit input (k, n, n) of a step of
        ``dt`` [s] on the piece (``column_noises`` of its lifted columns)."""
        columns = self.input_columns(G, inputs)
        phi, noises = column_noises(self.F, columns.reshape(-1, columns.shape[-1]), dt)
        return phi, noises.reshape(len(columns), -1, *phi.shape).sum(axis=0)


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


def column_noises(F: np.ndarray, columns: np.ndarray, dt: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Transition and the discrete noise of each rank-one input, by quadrature.

    Qd_j = int_0^dt expm(F s) L_j L_j' expm(F s)' ds for the columns L_j (k, n), the same
    integral as the Van Loan step of the noise L_j L_j', from the exponentials of the
    balanced F at Gauss-Legendre nodes (instead of k exponentials of size 2n): one piece of
    ``budget.engine.piece_steps``.

    Returns Phi (n, n) and Qd (k, n, n).
    """
    step = piece_steps(np.asarray(F, dtype=float)[None], np.asarray(columns, dtype=float)[None],
                       np.array([float(dt)]))[0]
    return step.phi, step.unit_noises()


def unit_noises(G: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """G e_j e_j' G' for the unit inputs j listed in ``inputs``: (k, n, n) [state²/s per q]."""
    columns = G[:, inputs].T
    return columns[:, :, None] * columns[:, None, :]


References = Callable[[np.ndarray], np.ndarray]
"""Reference covariances of stretches: bounds (K, 2) [s] -> (K, R, n, n), R covariances per
stretch (e.g. at its start and end) against which a piece's errors are judged."""


def stretches(start: float, end: float, breakpoints: Sequence[float] = (),
              max_piece: float = MAX_PIECE, grid: Sequence[float] = ()) -> np.ndarray:
    """The stretches the subdivision starts from: [start, end] [s] cut at the
    ``breakpoints`` inside it and into equal parts of at most ``max_piece`` [s] (cuts moved to
    the ``grid``, see constant_pieces). Returns bounds (K, 2) [s]."""
    edges = sorted({start, end, *(b for b in breakpoints if start < b < end)})
    bounds = []
    for a, b in zip(edges[:-1], edges[1:]):
        cuts = np.linspace(a, b, int(np.ceil((b - a) / max_piece)) + 1)
        cuts[1:-1] = [_snap(lo, hi, c, grid) for lo, hi, c in zip(cuts[:-2], cuts[2:], cuts[1:-1])]
        bounds.extend(zip(cuts[:-1], cuts[1:]))
    return np.array(bounds, dtype=float).reshape(-1, 2)


def _snap(a: float, b: float, at: float, grid: Sequence[float]) -> float:
    """``at`` moved to the nearest multiple of the coarsest ``grid`` spacing [s] that keeps it
    inside the middle half of [a, b], or left where it is."""
    for spacing in sorted(grid, reverse=True):
        snapped = round(at / spacing) * spacing
        if a + 0.25 * (b - a) <= snapped <= b - 0.25 * (b - a):
            return snapped
    return at


def balanced_references(F_series: FSeries) -> References:
    """For propagations without a covariance: uncorrelated states whose sigmas are the powers
    of two that balance F at each stretch's start (its rows and columns alike in size)."""
    def references(bounds: np.ndarray) -> np.ndarray:
        scales = np.array([matrix_balance(F, permute=False, separate=True)[1][0]
                           for F in F_series(bounds[:, 0])])
        return (scales[:, :, None] * np.eye(scales.shape[1]) * scales[:, None, :])[:, None]
    return references


def piece_errors(samples: np.ndarray, lengths: np.ndarray, references: np.ndarray,
                 with_inner: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The error estimates of candidate pieces from F at their five samples.

    samples : (N, 5, n, n) [1/s]; lengths : (N,) [s]; references : (N, R, n, n) covariances
    the errors are judged against.

    An error E of the transition moves a state x ~ N(0, P) by E x, whose sigma in state i is
    sqrt((E P E')_ii); the measure of E is the largest sqrt((E P E')_ii / P_ii) over the
    states and the references: a bound of the relative error of sigma_i, (E P)_ii / P_ii. It
    weighs each coupling by the sizes and correlations of the states it joins, so an entry
    of F that passes near zero, or whose effect cancels between correlated states (an
    altitude and the baro error it tracks), costs nothing. A state whose variance in a
    reference is nil (NIL_VARIANCE) is judged there against its largest in the references.
    Returns (end, inner), each (N,) [-]:

    - end: one fourth-order Magnus step over the piece against two over its halves, on the
      transition matrix: an estimate of the error at the piece's end, of order h^5;
    - inner: the error of a step from the piece's start to a quarter point once mapped by
      ``inner_step_maps`` (its first-order error removed), the largest over the
      three: the integral of what those maps leave out, [h mean(F), C] + h (F - mean(F)) C
      less the Magnus term h (F_piece - mean(F)), with C the integral of F - mean(F) (the
      generator of the mapped state to second order; zeros without ``with_inner``).

      It is at least the sum of the measures of that integral over the four quarters: a
      fix of the aided filter inside a piece restarts the chain of inner steps, so their
      errors no longer cancel at the piece's end; that sum estimates what they add up to
      (on toy pieces 2 to 4 times the error of a step from the start, and within about
      1.5 times the sum over many short steps, whose residual changes sign inside a
      quarter).
    """
    from scipy.linalg import expm

    base, P, variance = _judging_scales(references)
    scaled = samples * (base[:, None, :] / base[:, :, None])[:, None]   # D^-1 F D
    h = lengths[:, None, None]
    whole = _magnus(np.tensordot(_TO_GAUSS, scaled, (1, 1)), h)
    halves = np.tensordot(_TO_HALVES, scaled, (1, 1))
    first, second = _magnus(halves[:2], 0.5 * h), _magnus(halves[2:], 0.5 * h)
    exp = expm(np.concatenate([whole, first, second])).reshape((3, *whole.shape))
    end = exp[0] - exp[2] @ exp[1]                                      # (N, n, n)

    def measure(E: np.ndarray) -> np.ndarray:
        EP = E[..., None, :, :] @ P                                      # (..., N, R, n, n)
        spread = (EP * E[..., None, :, :]).sum(axis=-1)                  # (E P E')_ii
        return np.sqrt(np.clip(spread, 0.0, None) / variance).max(axis=(-2, -1))

    if not with_inner:
        return measure(end), np.zeros(len(lengths))
    mean = np.tensordot(_MEAN, scaled, (0, 1)) * h                        # h mean(F)
    integral = np.tensordot(_DRIFT_AT_RESIDUAL, scaled, (1, 1)) * h        # C (8, N, n, n)
    varying = np.tensordot(_TO_RESIDUAL, scaled, (1, 1)) * h - mean        # h (F - mean F)
    residual = (mean @ integral - integral @ mean + varying @ integral - (whole - mean))
    quarters = 0.125 * (residual[0::2] + residual[1::2])                   # (4, N, n, n)
    inner = measure(np.cumsum(quarters[:3], axis=0)).max(axis=0)
    return measure(end), np.maximum(inner, measure(quarters).sum(axis=0))


def _judging_scales(references: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scales errors are judged in, from the reference covariances (N, R, n, n): base
    (N, n), each state's largest sigma in the references (1 where it is nil); P (N, R, n, n),
    the references in units of base; variance (N, R, n), their diagonals, those that are nil
    (NIL_VARIANCE) set to 1 (such a state is judged against its largest)."""
    variances = np.diagonal(references, axis1=-2, axis2=-1)             # (N, R, n)
    base = np.sqrt(variances.max(axis=1))
    base = np.where(base > 0, base, 1.0)                                # (N, n)
    P = references / (base[:, None, :, None] * base[:, None, None, :])  # (N, R, n, n)
    variance = np.diagonal(P, axis1=-2, axis2=-1)                      # (N, R, n), max 1
    return base, P, np.where(variance > NIL_VARIANCE, variance, 1.0)


def noise_errors(g: np.ndarray, Qc: np.ndarray, lengths: np.ndarray,
                 references: np.ndarray) -> np.ndarray:
    """The error estimates (N,) [-] of the noise of candidate pieces whose G varies, from G
    at the ``_G_POINTS`` (N, 11, n, m), the intensities Qc (m, m), the lengths (N,) [s] and
    the references (N, R, n, n).

    A piece's own noise is the mean of G Qc G' at its two Gauss points: the two-point
    Gauss rule for the noise it takes in. That mean is the noise wherever the piece is taken
    as one of constant coefficients (the midpoint of an interpolated piece, and the pieces
    whose G is the same at both points); its steps take G at every node of their own
    quadrature (``piece_steps``), whose outputs are interpolated from its samples of G. The
    rule's error, estimated as the rule over the whole piece against the rule over its halves
    (order h^5), bounds how far G turns within a piece for all of them. An error E of a
    covariance changes the covariance of states i and j by E_ij; its measure is the largest
    |E_ij| / (2 sqrt(P_ii P_jj)) over the states and the references, a bound of the relative
    error of sigma_i where i = j.
    """
    base, _, variance = _judging_scales(references)
    noise = g[:, 5:] @ Qc @ np.swapaxes(g[:, 5:], -1, -2)
    noise = noise / (base[:, None, :, None] * base[:, None, None, :])
    error = lengths[:, None, None] * (0.5 * noise[:, :2].sum(axis=1)
                                      - 0.25 * noise[:, 2:].sum(axis=1))  # (N, n, n)
    sigma = np.sqrt(variance)                                           # (N, R, n)
    bound = 2.0 * sigma[..., :, None] * sigma[..., None, :]              # (N, R, n, n)
    return (np.abs(error[:, None]) / bound).max(axis=(-3, -2, -1))


def _probed_parts(F_series: FSeries, spans: np.ndarray, parts: np.ndarray,
                  references: np.ndarray, tolerance: float, noise: NoiseInput = None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The parts each of the stretches ``spans`` (K, 2) [s] is cut into, from probes of its own.

    Far from the asymptotic h^5 regime (long stretches, fast turns) the prediction from the
    whole stretch is too optimistic. The stretch's first part at the predicted ``parts`` (K,)
    is probed, and parts of the probe's length / ratio^(1/4) (with PARTS_MARGIN) meet the
    allowance where the h^5 rule holds. Every PROBE_STRIDE-th of those parts, and the last, is
    then probed at its own length; where one fails, the parts are predicted again from the
    worst probe and probed again (PROBE_ROUNDS in all). Returns the parts (K,) and whether
    every last probe met the allowance with PROBE_MARGIN to spare (K,) bool: then the parts
    between them meet it too (a stretch lies inside one segment, where the rates are constant
    and the error varies along it on the scale of the turn, which spans many parts) and need
    no judging of their own. A ratio that is not finite counts as failed.
    """
    starts, lengths = spans[:, 0], spans[:, 1] - spans[:, 0]
    worst = _ratios(F_series, starts, lengths / parts, references, tolerance, noise)
    counts, passed = parts.astype(int), np.zeros(len(spans), dtype=bool)
    for _ in range(PROBE_ROUNDS):
        again = np.flatnonzero(~passed)
        growth = np.ceil(PARTS_MARGIN * counts[again] * np.nan_to_num(worst[again], nan=np.inf,
                                                                      posinf=np.inf) ** 0.25)
        counts[again] = np.clip(growth, 2, MAX_PROBED_PARTS)
        part = lengths[again] / counts[again]
        probes = [sorted({*range(0, c, PROBE_STRIDE), c - 1}) for c in counts[again].tolist()]
        owner = np.repeat(np.arange(len(again)), [len(p) for p in probes])
        index = np.concatenate(probes)
        ratios = _ratios(F_series, starts[again][owner] + index * part[owner], part[owner],
                         references[again][owner], tolerance, noise)
        round_worst = np.zeros(len(again))
        np.maximum.at(round_worst, owner, np.where(np.isfinite(ratios), ratios, np.inf))
        worst[again] = round_worst
        passed[again] = round_worst * PROBE_MARGIN <= 1.0
        if passed.all():
            break
    return counts, passed


def _ratios(F_series: FSeries, starts: np.ndarray, lengths: np.ndarray, references: np.ndarray,
            tolerance: float, noise: NoiseInput = None) -> np.ndarray:
    """End error over allowance (K,) of the pieces [starts, starts + lengths] [s], as
    ``end_ratios`` (F's and, with ``noise``, the noise's)."""
    samples = sampled(F_series, starts, lengths)
    g = None if noise is None else sampled(noise[0], starts, lengths, _G_POINTS)
    return end_ratios(samples, g, None if noise is None else noise[1], lengths, references,
                      tolerance, with_inner=False)[0]


def end_ratios(samples: np.ndarray, g: np.ndarray | None, Qc: np.ndarray | None,
               lengths: np.ndarray, references: np.ndarray, tolerance: float,
               with_inner: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The end errors of candidate pieces over their allowance, and their inner errors (N,)
    each [-], from F at their five samples (N, 5, n, n) and, where G varies, G at the
    ``_G_POINTS`` (N, 11, n, m) with the intensities Qc (m, m).

    The allowance of the end errors is ``tolerance`` times the piece's share of HORIZON. The
    ratio is the larger of F's end error (``piece_errors``) and the noise's (``noise_errors``),
    each of order h^5 against an allowance in h, so that parts of h / ratio^(1/4) meet it
    whichever leads. Candidates whose five samples of F (of G) are
    all equal have no error of F (of the noise): Magnus gives F itself. The inner error is
    F's, against ``tolerance`` itself.
    """
    ratio, inner = np.zeros(len(lengths)), np.zeros(len(lengths))
    allowance = tolerance * lengths / HORIZON

    def over(error: np.ndarray, chosen: np.ndarray) -> np.ndarray:
        return np.divide(error, allowance[chosen], out=np.where(error > 0, np.inf, 0.0),
                         where=allowance[chosen] > 0)

    varies = np.flatnonzero(~np.all(samples == samples[:, :1], axis=(1, 2, 3)))
    if len(varies):
        end, inner[varies] = piece_errors(samples[varies], lengths[varies],
                                          references[varies], with_inner)
        ratio[varies] = over(end, varies)
    turns = (np.array([], dtype=int) if g is None
             else np.flatnonzero(~np.all(g == g[:, :1], axis=(1, 2, 3))))
    if len(turns):
        noise = noise_errors(g[turns], Qc, lengths[turns], references[turns])
        ratio[turns] = np.maximum(ratio[turns], over(noise, turns))
    return ratio, inner


def sampled(series: FSeries, starts: np.ndarray, lengths: np.ndarray,
             points: np.ndarray = _SAMPLES) -> np.ndarray:
    """F (or G) at the ``points`` (fractions; default the five samples) of each of the pieces
    [starts, starts + lengths] [s]: (K, len(points), ...), in one call of the series."""
    values = series((starts[:, None] + points * lengths[:, None]).ravel())
    return values.reshape((len(starts), len(points), *values.shape[1:]))


def _magnus(gauss: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Fourth-order Magnus exponent h (F1 + F2)/2 - MAGNUS h² [F1, F2] from F at the two Gauss
    points (2, N, n, n) and the lengths h (N, 1, 1) [s]."""
    first, second = gauss
    return 0.5 * h * (first + second) - MAGNUS * h**2 * (first @ second - second @ first)


def constant_pieces(F_series: FSeries, start: float, end: float,
                    breakpoints: Sequence[float] = (),
                    tolerance: float = DEFAULT_TOLERANCE,
                    max_piece: float = MAX_PIECE, short: float = 0.0,
                    grid: Sequence[float] = (), keep: Sequence[float] = (),
                    references: References | None = None, outputs: Sequence[float] = (),
                    G_series: FSeries | None = None, interpolated: bool = False,
                    Qc: np.ndarray | None = None) -> tuple[Piece, ...]:
    """Cut [start, end] [s] into pieces whose error stays within ``tolerance``.

    The subdivision starts from ``stretches`` (segment boundaries, at most ``max_piece``
    long) and halves a piece (down to MIN_PIECE) until both error estimates of
    ``piece_errors``, judged against the ``references`` covariances of its stretch
    (default: ``balanced_references``), are small enough: the end error at most ``tolerance`` times the
    piece's share of HORIZON (so that over HORIZON the end errors add up to ``tolerance``
    at most), and, where one of the ``outputs`` times [s] falls strictly inside the piece
    (without ``outputs``: where the piece is longer than ``short`` [s]), the inner error at
    most ``tolerance``. The error estimates are of the
    transition in those magnitudes, so an entry of F that passes near zero while its effect
    on the covariance is negligible costs nothing. ``breakpoints`` [s] are times where F may
    jump (segment boundaries); ``budget.engine.analysis`` adds the cuts that keep a stretch's
    turn within MAX_STRETCH_TURN (a caller with its own breakpoints must add them too).
    Cuts are moved to the nearest multiple of the coarsest of the ``grid`` spacings [s] that
    keeps them inside the middle half of the piece, so that steps
    between output times rarely straddle a piece end (fewer distinct steps). Neighbouring
    pieces with the same F are merged, except across the ``keep`` times [s] (where the state
    jumps). All candidate pieces of one level of halving are sampled in one call of
    ``F_series``. With ``G_series`` (times -> (N, n, m)) and the intensities ``Qc`` (m, m) each
    piece carries its own G, the G at its two Gauss points, and takes the mean of their
    noises, whose error is judged with F's (``end_ratios``). With ``interpolated``
    the outputs inside a piece are not judged here: each piece where F varies keeps its
    samples, and ``propagate`` interpolates the outputs inside it (``budget.engine.hermite``);
    a piece that fails is cut into the parts its end error predicts, and a stretch predicted to
    need PROBE_PARTS or more is cut by probes of its own parts instead (``_probed_parts``),
    whose passing parts are accepted without being judged one by one.
    """
    bounds = stretches(start, end, breakpoints, max_piece, grid)
    if G_series is not None and Qc is None:
        raise ValueError("a G that varies needs the intensities Qc it is judged with")
    noise = None if G_series is None else (G_series, np.asarray(Qc, dtype=float))
    outputs = np.unique(np.asarray(outputs, dtype=float))
    judged = (references or balanced_references(F_series))(bounds)
    level = [(a, b, k) for k, (a, b) in enumerate(bounds.tolist())]
    accepted: list[Piece] = []
    trusted: list[tuple[float, float, int]] = []      # parts whose probes met the allowance
    first_level = True                                 # the stretches themselves
    while level:
        spans = np.array([(a, b) for a, b, _ in level])
        lengths = spans[:, 1] - spans[:, 0]
        states = len(judged[0, 0])
        if len(level) * len(_SAMPLES) * states**2 * 8 > MAX_CANDIDATES:
            raise RuntimeError(f"the pieces do not converge: {len(level)} candidates between "
                               f"{spans[0, 0]:g} s and {spans[-1, 1]:g} s")
        samples = sampled(F_series, spans[:, 0], lengths)
        g = None if G_series is None else sampled(G_series, spans[:, 0], lengths, _G_POINTS)
        ratio, inner_error = end_ratios(samples, g, Qc, lengths,
                                        judged[[k for _, _, k in level]], tolerance,
                                        with_inner=not interpolated)
        if interpolated:
            inside = np.zeros(len(level), dtype=bool)
        elif len(outputs):
            inside = (np.searchsorted(outputs, spans[:, 1], side="left")
                      > np.searchsorted(outputs, spans[:, 0], side="right"))
        else:
            inside = lengths > short
        good = (lengths <= MIN_PIECE) | ((ratio <= 1.0) & (~inside | (inner_error <= tolerance)))
        # the ratio goes as h^4: parts of h / ratio^(1/4) meet the allowance; the outputs
        # inside need halving (the inner error's order is not that clean)
        parts = np.where(interpolated & (ratio < np.inf),
                         np.clip(np.ceil(PARTS_MARGIN * ratio ** 0.25), 2, MAX_PARTS), 2)
        probed = np.flatnonzero(interpolated & first_level & ~good & (parts >= PROBE_PARTS))
        verified = np.zeros(len(level), dtype=bool)
        if len(probed):
            parts[probed], verified[probed] = _probed_parts(
                F_series, spans[probed], parts[probed], judged[[level[i][2] for i in probed]],
                tolerance, noise)
        fine = np.flatnonzero(good)
        if len(fine):
            accepted += _magnus_pieces([level[i][:2] for i in fine], samples[fine],
                                       None if g is None else g[fine], interpolated)
        following = []
        for (a, b, k), passed, count, sure in zip(level, good, parts.astype(int).tolist(),
                                                  verified):
            if passed:
                continue
            if count == 2:
                middle = _snap(a, b, 0.5 * (a + b), grid)
                following.extend([(a, middle, k), (middle, b, k)])
            else:
                cuts = np.linspace(a, b, count + 1).tolist()
                (trusted if sure else following).extend(
                    (lo, hi, k) for lo, hi in zip(cuts[:-1], cuts[1:]))
        level, first_level = following, False
    if trusted:
        spans = np.array([(a, b) for a, b, _ in trusted])
        starts, lengths = spans[:, 0], spans[:, 1] - spans[:, 0]
        accepted += _magnus_pieces(
            spans.tolist(), sampled(F_series, starts, lengths),
            None if G_series is None else sampled(G_series, starts, lengths, _G_POINTS),
            interpolated)
    accepted.sort(key=lambda piece: piece.start)
    merged = [accepted[0]]
    for piece in accepted[1:]:
        last = merged[-1]
        same_G = piece.G is None or np.array_equal(piece.G, last.G)
        if (np.array_equal(piece.F, last.F) and not piece.D.any() and not last.D.any()
                and piece.samples is None and last.samples is None
                and same_G and piece.start not in keep):
            merged[-1] = Piece(last.start, piece.end, piece.F, piece.D, piece.G)
        else:
            merged.append(piece)
    return tuple(merged)


def covariance_references(F_series: FSeries, noise: np.ndarray, P0: np.ndarray,
                          jumps: "Jumps" = ()) -> References:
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


def _magnus_pieces(spans: Sequence[tuple[float, float]], samples: np.ndarray,
                   g_samples: np.ndarray | None = None, keep_samples: bool = False
                   ) -> list[Piece]:
    """The constant-coefficient pieces of the ``spans`` [(start, end)] [s] from F at their
    five samples (K, 5, n, n) (F itself where they are all equal: no rounding from the fit),
    and G at the ``_G_POINTS`` (K, 11, n, m) where G varies (the piece's own G: the two at its
    Gauss points); with ``keep_samples`` a piece whose F or G varies keeps its five samples of
    both. The Gauss points of all pieces come from one product."""
    samples = np.asarray(samples, dtype=float)
    gauss = np.einsum("gs,ksij->gkij", _TO_GAUSS, samples)                # (2, K, n, n)
    first, second = gauss
    h = MAGNUS * np.array([b - a for a, b in spans], dtype=float)[:, None, None]
    F = 0.5 * (first + second) - h * (first @ second - second @ first)
    D = h * (second - first)
    constant = np.all(samples == samples[:, :1], axis=(1, 2, 3))
    if g_samples is None:
        G, varies_G = [None] * len(spans), np.zeros(len(spans), dtype=bool)
    else:
        G = g_samples[:, len(_SAMPLES):len(_SAMPLES) + 2]                  # (K, 2, n, m)
        varies_G = ~np.all(g_samples == g_samples[:, :1], axis=(1, 2, 3))
        g_samples = g_samples[:, :len(_SAMPLES)]
    zero = np.zeros(samples.shape[2:])
    zero.flags.writeable = False
    pieces = []
    for k, (a, b) in enumerate(spans):
        kept_g = g_samples[k] if varies_G[k] else None
        if constant[k]:
            kept = (samples[k], kept_g) if keep_samples and varies_G[k] else (None, None)
            pieces.append(Piece(float(a), float(b), samples[k, 0], zero, G[k], *kept))
        else:
            kept = (samples[k], kept_g) if keep_samples else (None, None)
            pieces.append(Piece(float(a), float(b), F[k], D[k], G[k], *kept))
    return pieces


Jumps = Sequence[tuple[float, np.ndarray]]
"""Instantaneous linear maps of the state: (time [s], J (n, n)), x <- J x at that time."""

BATCH = 8
"""Shortest run of equal steps whose outputs ``propagate`` fills in a batch [steps]."""


@dataclass(frozen=True)
class _Steps:
    """Elementary steps from each time to the next, cut at the ends of pieces, as arrays.

    piece : (N,) piece index; length : (N,) [s]; reached : (N,) index of the time the step
    reaches, or -1 inside an interval; jump : (N,) index of the jump applied at the step's end,
    or -1.
    """

    piece: np.ndarray
    length: np.ndarray
    reached: np.ndarray
    jump: np.ndarray


def _steps(pieces: Sequence[Piece], times: np.ndarray, jump_times: Sequence[float] = (),
           whole: frozenset[int] = frozenset()) -> _Steps:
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
    steps = _Steps(np.empty(count.sum(), dtype=int), np.empty(count.sum()),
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


class _StepCache:
    """Steps per (piece, length), computed once and shared by both passes: the total by Van
    Loan, the unit inputs by quadrature (``column_noises``)."""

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
        it, by quadrature with G from ``G_series`` at every node, as ``_whole_steps``."""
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


def _runs(steps: _Steps) -> list[tuple[int, int]]:
    """(first, count) of each run of equal steps that all reach an output, no jump inside."""
    same = ((steps.piece[1:] == steps.piece[:-1]) & (steps.length[1:] == steps.length[:-1])
            & (steps.reached[1:] >= 0) & (steps.reached[:-1] >= 0) & (steps.jump[:-1] < 0))
    starts = np.concatenate([[0], np.flatnonzero(~same) + 1])
    return list(zip(starts.tolist(), np.diff(np.append(starts, len(steps.piece))).tolist()))


def sandwich(phi: np.ndarray, stack: np.ndarray) -> np.ndarray:
    """phi X phi' (J, k, k) for every symmetric X of a stack (J, n, n) and phi (k, n),
    symmetrised, as two products of all J n rows with phi' (two large matrix products
    instead of 2 J small ones)."""
    count, n, _ = stack.shape
    k = len(phi)
    half = (stack.reshape(count * n, n) @ phi.T).reshape(count, n, k)          # X phi'
    full = (np.swapaxes(half, 1, 2).reshape(count * k, n) @ phi.T).reshape(count, k, k)
    return 0.5 * (full + np.swapaxes(full, 1, 2))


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


def _march_total(cache: _StepCache, steps: _Steps, P: _Outputs, P0: np.ndarray, jumps: Jumps,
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


def turning_pieces(pieces: Sequence[Piece], G_series: FSeries | None) -> list[int]:
    """The indices of the pieces whose G varies along them (their own G differs between its
    Gauss points), where G comes from ``G_series``: their steps take the noise at every
    quadrature node (``piece_steps``)."""
    if G_series is None:
        return []
    return [k for k, piece in enumerate(pieces)
            if piece.G is not None and not np.array_equal(piece.G[0], piece.G[1])]


def _whole_steps(cache: _StepCache, pieces: Sequence[Piece], inputs: np.ndarray,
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


def seen_through(R: np.ndarray, P: np.ndarray) -> np.ndarray:
    """R P R' for rows R (p, n) or (K, p, n) and covariances P (..., n, n), symmetrised."""
    R = np.asarray(R, dtype=float)
    if R.ndim == 2:
        Y = R @ P @ R.T
    else:
        Y = np.einsum("kan,k...nm,kbm->k...ab", R, P, R)
    return 0.5 * (Y + np.swapaxes(Y, -1, -2))


def _march_sources(cache: _StepCache, steps: _Steps, stack: np.ndarray, source_P: np.ndarray,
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
    as in ``_march_total``. Returns the stack at the last output."""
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


def fill_interpolated(cache: _StepCache, pieces: Sequence[Piece], times: np.ndarray,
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
    from budget.engine import hermite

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
    steps = _steps(pieces, march_times, [t for t, _ in jumps],
                   frozenset(turning_pieces(pieces, G_series)))
    steps.reached[:] = np.where(steps.reached >= 0, row[steps.reached], -1)
    before: dict = {}
    _march_total(cache, steps, marched, P0, jumps, advance, before)
    P = marched.block
    noise = cache.noise
    weights = hermite.end_weights(_SAMPLES)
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


CHECKED_OUTPUTS = 128
"""Marched outputs whose whole P is checked for positive semi-definiteness [-]."""

MAX_HALVINGS = 12
"""Most halvings of a piece whose interpolation error estimate exceeds the tolerance [-]."""

INTERPOLATION_CHUNK = 256
"""Pieces whose outputs are interpolated together (bounds the memory of their derivatives)."""


def _derivative_data(pieces: Sequence[Piece], weights: np.ndarray, noise: np.ndarray,
                     Qc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_d = d^d/ds^d (h F) and M_d = d^d/ds^d (h N) at both ends of each piece, from the
    quartics through its samples: (D, 2, K, n, n) each, indexed (d, end, piece), for the D
    derivatives d = 0..D-1 that the end ``weights`` (2, D, 5) give. ``noise`` is
    G Qc G' of the model's G, for pieces without their own G."""
    h = np.array([p.end - p.start for p in pieces])[None, None, :, None, None]
    samples = np.array([p.F[None].repeat(len(_SAMPLES), 0) if p.samples is None  # F constant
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
                       cache: _StepCache, F_series: FSeries, G_series: FSeries | None,
                       tolerance: float, kept: np.ndarray | None = None, depth: int = 0
                       ) -> np.ndarray:
    """P at the times ``at`` [s] inside a piece whose F (or G) varies, from P at its ends
    (the block of the ``kept`` states): septic Hermite interpolation, its error estimated
    against the degree-9 polynomial (all four derivatives of the end ``weights``); where that
    estimate exceeds ``tolerance`` the piece is halved (its middle from a step of the first
    half) and each half interpolated."""
    from budget.engine import hermite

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
    halves = _magnus_pieces(((piece.start, middle), (middle, piece.end)),
                            sampled(F_series, starts, lengths),
                            None if G_series is None
                            else sampled(G_series, starts, lengths, _G_POINTS),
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


def cut_at(pieces: Sequence[Piece], times: np.ndarray, F_series: FSeries,
           G_series: FSeries | None = None) -> tuple[Piece, ...]:
    """The pieces with every one whose F varies cut at the ``times`` [s] strictly inside it
    (each part its own Magnus piece, from F sampled on it)."""
    times = np.asarray(times, dtype=float)
    parts: list[tuple[float, float]] = []
    owner: list[int] = []
    for k, piece in enumerate(pieces):
        if piece.samples is None:
            continue
        inside = times[(times > piece.start) & (times < piece.end)]
        if len(inside):
            edges = [piece.start, *inside.tolist(), piece.end]
            parts += list(zip(edges[:-1], edges[1:]))
            owner += [k] * (len(edges) - 1)
    if not parts:
        return tuple(pieces)
    spans = np.array(parts)
    starts, lengths = spans[:, 0], spans[:, 1] - spans[:, 0]
    samples = sampled(F_series, starts, lengths)
    g = None if G_series is None else sampled(G_series, starts, lengths, _G_POINTS)
    replaced: dict[int, list[Piece]] = {}
    for k, piece in zip(owner, _magnus_pieces(parts, samples, g, True)):
        replaced.setdefault(k, []).append(piece)
    out: list[Piece] = []
    for k, piece in enumerate(pieces):
        out += replaced.get(k, [piece])
    return tuple(out)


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
    cache = _StepCache(pieces, G, Qc, inputs)

    whole = _whole_steps(cache, pieces, inputs, G_series)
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
    _march_sources(cache, _steps(pieces, source_times, jump_times,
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
    cache = _StepCache(tuple(pieces), G, Qc, np.array([], dtype=int))
    x = rng.standard_normal((runs, P0.shape[0])) @ _root(P0).T
    out = np.empty((len(times), runs, P0.shape[0]))
    out[0] = x
    roots: dict = {}
    steps = _steps(pieces, np.asarray(times, dtype=float), [t for t, _ in jumps])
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
