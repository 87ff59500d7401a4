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
    the same numbers as ``_plain`` of each element, without its per-element dispatch (a 4 h
    mission on a 1 s grid has 200 000 of them)."""
    if values.ndim > 1:
        return [_plain_floats(row) for row in values]
    return [float(f"{v:.{SIGNIFICANT}g}") if math.isfinite(v) else None
            for v in values.tolist()]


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
