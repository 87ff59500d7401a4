"""The fit of a record as JSON (SI) and as an IMU file in the catalogue's format (TOML text).

The IMU file writes a term only when it is resolved on all three axes (a spec term is one value
or a list of three), never a ``bias`` (a static record's mean holds Earth rate or gravity, not
a turn-on bias), and names the record and the fit in its ``[sources]`` table.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence

from budget import __version__
from budget.characterise.allan import (
    FLOOR,
    MARKOV_MODEL,
    MARKOV_PEAK,
    MARKOV_SIGMA,
    SELECTION_MARGIN,
    TERMS,
    Fit,
)
from budget.characterise.record import Record
from budget.spec.types import AXES
from budget.spec.units import from_si

# spec key and display unit of each fitted term, per sensor
SPEC_KEYS = {
    "gyro": {"white": ("arw", "deg/sqrt(h)"), "bias_instability": ("markov", "deg/h"),
             "random_walk": ("rate_random_walk", "deg/h/sqrt(h)")},
    "accel": {"white": ("vrw", "m/s/sqrt(h)"), "bias_instability": ("markov", "ug"),
              "random_walk": ("random_walk", "ug/sqrt(h)")},
}
SI_UNITS = {"gyro": {"white": "rad/sqrt(s)", "bias_instability": "rad/s",
                     "random_walk": "rad/s/sqrt(s)"},
            "accel": {"white": "m/s/sqrt(s)", "bias_instability": "m/s^2",
                      "random_walk": "m/s^2/sqrt(s)"}}
TERM_NAMES = {"white": "white noise", "bias_instability": "bias instability",
              "random_walk": "random walk"}


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def fit_json(record: Record, sensor: str, fits: Sequence[Fit]) -> dict:
    """Per axis SI values, the 1-sigma relative uncertainty beside each term, the curve."""
    axes = {}
    for name, fit in zip(AXES, fits):
        entry: dict = {"duration_s": record.duration}
        for term in TERMS:
            entry[term] = _finite(fit.values[term])
            entry[f"{term}_uncertainty"] = _finite(fit.uncertainties[term])
        entry["markov"] = None if fit.markov_sigma is None else \
            {"sigma": fit.markov_sigma, "tau": fit.markov_tau}
        entry["markov_uncertainty"] = entry["bias_instability_uncertainty"]
        entry["markov_tau_uncertainty"] = _finite(fit.markov_tau_uncertainty)
        entry["markov_tau_basis"] = fit.tau_basis or None
        entry["model"] = fit.model
        entry["aic_difference"] = _finite(fit.evidence)
        entry["minimum_tau_s"] = fit.minimum_tau
        entry["curve"] = {"tau_s": fit.curve.taus.tolist(), "adev": fit.curve.adev.tolist(),
                          "relative_error": fit.curve.relative_error.tolist(),
                          "clusters": fit.curve.clusters.astype(int).tolist()}
        axes[name] = entry
    return {"record": record.name, "sensor": sensor, "rate_hz": record.rate,
            "samples": record.samples, "duration_s": record.duration,
            "units": SI_UNITS[sensor], "axes": axes,
            "conventions": "Allan variance fitted to N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 "
                           "(IEEE Std 952 annex C), two-sided densities; markov sigma = "
                           f"{MARKOV_SIGMA} B, tau = cluster time at the fitted minimum / "
                           f"{MARKOV_PEAK} unless given (model flicker); or, where its Akaike "
                           f"criterion is lower by more than {SELECTION_MARGIN:g}, fitted to "
                           "N^2/tau + sigma^2 (tau_c/tau)^2 [2 tau/tau_c - 3 + 4 exp(-tau/tau_c) "
                           "- exp(-2 tau/tau_c)] + K^2 tau/3 with markov = (sigma, tau_c) and "
                           f"B = sigma / {MARKOV_SIGMA} (model {MARKOV_MODEL})",
            "generator": f"ins-budget {__version__} (budget allan)"}


def fit_json_bytes(document: dict) -> bytes:
    return (json.dumps(document, indent=2, allow_nan=False) + "\n").encode("utf-8")


def _toml_string(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)


def _shown(value: float, unit: str) -> str:
    return _toml_string(f"{from_si(value, unit):.4g} {unit}")


def _axes_value(values: Sequence[float], unit: str) -> str:
    shown = [_shown(v, unit) for v in values]
    return shown[0] if len(set(shown)) == 1 else f"[{', '.join(shown)}]"


def _figures(pairs, term: str, unit: str) -> str:
    """"x 1.23 +-4 %, ..." of a term over (axis, fit) pairs."""
    return ", ".join(f"{axis} {from_si(fit.values[term], unit):.4g} "
                     f"+-{100 * fit.uncertainties[term]:.2g} %" for axis, fit in pairs)


FIT_TEXT = "weighted least-squares fit of the overlapping Allan variance (IEEE Std 952 annex C " \
           "terms, weights from the independent clusters)"

TAU_BASES = {"given": "given with --tau",
             "fit": f"the cluster time of the fitted curve's minimum / {MARKOV_PEAK}",
             "longest cluster": f"the longest cluster time / {MARKOV_PEAK} (the curve has no "
                                "minimum within the record: a lower bound)",
             "shortest cluster": f"the shortest cluster time / {MARKOV_PEAK}"}


def _markov_source(fits: Sequence[Fit], unit: str) -> str:
    """What the markov term was read from, per model: the flicker mapping or a Gauss-Markov fit."""
    flicker = [(a, f) for a, f in zip(AXES, fits) if f.model != MARKOV_MODEL]
    markov = [(a, f) for a, f in zip(AXES, fits) if f.model == MARKOV_MODEL]
    parts = []
    if flicker:
        bases = sorted({TAU_BASES[f.tau_basis] for _, f in flicker})
        parts.append(f"model flicker on {', '.join(a for a, _ in flicker)}: {FIT_TEXT}; "
                     f"bias instability B = {_figures(flicker, 'bias_instability', unit)}; "
                     f"sigma = {MARKOV_SIGMA} B (Allan deviation peak 0.6174 sigma of a "
                     f"Gauss-Markov process matched to the flicker floor {FLOOR:.3f} B); "
                     f"tau assumed: {'; '.join(bases)}")
    if markov:
        figures = ", ".join(
            f"{a} sigma {from_si(f.markov_sigma, unit):.4g} "
            f"+-{100 * f.uncertainties['bias_instability']:.2g} %, tau {f.markov_tau:.4g} s"
            + ("" if f.markov_tau_uncertainty is None
               else f" +-{100 * f.markov_tau_uncertainty:.2g} %")
            for a, f in markov)
        given = " (tau given with --tau)" if any(f.tau_basis == "given" for _, f in markov) \
            else ""
        parts.append(f"model {MARKOV_MODEL} on {', '.join(a for a, _ in markov)}: a first-order "
                     "Gauss-Markov process identified (white noise + Gauss-Markov + random walk "
                     "fitted to the overlapping Allan variance, its Akaike criterion lower than "
                     f"the flicker model's by more than {SELECTION_MARGIN:g}); {figures}{given}")
    return "; ".join(parts)


def imu_toml(record: Record, sensor: str, fits: Sequence[Fit], sha256: str,
             fit_file: str | None = None) -> str:
    """The IMU file: name, grade, description, [sensor] with the resolved terms, [sources].

    fit_file : the ``--json`` file relative to the IMU file, written as ``allan`` so that a
        report of a spec using this file draws the Allan deviation.
    """
    seen = f"record {record.name} (sha256 {sha256[:16]}, {record.samples} samples at " \
           f"{record.rate:g} Hz, {record.duration / 3600:.3g} h)"
    read = ", ".join(f"{a} {f.model}" for a, f in zip(AXES, fits))
    terms, missing = [], []
    sources = [("model", f"{seen}: Allan variance model read per axis: {read} (flicker: white "
                         "noise + bias instability + random walk; gauss-markov: white noise + "
                         "first-order Gauss-Markov + random walk, taken where its Akaike "
                         f"criterion is lower by more than {SELECTION_MARGIN:g})")]
    for term in TERMS:
        key, unit = SPEC_KEYS[sensor][term]
        where = f"{sensor}.{key}"
        if any(fit.values[term] is None for fit in fits):
            lacking = [a for a, fit in zip(AXES, fits) if fit.values[term] is None]
            missing.append(f"{TERM_NAMES[term]} (not resolved on {', '.join(lacking)})")
            continue
        if term == "bias_instability":
            sigma = _axes_value([f.markov_sigma for f in fits], unit)
            tau = _axes_value([f.markov_tau for f in fits], "s")
            terms.append(f"markov = {{ sigma = {sigma}, tau = {tau} }}")
            sources.append((where, f"{seen}: {_markov_source(fits, unit)}"))
        else:
            terms.append(f"{key} = {_axes_value([f.values[term] for f in fits], unit)}")
            sources.append((where, f"{seen}: {FIT_TEXT}; {_figures(zip(AXES, fits), term, unit)}"))
    if missing:
        sources.append(("not resolved", f"{seen}: the record is too short or too quiet to "
                                        f"resolve {'; '.join(missing)}: not written"))
    sources.append(("not measured", "bias: a static record's mean holds Earth rate or "
                                    "gravity, not the turn-on bias; give it from the datasheet"))
    lines = [
        f"# Fitted by ins-budget {__version__} (budget allan) from {record.name}.",
        "# Noise densities are two-sided (the white-noise intensity; see docs/spec.md).",
        f"name = {_toml_string(f'IMU fitted from {record.name} ({sensor})')}",
        'grade = "measured"',
        f"description = {_toml_string(f'{sensor} terms fitted to the Allan deviation of a static record')}",
        *([f"allan = {_toml_string(fit_file)}"] if fit_file else []),
        "",
        f"[{sensor}]",
        *terms,
        "",
        "[sources]",
        *(f"{_toml_string(k)} = {_toml_string(v)}" for k, v in sources),
    ]
    return "\n".join(lines) + "\n"


def file_sha256(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
