"""The linear budget held against the Monte Carlo of the nonlinear equations (``budget validate``).

For each output channel and output time: the linear sigma of ``analyse``, the sample sigma of
``simulate_runs`` (root mean square about zero), and the band the sample sigma falls in if the
linear sigma were true: with N runs of a zero-mean normal error, N s²/sigma² is chi-square
with N degrees of freedom. The band is simultaneous: over the M points compared (every channel
at every time where its linear sigma is not zero) each lies in its band with probability
1 - (1 - CONFIDENCE) / M, equal tails, so that a true linear model leaves the band somewhere
with probability at most 1 - CONFIDENCE, whatever the number of runs and points (Bonferroni:
the points of one channel are correlated, which makes it rarer still). The linear model holds
while s/sigma stays inside that band widened by ``tolerance`` on either side.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from budget.engine.analysis import Analysis, analyse
from budget.engine.monte_carlo import Sample, simulate_runs
from budget.engine.results import SIGMA_KEYS, json_bytes
from budget.engine.strapdown_runs import simulate_strapdown_runs
from budget.errors import SpecError
from budget.progress import Advance
from budget.spec.types import Spec

CONFIDENCE = 0.99
"""Probability that a true linear model keeps the sample sigma inside the band at every point."""

TOLERANCE = 0.05
"""Default widening of the band, as a fraction of the linear sigma [-]."""

CHANNEL_LABELS = {"north_m": ("north", "m"), "east_m": ("east", "m"), "up_m": ("up", "m"),
                  "velocity_north_mps": ("velocity north", "m/s"),
                  "velocity_east_mps": ("velocity east", "m/s"),
                  "velocity_up_mps": ("velocity up", "m/s"), "tilt_x_rad": ("tilt x", "rad"),
                  "tilt_y_rad": ("tilt y", "rad"), "azimuth_rad": ("azimuth", "rad"),
                  "roll_rad": ("roll", "rad"), "pitch_rad": ("pitch", "rad"),
                  "heading_rad": ("heading", "rad")}
"""validate JSON channel key -> (name shown, SI unit); roll, pitch, heading: strapdown only."""

ZERO = 1e-12
"""A linear sigma below this fraction of its channel's largest is taken as zero (t = 0 of a
channel no initial error reaches): no ratio there."""


@dataclass(frozen=True)
class Validation:
    """A validation: the analysis, the Monte Carlo sample and the validate JSON content."""

    analysis: Analysis
    sample: Sample
    results: dict

    @property
    def holds(self) -> bool:
        return bool(self.results["holds"])


def check_supported(spec: Spec) -> None:
    """Refuse specs the nonlinear simulation does not cover (one-line SpecError)."""
    mechanisation = getattr(spec.imu, "mechanisation", "platform")
    if mechanisation not in ("platform", "strapdown"):
        raise SpecError(spec.path, "imu.mechanisation",
                        f"budget validate simulates the platform and strapdown mechanisations; "
                        f"expected \"platform\" or \"strapdown\", found \"{mechanisation}\"")
    if getattr(spec, "aiding", None) is not None:
        raise SpecError(spec.path, "aiding",
                        "budget validate simulates free-inertial navigation; expected a spec "
                        "without [aiding], found one")


def band(runs: int, points: int = 1) -> tuple[float, float]:
    """(low, high) of the sample sigma over the true sigma for N runs: each of ``points``
    points inside with probability 1 - (1 - CONFIDENCE) / points, equal tails."""
    tail = 0.5 * (1.0 - CONFIDENCE) / max(points, 1)
    from scipy.stats import chi2  # a quarter of a second to import: only when validating

    low, high = chi2.ppf([tail, 1.0 - tail], runs) / runs
    return float(np.sqrt(low)), float(np.sqrt(high))


def validate(spec: Spec, runs: int, seed: int, tolerance: float = TOLERANCE,
             step: float | None = None, advance: Advance | None = None) -> Validation:
    """Analyse the spec, run the Monte Carlo on its output grid and compare channel by channel.

    advance : progress callback taking the fraction done (the Monte Carlo is nearly all of it).
    """
    check_supported(spec)
    advance = advance or (lambda fraction: None)
    analysis = analyse(spec, lambda fraction: advance(0.05 * fraction))
    times = np.asarray(analysis.results["times_s"], dtype=float)
    simulate = (simulate_strapdown_runs if analysis.model.mechanisation == "strapdown"
                else simulate_runs)
    sample = simulate(spec, analysis.trajectory, times, runs, seed, step=step,
                      advance=lambda fraction: advance(0.05 + 0.95 * fraction))
    return Validation(analysis, sample,
                      compare(spec.title, analysis, sample, runs, seed, tolerance))


def compare(title: str, analysis: Analysis, sample: Sample, runs: int, seed: int,
            tolerance: float) -> dict:
    """The validate JSON content: per channel linear, monte_carlo, low, high, mean; worst; holds;
    the band simultaneous over the points compared."""
    times = sample.times
    linears = {name: np.asarray(analysis.results["sigma"][SIGMA_KEYS[name]], dtype=float)
               for name in analysis.model.outputs}
    points = sum(int(np.count_nonzero(linear > ZERO * linear.max()))
                 for linear in linears.values() if np.any(linear > 0))
    low, high = band(runs, points)
    channels, worst, farthest, largest = {}, None, 0.0, -1.0
    for j, name in enumerate(analysis.model.outputs):
        key = SIGMA_KEYS[name]
        linear = linears[name]
        if not np.any(linear > 0):
            zeros = np.zeros_like(linear)
            channels[key] = {"linear": zeros, "monte_carlo": zeros, "low": zeros,
                             "high": zeros, "mean": zeros}
            continue
        rms, mean = sample.rms[:, j], sample.mean[:, j]
        channels[key] = {"linear": linear, "monte_carlo": rms, "low": low * linear,
                         "high": high * linear, "mean": mean}
        used = linear > ZERO * linear.max()
        ratio = rms[used] / linear[used]
        outside = np.maximum(low - tolerance - ratio, ratio - high - tolerance)
        at = times[used]
        k = int(np.argmax(outside))
        if outside[k] > 0 and outside[k] > farthest:
            farthest, worst = float(outside[k]), (key, float(at[k]), float(ratio[k]))
        k = int(np.argmax(np.abs(ratio - 1.0)))
        if farthest == 0.0 and abs(ratio[k] - 1.0) > largest:
            largest = abs(float(ratio[k]) - 1.0)
            worst = (key, float(at[k]), float(ratio[k]))
    holds = farthest == 0.0
    return {
        "schema_version": 1,
        "title": title,
        "runs": runs,
        "seed": seed,
        "tolerance": tolerance,
        "confidence": CONFIDENCE,
        "band": "simultaneous",
        "points_compared": points,
        "step_s": sample.step,
        "times_s": times,
        "channels": channels,
        "worst": None if worst is None else {"channel": worst[0], "at_s": worst[1],
                                             "ratio": worst[2]},
        "holds": holds,
    }


def verdict(results: dict) -> str:
    """The verdict of a validate JSON content in one sentence."""
    worst, runs = results["worst"], results["runs"]
    band_text = (f"its simultaneous {100 * results['confidence']:g} % band over "
                 f"{results['points_compared']} points for {runs} runs, widened by "
                 f"{100 * results['tolerance']:g} %,")
    if worst is None:
        return f"No channel has a nonzero linear sigma: {runs} runs had nothing to check."
    where = (f"{CHANNEL_LABELS[worst['channel']][0]} at {worst['at_s']:g} s, sample/linear "
             f"sigma = {worst['ratio']:.3f}")
    if results["holds"]:
        return (f"The linear model holds: the nonlinear sample sigma stays inside {band_text} "
                f"on every channel at every time (largest departure: {where}).")
    return (f"The linear model does NOT hold: the nonlinear sample sigma leaves {band_text} "
            f"most at {where}.")


def validation_json_bytes(validation: Validation) -> bytes:
    """The validate JSON as bytes: sorted keys, fixed digits, the same bytes on every run."""
    return json_bytes(validation.results)
