"""Overlapping Allan deviation of one axis and the weighted least-squares fit of its terms.

The Allan variance is fitted to the sum of the IEEE Std 952 (annex C) term models

    AVAR(tau) = N² / tau  +  (2 ln 2 / pi) B²  +  K² tau / 3

white noise N [rad/√s or m/s^1.5], flicker (bias instability) B [rad/s or m/s²] whose floor is
0.664 B, random walk K [rad/s^1.5 or m/s^2.5]; the densities are two-sided (docs/spec.md). The
fit is linear in (N², B², K²); each octave point is weighted by the inverse variance of its
estimate, 2 AVAR² / (M - 1) with M the number of independent clusters of that length, and the
weights are taken from the fitted curve and the fit repeated (iteratively reweighted). A term
is resolved when its coefficient exceeds three times its 1-sigma uncertainty (the fit's
covariance times :data:`CORRELATION`); an unresolved
term is removed and the others fitted again, so that it neither inflates nor biases them.

A flicker floor is not a Gauss-Markov hump, so a second model is fitted too: white noise +
a first-order Gauss-Markov process (sigma [rad/s or m/s²], correlation time tau [s]) + random
walk, linear in (N², sigma², K²) for a given tau, tau found by a 1-D search. It is taken when
its Akaike criterion (chi² of the weighted residuals + 2 per parameter) is lower than the
three-term model's by more than :data:`SELECTION_MARGIN` and its sigma and tau are resolved;
sigma and tau then come from that fit, with uncertainties from its Jacobian (docs/allan.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

TERMS = ("white", "bias_instability", "random_walk")
"""The fitted terms, in the order of the design matrix."""

FLICKER = 2.0 * math.log(2.0) / math.pi
"""AVAR of flicker noise over B²: the floor of its Allan deviation is sqrt(FLICKER) = 0.664 B."""

FLOOR = math.sqrt(FLICKER)
"""Allan deviation floor of flicker noise over B (0.6643)."""

MARKOV_SIGMA = 1.076
"""sigma of the first-order Gauss-Markov process equivalent to a bias instability B, over B:
its Allan deviation peak 0.6174 sigma matched to the floor 0.664 B."""

MARKOV_PEAK = 1.89
"""Cluster time of a Gauss-Markov process's Allan deviation peak over its correlation time."""

RESOLVED = 3.0
"""A coefficient is resolved when it exceeds this many 1-sigma uncertainties."""

STOP_RATIO = 4
"""Longest cluster: a quarter of the record (at least 4 independent clusters, as Stable32)."""

READ_AT = {"white": 1.0, "random_walk": 3.0}
"""Cluster time [s] where a term's slope line crosses the term's own value."""

CORRELATION = 1.5
"""Factor on the fit's uncertainties: the octave points are not independent (a long cluster
reuses the data of the short ones), which the weighted fit ignores. Monte Carlo records of
white, flicker and random-walk noise (docs/allan.md) give errors 1.3-1.6 times the uncorrected
uncertainty; 1.5 brings them to about 1 sigma."""

ROUNDING = 1e-12
"""An Allan deviation below this fraction of the largest |sample| is float64 rounding of the
phase sums (a constant record), taken as zero."""

MARKOV_MODEL = "gauss-markov"
"""``model`` of a fit that identified a first-order Gauss-Markov process; the contract's
three-term fit is :data:`FLICKER_MODEL`."""

FLICKER_MODEL = "flicker"

MARKOV_FIT = "Gauss-Markov fit"
"""``tau_basis`` of a correlation time fitted to the record's Gauss-Markov hump."""

SELECTION_MARGIN = 10.0
"""The Gauss-Markov model is taken when its Akaike criterion (chi² + 2 parameters) is below the
three-term fit's by more than this."""

TAU_RANGE = 10.0
"""The correlation-time search starts at the shortest cluster time over this."""

GRID_PER_OCTAVE = 2
"""Points of the correlation-time grid per octave, before the scalar refinement."""

_REWEIGHTS = 4

UNRESOLVED = 1e300
"""chi² standing for a correlation time at which no Gauss-Markov term is resolved (finite, so
that the scalar search can compare it)."""


@dataclass(frozen=True)
class Curve:
    """Overlapping Allan deviation at octave cluster times.

    taus [s], adev [SI of the sample], clusters: independent clusters M = floor(N / m) at each.
    """

    taus: np.ndarray
    adev: np.ndarray
    clusters: np.ndarray

    @property
    def dof(self) -> np.ndarray:
        """Degrees of freedom of each point's variance, M - 1."""
        return self.clusters - 1.0

    @property
    def relative_error(self) -> np.ndarray:
        """1-sigma relative error of each Allan deviation point, 1 / sqrt(2 (M - 1))."""
        return 1.0 / np.sqrt(2.0 * self.dof)


@dataclass(frozen=True)
class Fit:
    """The fitted terms of one axis.

    values : term -> coefficient (N, B, K in SI) or None when not resolved.
    uncertainties : term -> 1-sigma relative uncertainty of the coefficient, or None.
    markov_sigma [SI], markov_tau [s]: the Gauss-Markov equivalent of B (None without B).
    tau_basis : how markov_tau was found ("fit", "longest cluster", "shortest cluster",
        "given", or MARKOV_FIT).
    minimum_tau [s]: cluster time of the fitted curve's minimum within the analysed range.
    model : FLICKER_MODEL (white + flicker + random walk, markov by the stated mapping) or
        MARKOV_MODEL (white + Gauss-Markov + random walk, markov fitted; then
        bias_instability = markov_sigma / MARKOV_SIGMA).
    markov_tau_uncertainty : 1-sigma relative uncertainty of a fitted tau, else None.
    evidence : Akaike criterion of the three-term fit less that of the Gauss-Markov fit
        (None when no Gauss-Markov term was resolved).
    """

    curve: Curve
    values: dict
    uncertainties: dict
    markov_sigma: float | None
    markov_tau: float | None
    tau_basis: str
    minimum_tau: float
    model: str = FLICKER_MODEL
    markov_tau_uncertainty: float | None = None
    evidence: float | None = None

    def model_adev(self, taus) -> np.ndarray:
        """The fitted Allan deviation at ``taus`` [s]."""
        white, walk = self.values["white"], self.values["random_walk"]
        if self.model == MARKOV_MODEL:
            return np.sqrt(model_avar(taus, white, None, walk,
                                      (self.markov_sigma, self.markov_tau)))
        return np.sqrt(model_avar(taus, white, self.values["bias_instability"], walk))


def octave_taus(samples: int, rate: float) -> np.ndarray:
    """Cluster sizes m = 1, 2, 4, ... up to samples / STOP_RATIO, as cluster times [s]."""
    count = int(math.floor(math.log2(max(samples // STOP_RATIO, 1)))) + 1
    return (2.0 ** np.arange(count)) / rate


def allan_curve(samples: np.ndarray, rate: float) -> Curve:
    """Overlapping Allan deviation (allantools.oadev) of rate or acceleration samples [SI]."""
    import allantools

    # the phase (the integral of the samples, mean removed, starting at 0) built here in one
    # buffer, as allantools' frequency2phase does with three temporary copies
    phase = np.empty(len(samples) + 1)
    phase[0] = 0.0
    np.subtract(samples, samples.mean(), out=phase[1:])
    np.cumsum(phase[1:], out=phase[1:])
    phase /= rate
    taus, adev, _, _ = allantools.oadev(phase, rate=rate, data_type="phase",
                                        taus=octave_taus(len(samples), rate))
    del phase
    m = np.round(taus * rate)
    adev = np.asarray(adev)
    adev[adev <= ROUNDING * np.abs(samples).max()] = 0.0    # the sums' rounding, not noise
    return Curve(np.asarray(taus), adev, np.floor(len(samples) / m))


def markov_shape(taus, tau: float) -> np.ndarray:
    """Allan variance of a first-order Gauss-Markov process over sigma², at cluster times
    ``taus`` [s] for correlation time ``tau`` [s] (IEEE Std 952 annex C):
    (tau/T)² [2 T/tau - 3 + 4 e^(-T/tau) - e^(-2 T/tau)], a series where T << tau."""
    x = np.asarray(taus, dtype=float) / tau
    small = x < 0.05
    xs = np.where(small, x, 1.0)
    # sum over n >= 3 of (-1)^n (4 - 2^n) x^n / n!, over x²
    series = xs * (2 / 3 + xs * (-1 / 2 + xs * (7 / 30 + xs * (-1 / 12 + xs * (31 / 1260
                                                                           - xs / 160)))))
    xl = np.where(small, 1.0, x)
    closed = (2.0 * xl + 4.0 * np.expm1(-xl) - np.expm1(-2.0 * xl)) / xl**2
    return np.where(small, series, closed)


def model_avar(taus, white: float | None, flicker: float | None, walk: float | None,
               markov: tuple[float, float] | None = None) -> np.ndarray:
    """Allan variance [SI²] of the terms at cluster times ``taus`` [s]: white N, flicker B,
    random walk K (None or 0 when absent) and a Gauss-Markov (sigma, tau) [SI, s]."""
    taus = np.asarray(taus, dtype=float)
    avar = ((white or 0.0) ** 2 / taus + FLICKER * (flicker or 0.0) ** 2
            + (walk or 0.0) ** 2 * taus / 3.0)
    if markov is not None:
        avar = avar + markov[0] ** 2 * markov_shape(taus, markov[1])
    return avar


def _design(taus: np.ndarray, tau: float | None = None) -> np.ndarray:
    """Columns of (N², B², K²), or of (N², sigma², K²) for a Gauss-Markov correlation time."""
    middle = np.full_like(taus, FLICKER) if tau is None else markov_shape(taus, tau)
    return np.column_stack([1.0 / taus, middle, taus / 3.0])


@dataclass(frozen=True)
class _Solution:
    """One weighted fit: squared coefficients, their covariance (zero outside the active set),
    the fitted Allan variance and chi² of the weighted residuals."""

    squares: np.ndarray
    covariance: np.ndarray
    model: np.ndarray
    chi2: float


def _solve(curve: Curve, design: np.ndarray, active: list[int]) -> _Solution:
    """Non-negative weighted least squares of the squared coefficients over the active
    columns, the weights taken from the fitted curve and the fit repeated."""
    from scipy.optimize import nnls

    avar = curve.adev ** 2
    columns = design[:, active]
    model = avar
    squares = np.zeros(len(active))
    for _ in range(_REWEIGHTS):
        sigma = np.sqrt(2.0 / curve.dof) * np.maximum(model, 1e-300)
        squares, _ = nnls(columns / sigma[:, None], avar / sigma)
        fitted = columns @ squares
        model = np.where(fitted > 0, fitted, avar)
    sigma = np.sqrt(2.0 / curve.dof) * model
    weighted = columns / sigma[:, None]
    full, full_cov = np.zeros(3), np.zeros((3, 3))
    full[active] = squares
    full_cov[np.ix_(active, active)] = np.linalg.pinv(weighted.T @ weighted)
    return _Solution(full, full_cov, model, float(np.sum(((avar - model) / sigma) ** 2)))


def _relative(squares: np.ndarray, variance: float) -> float:
    """Relative 1-sigma uncertainty of a coefficient (not its square), CORRELATION included:
    d(sqrt p) / sqrt p = dp / 2p."""
    return CORRELATION * math.sqrt(max(variance, 0.0)) / (2.0 * squares) if squares > 0 \
        else math.inf


def _resolved_fit(curve: Curve, design: np.ndarray, keep: int | None = None
                  ) -> tuple[_Solution | None, list[int]]:
    """Fit, drop the least significant unresolved term, fit again, until every term left is
    resolved; ``keep`` is a column that may not be dropped (the fit fails instead: None)."""
    active = [0, 1, 2] if np.all(curve.adev > 0) else []     # a constant record: no term
    solution = None
    while active:
        solution = _solve(curve, design, active)
        relative = {i: _relative(solution.squares[i], solution.covariance[i, i]) for i in active}
        worst = max(active, key=lambda i: relative[i])
        if relative[worst] * RESOLVED < 1.0:
            break
        if worst == keep:
            return None, []
        active.remove(worst)
    return solution, active


def _markov_at(curve: Curve, tau: float) -> tuple[_Solution | None, list[int]]:
    return _resolved_fit(curve, _design(curve.taus, tau), keep=1)


def _markov_chi2(curve: Curve, log_tau: float) -> float:
    """chi² of the Gauss-Markov fit at a correlation time, UNRESOLVED where its term is not."""
    solution, _ = _markov_at(curve, math.exp(log_tau))
    return UNRESOLVED if solution is None else solution.chi2


def _search_tau(curve: Curve) -> float | None:
    """Correlation time [s] of the best Gauss-Markov fit: a log grid over the analysed cluster
    times, then a bounded scalar refinement around the best grid point; None if no Gauss-Markov
    term is resolved anywhere."""
    from scipy.optimize import minimize_scalar

    low, high = math.log(curve.taus[0] / TAU_RANGE), math.log(curve.taus[-1])
    grid = np.linspace(low, high, max(int((high - low) / math.log(2.0) * GRID_PER_OCTAVE), 2) + 1)
    chi2 = np.array([_markov_chi2(curve, g) for g in grid])
    if np.all(chi2 == UNRESOLVED):
        return None
    best = int(np.argmin(chi2))
    left, right = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]
    refined = minimize_scalar(lambda g: _markov_chi2(curve, g), bounds=(left, right),
                              method="bounded", options={"xatol": 1e-4})
    return math.exp(refined.x if refined.fun <= chi2[best] else grid[best])


def _tau_uncertainty(curve: Curve, solution: _Solution, active: list[int], tau: float
                     ) -> tuple[float, float]:
    """Relative 1-sigma uncertainties of sigma and of tau of a Gauss-Markov fit: the weighted
    fit's Jacobian in the logarithms of the active squared coefficients and of tau (columns of
    one scale), times CORRELATION."""
    step = 1e-5
    slope = (markov_shape(curve.taus, tau * math.exp(step))
             - markov_shape(curve.taus, tau * math.exp(-step))) / (2 * step)
    jacobian = np.column_stack([_design(curve.taus, tau)[:, active] * solution.squares[active],
                                solution.squares[1] * slope])
    weighted = jacobian / (np.sqrt(2.0 / curve.dof) * solution.model)[:, None]
    covariance = np.linalg.pinv(weighted.T @ weighted)
    spread = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    # d(sqrt p) / sqrt p = d(ln p) / 2
    return CORRELATION * spread[active.index(1)] / 2.0, CORRELATION * spread[-1]


def _terms(solution: _Solution | None, active: list[int]) -> tuple[dict, dict]:
    """term -> coefficient [SI] and term -> relative 1-sigma uncertainty, None where dropped."""
    values = {t: (math.sqrt(solution.squares[i]) if i in active else None)
              for i, t in enumerate(TERMS)}
    uncertainties = {t: (_relative(solution.squares[i], solution.covariance[i, i])
                         if i in active else None) for i, t in enumerate(TERMS)}
    return values, uncertainties


def _contract_fit(curve: Curve, tau: float | None) -> Fit:
    """White + flicker + random walk; the Gauss-Markov equivalent of B by the stated mapping."""
    values, uncertainties = _terms(*_resolved_fit(curve, _design(curve.taus)))
    first, last = float(curve.taus[0]), float(curve.taus[-1])
    white, walk = values["white"], values["random_walk"]
    if white and walk:
        minimum = min(max(math.sqrt(3.0) * white / walk, first), last)
    else:
        minimum = first if walk else last
    flicker = values["bias_instability"]
    if flicker is None:
        markov_sigma = markov_tau = None
        basis = ""
    else:
        markov_sigma = MARKOV_SIGMA * flicker
        if tau is not None:
            markov_tau, basis = tau, "given"
        else:
            markov_tau = minimum / MARKOV_PEAK
            basis = "fit" if first < minimum < last else "longest cluster" \
                if minimum == last else "shortest cluster"
    return Fit(curve, values, uncertainties, markov_sigma, markov_tau, basis, minimum)


def _markov_fit(curve: Curve, tau: float | None) -> Fit | None:
    """White + first-order Gauss-Markov + random walk, tau searched (or given); None when the
    record resolves no Gauss-Markov term."""
    if not np.all(curve.adev > 0):
        return None
    fitted = _search_tau(curve) if tau is None else tau
    if fitted is None:
        return None
    solution, active = _markov_at(curve, fitted)
    if solution is None:
        return None
    values, uncertainties = _terms(solution, active)
    tau_relative = None
    if tau is None:             # sigma's uncertainty with tau's freedom (a given tau has none)
        uncertainties["bias_instability"], tau_relative = _tau_uncertainty(curve, solution,
                                                                           active, fitted)
        if not tau_relative * RESOLVED < 1.0:
            return None
    sigma = values["bias_instability"]
    values["bias_instability"] = sigma / MARKOV_SIGMA        # the floor-equivalent B
    grid = np.geomspace(curve.taus[0], curve.taus[-1], 2001)
    minimum = float(grid[np.argmin(model_avar(grid, values["white"], None, values["random_walk"],
                                              (sigma, fitted)))])
    return Fit(curve, values, uncertainties, sigma, fitted,
               "given" if tau is not None else MARKOV_FIT, minimum, model=MARKOV_MODEL,
               markov_tau_uncertainty=tau_relative)


def fit_curve(curve: Curve, tau: float | None = None) -> Fit:
    """Fit an Allan deviation curve: the contract's three terms, and white + Gauss-Markov +
    random walk; the second is taken when its Akaike criterion is lower by more than
    :data:`SELECTION_MARGIN` (docs/allan.md). Unresolved terms are dropped.

    tau : correlation time [s] of the markov term; None takes the fitted curve's minimum / 1.89
        (flicker) or the fitted correlation time (Gauss-Markov).
    """
    contract = _contract_fit(curve, tau)
    markov = _markov_fit(curve, tau)
    if markov is None:
        return contract
    # both models with all their terms (the dropping of unresolved ones is for reporting)
    flicker_chi2 = _solve(curve, _design(curve.taus), [0, 1, 2]).chi2
    markov_chi2 = _solve(curve, _design(curve.taus, markov.markov_tau), [0, 1, 2]).chi2
    evidence = (flicker_chi2 + 2 * 3) - (markov_chi2 + 2 * (3 + (tau is None)))
    chosen = markov if evidence > SELECTION_MARGIN else contract
    return replace(chosen, evidence=evidence)
