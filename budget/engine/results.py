"""results.json, the machine-readable contract: the analysis as plain, sorted, rounded JSON.

``results_dict`` lays out one analysis under the keys of the contract (docs/covariance.md lists
them; every value SI, 1 sigma); ``results_json_bytes`` writes it with ``SIGNIFICANT`` digits so
that two runs of one spec give the same bytes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

from budget import __version__
from budget.engine.budget import Budget, drms_shares
from budget.engine.covariance import Propagation
from budget.engine.verdict import Verdict
from budget.model.error_model import ErrorModel
from budget.spec.types import Spec

SIGNIFICANT = 12
"""Significant digits of every number in results.json."""


SIGMA_KEYS = {"north": "north_m", "east": "east_m", "up": "up_m",
              "velocity_north": "velocity_north_mps", "velocity_east": "velocity_east_mps",
              "velocity_up": "velocity_up_mps", "tilt_x": "tilt_x_rad", "tilt_y": "tilt_y_rad",
              "azimuth": "azimuth_rad", "drms": "drms_m", "cep50": "cep50_m", "r95": "r95_m",
              "roll": "roll_rad", "pitch": "pitch_rad", "heading": "heading_rad"}
"""Metric series -> key of results.json ``sigma`` (roll, pitch, heading: strapdown runs only)."""


def results_dict(spec: Spec, model: ErrorModel, propagation: Propagation,
                 series: dict[str, np.ndarray], budgets: tuple[Budget, ...],
                 verdicts: tuple[Verdict, ...], positions: np.ndarray,
                 warnings: list[str]) -> dict:
    """The results.json content: the contract keys plus the extras of docs/covariance.md.

    positions : (K, S, 3, 3) each source's north/east/up covariance at the share times [m²].
    """
    share_times = propagation.source_times
    shares = drms_shares(positions)
    nominal = model.trajectory.sample(share_times)
    speed = np.hypot(nominal.velocity[:, 0], nominal.velocity[:, 1])
    heading = np.degrees(np.arctan2(nominal.velocity[:, 0], nominal.velocity[:, 1])) % 360.0
    return {
        "schema_version": 1,
        "tool_version": __version__,
        "title": spec.title,
        "spec_sha256": spec.sha256,
        "vertical_mode": model.vertical_mode,
        "times_s": propagation.times,
        "sigma": {key: series[name] for name, key in SIGMA_KEYS.items() if name in series},
        "mechanisation": model.mechanisation,
        "budgets": [_budget_entry(b) for b in budgets],
        "requirements": [_requirement_entry(v) for v in verdicts],
        "share_history": {"times_s": share_times,
                          "sources": {s.name: shares[:, i] for i, s in enumerate(model.sources)}},
        "trajectory": {"times_s": share_times, "latitude_deg": np.degrees(nominal.latitude),
                       "longitude_deg": np.degrees(nominal.longitude),
                       "altitude_m": nominal.altitude, "speed_mps": speed,
                       "heading_deg": heading},
        "warnings": warnings,
    }


def _budget_entry(budget: Budget) -> dict:
    return {
        "at_s": budget.at,
        "total": {"north_var_m2": budget.north_var, "east_var_m2": budget.east_var,
                  "up_var_m2": budget.up_var, "north_east_cov_m2": budget.north_east_cov,
                  "drms_m": budget.drms, "cep50_m": budget.cep50},
        "sources": [{"name": s.name, "group": s.group, "kind": s.kind,
                     "north_var_m2": s.north_var, "east_var_m2": s.east_var,
                     "up_var_m2": s.up_var, "north_east_cov_m2": s.north_east_cov,
                     "drms_share": s.drms_share, "rank": s.rank,
                     "equivalent_sigma_m": s.equivalent_sigma,
                     "cep50_without_m": s.cep50_without} for s in budget.sources],
        "groups": [{"name": n, "drms_share": v} for n, v in budget.groups],
        "kinds": [{"name": n, "drms_share": v} for n, v in budget.kinds],
    }


def _requirement_entry(verdict: Verdict) -> dict:
    r = verdict.requirement
    return {"metric": r.metric, "at_s": r.at, "limit": r.limit, "value": verdict.value,
            "pass": verdict.passed, "at_text": r.at_text, "limit_text": r.limit_text,
            "unit": verdict.unit, "value_shown": verdict.value_shown,
            "limit_shown": verdict.limit_shown, "margin": verdict.margin}


def _plain(value):
    """JSON-ready copy: arrays to lists, floats to SIGNIFICANT digits, keys kept."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray) and value.dtype.kind == "f":
        return _plain_floats(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            return None
        return float(f"{value:.{SIGNIFICANT}g}")
    return value


def _plain_floats(values: np.ndarray) -> list:
    """A float array as (nested) lists of floats at SIGNIFICANT digits, None where not finite:
    the same numbers as ``_plain`` of each element (a 4 h mission on a 1 s grid has 300 000
    of them), rounded at once by ``rounded``."""
    values = rounded(values)
    finite = np.isfinite(values)
    if finite.all():
        return values.tolist()
    return np.where(finite, values, None).tolist()


_POWERS = np.array([float(10**k) for k in range(23)])
"""10^0 .. 10^22, each exact in binary64 (5^22 < 2^53)."""

TIE_MARGIN = 1e-3
"""How close to a half the scaled value's fraction may come before the element is rounded
one by one [-]: the scaling's rounding moves it by about 1e-4 at 12 digits."""


def rounded(values: np.ndarray) -> np.ndarray:
    """Each element as float(f"{v:.{SIGNIFICANT}g}"), bit for bit, without formatting it: v
    scaled by a power of ten to SIGNIFICANT digits before the point, rounded to an integer
    m, and m divided by (or multiplied by) the same power, which is exact in binary64 up
    to 10^22, so the quotient is the double nearest to the decimal m 10^-k, as the parsed
    string is. The elements where that does not hold (a power beyond 10^22, a scaled value
    whose fraction is within TIE_MARGIN of a half, where the scaling's own rounding could
    decide the digit, or a logarithm that missed the decade) are formatted one by one. Zeros
    and values that are not finite are kept as they are."""
    values = np.array(values, dtype=float, order="C")             # flat is a view of it
    flat = values.reshape(-1)
    chosen = np.flatnonzero(np.isfinite(flat) & (flat != 0.0))
    v = flat[chosen]
    k = (SIGNIFICANT - 1) - np.floor(np.log10(np.abs(v))).astype(int)
    exact = np.abs(k) < len(_POWERS)
    power = _POWERS[np.clip(np.abs(k), 0, len(_POWERS) - 1)]
    up = k >= 0
    with np.errstate(over="ignore", under="ignore"):
        scaled = np.where(up, v * power, v / power)
    size = np.abs(scaled)
    fraction = size - np.floor(size)
    plain = (exact & (size >= 10.0 ** (SIGNIFICANT - 1)) & (size < 10.0**SIGNIFICANT)
             & (np.abs(fraction - 0.5) > TIE_MARGIN))
    whole = np.rint(scaled)
    flat[chosen] = np.where(plain, np.where(up, whole / power, whole * power), v)
    for i in chosen[~plain].tolist():
        flat[i] = float(f"{flat[i]:.{SIGNIFICANT}g}")
    return values


def json_bytes(content: Mapping) -> bytes:
    """A results mapping as JSON bytes: sorted keys, one key per line (indented by one space a
    level), a list of numbers on one line, SIGNIFICANT digits: the same bytes every run."""
    return (_json_text(_plain(content), 0) + "\n").encode("utf-8")


def _json_text(value, depth: int) -> str:
    """``value`` (plain: dicts, lists, numbers, strings, None) as JSON text at ``depth``."""
    if isinstance(value, dict):
        if not value:
            return "{}"
        inner = " " * (depth + 1)
        items = [f"{inner}{json.dumps(key, ensure_ascii=False)}: {_json_text(value[key], depth + 1)}"
                 for key in sorted(value)]
        return "{\n" + ",\n".join(items) + "\n" + " " * depth + "}"
    if isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        inner = " " * (depth + 1)
        items = [inner + _json_text(v, depth + 1) for v in value]
        return "[\n" + ",\n".join(items) + "\n" + " " * depth + "]"
    return json.dumps(value, allow_nan=False, ensure_ascii=False)


def results_json_bytes(results: Mapping) -> bytes:
    """results.json as bytes: sorted keys, fixed float digits, the same bytes on every run."""
    return json_bytes(results)
