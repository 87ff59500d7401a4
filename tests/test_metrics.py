"""Accuracy measures against published values, an independent integral and a Monte Carlo."""

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.stats import norm

from budget.engine.metrics import (
    cep50,
    drms,
    largest_level_error,
    principal_sigmas,
    quantile_radius,
    r95,
    sigma_series,
)


def theta_probability(c, sx, sy):
    """P(r < c) by the angular integral (1/(2 pi sx sy)) int (1 - exp(-c² a/2))/a dtheta."""
    def integrand(theta):
        a = np.cos(theta) ** 2 / sx**2 + np.sin(theta) ** 2 / sy**2
        return (1.0 - np.exp(-0.5 * c * c * a)) / a
    return quad(integrand, 0.0, 2.0 * np.pi, limit=400, epsabs=1e-14, epsrel=1e-13)[0] / (
        2.0 * np.pi * sx * sy)


def test_cep_of_the_published_ellipse():
    # domain notes: sx = 1, sy = 0.5 gives CEP = 0.87042
    assert quantile_radius(1.0, 0.5, 0.5) == pytest.approx(0.87042, abs=5e-6)


def test_circular_case():
    # CEP50 = 1.17741 sigma, R95 = 2.44775 sigma (Rayleigh: sigma sqrt(-2 ln(1 - p)))
    sigma = 3.7
    assert quantile_radius(sigma, sigma, 0.5) == pytest.approx(sigma * np.sqrt(2 * np.log(2)),
                                                                rel=1e-9)
    assert quantile_radius(sigma, sigma, 0.95) == pytest.approx(sigma * np.sqrt(-2 * np.log(0.05)),
                                                                 rel=1e-9)
    assert quantile_radius(1.0, 1.0, 0.5) == pytest.approx(1.17741, abs=5e-6)
    assert quantile_radius(1.0, 1.0, 0.95) == pytest.approx(2.44775, abs=5e-6)


def test_degenerate_ellipse_is_the_one_dimensional_normal():
    assert quantile_radius(2.0, 0.0, 0.5) == pytest.approx(2.0 * norm.ppf(0.75), rel=1e-7)
    assert quantile_radius(2.0, 0.0, 0.95) == pytest.approx(2.0 * norm.ppf(0.975), rel=1e-7)
    assert quantile_radius(0.0, 0.0, 0.5) == 0.0
    assert cep50(np.zeros((2, 2))) == 0.0


@pytest.mark.parametrize("ratio", [0.003, 0.04, 0.2, 0.37, 0.61, 0.83, 0.97])
@pytest.mark.parametrize("probability", [0.5, 0.95, 0.999])
def test_against_the_angular_integral(ratio, probability):
    reference = brentq(lambda c: theta_probability(c, 1.0, ratio) - probability, 0.1, 5.0,
                       xtol=1e-13)
    assert quantile_radius(5.0, 5.0 * ratio, probability) == pytest.approx(5.0 * reference,
                                                                            rel=1e-6)


def test_a_zero_or_subnormal_axis_ratio_gives_the_one_dimensional_radius():
    # P = erf(c / sqrt(2)) with the minor axis gone: c = norm.ppf(0.75) for P = 0.5
    for ratio in (0.0, 5e-324, 1e-309):
        assert quantile_radius(1.0, ratio, 0.5) == pytest.approx(norm.ppf(0.75), rel=1e-7)
    from budget.engine.metrics import _unit_radius
    np.testing.assert_allclose(_unit_radius(np.array([0.0, 5e-324, 1e-309]), 0.5),
                               norm.ppf(0.75), rtol=1e-12)


def test_vectorised_over_time_and_rotation_invariant():
    rng = np.random.default_rng(3)
    major = rng.uniform(1, 100, 500)
    minor = major * rng.uniform(0, 1, 500)
    angle = rng.uniform(0, np.pi, 500)
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    cov = rotation @ (np.eye(2) * np.stack([major**2, minor**2], -1)[:, None, :]) @ np.swapaxes(
        rotation, -1, -2)
    got_major, got_minor = principal_sigmas(cov)
    assert np.allclose(got_major, major, rtol=1e-9)
    assert np.allclose(got_minor, minor, rtol=1e-6, atol=1e-9 * major)
    one_by_one = [quantile_radius(a, b, 0.5) for a, b in zip(major[:20], minor[:20])]
    assert np.allclose(cep50(cov)[:20], one_by_one, rtol=1e-9)


def test_monte_carlo_of_a_correlated_ellipse():
    cov = np.array([[900.0, -420.0], [-420.0, 400.0]])
    samples = np.random.default_rng(11).multivariate_normal([0, 0], cov, size=400_000)
    radius = np.hypot(samples[:, 0], samples[:, 1])
    for probability, value in ((0.5, cep50(cov)), (0.95, r95(cov))):
        inside = np.mean(radius < value)
        # binomial standard error of the fraction is below 8e-4: 5 of them
        assert abs(inside - probability) < 4e-3


def test_drms_and_other_series():
    Y = np.diag([9.0, 16.0, 4.0, 0.01, 0.04, 0.09, 1e-8, 4e-8, 1e-6])
    Y[6, 7] = Y[7, 6] = 1.5e-8
    series = sigma_series(Y[None])
    assert series["drms"][0] == pytest.approx(5.0)
    assert series["2drms"][0] == pytest.approx(10.0)
    assert series["velocity_horizontal"][0] == pytest.approx(np.sqrt(0.05))
    assert series["up"][0] == pytest.approx(2.0)
    assert series["azimuth"][0] == pytest.approx(1e-3)
    tilt = np.linalg.eigvalsh(Y[6:8, 6:8]).max() ** 0.5
    assert series["tilt"][0] == pytest.approx(tilt)
    assert series["tilt"][0] >= max(series["tilt_x"][0], series["tilt_y"][0])
    assert drms(3.0**2, 4.0**2) == pytest.approx(5.0)
    assert largest_level_error(np.diag([1.0, 4.0])) == pytest.approx(2.0)
