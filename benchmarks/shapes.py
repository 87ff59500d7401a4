"""Mission shapes of the propagation benchmarks: 4 h on a 1 s grid (72 h on 60 s for the
stationary one), every sensor term on every axis, a baro-inertial vertical channel.

``SHAPES`` maps each shape's name to its spec (TOML text), in table order; ``BENCHMARK`` is
the benchmark mission of ``bench_propagation.py`` (climb, cruise, turn, north-east leg,
descent); ``AIDED`` the benchmark mission flown by a strapdown IMU on 1 Hz GNSS fixes with two
outages; ``CAR`` a 1 h car drive with odometer and NHC at 10 Hz; ``LONG_LEG`` a day-long leg
on a 1 s grid, for the memory a long grid takes.
"""

from __future__ import annotations

SENSORS = """
[imu.gyro]
bias = "0.003 deg/h"
markov = { sigma = "0.004 deg/h", tau = "30 min" }
arw = "0.002 deg/sqrt(h)"
rate_random_walk = "0.0001 deg/h/sqrt(h)"
[imu.accel]
bias = "25 ug"
markov = { sigma = "10 ug", tau = "10 min" }
vrw = "20 ug/sqrt(Hz)"
[alignment]
tilt = "5 arcsec"
azimuth = "1 arcmin"
velocity = "0.02 m/s"
position = "5 m"
altitude = "10 m"
[vertical]
mode = "baro"
baro = { bias = "10 m", markov = { sigma = "3 m", tau = "20 min" } }
"""


def _segment(duration: str, speed: str, heading: float, **terms: str) -> str:
    extra = "".join(f'{key} = "{value}"\n' for key, value in terms.items())
    return (f'[[mission.segments]]\nduration = "{duration}"\nspeed = "{speed}"\n'
            f'heading = "{heading:g} deg"\n{extra}')


def _mission(title: str, duration: str, step: str, start: tuple[str, str, str],
             segments: list[str]) -> str:
    latitude, longitude, altitude = start
    return (f'title = "{title}"\n[mission]\nduration = "{duration}"\noutput_step = "{step}"\n'
            f'start = {{ latitude = "{latitude}", longitude = "{longitude}", '
            f'altitude = "{altitude}" }}\n' + "".join(segments) + SENSORS)


def _zigzag() -> list[str]:
    segments, heading = [], 45.0
    for _ in range(48):                      # 48 x (270 s straight + 30 s turn of 90 deg) = 4 h
        turn = 3.0 if heading == 45.0 else -3.0
        segments.append(_segment("270 s", "230 m/s", heading))
        segments.append(_segment("30 s", "230 m/s", heading, turn_rate=f"{turn:g} deg/s"))
        heading += 30.0 * turn
    return segments


def _holding() -> list[str]:
    segments, heading = [], 0.0
    for _ in range(80):                      # 80 x (120 s straight + 60 s turn of 180 deg) = 4 h
        segments.append(_segment("120 s", "180 m/s", heading))
        segments.append(_segment("60 s", "180 m/s", heading, turn_rate="3 deg/s"))
        heading = (heading + 180.0) % 360.0
    return segments


SHAPES = {
    "straight cruise": _mission(
        "Straight cruise due east", "4 h", "1 s", ("48 deg", "11 deg", "10 km"),
        [_segment("4 h", "230 m/s", 90.0)]),
    "climb, cruise, turn, north-east leg, descent": _mission(
        "Climb, cruise, turn, north-east leg, descent", "4 h", "1 s",
        ("48 deg", "11 deg", "500 m"),
        [_segment("20 min", "180 m/s", 90.0, climb_rate="8 m/s"),
         _segment("80 min", "230 m/s", 90.0),
         _segment("30 s", "230 m/s", 90.0, turn_rate="-1.5 deg/s"),
         _segment("7170 s", "230 m/s", 45.0),
         _segment("20 min", "230 m/s", 45.0, climb_rate="-7 m/s")]),
    "north leg, then south-west leg at 55 N": _mission(
        "North leg, then a long south-west leg", "4 h", "1 s", ("55 deg", "20 deg", "10 km"),
        [_segment("1 h", "230 m/s", 0.0),
         _segment("90 s", "230 m/s", 0.0, turn_rate="-1.5 deg/s"),
         _segment("10710 s", "230 m/s", 225.0)]),
    "zigzag, 90 deg turn every 5 min": _mission(
        "Zigzag of 90 deg turns every 5 min", "4 h", "1 s", ("50 deg", "10 deg", "8 km"),
        _zigzag()),
    "climbing spiral": _mission(
        "Climbing spiral", "4 h", "1 s", ("45 deg", "10 deg", "500 m"),
        [_segment("4 h", "120 m/s", 0.0, turn_rate="1 deg/s", climb_rate="1 m/s")]),
    "holding pattern at 65 N (80 laps, 3 deg/s turns)": _mission(
        "Holding pattern at 65 N", "4 h", "1 s", ("65 deg", "25 deg", "6 km"), _holding()),
    "72 h stationary at 60 N, 60 s grid": _mission(
        "Stationary 72 h at 60 N", "72 h", "60 s", ("60 deg", "30 deg", "100 m"), []),
}

BENCHMARK = SHAPES["climb, cruise, turn, north-east leg, descent"]

GNSS_FIXES = """
[aiding]
rate = "1 Hz"
position = "1.5 m"
velocity = "0.05 m/s"
position_markov = { sigma = "1 m", tau = "10 min" }
"""
"""1 Hz GNSS position and velocity fixes on every axis with a Markov position error."""


def outage(start: str, duration: str) -> str:
    """An [[aiding.outages]] table."""
    return f'[[aiding.outages]]\nstart = "{start}"\nduration = "{duration}"\n'


AIDED = (BENCHMARK.replace("[imu.gyro]", '[imu]\nmechanisation = "strapdown"\n[imu.gyro]')
         + GNSS_FIXES + outage("2 h", "10 min") + outage("3 h", "2 min"))
"""The benchmark mission, strapdown, on 1 Hz position and velocity fixes on every axis with a
Markov position error, losing GNSS for 10 min at 2 h and for 2 min at 3 h (13 680 fixes)."""


def _city_block() -> list[str]:
    segments, heading = [], 0.0
    for _ in range(30):                      # 30 x (110 s straight + 10 s right turn) = 1 h
        segments.append(_segment("110 s", "15 m/s", heading, attitude="level"))
        segments.append(_segment("10 s", "15 m/s", heading, turn_rate="9 deg/s", attitude="level"))
        heading = (heading + 90.0) % 360.0
    return segments


CAR = _mission("A 1 h car drive round city blocks", "1 h", "1 s", ("50 deg", "30 deg", "150 m"),
               _city_block()).replace(SENSORS, """
[imu]
preset = "industrial"
mechanisation = "strapdown"
[alignment]
tilt = "0.2 deg"
azimuth = "1 deg"
velocity = "0.1 m/s"
position = "3 m"
[vertical]
mode = "reference"
[aiding]
rate = "1 Hz"
position = "3 m"
velocity = "0.1 m/s"
lever_arm = ["0.5 m", "0 m", "-1.2 m"]
[aiding.odometer]
rate = "10 Hz"
sigma = "0.05 m/s"
scale_factor = "0.5 %"
[aiding.nhc]
rate = "10 Hz"
sigma = "0.1 m/s"
""") + outage("20 min", "2 min") + outage("40 min", "5 min")
"""A strapdown industrial MEMS IMU in a car, 1 h round city blocks: GNSS at 1 Hz with a lever
arm, odometer and NHC at 10 Hz (one update each tenth of a second), GNSS lost for 2 and 5 min
(36 000 fix instants)."""

LONG_LEG = _mission("A 24 h south-east leg", "24 h", "1 s", ("48 deg", "11 deg", "10 km"),
                    [_segment("24 h", "230 m/s", 100.0)])
"""24 h on a 1 s grid (86 401 outputs), the leg drifting south so that F varies: memory."""
