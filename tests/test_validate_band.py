"""The band of ``budget validate`` is simultaneous: a true linear model passes about 99 % of the
time whatever the number of runs and of points compared, and a wrong one is still caught.

With N runs of a zero-mean normal error, N s² / sigma² is chi-square with N degrees of
freedom at every point; a band of 99 % at each of hundreds of points is left somewhere by a true
model most of the time. Each point's band is therefore taken at 1 - 0.01 / M for the M points
compared (Bonferroni), checked here three ways: by sampling the chi-square directly, by the real
Monte Carlo of a cheap flight whose errors are small enough for the linear model to be true
(50 seeds of 100 runs), and by a sigma inflated by 15 % at 1000 runs.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import chi2

from budget.engine.analysis import analyse
from budget.engine.monte_carlo import simulate_runs
from budget.engine.validation import band, compare
from budget.spec.loader import parse_spec

CHEAP = {"title": "A 5 min leg with small errors",
         "mission": {"duration": "5 min", "output_step": "30 s",
                     "start": {"latitude": "45 deg", "longitude": "0 deg", "altitude": "100 m"},
                     "segments": [{"duration": "5 min", "speed": "100 m/s", "heading": "30 deg"}]},
         "imu": {"gyro": {"bias": "0.01 deg/h", "arw": "0.005 deg/sqrt(h)"},
                 "accel": {"bias": "50 ug", "vrw": "50 ug/sqrt(Hz)"}},
         "alignment": {"tilt": "10 arcsec", "azimuth": "2 arcmin", "velocity": "0.05 m/s",
                       "position": "10 m"},
         "vertical": {"mode": "reference"}}
STEP = 5.0
"""Integration step of the cheap runs [s]: the Schuler period is 84 min."""


@pytest.fixture(scope="module")
def cheap():
    spec = parse_spec(CHEAP, "cheap.toml")
    analysis = analyse(spec)
    return spec, analysis, np.asarray(analysis.results["times_s"], dtype=float)


def test_each_point_takes_the_chi_square_quantiles_at_one_hundredth_over_the_points():
    assert band(100, 40) == pytest.approx(np.sqrt(chi2.ppf([0.005 / 40, 1 - 0.005 / 40], 100) / 100))
    assert band(100) == pytest.approx(np.sqrt(chi2.ppf([0.005, 0.995], 100) / 100))


def test_sampled_independent_points_leave_the_band_about_one_time_in_a_hundred():
    rng = np.random.default_rng(4)
    trials, runs, points = 20000, 100, 200
    sigma = np.sqrt(rng.chisquare(runs, size=(trials, points)) / runs)   # s / sigma at each point
    low, high = band(runs, points)
    alarms = int(np.count_nonzero(((sigma < low) | (sigma > high)).any(axis=1)))
    # independent points: 1 - (1 - 0.01 / M)^M = 0.995 %, 199 expected of 20000 (+-14)
    assert 150 <= alarms <= 250, alarms
    per_point = band(runs)
    old = int(np.count_nonzero(((sigma < per_point[0]) | (sigma > per_point[1])).any(axis=1)))
    assert old > 0.8 * trials                  # a 99 % band at each of 200 points: 87 % alarms


def test_a_true_model_holds_at_100_runs_for_nearly_every_seed(cheap):
    """The cheap leg's nonlinear runs follow the linear model; of 50 seeds of 100 runs at most
    two may leave the simultaneous band with no widening (measured: none), where a band of 99 %
    at each point is left by 6 (its 77 points are strongly correlated in time)."""
    spec, analysis, times = cheap
    alarms, per_point_alarms = 0, 0
    for seed in range(50):
        sample = simulate_runs(spec, analysis.trajectory, times, 100, seed, step=STEP)
        results = compare(spec.title, analysis, sample, 100, seed, tolerance=0.0)
        alarms += not results["holds"]
        low, high = band(100)
        per_point_alarms += any(
            np.any((ratio < low) | (ratio > high)) for ratio in _ratios(results))
    assert results["band"] == "simultaneous" and results["points_compared"] == 7 * 11   # 7 channels, 11 times
    assert alarms <= 2, alarms
    assert per_point_alarms >= 3, per_point_alarms


def test_a_sigma_15_percent_too_small_is_caught_at_1000_runs(cheap):
    spec, analysis, times = cheap
    sample = simulate_runs(spec, analysis.trajectory, times, 1000, 3, step=STEP)
    assert compare(spec.title, analysis, sample, 1000, 3, tolerance=0.05)["holds"]
    sigma = {key: list(np.asarray(values) / 1.15) for key, values in analysis.results["sigma"].items()}
    shrunk = replace(analysis, results={**analysis.results, "sigma": sigma})
    results = compare(spec.title, shrunk, sample, 1000, 3, tolerance=0.05)
    assert not results["holds"] and results["worst"]["ratio"] > 1.1


def _ratios(results: dict):
    """Each channel's sample over linear sigma where the linear one is not zero."""
    for channel in results["channels"].values():
        linear = np.asarray(channel["linear"], dtype=float)
        if np.any(linear > 0):
            used = linear > 1e-12 * linear.max()
            yield np.asarray(channel["monte_carlo"])[used] / linear[used]
