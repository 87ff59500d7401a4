"""The aids beyond GNSS against equivalences, closed forms and physical expectations.

- At rest, level, on heading 0 (90), the odometer reads the north (east) velocity and the NHC
  the east (south) and the down velocity: GNSS position fixes with an odometer and an NHC give
  the covariance of GNSS position and velocity fixes with those sigmas on those axes. GNSS
  velocity cannot come without GNSS position in a spec, hence the position fixes on both
  sides.
- ZUPT at rest is a GNSS velocity fix of the same sigma (platform and strapdown).
- Heading fixes at rest, with a gyro whose vertical errors are negligible, make the azimuth a
  random constant observed N times: 1 / sigma² = 1 / sigma0² + N / s²; with a vertical angle
  random walk q, the prior before each fix settles where the scalar discrete Riccati equation
  puts it, p = (Q + sqrt(Q² + 4 Q s²)) / 2 with Q = q / rate.
- An industrial MEMS IMU in a car through a 60 s GNSS outage: an odometer and an NHC cut the
  along- and cross-track position sigmas at the outage's end by more than 3.
- A lever arm makes heading observable where nothing else does: a vehicle turning on the
  spot (no acceleration) with position fixes only.
- Every new source adds up: the budgets' per-source covariances sum to the filter's total.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_aids_filter import ALIGNMENT, START, aided_run, car

from budget.engine.analysis import analyse
from budget.engine.metrics import output_covariance
from budget.spec.loader import parse_spec

QUIET_GYRO = {"bias": "0.001 deg/h", "arw": "0.0001 deg/sqrt(h)"}
"""A gyro whose errors do not move the azimuth in minutes (against fixes of 0.5 deg)."""

SENSORS = {"gyro": {"bias": "10 deg/h", "arw": "0.2 deg/sqrt(h)"},
           "accel": {"bias": "1 mg", "vrw": "100 ug/sqrt(Hz)"}}


def at_rest(mechanisation: str, aiding: dict, heading: str = "0 deg", duration: str = "60 s",
            sensors: dict = SENSORS, azimuth: str = "1 deg"):
    """A stationary spec (no segments), on ``heading`` when strapdown."""
    start = dict(START, heading=heading) if mechanisation == "strapdown" else START
    document = {"mission": {"duration": duration, "output_step": "1 s", "start": start},
                "imu": {"mechanisation": mechanisation, **sensors},
                "alignment": dict(ALIGNMENT, azimuth=azimuth), "aiding": aiding}
    return parse_spec(document, "inline.toml")


def same_covariance(first, second) -> float:
    """The largest difference of two specs' state covariances at every output time, each
    entry relative to sqrt(P_ii P_jj) of the first (their states must be the same)."""
    _, one, a = aided_run(first)
    _, two, b = aided_run(second)
    assert a.model.states == b.model.states
    assert len(a.fixes) == len(b.fixes) > 10
    d = np.sqrt(np.clip(np.diagonal(one.P, axis1=1, axis2=2), 1e-300, None))
    return float((np.abs(one.P - two.P) / (d[:, :, None] * d[:, None, :])).max())


@pytest.mark.parametrize("heading, velocity", [
    ("0 deg", ["0.1 m/s", "0.03 m/s", "0.2 m/s"]),     # east = NHC y, north = odometer
    ("90 deg", ["0.03 m/s", "0.1 m/s", "0.2 m/s"]),    # east = odometer, south = NHC y
])
def test_odometer_and_nhc_at_rest_are_velocity_fixes_on_the_body_axes(heading, velocity):
    """Odometer 0.03 m/s and NHC (0.1, 0.2) m/s at 2 Hz against GNSS velocity fixes of those
    sigmas on the body axes' north/east/up counterparts, both beside 2 Hz position fixes:
    the same covariance to 1e-9."""
    position = {"rate": "2 Hz", "position": "1.5 m"}
    gnss = at_rest("strapdown", {**position, "velocity": velocity}, heading)
    body = at_rest("strapdown", {**position, "odometer": {"rate": "2 Hz", "sigma": "0.03 m/s"},
                                 "nhc": {"rate": "2 Hz", "sigma": ["0.1 m/s", "0.2 m/s"]}},
                   heading)
    difference = same_covariance(gnss, body)
    assert difference < 1e-9, f"{difference:.2e}"


@pytest.mark.parametrize("mechanisation", ["platform", "strapdown"])
def test_zupt_at_rest_is_a_velocity_fix_of_the_same_sigma(mechanisation):
    """ZUPT (0.01, 0.02, 0.03) m/s at 1 Hz against GNSS velocity fixes of those sigmas, both
    beside 1 Hz position fixes: the same covariance to 1e-9. A standstill's first instant (t =
    0) is on its boundary and takes no ZUPT, so an outage removes GNSS there in both."""
    sigma = ["0.01 m/s", "0.02 m/s", "0.03 m/s"]
    gnss = {"rate": "1 Hz", "position": "1.5 m",
            "outages": [{"start": "0 s", "duration": "0.5 s"}]}
    velocity = at_rest(mechanisation, {**gnss, "velocity": sigma})
    zupt = at_rest(mechanisation, {**gnss, "zupt": {"rate": "1 Hz", "sigma": sigma}})
    difference = same_covariance(velocity, zupt)
    assert difference < 1e-9, f"{difference:.2e}"


def heading_sigma(spec) -> tuple[np.ndarray, np.ndarray]:
    """Output times [s] and the sigma of the heading error [rad] (a strapdown body's Euler
    heading, a platform's azimuth)."""
    results = analyse(spec, aid_values=False).results
    key = "heading_rad" if results["mechanisation"] == "strapdown" else "azimuth_rad"
    return np.asarray(results["times_s"]), np.asarray(results["sigma"][key])


@pytest.mark.parametrize("mechanisation", ["platform", "strapdown"])
def test_heading_fixes_observe_a_constant_azimuth_as_n_measurements(mechanisation):
    """Heading fixes of 0.5 deg at 1 Hz on an azimuth known to 2 deg, a quiet gyro: after N
    fixes (output at t = N, just before the next) sigma = (1/sigma0² + N/s²)^-1/2, to 1e-4
    (measured 3.7e-6 at N = 59: the earth rate's coupling of tilt into azimuth)."""
    spec = at_rest(mechanisation, {"heading": {"rate": "1 Hz", "sigma": "0.5 deg"}},
                   sensors={"gyro": QUIET_GYRO, "accel": {"bias": "10 ug"}}, azimuth="2 deg")
    times, sigma = heading_sigma(spec)
    N = np.array([0, 1, 5, 30, 59])
    expected = (1 / np.radians(2.0) ** 2 + N / np.radians(0.5) ** 2) ** -0.5
    got = sigma[np.searchsorted(times, N)]
    error = np.abs(got / expected - 1).max()
    assert error < 1e-4, f"{error:.2e}: {got} against {expected}"


@pytest.mark.parametrize("mechanisation", ["platform", "strapdown"])
def test_heading_fixes_on_a_random_walk_settle_at_the_riccati_steady_state(mechanisation):
    """A vertical gyro ARW of 1 deg/sqrt(h) (the level axes quiet) and heading fixes of
    0.5 deg at 2 Hz: the prior sigma before a fix settles at sqrt(p), p = (Q + sqrt(Q² +
    4 Q s²)) / 2, Q = ARW² / rate (1.348e-3 rad; the continuous sqrt(q s² / rate) is 2 %
    lower); held from 2 to 5 min to 2e-4 (measured 6.8e-5 at most, growing slowly as the
    unaided tilts feed the azimuth through the earth rate)."""
    arw = ["0.0001 deg/sqrt(h)", "0.0001 deg/sqrt(h)", "1 deg/sqrt(h)"]
    spec = at_rest(mechanisation, {"heading": {"rate": "2 Hz", "sigma": "0.5 deg"}},
                   duration="5 min", sensors={"gyro": {"bias": "0.001 deg/h", "arw": arw},
                                              "accel": {"bias": "10 ug"}})
    times, sigma = heading_sigma(spec)
    Q, s2 = np.radians(1.0 / 60.0) ** 2 / 2.0, np.radians(0.5) ** 2
    steady = np.sqrt((Q + np.sqrt(Q * Q + 4 * Q * s2)) / 2)
    settled = sigma[(times >= 120.0) & (times < 300.0)]
    error = np.abs(settled / steady - 1).max()
    assert error < 2e-4, f"{error:.2e}"


INDUSTRIAL = {"preset": "industrial", "mechanisation": "strapdown"}

TRACK = np.radians(130.0)
"""The car's heading through the outage."""


def track_sigmas(spec, t: float) -> tuple[float, float]:
    """Along- and cross-track position sigmas [m] at time t, the north/east covariance turned
    onto the heading TRACK."""
    times, result, aided = aided_run(spec)
    k = int(np.argmin(np.abs(times - t)))
    Y = output_covariance(aided.model.C_series(times[k:k + 1]), result.P[k:k + 1])[0, :2, :2]
    along = np.array([np.cos(TRACK), np.sin(TRACK)])          # (north, east)
    cross = np.array([-np.sin(TRACK), np.cos(TRACK)])
    return float(np.sqrt(along @ Y @ along)), float(np.sqrt(cross @ Y @ cross))


def test_odometer_and_nhc_cut_the_drift_of_an_industrial_imu_in_an_outage():
    """An industrial MEMS IMU in a car at 15 m/s (a 90 deg turn, then straight on 130 deg),
    GNSS lost for 60 s: with a 10 Hz odometer (0.3 % scale factor) and NHC, the along- and
    cross-track sigmas at the outage's end are more than 3 times smaller than with GNSS
    alone (measured 4.42 -> 0.41 m along, 4.20 -> 0.62 m cross: 10.9 and 6.8)."""
    segments = [{"duration": "60 s", "speed": "15 m/s", "heading": "40 deg"},
                {"duration": "10 s", "speed": "15 m/s", "heading": "40 deg",
                 "turn_rate": "9 deg/s"},
                {"duration": "110 s", "speed": "15 m/s", "heading": "130 deg"}]
    gnss = {"rate": "1 Hz", "position": ["1.5 m", "1.5 m", "3 m"], "velocity": "0.05 m/s",
            "outages": [{"start": "100 s", "duration": "60 s"}]}
    alone = track_sigmas(car(segments, gnss, INDUSTRIAL), 160.0)
    body = {"odometer": {"rate": "10 Hz", "sigma": "0.05 m/s", "scale_factor": "0.3 %"},
            "nhc": {"rate": "10 Hz", "sigma": "0.1 m/s"}}
    aided = track_sigmas(car(segments, {**gnss, **body}, INDUSTRIAL), 160.0)
    ratios = np.array(alone) / np.array(aided)
    assert alone[0] > 2.0 and alone[1] > 2.0, alone        # the outage does drift
    assert (ratios > 3.0).all(), f"along, cross: {alone} -> {aided}"


def test_a_lever_arm_makes_heading_observable_turning_on_the_spot():
    """An industrial MEMS IMU on a vehicle that turns a full circle on the spot in 20 s, with
    2 cm position fixes only: without an arm nothing shows the heading (no acceleration; it
    stays above 0.98 of its 1 deg: 0.993), with the antenna 2 m forward and 1 m up the heading
    sigma at the turn's end is more than 2 times smaller (measured 0.994 -> 0.378 deg: 2.6).
    In a car turning at speed, the acceleration already shows the heading and a 1.5 m arm
    adds less than 1 % at 1.5 m fixes."""
    segments = [{"duration": "20 s", "speed": "0 m/s", "heading": "0 deg"},
                {"duration": "20 s", "speed": "0 m/s", "heading": "0 deg",
                 "turn_rate": "18 deg/s"},
                {"duration": "20 s", "speed": "0 m/s", "heading": "0 deg"}]
    fixes = {"rate": "1 Hz", "position": "2 cm"}
    times, plain = heading_sigma(car(segments, fixes, INDUSTRIAL))
    _, armed = heading_sigma(car(segments, {**fixes, "lever_arm": ["2 m", "0 m", "-1 m"]},
                                 INDUSTRIAL))
    end = int(np.searchsorted(times, 40.0))
    assert plain[end] > 0.98 * np.radians(1.0), np.degrees(plain[end])
    assert plain[end] / armed[end] > 2.0, np.degrees([plain[end], armed[end]])


EVERY_AID = {"rate": "1 Hz", "position": "1.5 m", "velocity": "0.05 m/s",
             "lever_arm": ["1.2 m", "0.3 m", "-1.5 m"], "lever_arm_uncertainty": "5 cm",
             "odometer": {"rate": "5 Hz", "sigma": "0.05 m/s", "scale_factor": "0.5 %"},
             "nhc": {"rate": "5 Hz", "sigma": ["0.1 m/s", "0.2 m/s"]},
             "zupt": {"rate": "2 Hz", "sigma": "0.01 m/s"},
             "heading": {"source": "magnetometer", "rate": "1 Hz", "sigma": "1 deg",
                         "markov": {"sigma": "2 deg", "tau": "2 min"}},
             "outages": [{"start": "20 s", "duration": "40 s"}]}

NEW_SOURCES = ("gnss.lever_arm.x", "gnss.lever_arm.y", "gnss.lever_arm.z", "odometer.noise",
               "odometer.scale_factor", "nhc.noise.y", "nhc.noise.z", "zupt.noise.east",
               "zupt.noise.north", "zupt.noise.up", "heading.noise", "heading.markov")


def test_the_budgets_of_every_new_source_add_up_to_the_filters_total():
    """A car with every aid (GNSS lost from 20 to 60 s) that turns, brakes, stands 20 s and
    drives off: at each budget time (a requirement in the stop, the outage's end, the
    mission's end) the sources' north, east and up variances sum to the filter's own (the
    squared sigmas of its total P), relative 1e-9, and every new source has a part."""
    segments = [{"duration": "15 s", "speed": "10 m/s", "heading": "0 deg",
                 "turn_rate": "6 deg/s"},
                {"duration": "10 s", "speed": "10 m/s", "heading": "90 deg",
                 "acceleration": "-1 m/s^2"},
                {"duration": "20 s", "speed": "0 m/s", "heading": "90 deg"},
                {"duration": "10 s", "speed": "0 m/s", "heading": "90 deg",
                 "acceleration": "1 m/s^2"},
                {"duration": "15 s", "speed": "10 m/s", "heading": "90 deg"}]
    requirement = [{"metric": "drms", "at": "40 s", "limit": "1 km"}]
    spec = car(segments, EVERY_AID, requirements=requirement)
    results = analyse(spec, aid_values=False).results
    times = np.asarray(results["times_s"])
    assert [b["at_s"] for b in results["budgets"]] == [40.0, 60.0, 70.0]
    for budget in results["budgets"]:
        k = int(np.argmin(np.abs(times - budget["at_s"])))
        sources = {s["name"]: s for s in budget["sources"]}
        for axis in ("north", "east", "up"):
            total = results["sigma"][f"{axis}_m"][k] ** 2
            parts = sum(s[f"{axis}_var_m2"] for s in sources.values())
            assert abs(parts / total - 1) < 1e-9, (budget["at_s"], axis, parts, total)
        for name in NEW_SOURCES:
            part = sum(sources[name][f"{a}_var_m2"] for a in ("north", "east", "up"))
            assert part > 1e-12 * budget["total"]["north_var_m2"], (budget["at_s"], name)
