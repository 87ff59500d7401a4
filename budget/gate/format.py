"""Numbers and verdicts as people read them, shared by the gate's outputs and the reports.

A verdict's table cells (``verdict_row``: the metric in words, its time, value, limit and margin
as shown, PASS or FAIL), numbers to SIGNIFICANT digits and never in exponent form
(``significant``), shares [0..1] in per cent (``percent``), mission times [s] as people say
them (``duration``) and a source's share of the variance behind a metric (``source_share``):
``budget check`` prints them and the HTML report (``budget.report``, which sits above the gate)
shows the same, so the two never disagree on a digit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from budget.engine.verdict import Verdict

SIGNIFICANT = 3
"""Significant digits of every number in the tables that is not a verdict."""

METRIC_NAMES = {
    "north": "north position 1σ", "east": "east position 1σ", "up": "vertical position 1σ",
    "drms": "DRMS", "2drms": "2DRMS", "cep50": "CEP50", "r95": "R95",
    "velocity_north": "north velocity 1σ", "velocity_east": "east velocity 1σ",
    "velocity_up": "vertical velocity 1σ", "velocity_horizontal": "horizontal velocity 1σ",
    "tilt": "largest tilt 1σ", "azimuth": "azimuth 1σ",
}
"""What a requirement's metric is, in words."""


def significant(value: float, digits: int = SIGNIFICANT) -> str:
    """``value`` with ``digits`` significant digits, never in exponent form: 1234.5 -> "1234"."""
    if not math.isfinite(value):
        return "inf" if value > 0 else ("-inf" if value < 0 else "nan")
    if value == 0:
        return "0"
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f}"


def percent(share: float) -> str:
    """A share [0..1] in per cent with one decimal: "12.3 %"."""
    return f"{100.0 * share:.1f} %"


def duration(seconds: float) -> str:
    """A mission time [s] as people say it: "2 h", "1 h 30 min", "10 min", "45 s"."""
    seconds = round(seconds)
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    parts = [f"{hours} h"] if hours else []
    parts += [f"{minutes} min"] if minutes else []
    parts += [f"{secs} s"] if secs or not parts else []
    return " ".join(parts)


def verdict_row(verdict: Verdict) -> dict[str, str]:
    """One requirement as table cells: metric, time, value, limit, margin, verdict."""
    requirement = verdict.requirement
    at = "end" if requirement.at_text == "end" else requirement.at_text
    return {
        "metric": requirement.metric,
        "what": METRIC_NAMES.get(requirement.metric, requirement.metric),
        "at": f"{at} ({duration(requirement.at)})" if at == "end" else at,
        "value": f"{verdict.value_shown} {verdict.unit}",
        "limit": f"{verdict.limit_shown} {verdict.unit}",
        "margin": verdict.margin_shown,
        "verdict": "PASS" if verdict.passed else "FAIL",
        "css": "pass" if verdict.passed else "fail",
    }


def source_share(source: Mapping, metric: str, total: Mapping) -> float:
    """A source's share [0..1] of the variance behind ``metric`` (DRMS² for horizontal ones)."""
    axis = {"north": "north_var_m2", "east": "east_var_m2", "up": "up_var_m2"}.get(metric)
    if axis is None:
        return source["drms_share"]
    whole = total[axis]
    return source[axis] / whole if whole > 0 else 0.0
