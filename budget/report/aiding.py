"""The report's "Aided navigation and outages" section (docs/aiding.md), formatted.

The aids in words (every aid the spec has, GNSS or not), the outage table, what each aid buys
(the analysis run again without each aid kind, results.json "aid_value": an exact re-run with
the gains recomputed, not a reading of the budget) and what the filter had estimated before
the first outage. The templates only lay these strings out (``templates/aiding.html.j2``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

from budget.engine.budget import budget_at
from budget.engine.verdict import Verdict, evaluate
from budget.gate import format as fmt
from budget.report.format import AID_NAMES, AID_SHORT, length
from budget.spec.types import Aiding
from budget.spec.units import DEG, DEG_PER_HOUR, STANDARD_GRAVITY

TOP_CONTRIBUTORS = 3
"""Largest sources named at each outage's end."""

OUTAGE_KEYS = ("10", "30", "60", "120")
"""Offsets [s] of the outage table's columns (results.json "outages" keys)."""

ENU_TEXT = "east, north, up"


def _number(value: float) -> str:
    """A spec value to three significant digits, as people write it: 0.05 -> "0.05"."""
    return f"{value:.3g}"


def _rate(rate: float) -> str:
    """A fix rate [1/s]: "10 Hz"."""
    return f"{_number(rate)} Hz"


def _metres(value: float) -> str:
    """A length [m]: "1.5 m"."""
    return f"{_number(value)} m"


def _speed(value: float) -> str:
    """A speed [m/s]: "0.05 m/s"."""
    return f"{_number(value)} m/s"


def _angle(value: float) -> str:
    """An angle [rad] in degrees: "0.5 deg"."""
    return f"{_number(value / DEG)} deg"


def _per_axis(values: Sequence[float], shown: Callable[[float], str], axes: str) -> str:
    """One value when every axis has it, else each axis's: "3 m", "3 m / 3 m / 6 m (east,
    north, up)"; ``shown`` formats one value [SI]."""
    if len(set(values)) == 1:
        return shown(values[0])
    return f"{' / '.join(shown(v) for v in values)} ({axes})"


def _gnss(aiding: Aiding) -> list[str]:
    """The receiver's fixes and its antenna's lever arm, in words (none without GNSS)."""
    if not aiding.gnss:
        return []
    text = (f"GNSS position fixes at {_rate(aiding.rate)}, "
            f"{_per_axis(aiding.position, _metres, ENU_TEXT)} 1σ")
    if aiding.velocity is not None:
        text += f", velocity {_per_axis(aiding.velocity, _speed, ENU_TEXT)} 1σ"
    markov = aiding.position_markov
    if markov is not None:
        text += (f", with a time-correlated (Gauss-Markov) position error of "
                 f"{_per_axis(markov.sigma, _metres, ENU_TEXT)} 1σ, τ = "
                 f"{_per_axis(markov.tau, fmt.duration, ENU_TEXT)}")
    parts = [text]
    if aiding.lever_arm is not None:
        arm = (f"the antenna {' / '.join(_metres(v) for v in aiding.lever_arm)} (body x, y, z) "
               "from the IMU")
        uncertainty = aiding.lever_arm_uncertainty
        arm += (", taken as exact" if uncertainty is None else
                f", known to {_per_axis(uncertainty, _metres, 'x, y, z')} 1σ (estimated)")
        parts.append(arm)
    return parts


def _odometer(aiding: Aiding) -> list[str]:
    """The odometer's fixes and its scale factor, in words."""
    odometer = aiding.odometer
    if odometer is None:
        return []
    text = f"odometer speed along body x at {_rate(odometer.rate)}, {_speed(odometer.sigma)} 1σ"
    if odometer.scale_factor is not None:
        text += f", scale factor {_number(100 * odometer.scale_factor)} % 1σ (estimated)"
    return [text]


def _zero_velocity(aid, what: str, axes: str) -> list[str]:
    """An aid that measures a velocity as zero (NHC, ZUPT) in words: "{what} at 5 Hz,
    0.1 m/s 1σ"; ``axes`` names its sigmas' axes."""
    if aid is None:
        return []
    return [f"{what} at {_rate(aid.rate)}, {_per_axis(aid.sigma, _speed, axes)} 1σ"]


def _nhc(aiding: Aiding) -> list[str]:
    """The non-holonomic constraint, in words."""
    return _zero_velocity(aiding.nhc, "non-holonomic constraint (body y and z velocity zero)",
                          "y, z")


def _zupt(aiding: Aiding) -> list[str]:
    """The zero-velocity updates, in words."""
    return _zero_velocity(aiding.zupt, "zero-velocity updates (while the vehicle stands still)",
                          ENU_TEXT)


def _heading(aiding: Aiding) -> list[str]:
    """The heading fixes, their source and Markov error, in words."""
    heading = aiding.heading
    if heading is None:
        return []
    source = "dual-antenna GNSS" if heading.source == "gnss" else heading.source
    text = f"{source} heading fixes at {_rate(heading.rate)}, {_angle(heading.sigma)} 1σ"
    if heading.markov is not None:
        text += (f", with a time-correlated (Gauss-Markov) disturbance of "
                 f"{_angle(heading.markov.sigma)} 1σ, τ = {fmt.duration(heading.markov.tau)} "
                 "(estimated)")
    return [text]


def aids_text(aiding: Aiding) -> str:
    """Every aid of the spec in words, in ``AID_KINDS`` order, joined by "; "."""
    return "; ".join(part for describe in (_gnss, _odometer, _nhc, _zupt, _heading)
                     for part in describe(aiding))


def outage_rows(aiding: Aiding, results: Mapping) -> list[dict]:
    """The outage table: per outage its start, length, the aids it removes, DRMS at 10, 30,
    60, 120 s into it ("–" where it is shorter) and at its end, and the largest sources there."""
    rows = []
    for number, (outage, spec_outage) in enumerate(zip(results["outages"], aiding.outages),
                                                   start=1):
        drms = outage["drms_m"]
        budget = budget_at(results, outage["resume_s"])
        top = sorted(budget["sources"], key=lambda s: s["rank"])[:TOP_CONTRIBUTORS] \
            if budget else []
        rows.append({
            "number": str(number), "start": fmt.duration(outage["start_s"]),
            "length": "to the end" if outage["rest"] else
            fmt.duration(outage["end_s"] - outage["start_s"]),
            "removes": ", ".join(AID_SHORT[kind] for kind in spec_outage.aids),
            "cells": [length(drms[k]) if k in drms else "–" for k in OUTAGE_KEYS],
            "end": length(drms["end"]),
            "top": [f"{s['name']} {fmt.percent(s['drms_share'])}" for s in top]})
    return rows


def _value_row(label: str, verdicts: Sequence[Verdict], ends: Sequence[float]) -> dict:
    """One row of the aid-value table: each requirement's value with its verdict, and each
    outage's end DRMS [m]."""
    shown = [fmt.verdict_row(v) for v in verdicts]
    return {"label": label, "error": "",
            "cells": [{"value": r["value"], "verdict": r["verdict"], "css": r["css"]}
                      for r in shown],
            "ends": [length(end) for end in ends]}


def aid_value_table(results: Mapping, verdicts: Sequence[Verdict]) -> dict:
    """What each aid buys: the columns (each requirement, each outage's end) and the rows, with
    every aid (the analysis's own verdicts) and then without each aid kind (results.json
    "aid_value"); {} when the analysis has no "aid_value" (fewer than two aid kinds)."""
    entries = results.get("aid_value")
    if not entries:
        return {}
    requirements = [v.requirement for v in verdicts]
    rows = [_value_row("with every aid", verdicts,
                       [o["drms_m"]["end"] for o in results["outages"]])]
    for entry in entries:
        label = f"without {AID_NAMES[entry['without']]}"
        if entry.get("error"):
            rows.append({"label": label, "error": entry["error"], "cells": [], "ends": []})
            continue
        again = [evaluate(r, item["value"]) for r, item in zip(requirements, entry["requirements"])]
        rows.append(_value_row(label, again, [o["drms_m"]["end"] for o in entry["outages"]]))
    headers = [f"{r['what']} ≤ {r['limit']} at {r['at']}" for r in map(fmt.verdict_row, verdicts)]
    return {"requirements": headers,
            "outages": [f"outage {n} end" for n in range(1, len(results["outages"]) + 1)],
            "rows": rows}


def aiding_section(spec, results: Mapping, verdicts: Sequence[Verdict]) -> dict:
    """The "Aided navigation and outages" section: the aids in words, the outage table, what
    each aid buys, and what the filter had learnt of the sensor errors before the first
    outage; {} without [aiding]."""
    if "outages" not in results:
        return {}
    return {"fixes": aids_text(spec.aiding), "outages": outage_rows(spec.aiding, results),
            "value": aid_value_table(results, verdicts), "learnt": _learnt(results),
            "count": results["aiding"]["fixes"]}


_STATE_UNITS = {"gyro": (DEG_PER_HOUR, "deg/h"), "accel": (1e-3 * STANDARD_GRAVITY, "mg"),
                "baro": (1.0, "m"), "gnss": (1.0, "m"), "odometer": (0.01, "%"),
                "heading": (DEG, "deg")}
"""How the "estimated" table shows a state of each group: the SI value per unit, the unit."""

_SENSOR_KIND_UNITS = {"scale_factor": (1e-6, "ppm"), "misalignment": (DEG, "deg")}
"""The same for the dimensionless sensor states of a strapdown IMU, by kind."""


def _state_unit(name: str) -> tuple[float, str]:
    """How the "estimated" table shows a state: "gyro.bias.x" -> (rad/s per deg/h, "deg/h"),
    "accel.misalignment.xy" -> (rad per deg, "deg"), "odometer.scale_factor" -> (0.01, "%")."""
    group, kind = name.split(".")[:2]
    if group in ("gyro", "accel") and kind in _SENSOR_KIND_UNITS:
        return _SENSOR_KIND_UNITS[kind]
    return _STATE_UNITS[group]


def _learnt(results: Mapping) -> dict:
    """What the filter had estimated at the start of the first outage: each sensor (and aid)
    state's prior and posterior sigma, and a sentence on the turn-on biases."""
    estimated = results["aiding"]["estimated"]
    if not estimated:
        return {}
    first = estimated[0]
    rows = []
    for state in first["states"]:
        scale, unit = _state_unit(state["name"])
        prior, posterior = state["prior"], state["posterior"]
        observed = 1.0 - posterior / prior if prior > 0 else None
        rows.append({"name": state["name"],
                     "prior": f"{fmt.significant(prior / scale)} {unit}" if prior else "0",
                     "posterior": f"{fmt.significant(posterior / scale)} {unit}",
                     "observed": fmt.percent(observed) if observed is not None else "–",
                     "value": observed})
    return {"sentence": _learnt_sentence(rows, first["at_s"]), "rows": rows}


def _learnt_sentence(rows: Sequence[Mapping], at: float) -> str:
    """The sentence on the turn-on biases the filter had estimated by ``at`` [s]."""
    biases = [r for r in rows if ".bias." in r["name"] and r["value"] is not None]
    gyro = [r for r in biases if r["name"].startswith("gyro")]
    when = f"(at {fmt.duration(at)})"
    if gyro:
        parts = ", ".join(f"{r['name'].split('.')[-1]} {r['prior']} → {r['posterior']}"
                          for r in gyro)
        return (f"Before outage 1 {when} the filter had estimated the gyro turn-on bias down "
                f"from its prior, per axis (prior → posterior 1σ): {parts}; what is left is "
                "what drifts in the outage.")
    if biases:
        return (f"Before outage 1 {when} the filter had estimated the turn-on biases as "
                "listed below; the IMU has no gyro turn-on bias term.")
    return (f"The IMU has no turn-on bias term: before outage 1 {when} the filter could only "
            "estimate the in-run terms listed below.")
