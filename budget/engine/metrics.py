"""Accuracy measures from covariances: sigmas, DRMS, exact CEP50 and R95, velocity, attitude.

Every function is vectorised over leading axes (a time series of covariances). Values are
1 sigma in SI unless the name says otherwise (2DRMS, CEP50 = 50 % radius, R95 = 95 % radius).

The exact radius of an elliptical normal: with principal sigmas s_major >= s_minor, the
probability of falling within radius c is

    P(c) = 2 c/s_major int_0^{pi/2} phi(c sin(u)/s_major) erf(c cos(u)/(sqrt(2) s_minor)) cos(u) du

(phi the standard normal density), the same integral as (1/(2 pi sx sy)) int_0^{2pi}
(1 - exp(-c² a/2))/a dtheta, a = cos²theta/sx² + sin²theta/sy², written so that s_minor = 0
is regular (then P(c) = erf(c/(sqrt(2) s_major))). It is solved for P = 0.5 and 0.95 on
Chebyshev nodes of the axis ratio s_minor/s_major in [0, 1], by Newton's method on a fixed
Gauss-Legendre quadrature (with its own derivative), and the radius/s_major is interpolated
by a Chebyshev series in the ratio: exact to about 1e-10 relative and cheap on any number of
times.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev
from scipy.special import erf

QUADRATURE_NODES = 400
CHEBYSHEV_DEGREE = 40


def principal_sigmas(horizontal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal sigmas (major, minor) of 2x2 covariances (..., 2, 2) [m²] -> [m], [m]."""
    a = horizontal[..., 0, 0]
    b = horizontal[..., 1, 1]
    c = horizontal[..., 0, 1]
    mean = 0.5 * (a + b)
    radius = np.hypot(0.5 * (a - b), c)
    major = np.sqrt(np.clip(mean + radius, 0.0, None))
    minor = np.sqrt(np.clip(mean - radius, 0.0, None))
    return major, minor


def probability_within(radius: np.ndarray, major: np.ndarray, minor: np.ndarray,
                       rule: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """P(|error| < radius) for a centred elliptical normal with principal sigmas [m] (major > 0).

    rule : Gauss-Legendre nodes and weights on [-1, 1] (default QUADRATURE_NODES of them).
    """
    return _within(radius, major, minor, rule)[0]


def _within(radius: np.ndarray, major: np.ndarray, minor: np.ndarray,
            rule: tuple[np.ndarray, np.ndarray] | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """``probability_within`` and its derivative in the radius [1/m], from the same
    quadrature: d/dc of 2 c phi(c s) erf(c k) is 2 phi(c s) (erf(c k) (1 - c² s²)
    + c k (2/sqrt(pi)) exp(-c² k²)), s = sin(u), k = cos(u) / (sqrt(2) ratio)."""
    x, w = rule or np.polynomial.legendre.leggauss(QUADRATURE_NODES)
    u = 0.25 * np.pi * (x + 1.0)
    w = 0.25 * np.pi * w * np.cos(u)
    major = np.asarray(major, dtype=float)
    c = (np.asarray(radius, dtype=float) / major)[..., None]
    ratio = (np.asarray(minor, dtype=float) / major)[..., None]
    with np.errstate(divide="ignore", over="ignore"):     # a ratio of 0 or a subnormal one
        slope = np.where(ratio > 0, np.cos(u) / (np.sqrt(2.0) * ratio), np.inf)
    with np.errstate(invalid="ignore", over="ignore"):
        argument = np.where(ratio > 0, c * slope, np.inf)
        edge = np.where(np.isfinite(argument), argument * np.exp(-argument**2), 0.0)
    sine = np.sin(u)
    density = np.exp(-0.5 * (c * sine) ** 2) / np.sqrt(2.0 * np.pi)
    inside = erf(argument)
    probability = 2.0 * c[..., 0] * np.sum(w * density * inside, axis=-1)
    derivative = 2.0 * np.sum(w * density * (inside * (1.0 - (c * sine) ** 2)
                                             + (2.0 / np.sqrt(np.pi)) * edge), axis=-1)
    return probability, derivative / major


NEWTON_STEPS = 40
"""Most Newton steps of ``_unit_radius`` (it takes about six) [-]."""

EPS = float(np.finfo(float).eps)


def _unit_radius(ratio: np.ndarray, probability: float) -> np.ndarray:
    """Radius / s_major giving ``probability``, at axis ratios in [0, 1]: Newton's method on
    the quadrature's P(c) with its own derivative, from the circular radius and kept inside
    a bracket that every step narrows (a step that would leave it bisects instead), until
    every radius moves by a few units in its last place at most, or its P is within a few
    units of the last place of ``probability`` (in the tail P'(c) is small, and the rounding
    of P moves the step by more)."""
    low = np.zeros(ratio.shape)
    high = np.full(ratio.shape, 5.0)  # holds up to P = 0.9999 (circular: 4.29)
    ones = np.ones_like(ratio)
    rule = np.polynomial.legendre.leggauss(QUADRATURE_NODES)
    radius = np.full(ratio.shape, np.sqrt(-2.0 * np.log1p(-probability)))
    for _ in range(NEWTON_STEPS):
        value, slope = _within(radius, ones, ratio, rule)
        below = value < probability
        low = np.where(below, radius, low)
        high = np.where(below, high, radius)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = radius - (value - probability) / slope
        following = np.where(np.isfinite(step) & (step >= low) & (step <= high), step,
                             0.5 * (low + high))
        settled = ((np.abs(following - radius) <= 8.0 * EPS * radius)
                   | (np.abs(value - probability) <= 4.0 * EPS))
        if np.all(settled):
            return following
        radius = following
    raise ArithmeticError(f"the {probability:g} radius did not converge")


@lru_cache(maxsize=16)
def _radius_series(probability: float) -> np.ndarray:
    """Chebyshev series in the axis ratio of the unit-major radius holding ``probability``."""
    nodes = 0.5 * (1.0 + np.cos(np.pi * (np.arange(CHEBYSHEV_DEGREE + 1) + 0.5)
                                / (CHEBYSHEV_DEGREE + 1)))
    series = chebyshev.chebfit(2.0 * nodes - 1.0, _unit_radius(nodes, probability),
                               CHEBYSHEV_DEGREE)
    series.setflags(write=False)
    return series


def quantile_radius(major: np.ndarray, minor: np.ndarray, probability: float) -> np.ndarray:
    """Exact radius containing ``probability`` of an elliptical normal [m], vectorised.

    major, minor : principal sigmas [m], any shape; probability in (0, 1), e.g. 0.5 for CEP50.
    All-zero covariances give 0. The series in the axis ratio holds the product's 0.5 and
    0.95 (and 0.999) within 1e-6 of the angular integral, and far closer; at a low
    probability it is less smooth near a zero ratio (at 0.2 and a ratio of 0.04 it is 2.2e-6
    off).
    """
    major = np.asarray(major, dtype=float)
    minor = np.asarray(minor, dtype=float)
    series = _radius_series(float(probability))
    safe = np.where(major > 0, major, 1.0)
    ratio = np.clip(minor / safe, 0.0, 1.0)
    return np.where(major > 0, major * chebyshev.chebval(2.0 * ratio - 1.0, series), 0.0)


def cep50(horizontal: np.ndarray) -> np.ndarray:
    """Circular error probable (50 % radius) of 2x2 covariances (..., 2, 2) [m²] -> [m]."""
    return quantile_radius(*principal_sigmas(horizontal), 0.5)


def r95(horizontal: np.ndarray) -> np.ndarray:
    """95 % radius of 2x2 covariances (..., 2, 2) [m²] -> [m]."""
    return quantile_radius(*principal_sigmas(horizontal), 0.95)


def drms(north_var: np.ndarray, east_var: np.ndarray) -> np.ndarray:
    """Distance root mean square sqrt(sN² + sE²) from the variances [m²] -> [m]."""
    return np.sqrt(np.clip(north_var + east_var, 0.0, None))


def largest_level_error(tilt: np.ndarray) -> np.ndarray:
    """Larger principal sigma of the 2x2 tilt covariance (..., 2, 2) [rad²] -> [rad].

    Rotation-invariant, so it never falls below the 1-sigma tilt about either level axis.
    """
    return principal_sigmas(tilt)[0]


OUTPUTS = ("north", "east", "up", "velocity_north", "velocity_east", "velocity_up",
           "tilt_x", "tilt_y", "azimuth")
"""Model outputs the metrics read, by name, in the order of ``output_covariance``."""

EULER_OUTPUTS = ("roll", "pitch", "heading")
"""Outputs a strapdown model adds after OUTPUTS: the vehicle's Euler-angle errors [rad]."""


def sigma_series(Y: np.ndarray) -> dict[str, np.ndarray]:
    """All metrics of output covariances Y (..., p, p) in the order of OUTPUTS [SI, 1 sigma].

    Keys: north, east, up, velocity_north, velocity_east, velocity_up, tilt_x, tilt_y,
    azimuth, drms, 2drms, cep50, r95, velocity_horizontal, tilt; with p = 12 (strapdown) also
    roll, pitch, heading.
    """
    variance = np.clip(np.diagonal(Y, axis1=-2, axis2=-1), 0.0, None)
    out = {name: np.sqrt(variance[..., i]) for i, name in enumerate(OUTPUTS)}
    if variance.shape[-1] > len(OUTPUTS):            # strapdown: roll, pitch, heading errors
        out.update({name: np.sqrt(variance[..., len(OUTPUTS) + i])
                    for i, name in enumerate(EULER_OUTPUTS)})
    horizontal = Y[..., :2, :2]
    out["drms"] = drms(variance[..., 0], variance[..., 1])
    out["2drms"] = 2.0 * out["drms"]
    major, minor = principal_sigmas(horizontal)
    out["cep50"] = quantile_radius(major, minor, 0.5)
    out["r95"] = quantile_radius(major, minor, 0.95)
    out["velocity_horizontal"] = drms(variance[..., 3], variance[..., 4])
    out["tilt"] = largest_level_error(Y[..., 6:8, 6:8])
    return out


def output_covariance(C: np.ndarray, P: np.ndarray) -> np.ndarray:
    """C P C' over a time series: C (T, p, n), P (T, n, n) -> (T, p, p).

    Only the states some output reads (columns of C not all zero) take part.
    """
    read = np.flatnonzero(np.any(C != 0, axis=tuple(range(C.ndim - 1))))
    C = C[..., read]
    P = P[..., read[:, None], read]
    return np.matmul(np.matmul(C, P), np.swapaxes(C, -1, -2))
