"""Phrases of the reports: the mission, the IMU, a budget row's name and a length, formatted in
Python so templates only lay them out; the numbers and verdict cells the reports share with the
gate's outputs are ``budget.gate.format``'s.
"""

from __future__ import annotations

import math

from budget.gate.format import duration, significant
from budget.spec.types import Spec

VERTICAL_MODES = {"free": "free inertial (unstable, time constant 9.5 min)",
                  "baro": "baro-inertial loop", "reference": "external height reference"}


def length(value: float) -> str:
    """A length [m] for a table: "1234 m", "12.3 m"."""
    return f"{significant(value)} m"


def mission_line(spec: Spec) -> str:
    """The mission in one line: duration, legs, start point, vertical channel."""
    mission = spec.mission
    start = mission.start
    latitude = math.degrees(start.latitude)
    longitude = math.degrees(start.longitude)
    where = (f"{abs(latitude):.4f}° {'N' if latitude >= 0 else 'S'}, "
             f"{abs(longitude):.4f}° {'E' if longitude >= 0 else 'W'}, "
             f"{significant(start.altitude, 4) if start.altitude else '0'} m")
    if mission.segments:
        speeds = sorted({round(s.speed, 1) for s in mission.segments})
        legs = (f"{len(mission.segments)} leg{'s' if len(mission.segments) > 1 else ''} at "
                + ", ".join(f"{significant(v)}" for v in speeds) + " m/s")
    else:
        legs = "stationary"
    vertical = VERTICAL_MODES.get(spec.vertical.mode, spec.vertical.mode)
    return f"{duration(mission.duration)}, {legs}, from {where}; vertical channel: {vertical}"


AID_NAMES = {"gnss": "GNSS", "odometer": "the odometer", "nhc": "the non-holonomic constraint",
             "zupt": "the zero-velocity updates", "heading": "the magnetometer"}
"""An aid kind (``budget.spec.types.AID_KINDS``) in a sentence: "without the odometer". The
"heading" kind is the heading fixes that are not GNSS's own, a magnetometer's."""

AID_SHORT = {"gnss": "GNSS", "odometer": "odometer", "nhc": "NHC", "zupt": "ZUPT",
             "heading": "magnetometer"}
"""An aid kind in a table cell."""


BODY_AXES = {"x": "forward", "y": "right", "z": "down"}
"""Where a strapdown IMU's axes point on the route (the IMU aligned with the vehicle)."""

MECHANISATION_LINES = {
    "platform": "platform mechanisation (sensors on the local-level platform: x east, y north, "
                "z up)",
    "strapdown": "strapdown mechanisation (sensors fixed to the body: x forward, y right, "
                 "z down)"}


def source_label(name: str, mechanisation: str) -> str:
    """A budget row's name; in strapdown a sensor row of a body axis says where it points:
    "gyro.scale_factor.z (body z: down)", "accel.misalignment.xz (forward senses down)"."""
    group, _, axis = (name.split(".") + ["", ""])[:3]
    if mechanisation != "strapdown" or group not in ("gyro", "accel") or not axis:
        return name
    if len(axis) == 2:
        return f"{name} ({BODY_AXES[axis[0]]} senses {BODY_AXES[axis[1]]})"
    return f"{name} (body {axis}: {BODY_AXES[axis]})"


def imu_line(spec: Spec) -> str:
    """The IMU in one line: its name, preset and the figures as written."""
    imu = spec.imu
    written: dict[str, list[str]] = {}
    for line in spec.inputs:
        if line.key.startswith("imu."):
            written.setdefault(line.key[4:].split("[")[0], []).append(line.written)
    figures = [f"{key} {values[0]}" if len(values) == 1 else f"{key} [{', '.join(values)}]"
               for key, values in written.items()]
    preset = f" (preset {imu.preset})" if imu.preset else ""
    cost = f"; cost {imu.cost}" if imu.cost else ""
    mechanisation = MECHANISATION_LINES.get(imu.mechanisation, imu.mechanisation)
    return f"{imu.name}{preset}: " + ", ".join(figures) + cost + f"; {mechanisation}"
