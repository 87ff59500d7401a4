"""The pieces of a mission: stretches of constant coefficients, and how the route is cut into them.

A piece [start, end] [s] takes the system matrix F (n, n) [1/s] as constant: its fourth-order
Magnus value from F at the two Gauss points, which the quartic through five samples of F along
the piece gives (``SAMPLES``), with the noise lift D [-] that goes with it and, where the noise
input G varies along the route, its own G at those points (``Piece``). The subdivision
(``constant_pieces``) starts from stretches cut at segment boundaries and at most MAX_PIECE [s]
long, and cuts a piece until the error it causes, judged against reference covariances of its
stretch, is within ``tolerance`` of the state sigmas [-] (``piece_errors`` for F,
``noise_errors`` for a turning G, ``end_ratios`` for both; ``docs/covariance.md``); ``cut_at``
cuts the varying pieces at given times. The maps that remove the first-order error of a step
inside a piece (``drift``, ``inner_step_maps``) come from the same samples. The pieces of a
whole mission, judged against a coarse propagation, are ``budget.engine.covariance``'s
``mission_pieces``; the steps of a covariance over them are ``budget.engine.steps``'s (a
piece gives only the unit noises of a step on it, ``Piece.unit_noises``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, matrix_balance

from budget.engine.piece_steps import column_noises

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

SAMPLES = np.linspace(0.0, 1.0, 5) * np.array([1, 1, 1, 1, 1 - 1e-9])
"""Where a piece is sampled, as fractions of it: the last one just inside, since at a segment
boundary the later segment applies."""


def _lagrange(points: np.ndarray) -> np.ndarray:
    """Weights (len(points), 5) giving F at ``points`` (fractions of a piece) from its five
    samples (the quartic through them)."""
    return np.array([[np.prod([(x - SAMPLES[j]) / (SAMPLES[i] - SAMPLES[j])
                               for j in range(len(SAMPLES)) if j != i])
                      for i in range(len(SAMPLES))] for x in points])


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
    basis = [np.polynomial.polynomial.polyfit(SAMPLES, np.eye(5)[i], 4) for i in range(5)]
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


G_POINTS = np.concatenate([SAMPLES, _GAUSS, 0.5 * _GAUSS, 0.5 + 0.5 * _GAUSS])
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
        ``dt`` [s] on the piece (``budget.engine.piece_steps.column_noises`` of its lifted columns)."""
        columns = self.input_columns(G, inputs)
        phi, noises = column_noises(self.F, columns.reshape(-1, columns.shape[-1]), dt)
        return phi, noises.reshape(len(columns), -1, *phi.shape).sum(axis=0)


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
    at the ``G_POINTS`` (N, 11, n, m), the intensities Qc (m, m), the lengths (N,) [s] and
    the references (N, R, n, n).

    A piece's own noise is the mean of G Qc G' at its two Gauss points: the two-point
    Gauss rule for the noise it takes in. That mean is the noise wherever the piece is taken
    as one of constant coefficients (the midpoint of an interpolated piece, and the pieces
    whose G is the same at both points); its steps take G at every node of their own
    quadrature (``budget.engine.piece_steps``), whose outputs are interpolated from its samples of G. The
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
    g = None if noise is None else sampled(noise[0], starts, lengths, G_POINTS)
    return end_ratios(samples, g, None if noise is None else noise[1], lengths, references,
                      tolerance, with_inner=False)[0]


def end_ratios(samples: np.ndarray, g: np.ndarray | None, Qc: np.ndarray | None,
               lengths: np.ndarray, references: np.ndarray, tolerance: float,
               with_inner: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The end errors of candidate pieces over their allowance, and their inner errors (N,)
    each [-], from F at their five samples (N, 5, n, n) and, where G varies, G at the
    ``G_POINTS`` (N, 11, n, m) with the intensities Qc (m, m).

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
             points: np.ndarray = SAMPLES) -> np.ndarray:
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
    samples, and ``propagate`` interpolates the outputs inside it (``budget.engine.interpolation``);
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
        if len(level) * len(SAMPLES) * states**2 * 8 > MAX_CANDIDATES:
            raise RuntimeError(f"the pieces do not converge: {len(level)} candidates between "
                               f"{spans[0, 0]:g} s and {spans[-1, 1]:g} s")
        samples = sampled(F_series, spans[:, 0], lengths)
        g = None if G_series is None else sampled(G_series, spans[:, 0], lengths, G_POINTS)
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
            accepted += magnus_pieces([level[i][:2] for i in fine], samples[fine],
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
        accepted += magnus_pieces(
            spans.tolist(), sampled(F_series, starts, lengths),
            None if G_series is None else sampled(G_series, starts, lengths, G_POINTS),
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


def magnus_pieces(spans: Sequence[tuple[float, float]], samples: np.ndarray,
                  g_samples: np.ndarray | None = None, keep_samples: bool = False
                  ) -> list[Piece]:
    """The constant-coefficient pieces of the ``spans`` [(start, end)] [s] from F at their
    five samples (K, 5, n, n) (F itself where they are all equal: no rounding from the fit),
    and G at the ``G_POINTS`` (K, 11, n, m) where G varies (the piece's own G: the two at its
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
        G = g_samples[:, len(SAMPLES):len(SAMPLES) + 2]                  # (K, 2, n, m)
        varies_G = ~np.all(g_samples == g_samples[:, :1], axis=(1, 2, 3))
        g_samples = g_samples[:, :len(SAMPLES)]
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
    g = None if G_series is None else sampled(G_series, starts, lengths, G_POINTS)
    replaced: dict[int, list[Piece]] = {}
    for k, piece in zip(owner, magnus_pieces(parts, samples, g, True)):
        replaced.setdefault(k, []).append(piece)
    out: list[Piece] = []
    for k, piece in enumerate(pieces):
        out += replaced.get(k, [piece])
    return tuple(out)
