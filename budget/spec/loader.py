"""Read a TOML spec file into frozen dataclasses in SI (see ``docs/spec.md``).

Every mistake is a ``SpecError`` whose one-line message names the file, the key, what was
expected and what was found. Nothing here prints or writes.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from budget.errors import SpecError
from budget.spec import catalog, units
from budget.spec.types import (
    AID_KINDS,
    ATTITUDES,
    MECHANISATIONS,
    MISALIGNMENT_PAIRS,
    VERTICAL_MODES,
    Aiding,
    Alignment,
    Baro,
    GnssMarkov,
    Heading,
    HeadingMarkov,
    Imu,
    InputLine,
    Markov,
    Mission,
    Nhc,
    Odometer,
    Outage,
    Requirement,
    Segment,
    SensorErrors,
    Spec,
    StartPoint,
    Vertical,
    Zupt,
)
from budget.spec.units import Kind, quote

METRIC_KINDS: dict[str, Kind] = {
    "north": units.LENGTH, "east": units.LENGTH, "up": units.LENGTH,
    "drms": units.LENGTH, "2drms": units.LENGTH, "cep50": units.LENGTH, "r95": units.LENGTH,
    "velocity_north": units.SPEED, "velocity_east": units.SPEED, "velocity_up": units.SPEED,
    "velocity_horizontal": units.SPEED,
    "tilt": units.ANGLE, "azimuth": units.ANGLE,
}
"""Requirement metrics and the kind of their limits."""

MAX_LATITUDE_DEG = 89.0
MAX_LATITUDE = math.radians(MAX_LATITUDE_DEG)
"""Largest |latitude| [rad]: the local-level mechanisation divides by cos(latitude)."""

MAX_OUTPUT_TIMES = 200_000
"""Most output times a spec may ask for (4 h at 0.1 s is 144 000)."""

ALTITUDE_RANGE = (-2000.0, 100000.0)
"""Altitudes the spherical-Earth error model is meant for [m]."""
DEFAULT_OUTPUT_STEP = 10.0
"""Default time step of results and plots [s]."""

# kinds of each sensor's fields: (bias, markov sigma, white noise, random walk)
_SENSOR_FIELDS: dict[str, dict[str, Kind]] = {
    "gyro": {"bias": units.ANGULAR_RATE, "markov": units.ANGULAR_RATE,
             "arw": units.ANGLE_RANDOM_WALK, "rate_random_walk": units.RATE_RANDOM_WALK,
             "scale_factor": units.SCALE_FACTOR, "misalignment": units.ANGLE},
    "accel": {"bias": units.ACCELERATION, "markov": units.ACCELERATION,
              "vrw": units.VELOCITY_RANDOM_WALK, "random_walk": units.ACCELERATION_RANDOM_WALK,
              "scale_factor": units.SCALE_FACTOR, "misalignment": units.ANGLE},
}
MAX_PITCH_DEG = 80.0
"""Largest flight-path angle of a strapdown segment [deg]: pitch follows it, and the Euler
angles (roll, heading) are undefined at 90 deg."""
_SI_NAMES = {"": "", "m": "m", "s": "s", "m/s": "m/s", "m/s^2": "m/s²", "rad": "rad",
             "rad/s": "rad/s", "rad/s^0.5": "rad/√s", "rad/s^1.5": "rad/s^1.5",
             "m/s^1.5": "m/s^1.5", "m/s^2.5": "m/s^2.5"}


class _Reader:
    """Typed access to a parsed TOML document, raising SpecError with the key's dotted path."""

    def __init__(self, path: str):
        self.path = path
        self.inputs: list[InputLine] = []

    def fail(self, key: str, problem: str) -> SpecError:
        return SpecError(self.path, key, problem)

    def _typed(self, data: Mapping, key: str, where: str, wanted: type, default, required):
        """data[key] when it is of the wanted type; default when absent and not required."""
        full = _join(where, key)
        if key not in data:
            if required:
                raise self.fail(full, f"missing; expected {_TYPE_NAMES[wanted]}")
            return default
        value = data[key]
        if not isinstance(value, wanted):
            raise self.fail(full, f"expected {_TYPE_NAMES[wanted]}, found {_type_name(value)}")
        return value

    def table(self, data: Mapping, key: str, where: str, allowed: tuple[str, ...],
              required: bool = False) -> dict | None:
        value = self._typed(data, key, where, dict, None, required)
        if value is not None:
            self.known_keys(value, _join(where, key), allowed)
        return value

    def tables(self, data: Mapping, key: str, where: str, allowed: tuple[str, ...]
               ) -> list[tuple[str, dict]]:
        """An array of tables ([[key]]), each with its dotted name ("requirements[0]")."""
        full = _join(where, key)
        items = data.get(key, [])
        if not isinstance(items, list):
            raise self.fail(full, f"expected [[{full}]] tables, found {_type_name(items)}")
        named = []
        for index, item in enumerate(items):
            name = f"{full}[{index}]"
            if not isinstance(item, dict):
                raise self.fail(name, f"expected a table, found {_type_name(item)}")
            self.known_keys(item, name, allowed)
            named.append((name, item))
        return named

    def known_keys(self, data: Mapping, where: str, allowed: tuple[str, ...]) -> None:
        for key in data:
            if key not in allowed:
                raise self.fail(_join(where, key), _unknown("key", key, allowed))

    def string(self, data: Mapping, key: str, where: str, default: str | None = None,
               required: bool = False) -> str | None:
        return self._typed(data, key, where, str, default, required)

    def quantity(self, data: Mapping, key: str, where: str, kind: Kind, *, required=False,
                 default: float | None = None, minimum: float | None = None,
                 strictly_positive=False, origin="spec") -> float | None:
        full = _join(where, key)
        if key not in data:
            if required:
                raise self.fail(full, f"missing; expected {kind.name} such as {quote(kind.example)}")
            return default
        return self._one(data[key], full, kind, minimum, strictly_positive, origin)

    def axes(self, data: Mapping, key: str, where: str, kind: Kind, names: tuple[str, ...], *,
             nonnegative=False, strictly_positive=False, origin="spec") -> tuple | None:
        """A value for every axis: one string for all, or a list of len(names) strings."""
        full = _join(where, key)
        if key not in data:
            return None
        value = data[key]
        minimum = 0.0 if nonnegative else None
        if isinstance(value, list):
            if len(value) != len(names):
                raise self.fail(full, f"expected one value or a list of {len(names)} "
                                      f"[{', '.join(names)}], found a list of {len(value)}")
            return tuple(self._one(item, f"{full}[{i}]", kind, minimum, strictly_positive, origin)
                         for i, item in enumerate(value))
        single = self._one(value, full, kind, minimum, strictly_positive, origin)
        return (single,) * len(names)

    def _one(self, value: Any, full: str, kind: Kind, minimum: float | None,
             strictly_positive: bool, origin: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.fail(full, f"expected {kind.name} as a string such as "
                                  f"{quote(kind.example)}, found {_type_name(value)}")
        if kind is units.SCALE_FACTOR and not isinstance(value, str):
            value = repr(float(value))                       # a bare TOML number: a fraction
        if not isinstance(value, str):
            raise self.fail(full, f"{value!r} is a bare number; expected {kind.name} with a "
                                  f"unit, such as {quote(kind.example)}")
        try:
            si = units.parse(value, kind)
        except units.UnitError as error:
            raise self.fail(full, str(error)) from None
        if strictly_positive and not si > 0:
            raise self.fail(full, f"{quote(value)} must be greater than zero")
        if minimum is not None and si < minimum:
            raise self.fail(full, f"{quote(value)} is negative; expected a value >= 0")
        self.inputs.append(InputLine(full, value, f"{si:.6g} {_SI_NAMES.get(kind.si, kind.si)}"
                                     .strip(), origin))
        return si


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


_TYPE_NAMES = {bool: "a boolean", int: "a number", float: "a number", str: "a string",
               list: "a list", dict: "a table"}


def _type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _found(value: Any) -> str:
    """A found value for messages, its type and itself: 'a string "1 m"', 'a number 5'."""
    return f"{_type_name(value)} {json.dumps(value, ensure_ascii=False, default=str)}"


def _unknown(what: str, value: str, choices) -> str:
    """'unknown metric "cep"; did you mean "cep50"? expected one of: ...' (one line)."""
    choices = list(choices)
    close = difflib.get_close_matches(value, choices, n=1, cutoff=0.5)
    hint = f'did you mean "{close[0]}"? ' if close else ""
    return f"unknown {what} {quote(value)}; {hint}expected one of: {', '.join(choices)}"


def load_spec(path: str | Path) -> Spec:
    """Read a spec file.

    Parameters
    ----------
    path : the TOML file.

    Returns
    -------
    The spec, every value in SI [m, s, rad, m/s, m/s², ...].

    Raises
    ------
    SpecError (one line: file, key, expected, found).
    """
    document, raw = read_toml(path, "a spec file (TOML)")
    return parse_spec(document, str(path), hashlib.sha256(raw).hexdigest())


def read_toml(path: str | Path, expected: str) -> tuple[dict, bytes]:
    """A TOML file's document and bytes; SpecError naming the file for any failure.

    expected : what the file should be, for messages ("a spec file (TOML)").
    """
    name = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise SpecError(name, "", f"no such file; expected {expected}") from None
    except IsADirectoryError:
        raise SpecError(name, "", f"is a folder; expected {expected}") from None
    except OSError as error:
        raise SpecError(name, "", f"cannot be read ({error.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise SpecError(name, "", f"is not UTF-8 text (byte {error.start}); expected a TOML "
                                  "file in UTF-8") from None
    if not text.strip():
        raise SpecError(name, "", f"is empty; expected {expected}")
    try:
        return tomllib.loads(text), raw
    except tomllib.TOMLDecodeError as error:
        raise SpecError(name, "", f"is not valid TOML: {error}") from None


_TOP_KEYS = ("title", "description", "mission", "imu", "alignment", "vertical", "aiding",
             "requirements")


def parse_spec(document: Mapping, path: str, sha256: str = "") -> Spec:
    """Turn a parsed TOML document into a Spec; ``path`` names it in errors."""
    reader = _Reader(path)
    reader.known_keys(document, "", _TOP_KEYS)
    title = reader.string(document, "title", "", default=Path(path).stem)  # a quick what-if needs none
    description = reader.string(document, "description", "", default="")
    mission = _mission(reader, document)
    imu = _imu(reader, reader.table(document, "imu", "", ("preset", "name", "cost", "gyro",
                                                          "accel", "allan", "mechanisation"))
               or {}, "imu", Path(path).parent)
    _check_mechanisation(reader, document, mission, imu.mechanisation)
    alignment = _alignment(reader, document, imu.mechanisation)
    vertical = _vertical(reader, document)
    aiding = _aiding(reader, document, mission.duration, imu.mechanisation)
    requirements = _requirements(reader, document, mission.duration,
                                 aiding.outages if aiding else ())
    if not _has_sources(imu, alignment, vertical):
        raise reader.fail("imu", "no error source in the spec; expected at least one term in "
                                 "[imu] (or a preset), [alignment] or [vertical.baro]")
    return Spec(path=path, sha256=sha256, title=title, description=description, mission=mission,
                imu=imu, alignment=alignment, vertical=vertical, requirements=requirements,
                inputs=tuple(reader.inputs), aiding=aiding)


def _has_sources(imu: Imu, alignment: Alignment, vertical: Vertical) -> bool:
    """Whether any error term is present (None means absent; a zero term is present)."""
    terms = [getattr(sensor, name) for sensor in (imu.gyro, imu.accel)
             for name in ("bias", "markov", "white", "random_walk", "scale_factor",
                          "misalignment")]
    terms += [getattr(alignment, name) for name in ("tilt", "azimuth", "velocity", "position",
                                                    "altitude")]
    terms += [vertical.baro.bias, vertical.baro.markov_sigma]
    return any(term is not None for term in terms)


def _mission(reader: _Reader, document: Mapping) -> Mission:
    data = reader.table(document, "mission", "", ("duration", "output_step", "start", "segments"),
                        required=True)
    duration = reader.quantity(data, "duration", "mission", units.TIME, required=True,
                               strictly_positive=True)
    step = reader.quantity(data, "output_step", "mission", units.TIME,
                           default=DEFAULT_OUTPUT_STEP, strictly_positive=True)
    if duration / step > MAX_OUTPUT_TIMES:
        raise reader.fail("mission.output_step", f"{quote(data['output_step'])} gives "
                                                 f"{duration / step:.3g} output times; expected "
                                                 f"at most {MAX_OUTPUT_TIMES:g} (a coarser step)")
    if step > duration:
        raise reader.fail("mission.output_step", f"{quote(data['output_step'])} is longer than the "
                                                 "mission; expected at most mission.duration")
    start_data = reader.table(data, "start", "mission", ("latitude", "longitude", "altitude",
                                                         "heading"), required=True)
    where = "mission.start"
    latitude = reader.quantity(start_data, "latitude", where, units.ANGLE, required=True)
    if not -math.pi / 2 <= latitude <= math.pi / 2:
        raise reader.fail(f"{where}.latitude", f"{quote(start_data['latitude'])} is outside "
                                               "[-90, 90] deg")
    if abs(latitude) > MAX_LATITUDE:
        raise reader.fail(f"{where}.latitude", f"{quote(start_data['latitude'])} is in the polar "
                                               f"band; expected at most {MAX_LATITUDE_DEG:g} deg "
                                               "(the local-level model is singular at a pole)")
    longitude = reader.quantity(start_data, "longitude", where, units.ANGLE, default=0.0)
    altitude = reader.quantity(start_data, "altitude", where, units.LENGTH, default=0.0)
    heading = reader.quantity(start_data, "heading", where, units.ANGLE, default=0.0)
    _check_altitude(reader, f"{where}.altitude", altitude)
    segments = _segments(reader, data, duration)
    _check_flight(reader, altitude, segments)
    if segments and "heading" in start_data:
        raise reader.fail(f"{where}.heading", "applies only to a mission without segments (a "
                                              "segment's heading sets the vehicle's); expected "
                                              "no start.heading here")
    return Mission(duration, step, StartPoint(latitude, longitude, altitude, heading), segments)


def _check_mechanisation(reader: _Reader, document: Mapping, mission: Mission,
                         mechanisation: str) -> None:
    """What only a strapdown spec may say: a segment's attitude, the stationary heading; and
    what a strapdown route may not do: a flight path steeper than MAX_PITCH_DEG."""
    data = document.get("mission", {})
    items = data.get("segments", [])
    if mechanisation != "strapdown":
        for index, item in enumerate(items):
            if "attitude" in item:
                raise reader.fail(f"mission.segments[{index}].attitude",
                                  "applies only with imu.mechanisation = \"strapdown\" (a "
                                  "platform's sensors do not follow the vehicle's attitude); "
                                  f"found mechanisation = {quote(mechanisation)}")
        if "heading" in data.get("start", {}):
            raise reader.fail("mission.start.heading",
                              "applies only with imu.mechanisation = \"strapdown\"; found "
                              f"mechanisation = {quote(mechanisation)}")
        return
    for index, segment in enumerate(mission.segments):
        speeds = (segment.speed, segment.speed + segment.acceleration * segment.duration)
        pitch = max(math.degrees(math.atan2(abs(segment.climb_rate), s)) for s in speeds)
        if pitch > MAX_PITCH_DEG:
            raise reader.fail(f"mission.segments[{index}].climb_rate",
                              f"gives a flight-path angle of {pitch:.3g} deg; expected at most "
                              f"{MAX_PITCH_DEG:g} deg in strapdown (pitch follows the flight "
                              "path; roll and heading are undefined at 90 deg)")


def _check_altitude(reader: _Reader, key: str, altitude: float) -> None:
    low, high = ALTITUDE_RANGE
    if not low <= altitude <= high:
        raise reader.fail(key, f"{altitude:.6g} m is outside the altitudes the model covers; "
                               f"expected {low:g} m to {high:g} m")


def _check_flight(reader: _Reader, altitude: float, segments: tuple[Segment, ...]) -> None:
    """Speeds stay non-negative and altitudes in range through every segment."""
    for index, segment in enumerate(segments):
        where = f"mission.segments[{index}]"
        end_speed = segment.speed + segment.acceleration * segment.duration
        if end_speed < 0:
            raise reader.fail(f"{where}.acceleration", f"the speed would reach {end_speed:.4g} "
                                                       "m/s; expected a speed >= 0 throughout")
        altitude += segment.climb_rate * segment.duration
        _check_altitude(reader, f"{where}.climb_rate", altitude)


_SEGMENT_KEYS = ("duration", "speed", "heading", "climb_rate", "turn_rate", "acceleration",
                 "attitude")


def _segments(reader: _Reader, data: Mapping, duration: float) -> tuple[Segment, ...]:
    segments = []
    for where, item in reader.tables(data, "segments", "mission", _SEGMENT_KEYS):
        q = reader.quantity
        attitude = reader.string(item, "attitude", where, default="coordinated")
        if attitude not in ATTITUDES:
            raise reader.fail(f"{where}.attitude", _unknown("attitude", attitude, ATTITUDES))
        segments.append(Segment(
            duration=q(item, "duration", where, units.TIME, required=True, strictly_positive=True),
            speed=q(item, "speed", where, units.SPEED, required=True, minimum=0.0),
            heading=q(item, "heading", where, units.ANGLE, required=True),
            climb_rate=q(item, "climb_rate", where, units.SPEED, default=0.0),
            turn_rate=q(item, "turn_rate", where, units.ANGULAR_RATE, default=0.0),
            acceleration=q(item, "acceleration", where, units.ACCELERATION, default=0.0),
            attitude=attitude,
        ))
    if segments:
        total = sum(s.duration for s in segments)
        if not math.isclose(total, duration, rel_tol=1e-9, abs_tol=1e-6):
            raise reader.fail("mission.segments", f"durations add up to {total:g} s; expected "
                                                  f"mission.duration = {duration:g} s")
    return tuple(segments)


def _imu(reader: _Reader, data: Mapping, where: str, base: Path) -> Imu:
    """The [imu] table, merged over its preset: the spec's own keys win.

    base : the folder of the file being read; a preset path is relative to it.
    """
    preset_name = reader.string(data, "preset", where)
    preset = {} if preset_name is None else _preset(reader, preset_name, _join(where, "preset"),
                                                    base)
    allan = _allan(reader, data, _join(where, "allan"), base) if "allan" in data \
        else preset.get("allan", ())
    name = reader.string(data, "name", where) or preset.get("name") or preset_name or "IMU"
    cost = reader.string(data, "cost", where) or preset.get("cost")
    mechanisation = reader.string(data, "mechanisation", where, default="platform")
    if mechanisation not in MECHANISATIONS:
        raise reader.fail(f"{where}.mechanisation", _unknown("mechanisation", mechanisation,
                                                             MECHANISATIONS))
    sensors = {}
    for sensor, fields in _SENSOR_FIELDS.items():
        own = reader.table(data, sensor, where, tuple(fields)) or {}
        inherited = preset.get(sensor, {})
        sensors[sensor] = _sensor(reader, own, inherited, f"{where}.{sensor}", fields, preset_name)
    return Imu(name=name, preset=preset_name, gyro=sensors["gyro"], accel=sensors["accel"],
               cost=cost, allan=allan, mechanisation=mechanisation)


def _numbers(values, allow_none: bool = False) -> bool:
    return all((v is None and allow_none) or (isinstance(v, (int, float))
                                              and not isinstance(v, bool) and math.isfinite(v))
               for v in values)


def _is_fit(document) -> bool:
    """Whether a JSON document has what the report draws from a ``budget allan`` fit."""
    axes = document.get("axes") if isinstance(document, dict) else None
    if not (isinstance(axes, dict) and set(axes) == {"x", "y", "z"}
            and document.get("sensor") in ("gyro", "accel")):
        return False
    for entry in axes.values():
        curve = entry.get("curve") if isinstance(entry, dict) else None
        if not isinstance(curve, dict):
            return False
        lists = [curve.get(k) for k in ("tau_s", "adev", "relative_error")]
        if not all(isinstance(v, list) and len(v) == len(lists[0]) and _numbers(v) for v in lists):
            return False
        if not lists[0] or min(lists[0]) <= 0:
            return False
        terms = [entry.get(k) for k in ("white", "bias_instability", "random_walk")]
        if not _numbers(terms, allow_none=True) or not _numbers([entry.get("minimum_tau_s")]):
            return False
    return True


def _allan(reader: _Reader, data: Mapping, key: str, base: Path) -> tuple:
    """``allan = "fit.json"`` or a list of them: ``budget allan --json`` files, relative to
    the file naming them, read as (path, document) pairs."""
    value = data["allan"]
    paths = [value] if isinstance(value, str) else value
    if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
        raise reader.fail(key, f"expected a file name or a list of them, found {_type_name(value)}")
    fits = []
    for name in paths:
        path = base / name
        expected = "a fit written by budget allan --json"
        try:
            document = json.loads(path.read_text("utf-8"))
        except FileNotFoundError:
            raise reader.fail(key, f"{quote(name)}: no such file (looked for "
                                   f"{quote(str(path))}); expected {expected}") from None
        except (OSError, UnicodeDecodeError, ValueError) as error:
            raise reader.fail(key, f"{quote(name)} cannot be read as JSON ({error}); expected "
                                   f"{expected}") from None
        if not _is_fit(document):
            raise reader.fail(key, f"{quote(name)} is not {expected} (axes x, y, z and sensor)")
        fits.append((str(path), document))
    return tuple(fits)


def _sensor(reader: _Reader, own: Mapping, base: Mapping, where: str, fields: dict[str, Kind],
            preset_name: str | None) -> SensorErrors:
    terms: dict[str, Any] = {}
    for field, kind in fields.items():
        source = own if field in own else base
        origin = "spec" if field in own else f"preset {preset_name}"
        if field == "markov":
            terms[field] = _markov(reader, source, where, kind, origin)
        elif field == "misalignment":
            terms[field] = reader.axes(source, field, where, kind, MISALIGNMENT_PAIRS,
                                       nonnegative=True, origin=origin)
        else:
            terms[field] = reader.axes(source, field, where, kind, ("x", "y", "z"),
                                       nonnegative=True, origin=origin)
    return SensorErrors(bias=terms["bias"], markov=terms["markov"],
                        white=terms.get("arw") or terms.get("vrw"),
                        random_walk=terms.get("rate_random_walk") or terms.get("random_walk"),
                        scale_factor=terms["scale_factor"], misalignment=terms["misalignment"])


def _markov(reader: _Reader, data: Mapping, where: str, kind: Kind, origin: str) -> Markov | None:
    table = reader.table(data, "markov", where, ("sigma", "tau", "model"))
    if table is None:
        return None
    full = f"{where}.markov"
    sigma = reader.axes(table, "sigma", full, kind, ("x", "y", "z"), nonnegative=True,
                        origin=origin)
    tau = reader.axes(table, "tau", full, units.TIME, ("x", "y", "z"), strictly_positive=True,
                      origin=origin)
    if sigma is None or tau is None:
        missing = "sigma" if sigma is None else "tau"
        raise reader.fail(f"{full}.{missing}", "missing; a Gauss-Markov term needs sigma and tau")
    model = reader.string(table, "model", full, default="gauss-markov")
    if model not in ("gauss-markov", "white"):
        raise reader.fail(f"{full}.model", f"{quote(model)}; expected \"gauss-markov\" or \"white\"")
    return Markov(sigma=sigma, tau=tau, as_white=model == "white")


_ALIGNMENT_KEYS = ("tilt", "azimuth", "velocity", "position", "altitude")


def _alignment(reader: _Reader, document: Mapping, mechanisation: str) -> Alignment:
    data = reader.table(document, "alignment", "", _ALIGNMENT_KEYS) or {}
    w = "alignment"
    levels = ("roll", "pitch") if mechanisation == "strapdown" else ("x", "y")
    return Alignment(
        tilt=reader.axes(data, "tilt", w, units.ANGLE, levels, nonnegative=True),
        azimuth=reader.quantity(data, "azimuth", w, units.ANGLE, minimum=0.0),
        velocity=reader.axes(data, "velocity", w, units.SPEED, ("east", "north", "up"),
                             nonnegative=True),
        position=reader.axes(data, "position", w, units.LENGTH, ("east", "north"),
                             nonnegative=True),
        altitude=reader.quantity(data, "altitude", w, units.LENGTH, minimum=0.0),
    )


def _vertical(reader: _Reader, document: Mapping) -> Vertical:
    data = reader.table(document, "vertical", "", ("mode", "loop_time_constant", "baro")) or {}
    mode = reader.string(data, "mode", "vertical", default="free")
    if mode not in VERTICAL_MODES:
        raise reader.fail("vertical.mode", _unknown("mode", mode, VERTICAL_MODES))
    if mode != "baro":
        for key in ("loop_time_constant", "baro"):
            if key in data:
                raise reader.fail(f"vertical.{key}", f"applies only with mode = \"baro\"; "
                                                     f"found mode = {quote(mode)}")
    time_constant = reader.quantity(data, "loop_time_constant", "vertical", units.TIME,
                                    default=Vertical.loop_time_constant, strictly_positive=True)
    baro = Baro()
    baro_data = reader.table(data, "baro", "vertical", ("bias", "markov"))
    if baro_data is not None:
        where = "vertical.baro"
        markov = reader.table(baro_data, "markov", where, ("sigma", "tau")) or {}
        baro = Baro(
            bias=reader.quantity(baro_data, "bias", where, units.LENGTH, minimum=0.0),
            markov_sigma=reader.quantity(markov, "sigma", f"{where}.markov", units.LENGTH,
                                         required=bool(markov), minimum=0.0),
            markov_tau=reader.quantity(markov, "tau", f"{where}.markov", units.TIME,
                                       required=bool(markov), strictly_positive=True),
        )
    return Vertical(mode=mode, loop_time_constant=time_constant, baro=baro)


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


def _aiding(reader: _Reader, document: Mapping, duration: float,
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


def _gnss(reader: _Reader, data: Mapping) -> Aiding:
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
                                                  f"{_found(arm)}")
        lever_arm = reader.axes(data, "lever_arm", w, units.LENGTH, _BODY)
    elif "lever_arm_uncertainty" in data:
        raise reader.fail("aiding.lever_arm_uncertainty", "is the uncertainty of a lever arm; "
                                                          "expected aiding.lever_arm beside it, "
                                                          "found none")
    uncertainty = reader.axes(data, "lever_arm_uncertainty", w, units.LENGTH, _BODY,
                              strictly_positive=True)
    return Aiding(rate=rate, position=position, velocity=velocity, position_markov=markov,
                  lever_arm=lever_arm, lever_arm_uncertainty=uncertainty)


def _fixes(reader: _Reader, data: Mapping, key: str, keys: tuple[str, ...], sigma_kind: Kind,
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


def _odometer(reader: _Reader, data: Mapping) -> Odometer | None:
    """[aiding.odometer]: rate [1/s], sigma [m/s], scale_factor [-] (optional, > 0)."""
    fixes = _fixes(reader, data, "odometer", ("rate", "sigma", "scale_factor"), units.SPEED)
    if fixes is None:
        return None
    table, where, rate, sigma = fixes
    scale_factor = reader.quantity(table, "scale_factor", where, units.SCALE_FACTOR,
                                   strictly_positive=True)
    return Odometer(rate=rate, sigma=sigma, scale_factor=scale_factor)


def _nhc(reader: _Reader, data: Mapping) -> Nhc | None:
    """[aiding.nhc]: rate [1/s], sigma [m/s] on body y and z."""
    fixes = _fixes(reader, data, "nhc", ("rate", "sigma"), units.SPEED, ("y", "z"))
    return None if fixes is None else Nhc(rate=fixes[2], sigma=fixes[3])


def _zupt(reader: _Reader, data: Mapping) -> Zupt | None:
    """[aiding.zupt]: rate [1/s], sigma [m/s] on east, north, up."""
    fixes = _fixes(reader, data, "zupt", ("rate", "sigma"), units.SPEED, _ENU)
    return None if fixes is None else Zupt(rate=fixes[2], sigma=fixes[3])


def _heading(reader: _Reader, data: Mapping) -> Heading | None:
    """[aiding.heading]: source, rate [1/s], sigma [rad], markov (sigma [rad], tau [s])."""
    fixes = _fixes(reader, data, "heading", ("source", "rate", "sigma", "markov"), units.ANGLE)
    if fixes is None:
        return None
    table, where, rate, sigma = fixes
    source = reader.string(table, "source", where, default="magnetometer")
    if source not in HEADING_SOURCES:
        raise reader.fail(f"{where}.source", _unknown("heading source", source, HEADING_SOURCES))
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


def _outages(reader: _Reader, data: Mapping, duration: float,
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


def _outage_aids(reader: _Reader, item: Mapping, where: str, aiding: Aiding) -> tuple[str, ...]:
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
                               f"{_found(names)}")
    if not names:
        raise reader.fail(key, "is empty; expected at least one aid, from: "
                               f"{', '.join(present)}")
    for index, name in enumerate(names):
        full = f"{key}[{index}]"
        if not isinstance(name, str):
            raise reader.fail(full, f"expected an aid name as a string, found {_found(name)}")
        if name not in AID_KINDS:
            raise reader.fail(full, _unknown("aid", name, AID_KINDS))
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
    return min(_next_fix(outage.end, [o for o in outages if _removes(o, kind, dual_antenna)],
                         rates[kind], duration)
               for kind in outage.aids)


def _removes(outage: Outage, kind: str, dual_antenna: bool) -> bool:
    """Whether the outage removes the fixes of this aid kind; a dual-antenna heading's fixes
    are removed by a "heading" outage and by a "gnss" one."""
    return kind in outage.aids or (kind == "heading" and dual_antenna and "gnss" in outage.aids)


def _next_fix(t: float, outages: list[Outage], rate: float, duration: float) -> float:
    """The first fix time k / rate at or after t [s] that none of ``outages`` hides, at most
    the mission's end [s]."""
    while t < duration:
        t = math.ceil(t * rate * (1 - 1e-12)) / rate
        hiding = [o for o in outages if o.start * (1 - 1e-12) <= t < o.end * (1 - 1e-12)]
        if not hiding:
            break
        t = hiding[0].end
    return min(t, duration)


_OUTAGE_TIME = re.compile(r"^\s*outage\s+(\d+)\s*(?:(end)|\+\s*(.+?))\s*$")


def _requirement_time(reader: _Reader, item: Mapping, where: str, duration: float,
                      outages: tuple[Outage, ...]) -> float:
    """A requirement's time [s]: a time, "end", "outage N + 60 s" or "outage N end"."""
    at_text = item.get("at", "end")
    if at_text == "end":
        return duration
    match = _OUTAGE_TIME.match(at_text) if isinstance(at_text, str) else None
    if match is None:
        at = reader.quantity(item, "at", where, units.TIME, minimum=0.0)
    else:
        number = int(match.group(1))
        if not 1 <= number <= len(outages):
            count = f"{len(outages)} outage" + ("" if len(outages) == 1 else "s")
            raise reader.fail(f"{where}.at", f"{quote(at_text)} names outage {number}, but "
                                             f"[aiding] has {count}; expected outage 1 to "
                                             f"{len(outages)}" if outages else
                              f"{quote(at_text)} names an outage, but the spec has no "
                              "[[aiding.outages]]; expected a time or \"end\"")
        outage = outages[number - 1]
        if match.group(2):
            return outage.resume
        try:
            offset = units.parse(match.group(3), units.TIME)
        except units.UnitError as error:
            raise reader.fail(f"{where}.at", str(error)) from None
        if offset < 0:
            raise reader.fail(f"{where}.at", f"{quote(at_text)}: expected a time >= 0 after "
                                             "the outage's start")
        at = outage.start + offset
    if at > duration * (1 + 1e-12):
        raise reader.fail(f"{where}.at", f"{quote(at_text)} is after the end of the "
                                         f"mission ({duration:g} s); expected a time "
                                         "within the mission or \"end\"")
    return at


def _requirements(reader: _Reader, document: Mapping, duration: float,
                  outages: tuple[Outage, ...] = ()) -> tuple[Requirement, ...]:
    result = []
    for where, item in reader.tables(document, "requirements", "", ("metric", "at", "limit")):
        metric = reader.string(item, "metric", where, required=True)
        if metric not in METRIC_KINDS:
            raise reader.fail(f"{where}.metric", _unknown("metric", metric, METRIC_KINDS))
        at_text = reader.string(item, "at", where, default="end")
        at = _requirement_time(reader, item, where, duration, outages)
        limit = reader.quantity(item, "limit", where, METRIC_KINDS[metric], required=True,
                                strictly_positive=True)
        result.append(Requirement(metric=metric, at=at, limit=limit, at_text=at_text,
                                  limit_text=item["limit"]))
    return tuple(result)


IMU_FILE_KEYS = ("name", "grade", "cost", "description", "gyro", "accel", "sources", "preset",
                 "allan")
"""Top-level keys of an IMU file (the catalogue's format); name, cost, gyro, accel, preset and
allan (fits behind the terms, drawn in the report) are read, the others are documentation."""


def _imu_terms(document: Mapping) -> dict:
    return {k: v for k, v in document.items()
            if k in ("name", "cost", "gyro", "accel", "preset", "allan")}


def _read_imu_file(path: Path, shown: str) -> tuple[_Reader, dict]:
    document, _ = read_toml(path, f"a preset name ({', '.join(catalog.names())}) or an IMU "
                                  "file (TOML)")
    reader = _Reader(shown)
    reader.known_keys(document, "", IMU_FILE_KEYS)
    return reader, document


def _preset(reader: _Reader, name: str, key: str, base: Path) -> dict:
    """A preset as a TOML document: a catalogue entry, or an IMU file (a name ending .toml,
    relative to ``base``) whose own ``preset`` may name a catalogue entry beneath it."""
    if not name.endswith(".toml"):
        try:
            return catalog.load(name)
        except KeyError:
            raise reader.fail(key, _unknown("preset", name, catalog.names())
                              + ", or the path of an IMU file ending .toml") from None
    path = base / name
    if not path.is_file():
        raise reader.fail(key, f"{quote(name)}: no such IMU file (looked for {quote(str(path))}, "
                               "relative to the spec); expected a catalogue name or a .toml file")
    file_reader, document = _read_imu_file(path, str(path))
    if "allan" in document:
        document["allan"] = _allan(file_reader, document, "allan", path.parent)
    under = file_reader.string(document, "preset", "")
    if under is None:
        return document
    if under.endswith(".toml"):
        raise file_reader.fail("preset", f"{quote(under)}: an IMU file used as a preset may name "
                                         "a catalogue entry, not another file")
    merged = _preset(file_reader, under, "preset", path.parent)
    for sensor in ("gyro", "accel"):
        merged[sensor] = {**merged.get(sensor, {}), **document.get(sensor, {})}
    merged.update({k: v for k, v in document.items() if k not in ("gyro", "accel", "preset")})
    return merged


def parse_imu_file(path: str | Path) -> Imu:
    """Read a candidate IMU for ``budget compare``: a preset name or a TOML file in the
    catalogue's format (name, cost, [gyro], [accel])."""
    text_path = str(path)
    if text_path in catalog.names():
        return _imu(_Reader(f"preset {text_path}"), {"preset": text_path}, "imu", Path("."))
    reader, document = _read_imu_file(Path(path), text_path)
    return _imu(reader, _imu_terms(document), "", Path(path).parent)
