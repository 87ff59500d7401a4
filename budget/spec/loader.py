"""Read a TOML spec file into frozen dataclasses in SI (see ``docs/spec.md``).

Every mistake is a ``SpecError`` whose one-line message names the file, the key, what was
expected and what was found. Nothing here prints or writes.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from budget.errors import SpecError
from budget.spec import catalog, units
from budget.spec.aiding import read_aiding
from budget.spec.reader import Reader, join, type_name, unknown
from budget.spec.types import (
    ATTITUDES,
    MECHANISATIONS,
    MISALIGNMENT_PAIRS,
    VERTICAL_MODES,
    Alignment,
    Baro,
    Imu,
    Markov,
    Mission,
    Outage,
    Requirement,
    Segment,
    SensorErrors,
    Spec,
    StartPoint,
    Vertical,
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
    reader = Reader(path)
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
    aiding = read_aiding(reader, document, mission.duration, imu.mechanisation)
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


def _mission(reader: Reader, document: Mapping) -> Mission:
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


def _check_mechanisation(reader: Reader, document: Mapping, mission: Mission,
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


def _check_altitude(reader: Reader, key: str, altitude: float) -> None:
    low, high = ALTITUDE_RANGE
    if not low <= altitude <= high:
        raise reader.fail(key, f"{altitude:.6g} m is outside the altitudes the model covers; "
                               f"expected {low:g} m to {high:g} m")


def _check_flight(reader: Reader, altitude: float, segments: tuple[Segment, ...]) -> None:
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


def _segments(reader: Reader, data: Mapping, duration: float) -> tuple[Segment, ...]:
    segments = []
    for where, item in reader.tables(data, "segments", "mission", _SEGMENT_KEYS):
        q = reader.quantity
        attitude = reader.string(item, "attitude", where, default="coordinated")
        if attitude not in ATTITUDES:
            raise reader.fail(f"{where}.attitude", unknown("attitude", attitude, ATTITUDES))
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


def _imu(reader: Reader, data: Mapping, where: str, base: Path) -> Imu:
    """The [imu] table, merged over its preset: the spec's own keys win.

    base : the folder of the file being read; a preset path is relative to it.
    """
    preset_name = reader.string(data, "preset", where)
    preset = {} if preset_name is None else _preset(reader, preset_name, join(where, "preset"),
                                                    base)
    allan = _allan(reader, data, join(where, "allan"), base) if "allan" in data \
        else preset.get("allan", ())
    name = reader.string(data, "name", where) or preset.get("name") or preset_name or "IMU"
    cost = reader.string(data, "cost", where) or preset.get("cost")
    mechanisation = reader.string(data, "mechanisation", where, default="platform")
    if mechanisation not in MECHANISATIONS:
        raise reader.fail(f"{where}.mechanisation", unknown("mechanisation", mechanisation,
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


def _allan(reader: Reader, data: Mapping, key: str, base: Path) -> tuple:
    """``allan = "fit.json"`` or a list of them: ``budget allan --json`` files, relative to
    the file naming them, read as (path, document) pairs."""
    value = data["allan"]
    paths = [value] if isinstance(value, str) else value
    if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
        raise reader.fail(key, f"expected a file name or a list of them, found {type_name(value)}")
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


def _sensor(reader: Reader, own: Mapping, base: Mapping, where: str, fields: dict[str, Kind],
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


def _markov(reader: Reader, data: Mapping, where: str, kind: Kind, origin: str) -> Markov | None:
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


def _alignment(reader: Reader, document: Mapping, mechanisation: str) -> Alignment:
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


def _vertical(reader: Reader, document: Mapping) -> Vertical:
    data = reader.table(document, "vertical", "", ("mode", "loop_time_constant", "baro")) or {}
    mode = reader.string(data, "mode", "vertical", default="free")
    if mode not in VERTICAL_MODES:
        raise reader.fail("vertical.mode", unknown("mode", mode, VERTICAL_MODES))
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


_OUTAGE_TIME = re.compile(r"^\s*outage\s+(\d+)\s*(?:(end)|\+\s*(.+?))\s*$")


def _requirement_time(reader: Reader, item: Mapping, where: str, duration: float,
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


def _requirements(reader: Reader, document: Mapping, duration: float,
                  outages: tuple[Outage, ...] = ()) -> tuple[Requirement, ...]:
    result = []
    for where, item in reader.tables(document, "requirements", "", ("metric", "at", "limit")):
        metric = reader.string(item, "metric", where, required=True)
        if metric not in METRIC_KINDS:
            raise reader.fail(f"{where}.metric", unknown("metric", metric, METRIC_KINDS))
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


def _read_imu_file(path: Path, shown: str) -> tuple[Reader, dict]:
    document, _ = read_toml(path, f"a preset name ({', '.join(catalog.names())}) or an IMU "
                                  "file (TOML)")
    reader = Reader(shown)
    reader.known_keys(document, "", IMU_FILE_KEYS)
    return reader, document


def _preset(reader: Reader, name: str, key: str, base: Path) -> dict:
    """A preset as a TOML document: a catalogue entry, or an IMU file (a name ending .toml,
    relative to ``base``) whose own ``preset`` may name a catalogue entry beneath it."""
    if not name.endswith(".toml"):
        try:
            return catalog.load(name)
        except KeyError:
            raise reader.fail(key, unknown("preset", name, catalog.names())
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
        return _imu(Reader(f"preset {text_path}"), {"preset": text_path}, "imu", Path("."))
    reader, document = _read_imu_file(Path(path), text_path)
    return _imu(reader, _imu_terms(document), "", Path(path).parent)
