"""Error terms of a spec as the reports name them, and their allowable values as written.

A term is what a datasheet line sets: ``gyro.bias`` covers the sources ``gyro.bias.x``,
``.y`` and ``.z``, ``alignment.velocity`` its east, north and up sources. A term's part of the
position covariance [m²] is the sum of its sources' parts in a results.json budget; scaling the
term's value (a sigma or a noise density) by ``s`` scales that part by ``s²``
(``budget.engine.allowable``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from budget.engine import allowable
from budget.gate import format as fmt
from budget.ranking import ranked
from budget.spec.types import Spec
from budget.spec.units import unit_of

TERM_KEYS = {
    "gyro.bias": "imu.gyro.bias", "gyro.markov": "imu.gyro.markov.sigma",
    "gyro.arw": "imu.gyro.arw", "gyro.rate_random_walk": "imu.gyro.rate_random_walk",
    "accel.bias": "imu.accel.bias", "accel.markov": "imu.accel.markov.sigma",
    "accel.vrw": "imu.accel.vrw", "accel.random_walk": "imu.accel.random_walk",
    "gyro.scale_factor": "imu.gyro.scale_factor", "gyro.misalignment": "imu.gyro.misalignment",
    "accel.scale_factor": "imu.accel.scale_factor",
    "accel.misalignment": "imu.accel.misalignment",
    "baro.bias": "vertical.baro.bias",
    "baro.markov": "vertical.baro.markov.sigma",
    "gnss.position": "aiding.position", "gnss.velocity": "aiding.velocity",
    "gnss.position_markov": "aiding.position_markov.sigma",
    "gnss.lever_arm": "aiding.lever_arm_uncertainty",
    "odometer.noise": "aiding.odometer.sigma", "odometer.scale_factor": "aiding.odometer.scale_factor",
    "nhc.noise": "aiding.nhc.sigma", "zupt.noise": "aiding.zupt.sigma",
    "heading.noise": "aiding.heading.sigma", "heading.markov": "aiding.heading.markov.sigma",
}
"""Source term -> spec key of the value it scales (alignment terms are their own key). With
aiding, the gains stay those of the spec's filter: a scaled term is a sensor worse (or
better) than the filter was tuned for (docs/aiding.md)."""

BASIS = {"north": "north variance", "east": "east variance", "up": "vertical variance"}
"""The variance a requirement's metric is split by; DRMS² for every other position metric."""


def term_of(source_name: str) -> str:
    """The spec term of a source: "gyro.bias.x" -> "gyro.bias", "alignment.azimuth" kept."""
    return ".".join(source_name.split(".")[:2])


def part(entry: Mapping) -> allowable.Part:
    """A budget source or total as a position covariance with its north/east cross term."""
    cross = entry["north_east_cov_m2"]
    horizontal = np.array([[entry["north_var_m2"], cross], [cross, entry["east_var_m2"]]])
    return allowable.Part(horizontal, entry["up_var_m2"])


def term_parts(budget: Mapping) -> dict[str, allowable.Part]:
    """Each term's part of the position covariance in one budget, by term name (sorted)."""
    parts: dict[str, allowable.Part] = {}
    for source in budget["sources"]:
        term = term_of(source["name"])
        parts[term] = parts.get(term, allowable.Part(np.zeros((2, 2)), 0.0)).plus(part(source))
    return dict(sorted(parts.items()))


def basis_variance(metric: str, covariance: allowable.Part) -> float:
    """The variance [m²] a metric's budget is split by: north, east, up, else DRMS²."""
    if metric in ("north", "east", "up"):
        return allowable.linear_variance(metric, covariance)
    return allowable.linear_variance("drms", covariance)


def shares(metric: str, budget: Mapping) -> list[tuple[str, float]]:
    """Each term's share [0..1] of the metric's basis variance, largest first."""
    total = basis_variance(metric, part(budget["total"]))
    items = [(term, basis_variance(metric, p) / total if total > 0 else 0.0)
             for term, p in term_parts(budget).items()]
    return [items[i] for i in ranked([v for _, v in items], [n for n, _ in items])]


def written(spec: Spec, term: str) -> list[str]:
    """The term's value(s) as written in the spec or preset, one per axis where given so."""
    key = TERM_KEYS.get(term, term)
    return [line.written for line in spec.inputs
            if line.key == key or line.key.startswith(key + "[")]


def scaled(text: str, factor: float) -> str:
    """A written value times ``factor``, in the unit it was written in: "1 mg" x 0.6 -> "0.600 mg"."""
    unit = unit_of(text)
    number = float(text.strip()[: len(text.strip()) - len(unit)] if unit else text)
    return f"{fmt.significant(number * factor)} {unit}".strip()


def scaled_values(spec: Spec, term: str, factor: float) -> str:
    """All values of a term times ``factor``, joined: "0.6 deg/h" or "1.2 m / 1.8 m"."""
    return " / ".join(scaled(w, factor) for w in written(spec, term))


def allowable_text(spec: Spec, term: str, scale: float) -> str:
    """A term's allowable value for a variance scale ``k``: "1.80 mg (×1.80)", or words."""
    if scale == 0.0:
        return "fails even without it"
    if math.isinf(scale) or scale >= allowable.LARGEST_SCALE:
        return "no limit"
    factor = math.sqrt(scale)
    return f"{scaled_values(spec, term, factor)} (×{fmt.significant(factor)})".strip()
