"""The [aiding] table of a spec: GNSS, the aids beyond it, the outages (docs/aiding.md).

GNSS fixes (rate, position, velocity, a Markov part, a lever arm and its uncertainty), the
odometer, the non-holonomic constraint, zero-velocity updates and heading fixes, each with its
own rate [Hz -> 1/s] and 1-sigma noise in SI; the outages in time order, each with the aids it
removes and the time its removed aids fix again (``Outage.resume``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from budget.spec import units
from budget.spec.reader import Reader, found, unknown
from budget.spec.types import (
    AID_KINDS,
    Aiding,
    GnssMarkov,
    Heading,
    HeadingMarkov,
    Nhc,
    Odometer,
    Outage,
    Zupt,
)
from budget.spec.units import Kind, quote

EDGE = 1e-12
"""Relative slack of fix-grid and outage-edge comparisons [-]: a fix at k / rate on an edge."""

_ENU = ("east", "north", "up")
_BODY = ("x", "y", "z")

HEADING_SOURCES = ("magnetometer", "gnss")
"""Where heading fixes come from: a magnetometer (kept in GNSS outages) or a dual-antenna
receiver (an aid of the GNSS, lost with it)."""

_AIDING_KEYS = ("rate", "position", "velocity", "position_markov", "lever_arm",
                "lever_arm_uncertainty", "odometer", "nhc", "zupt", "heading", "outages")
_GNSS_ONLY_KEYS = ("velocity", "position_markov", "lever_arm", "lever_arm_uncertainty")
"""[aiding] keys that describe the receiver, refused without GNSS fixes."""
_BODY_AXIS_KEYS = ("lever_arm", "lever_arm_uncertainty", "odometer", "nhc")
"""[aiding] keys measured in body axes, refused unless the IMU is strapdown."""


def read_aiding(reader: Reader, document: Mapping, duration: float,
            mechanisation: str) -> Aiding | None:
    """The [aiding] table: GNSS fixes, the other aids and the outages (docs/aiding.md).

    duration : the mission's length [s]; mechanisation : the IMU's ("platform", "strapdown"),
    since the aids measured in body axes need a strapdown IMU.
    """
    data = reader.table(document, "aiding", "", _AIDING_KEYS)
    if data is None:
        return None
    if mechanisation != "strapdown":
        for key in _BODY_AXIS_KEYS:
            if key in data:
                raise reader.fail(f"aiding.{key}", "is measured in body axes and applies only "
                                                   "with imu.mechanisation = \"strapdown\" (a "
                                                   "platform's axes do not follow the vehicle); "
                                                   f"found mechanisation = {quote(mechanisation)}")
    aiding = replace(_gnss(reader, data), odometer=_odometer(reader, data),
                     nhc=_nhc(reader, data), zupt=_zupt(reader, data),
                     heading=_heading(reader, data))
    if not aiding.kinds:
        raise reader.fail("aiding", "has no aid; expected GNSS fixes (rate and position) or at "
                                    "least one of [aiding.odometer], [aiding.nhc], "
                                    "[aiding.zupt], [aiding.heading]")
    return replace(aiding, outages=_outages(reader, data, duration, aiding))


def _gnss(reader: Reader, data: Mapping) -> Aiding:
    """The receiver's part of [aiding] (rate [1/s], position [m], velocity [m/s], Markov,
    lever arm [m]) as an Aiding with no other aid; rate and position both None without GNSS."""
    w = "aiding"
    if "rate" not in data and "position" not in data:
        for key in _GNSS_ONLY_KEYS:
            if key in data:
                raise reader.fail(f"aiding.{key}", "describes the GNSS receiver; expected "
                                                   "aiding.rate and aiding.position beside it, "
                                                   "found neither")
        return Aiding(rate=None, position=None)
    if "position" not in data:
        raise reader.fail("aiding.position", "missing; expected a length such as \"1.5 m\" "
                                             "(1 sigma per fix) beside aiding.rate")
    if "rate" not in data:
        raise reader.fail("aiding.rate", "missing; expected a frequency such as \"1 Hz\" "
                                         "(the GNSS fix rate) beside aiding.position")
    rate = reader.quantity(data, "rate", w, units.FREQUENCY, strictly_positive=True)
    position = reader.axes(data, "position", w, units.LENGTH, _ENU, strictly_positive=True)
    velocity = reader.axes(data, "velocity", w, units.SPEED, _ENU, strictly_positive=True)
    markov = None
    table = reader.table(data, "position_markov", w, ("sigma", "tau"))
    if table is not None:
        full = "aiding.position_markov"
        sigma = reader.axes(table, "sigma", full, units.LENGTH, _ENU, nonnegative=True)
        tau = reader.axes(table, "tau", full, units.TIME, _ENU, strictly_positive=True)
        if sigma is None or tau is None:
            missing = "sigma" if sigma is None else "tau"
            raise reader.fail(f"{full}.{missing}", "missing; a Gauss-Markov term needs sigma "
                                                   "and tau")
        markov = GnssMarkov(sigma=sigma, tau=tau)
    lever_arm = None
    if "lever_arm" in data:
        arm = data["lever_arm"]
        if not isinstance(arm, list):
            raise reader.fail("aiding.lever_arm", "expected a list of 3 lengths [x, y, z] such "
                                                  "as [\"1.2 m\", \"0 m\", \"-1.5 m\"], found "
                                                  f"{found(arm)}")
        lever_arm = reader.axes(data, "lever_arm", w, units.LENGTH, _BODY)
    elif "lever_arm_uncertainty" in data:
        raise reader.fail("aiding.lever_arm_uncertainty", "is the uncertainty of a lever arm; "
                                                          "expected aiding.lever_arm beside it, "
                                                          "found none")
    uncertainty = reader.axes(data, "lever_arm_uncertainty", w, units.LENGTH, _BODY,
                              strictly_positive=True)
    return Aiding(rate=rate, position=position, velocity=velocity, position_markov=markov,
                  lever_arm=lever_arm, lever_arm_uncertainty=uncertainty)


def _fixes(reader: Reader, data: Mapping, key: str, keys: tuple[str, ...], sigma_kind: Kind,
           sigma_axes: tuple[str, ...] | None = None) -> tuple[dict, str, float, Any] | None:
    """An aid's table [aiding.<key>] (allowed ``keys``) with its fix rate [1/s] and its white
    sigma per fix (one value, or one per name of ``sigma_axes``), both required and > 0:
    (table, dotted name, rate, sigma), or None when the table is absent."""
    table = reader.table(data, key, "aiding", keys)
    if table is None:
        return None
    where = f"aiding.{key}"
    rate = reader.quantity(table, "rate", where, units.FREQUENCY, required=True,
                           strictly_positive=True)
    if sigma_axes is None:
        sigma = reader.quantity(table, "sigma", where, sigma_kind, required=True,
                                strictly_positive=True)
    elif "sigma" not in table:
        raise reader.fail(f"{where}.sigma", f"missing; expected {sigma_kind.name} such as "
                                            f"{quote(sigma_kind.example)} or a list "
                                            f"[{', '.join(sigma_axes)}]")
    else:
        sigma = reader.axes(table, "sigma", where, sigma_kind, sigma_axes, strictly_positive=True)
    return table, where, rate, sigma


def _odometer(reader: Reader, data: Mapping) -> Odometer | None:
    """[aiding.odometer]: rate [1/s], sigma [m/s], scale_factor [-] (optional, > 0)."""
    fixes = _fixes(reader, data, "odometer", ("rate", "sigma", "scale_factor"), units.SPEED)
    if fixes is None:
        return None
    table, where, rate, sigma = fixes
    scale_factor = reader.quantity(table, "scale_factor", where, units.SCALE_FACTOR,
                                   strictly_positive=True)
    return Odometer(rate=rate, sigma=sigma, scale_factor=scale_factor)


def _nhc(reader: Reader, data: Mapping) -> Nhc | None:
    """[aiding.nhc]: rate [1/s], sigma [m/s] on body y and z."""
    fixes = _fixes(reader, data, "nhc", ("rate", "sigma"), units.SPEED, ("y", "z"))
    return None if fixes is None else Nhc(rate=fixes[2], sigma=fixes[3])


def _zupt(reader: Reader, data: Mapping) -> Zupt | None:
    """[aiding.zupt]: rate [1/s], sigma [m/s] on east, north, up."""
    fixes = _fixes(reader, data, "zupt", ("rate", "sigma"), units.SPEED, _ENU)
    return None if fixes is None else Zupt(rate=fixes[2], sigma=fixes[3])


def _heading(reader: Reader, data: Mapping) -> Heading | None:
    """[aiding.heading]: source, rate [1/s], sigma [rad], markov (sigma [rad], tau [s])."""
    fixes = _fixes(reader, data, "heading", ("source", "rate", "sigma", "markov"), units.ANGLE)
    if fixes is None:
        return None
    table, where, rate, sigma = fixes
    source = reader.string(table, "source", where, default="magnetometer")
    if source not in HEADING_SOURCES:
        raise reader.fail(f"{where}.source", unknown("heading source", source, HEADING_SOURCES))
    markov = None
    markov_table = reader.table(table, "markov", where, ("sigma", "tau"))
    if markov_table is not None:
        full = f"{where}.markov"
        markov = HeadingMarkov(
            sigma=reader.quantity(markov_table, "sigma", full, units.ANGLE, required=True,
                                  strictly_positive=True),
            tau=reader.quantity(markov_table, "tau", full, units.TIME, required=True,
                                strictly_positive=True))
    return Heading(source=source, rate=rate, sigma=sigma, markov=markov)


def _outages(reader: Reader, data: Mapping, duration: float,
             aiding: Aiding) -> tuple[Outage, ...]:
    """[[aiding.outages]] in time order, each with the aids it removes and its resume time;
    outages that remove the same aid may not overlap."""
    outages = []
    for where, item in reader.tables(data, "outages", "aiding", ("start", "duration", "aids")):
        aids = _outage_aids(reader, item, where, aiding)
        start = reader.quantity(item, "start", where, units.TIME, required=True, minimum=0.0)
        if start >= duration:
            raise reader.fail(f"{where}.start", f"{quote(item['start'])} is not before the end "
                                                f"of the mission ({duration:g} s); expected an "
                                                "outage inside the mission")
        length = item.get("duration")
        if length == "rest":
            outages.append((where, Outage(start, duration, duration, rest=True, aids=aids)))
            continue
        if length is None:
            raise reader.fail(f"{where}.duration", "missing; expected a time such as \"60 s\" "
                                                   "or \"rest\"")
        span = reader.quantity(item, "duration", where, units.TIME, strictly_positive=True)
        if start + span > duration * (1 + 1e-12):
            raise reader.fail(f"{where}.duration", f"{quote(length)} from {start:g} s ends "
                                                   f"after the mission ({duration:g} s); "
                                                   "expected an outage inside the mission "
                                                   "(or \"rest\")")
        end = min(start + span, duration)
        outages.append((where, Outage(start, end, end, aids=aids)))
    outages.sort(key=lambda named: named[1].start)
    for index, (where, after) in enumerate(outages):
        for _, before in outages[:index]:
            shared = [kind for kind in after.aids if kind in before.aids]
            if shared and after.start < before.end:
                raise reader.fail(f"{where}.start", f"the outage from {after.start:g} s "
                                                    f"overlaps the one from {before.start:g} s "
                                                    f"to {before.end:g} s (both remove "
                                                    f"{', '.join(shared)}); expected outages "
                                                    "of one aid that do not overlap")
    spans = [outage for _, outage in outages]
    rates = _fix_rates(aiding)
    dual_antenna = aiding.heading is not None and aiding.heading.kind == "gnss"
    return tuple(replace(o, resume=_resume(o, spans, rates, duration, dual_antenna))
                 for o in spans)


def _outage_aids(reader: Reader, item: Mapping, where: str, aiding: Aiding) -> tuple[str, ...]:
    """The aid kinds an outage removes, in AID_KINDS order: its ``aids`` list, each name
    known, present in the spec and given once; ("gnss",) when absent."""
    key = f"{where}.aids"
    present = [kind for kind in AID_KINDS if _has_aid(aiding, kind)]
    if "aids" not in item:
        if "gnss" not in present:
            raise reader.fail(key, "missing; an outage removes GNSS by default, and this spec "
                                   "has none; expected a list of the aids it removes, from: "
                                   f"{', '.join(present)}")
        return ("gnss",)
    names = item["aids"]
    if not isinstance(names, list):
        raise reader.fail(key, "expected a list of aid names such as [\"gnss\"], found "
                               f"{found(names)}")
    if not names:
        raise reader.fail(key, "is empty; expected at least one aid, from: "
                               f"{', '.join(present)}")
    for index, name in enumerate(names):
        full = f"{key}[{index}]"
        if not isinstance(name, str):
            raise reader.fail(full, f"expected an aid name as a string, found {found(name)}")
        if name not in AID_KINDS:
            raise reader.fail(full, unknown("aid", name, AID_KINDS))
        if name not in present:
            raise reader.fail(full, f"{quote(name)} is not an aid of this spec; expected one "
                                    f"of: {', '.join(present)}")
        if name in names[:index]:
            raise reader.fail(full, f"{quote(name)} is given twice; expected each aid once")
    return tuple(kind for kind in AID_KINDS if kind in names)


def _has_aid(aiding: Aiding, kind: str) -> bool:
    """Whether an outage may remove this aid kind: one of ``aiding.kinds``, or "heading" for
    heading fixes of either source."""
    return kind in aiding.kinds or (kind == "heading" and aiding.heading is not None)


def _fix_rates(aiding: Aiding) -> dict[str, float]:
    """The fix rate [1/s] of each aid kind present: "gnss" the receiver's, or the heading's
    when the receiver gives only a dual-antenna heading; "heading" the heading's."""
    rates = {"gnss": aiding.rate if aiding.gnss else
             aiding.heading.rate if aiding.heading is not None else None,
             "odometer": aiding.odometer.rate if aiding.odometer else None,
             "nhc": aiding.nhc.rate if aiding.nhc else None,
             "zupt": aiding.zupt.rate if aiding.zupt else None,
             "heading": aiding.heading.rate if aiding.heading else None}
    return {kind: rate for kind, rate in rates.items() if rate is not None}


def _resume(outage: Outage, outages: list[Outage], rates: dict[str, float], duration: float,
            dual_antenna: bool = False) -> float:
    """The first time at or after the outage's end at which an aid it removes has a fix
    again, on that aid's grid k / rate, not hidden by another outage removing that aid; at
    most the mission's end [s].

    rates : fix rate [1/s] per aid kind; dual_antenna : whether the heading fixes come from
    the GNSS receiver (then a "gnss" outage hides them too).
    """
    kinds = set(outage.aids) | ({"heading"} if dual_antenna and "gnss" in outage.aids else set())
    return min(_next_fix(outage.end, [o for o in outages if removes(o, kind, dual_antenna)],
                         rates[kind], duration)
               for kind in kinds if kind in rates)


def removes(outage: Outage, kind: str, dual_antenna: bool) -> bool:
    """Whether the outage removes the fixes of this aid kind; a dual-antenna heading's fixes
    are removed by a "heading" outage and by a "gnss" one."""
    return kind in outage.aids or (kind == "heading" and dual_antenna and "gnss" in outage.aids)


def _next_fix(t: float, outages: list[Outage], rate: float, duration: float) -> float:
    """The first fix time k / rate at or after t [s] that none of ``outages`` hides, at most
    the mission's end [s]."""
    while t < duration:
        t = math.ceil(t * rate * (1 - EDGE)) / rate
        hiding = [o for o in outages if o.start * (1 - EDGE) <= t < o.end * (1 - EDGE)]
        if not hiding:
            break
        t = hiding[0].end
    return min(t, duration)
