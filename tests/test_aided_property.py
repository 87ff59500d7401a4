"""Generated aided missions: the filter keeps every state sigma within 1e-4 of a Kalman loop.

The missions of ``test_propagation_property`` (turns, orbits, turns in place, climbs, speed
changes and steps, latitudes up to 85 deg), 1 to 2 min long, with GNSS fixes at 0.2 to
1 Hz, outputs every 0.3 to 2.5 s and, in some, an outage: fixes and outputs fall inside the
pieces as well as at their ends. The reference is the Kalman loop of ``test_aided_turns``,
which shares nothing with the product's steps: ``solve_ivp`` between events, F and G from the
model at each time, Joseph updates with the textbook gain. It is compared at about 40 of the
outputs, and stops at every fix.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from test_aided_turns import kalman_loop
from test_propagation_property import GENERATED_STRAPDOWN, PLATFORM_KINDS, SENSORS, missions

from budget.engine.analysis import build_model, nominal_trajectory, propagate_aided, time_grids
from budget.errors import SpecError
from budget.model.aiding import measurements
from budget.spec.loader import load_spec

COMPARED = 40
"""About how many output times are compared with the Kalman loop [-]."""


@st.composite
def aided(draw, sensors: str, speeds: tuple[float, float], kinds: tuple[str, ...]) -> str:
    """TOML of a generated mission with an [aiding] section and a fine output grid."""
    text = draw(missions(sensors, (1, 2), speeds, kinds))
    step = draw(st.sampled_from(["0.3", "0.5", "1", "2.5"]))
    text = text.replace('output_step = "20 s"', f'output_step = "{step} s"')
    rate = draw(st.sampled_from(["0.2", "0.5", "0.7", "1"]))
    aiding = (f'[aiding]\nrate = "{rate} Hz"\nposition = "{draw(st.floats(0.5, 5.0)):.3f} m"\n')
    if draw(st.booleans()):
        aiding += f'velocity = "{draw(st.floats(0.02, 0.3)):.3f} m/s"\n'
    if draw(st.booleans()):
        aiding += (f'outages = [{{ start = "{draw(st.integers(5, 40))} s", '
                   f'duration = "{draw(st.integers(5, 40))} s" }}]\n')
    return text + aiding


def aided_error(tmp_path, text: str) -> float:
    """The largest relative error of a state sigma of the aided filter at the compared
    outputs after the first, against the Kalman loop; a spec the loader refuses is not an
    example."""
    path = tmp_path / "aided.toml"
    path.write_text(text)
    try:
        spec = load_spec(str(path))
        trajectory = nominal_trajectory(spec)
        gnss = measurements(build_model(spec, trajectory), spec.aiding)
    except SpecError:
        assume(False)
    times, share_times, _ = time_grids(spec)
    result = propagate_aided(gnss, times, share_times)
    chosen = np.unique(np.r_[np.arange(0, len(times), max(1, len(times) // COMPARED)),
                             len(times) - 1])
    reference = kalman_loop(gnss, times[chosen], gnss.fixes,
                            np.asarray(trajectory.segment_times))
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    got = np.sqrt(np.clip(np.diagonal(result.P[chosen], axis1=1, axis2=2), 0.0, None))[1:]
    reached = expected > 1e-9 * expected.max(axis=0, keepdims=True)
    return float(np.abs(got[reached] / expected[reached] - 1).max())


SETTINGS = settings(max_examples=5, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                           HealthCheck.function_scoped_fixture])


TURN_AFTER_SPEED_STEP = (
    'title = "generated"\n[mission]\nduration = "120 s"\noutput_step = "0.3 s"\n'
    'start = { latitude = "71.0331 deg", longitude = "20 deg", altitude = "12 km" }\n'
    '[[mission.segments]]\nduration = "46 s"\nspeed = "13.960 m/s"\nheading = "0 deg"\n'
    '[[mission.segments]]\nduration = "9 s"\nspeed = "44.738 m/s"\nheading = "0 deg"\n'
    'turn_rate = "-1.8592 deg/s"\n'
    '[[mission.segments]]\nduration = "65 s"\nspeed = "54.493 m/s"\n'
    'heading = "188.924 deg"\nturn_rate = "1.0000 deg/s"\n' + GENERATED_STRAPDOWN
    + '[aiding]\nrate = "0.7 Hz"\nposition = "1.100 m"\n')
"""A generated example judged against the unaided covariance once: 1.8e-4 off."""


@SETTINGS
@given(text=aided(GENERATED_STRAPDOWN, (5.0, 60.0), (*PLATFORM_KINDS, "orbit", "hover")))
@example(text=TURN_AFTER_SPEED_STEP)
def test_every_aided_strapdown_sigma_follows_a_kalman_loop(tmp_path, text):
    error = aided_error(tmp_path, text)
    assert error < 1e-4, f"{error:.2e}"


@SETTINGS
@given(text=aided(SENSORS, (60.0, 280.0), (*PLATFORM_KINDS, "orbit")))
def test_every_aided_platform_sigma_follows_a_kalman_loop(tmp_path, text):
    error = aided_error(tmp_path, text)
    assert error < 1e-4, f"{error:.2e}"
