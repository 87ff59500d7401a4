"""Generated mission shapes: the piece rule keeps every state sigma within 1e-4 of solve_ivp.

Headings, turns (and long turns: spirals), climbs and descents, speed changes and speed
steps (jumps of the error state), latitudes up to 85 deg, 10 min to 4 h. The reference is
``propagate_ode`` (DOP853, rtol 1e-10) of the same model; both are compared at every output
time of a 20 s grid, so that outputs fall inside the pieces as well as at their ends (the
sources, which cut the pieces, are kept every 10 min only: most outputs inside a piece where F
varies are interpolated, ``budget.engine.hermite``). The
model keeps one source of each kind (bias, random walk, Markov, baro) to keep the reference
fast; the shapes, not the number of sources, are what the rule has to follow. A strapdown
IMU, whose F and G turn with the body, gets slow vehicles (5-80 m/s), orbits and turns in
place, 5-25 min, its white noises unequal per axis; its reference turns the noise too.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from budget.engine.analysis import build_model as build_any_model
from budget.engine.analysis import nominal_trajectory, propagate_model, time_grids
from budget.engine.covariance import propagate_ode
from budget.errors import SpecError
from budget.model.platform import build_model
from budget.spec.loader import load_spec

SENSORS = """
[imu.gyro]
bias = "0.003 deg/h"
arw = "0.002 deg/sqrt(h)"
[imu.accel]
bias = "25 ug"
markov = { sigma = "10 ug", tau = "10 min" }
[alignment]
tilt = "5 arcsec"
azimuth = "1 arcmin"
velocity = "0.02 m/s"
position = "5 m"
altitude = "10 m"
[vertical]
mode = "baro"
baro = { bias = "10 m" }
"""

STEP = 20.0
"""Output grid of the comparison [s]."""

SOURCE_STEP = 600.0
"""Grid of the per-source covariances [s]."""


PLATFORM_KINDS = ("straight", "turn", "climb", "speed")


@st.composite
def missions(draw, sensors=SENSORS, minutes=(10, 240), speeds=(60.0, 280.0),
             kinds=PLATFORM_KINDS):
    """TOML of a mission: 1-4 segments, ``minutes`` long, start latitude up to 85 deg, with
    the ``sensors`` section. Kinds of segment: straight, turn (up to 3 deg/s), climb, speed
    change, orbit (an exact 2.4, 3 or 6 deg/s, whose circles can line up with the stretches'
    samples) and hover (turning in place)."""
    duration = draw(st.integers(*minutes)) * 60
    count = draw(st.integers(1, 4))
    weights = draw(st.lists(st.floats(0.05, 1.0), min_size=count, max_size=count))
    lengths = np.diff(np.round(np.cumsum([0.0, *weights]) / sum(weights) * duration))
    lengths[-1] += duration - lengths.sum()
    segments = []
    for length in lengths:
        kind = draw(st.sampled_from(kinds))
        heading = draw(st.floats(0.0, 359.0))
        speed = draw(st.floats(*speeds))
        terms = ""
        if kind == "turn":
            terms = f'turn_rate = "{draw(st.floats(-3.0, 3.0)):.4f} deg/s"\n'
        elif kind == "climb":
            terms = f'climb_rate = "{draw(st.floats(-4.0, 8.0)):.4f} m/s"\n'
        elif kind == "speed":
            change = draw(st.floats(-min(50.0, 0.9 * speed), 50.0))
            terms = f'acceleration = "{change / length:.6f} m/s^2"\n'
        elif kind in ("orbit", "hover"):
            rate = draw(st.sampled_from([2.4, 3.0, 6.0, -2.4, -3.0, -6.0]))
            terms = f'turn_rate = "{rate:g} deg/s"\n'
            speed = 0.0 if kind == "hover" else speed
        segments.append(f'[[mission.segments]]\nduration = "{length:.0f} s"\n'
                        f'speed = "{speed:.3f} m/s"\nheading = "{heading:.3f} deg"\n{terms}')
    latitude = draw(st.floats(-85.0, 85.0))
    return (f'title = "generated"\n[mission]\nduration = "{duration} s"\n'
            f'output_step = "{STEP:g} s"\n'
            f'start = {{ latitude = "{latitude:.4f} deg", longitude = "20 deg", '
            f'altitude = "12 km" }}\n' + "".join(segments) + sensors)


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
@given(text=missions())
def test_every_sigma_follows_solve_ivp(tmp_path, text):
    error, pieces, _ = generated_error(tmp_path, text)
    assert error < 1e-4, f"{error:.2e} with {pieces} pieces"


def generated_error(tmp_path, text: str) -> tuple[float, int, bool]:
    """``sigma_error`` of the generated mission ``text`` (TOML) on the 20 s grid, with the
    sources every 10 min; also its number of pieces and whether its G varies. A mission the
    loader refuses (a path into the polar band, or below -2 km) is not an example."""
    path = tmp_path / "generated.toml"
    path.write_text(text)
    try:
        spec = load_spec(str(path))
        trajectory = nominal_trajectory(spec)
        model = build_any_model(spec, trajectory)
    except SpecError:
        assume(False)
    times = np.arange(0.0, spec.mission.duration + 0.5, STEP)
    result = propagate_model(model, times, np.union1d(times[::int(SOURCE_STEP / STEP)],
                                                      times[-1:]))
    return sigma_error(model, trajectory, result), len(result.pieces), model.varies_G


def sigma_error(model, trajectory, result) -> float:
    """The largest relative error of a state sigma of ``result`` at its output times after
    the first, against propagate_ode (DOP853, rtol 1e-10) of the model, whose noise G Qc G'
    turns with the body where a strapdown IMU's G varies."""
    def noise(at):
        G = model.G_series(at)
        return G @ model.Qc @ np.swapaxes(G, 1, 2)

    reference = propagate_ode(model.F_series,
                              noise if model.varies_G else model.G @ model.Qc @ model.G.T,
                              model.P0, result.times, rtol=1e-10,
                              atol=1e-30, breakpoints=trajectory.segment_times,
                              jumps=model.jumps)
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    got = np.sqrt(np.diagonal(result.P, axis1=1, axis2=2))[1:]
    reached = expected > 0
    return float(np.abs(got[reached] / expected[reached] - 1).max())



REVIEWED_TURNS = """\
[[mission.segments]]
duration = "583 s"
speed = "184.35 m/s"
heading = "163.1 deg"
climb_rate = "0.396 m/s"
acceleration = "-0.06242 m/s^2"
[[mission.segments]]
duration = "726 s"
speed = "247.33 m/s"
heading = "359.4 deg"
turn_rate = "1.649 deg/s"
[[mission.segments]]
duration = "193 s"
speed = "93.56 m/s"
heading = "305.8 deg"
turn_rate = "-0.981 deg/s"
[[mission.segments]]
duration = "898 s"
speed = "40.14 m/s"
heading = "207.3 deg"
acceleration = "0.02619 m/s^2"
"""

SHAPES = {          # name: (start latitude, duration, output step, segments)
    "spiral": ("45 deg", "40 min", "1 s",
               '[[mission.segments]]\nduration = "40 min"\nspeed = "120 m/s"\n'
               'heading = "0 deg"\nturn_rate = "1 deg/s"\nclimb_rate = "1 m/s"\n'),
    "fast turns at 80 N": ("80 deg", "40 min", "1 s",
                           '[[mission.segments]]\nduration = "20 min"\nspeed = "250 m/s"\n'
                           'heading = "10 deg"\nturn_rate = "3 deg/s"\n'
                           '[[mission.segments]]\nduration = "20 min"\nspeed = "250 m/s"\n'
                           'heading = "0 deg"\nturn_rate = "-0.5 deg/s"\n'),
    # without the probes' margin, a part between two probes reached 1.036 of its allowance
    # here (the probes 0.982)
    "turns, slowing, climbing at 14 N": ("13.61 deg", "2400 s", "2 s", REVIEWED_TURNS),
}


def test_parts_the_probes_let_through_meet_the_allowance(tmp_path, monkeypatch):
    # A long stretch far over its allowance is cut into parts predicted from probes of its
    # own parts; when every fourth part and the last pass the probe (with a margin) the parts
    # between are taken unjudged. Each piece ``propagate`` cuts (before the cuts at the share
    # times), judged afterwards one by one against the references of its stretch (the
    # stretches and references that call of ``constant_pieces`` used), meets it.
    import inspect

    from budget.engine import covariance, pieces

    judged_candidates: list[int] = []
    calls: list = []
    judge_pieces, cut_pieces = pieces.piece_errors, pieces.constant_pieces

    def counting(samples, lengths, references, with_inner=True):
        judged_candidates.append(len(lengths))
        return judge_pieces(samples, lengths, references, with_inner)

    def capturing(*args, **options):
        cut = cut_pieces(*args, **options)
        bound = inspect.signature(cut_pieces).bind(*args, **options)
        bound.apply_defaults()
        calls.append((bound.arguments, cut))
        return cut

    for name, (latitude, duration, step, segments) in SHAPES.items():
        path = tmp_path / "shape.toml"
        path.write_text(f'title = "{name}"\n[mission]\nduration = "{duration}"\n'
                        f'output_step = "{step}"\nstart = {{ latitude = "{latitude}", '
                        f'longitude = "10 deg", altitude = "12 km" }}\n{segments}{SENSORS}')
        spec = load_spec(str(path))
        model = build_model(spec, nominal_trajectory(spec))
        times, share_times, _ = time_grids(spec)
        judged_candidates.clear()
        calls.clear()
        monkeypatch.setattr(pieces, "piece_errors", counting)
        # mission_pieces, in the entry, is where the subdivision is called from
        monkeypatch.setattr(covariance, "constant_pieces", capturing)
        propagate_model(model, times, share_times)
        monkeypatch.setattr(pieces, "piece_errors", judge_pieces)
        monkeypatch.setattr(covariance, "constant_pieces", cut_pieces)
        (used, cut), = calls
        varying = [p for p in cut if p.samples is not None]
        if name == "spiral":
            assert sum(judged_candidates) < 0.6 * len(varying)     # many parts unjudged
        bounds = pieces.stretches(used["start"], used["end"], used["breakpoints"],
                                  used["max_piece"], used["grid"])
        references = used["references"](bounds)
        starts = np.array([p.start for p in varying])
        lengths = np.array([p.end - p.start for p in varying])
        stretch = np.searchsorted(bounds[:, 0], starts, side="right") - 1
        errors, _ = judge_pieces(np.array([p.samples for p in varying]), lengths,
                                 references[stretch], False)
        allowance = used["tolerance"] * lengths / pieces.HORIZON
        assert np.all(errors <= allowance), f"{name}: {np.max(errors / allowance):.3f}"


STRAPDOWN_SENSORS = """
[imu]
preset = "industrial"
mechanisation = "strapdown"
[imu.accel]
bias = "2 mg"
scale_factor = "0.1 %"
misalignment = "1 mrad"
[alignment]
tilt = "0.1 deg"
azimuth = "0.5 deg"
velocity = "0.05 m/s"
position = "1 m"
[vertical]
mode = "baro"
loop_time_constant = "30 s"
baro = { bias = "2 m" }
"""


GENERATED_STRAPDOWN = """
[imu]
mechanisation = "strapdown"
[imu.gyro]
bias = "1 deg/h"
arw = ["0.1 deg/sqrt(h)", "0.2 deg/sqrt(h)", "0.05 deg/sqrt(h)"]
scale_factor = "300 ppm"
misalignment = "0.5 mrad"
[imu.accel]
bias = "0.5 mg"
markov = { sigma = "0.1 mg", tau = "5 min" }
vrw = ["50 ug/sqrt(Hz)", "80 ug/sqrt(Hz)", "30 ug/sqrt(Hz)"]
scale_factor = "0.05 %"
misalignment = "1 mrad"
[alignment]
tilt = "0.05 deg"
azimuth = "0.3 deg"
velocity = "0.05 m/s"
position = "1 m"
altitude = "2 m"
[vertical]
mode = "baro"
loop_time_constant = "60 s"
baro = { bias = "5 m" }
"""


@pytest.mark.parametrize("duration, turn_rate, speed, sensors", [
    ("8 min", "3 deg/s", "60 m/s", SENSORS),          # a standard-rate orbit: 360 deg/2 min
    ("20 min", "2.4 deg/s", "30 m/s", SENSORS),
    ("8 min", "3 deg/s", "14 m/s", STRAPDOWN_SENSORS),
    # a slow orbit: long pieces while the body-axis noises turn (the pieces once took the
    # noise of G's mean at their Gauss points, which shrinks a turning noise: 7.7e-4 off)
    ("10 min", "2.4 deg/s", "15 m/s", GENERATED_STRAPDOWN),
])
def test_orbits_follow_solve_ivp(tmp_path, duration, turn_rate,
                                                            speed, sensors):
    # Orbits, where F and a strapdown IMU's G turn for minutes. A stretch's five samples lie
    # a quarter of it apart. Where the vehicle turns a whole
    # number of circles in each quarter (8 min at 3 deg/s is one stretch of 480 s, 360 deg per
    # 120 s), F is the same at all five: the stretch was taken as one piece of constant F and
    # the sigmas came out up to 2.5 times off. Turns are now cut into stretches of at most
    # 180 deg.
    path = tmp_path / "orbit.toml"
    path.write_text(f'title = "orbit"\n[mission]\nduration = "{duration}"\n'
                    f'output_step = "10 s"\nstart = {{ latitude = "45 deg", '
                    f'longitude = "10 deg", altitude = "500 m" }}\n[[mission.segments]]\n'
                    f'duration = "{duration}"\nspeed = "{speed}"\nheading = "0 deg"\n'
                    f'turn_rate = "{turn_rate}"\n{sensors}')
    spec = load_spec(str(path))
    trajectory = nominal_trajectory(spec)
    model = build_any_model(spec, trajectory)
    times = np.arange(0.0, spec.mission.duration + 0.5, 10.0)
    result = propagate_model(model, times, np.union1d(times[::60], times[-1:]))
    error = sigma_error(model, trajectory, result)
    assert error < 1e-4, f"{error:.2e} with {len(result.pieces)} pieces"




WHITE_NOISES_STRAPDOWN = """
[imu]
mechanisation = "strapdown"
[imu.gyro]
arw = ["0.3 deg/sqrt(h)", "0.1 deg/sqrt(h)", "0.2 deg/sqrt(h)"]
[imu.accel]
vrw = ["100 ug/sqrt(Hz)", "30 ug/sqrt(Hz)", "60 ug/sqrt(Hz)"]
[alignment]
tilt = "0.05 deg"
azimuth = "0.3 deg"
velocity = "0.05 m/s"
position = "1 m"
[vertical]
mode = "reference"
"""
"""A strapdown IMU with white noises alone, unequal per body axis: F does not depend on the
heading, so only the noise tells a piece that the body turns."""


def test_turn_in_place_with_white_noises_alone_follows_solve_ivp(tmp_path):
    # 10 min of hover yaw at 0.5 deg/s. The pieces were judged by F alone, which does not
    # turn here, and took the noise as constant: 6.7e-3 off in the total (6.3e-2 with the
    # sources every 10 min, whose times cut the pieces). The noise's own error is judged
    # now, and the steps take G at every node of their quadrature: within 1e-8.
    path = tmp_path / "hover.toml"
    path.write_text('title = "hover"\n[mission]\nduration = "10 min"\noutput_step = "10 s"\n'
                    'start = { latitude = "45 deg", longitude = "10 deg", altitude = "500 m" }\n'
                    '[[mission.segments]]\nduration = "10 min"\nspeed = "0 m/s"\n'
                    'heading = "0 deg"\nturn_rate = "0.5 deg/s"\n' + WHITE_NOISES_STRAPDOWN)
    spec = load_spec(str(path))
    trajectory = nominal_trajectory(spec)
    model = build_any_model(spec, trajectory)
    times = np.arange(0.0, spec.mission.duration + 0.5, 10.0)
    result = propagate_model(model, times, times[::6])
    assert sigma_error(model, trajectory, result) < 1e-6
    for index, source in enumerate(model.sources):
        qc = np.diag(np.asarray(source.qc, dtype=float))
        if not qc.any():
            continue

        def noise(at, qc=qc):
            G = model.G_series(at)
            return G @ qc @ np.swapaxes(G, 1, 2)

        reference = propagate_ode(model.F_series, noise, np.zeros_like(model.P0),
                                  result.source_times, rtol=1e-10, atol=1e-30)
        expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
        got = np.sqrt(np.clip(np.diagonal(result.source_P[1:, index], axis1=1, axis2=2),
                              0.0, None))
        reached = expected > 1e-6 * expected.max(axis=0, keepdims=True)
        if not reached.any():                 # the vertical axis's noise, in reference mode
            assert not got.any()
            continue
        error = np.abs(got[reached] / expected[reached] - 1).max()
        assert error < 1e-6, f"{source.name}: {error:.2e}"


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
@given(text=missions(GENERATED_STRAPDOWN, (5, 25), (5.0, 80.0),
                     (*PLATFORM_KINDS, "orbit", "hover")))
def test_every_strapdown_sigma_follows_solve_ivp(tmp_path, text):
    # Slow vehicles, orbits and turns in place, with scale factors, misalignments and white
    # noises unequal per body axis: F and G turn with the body.
    error, pieces, varies_G = generated_error(tmp_path, text)
    assert varies_G
    assert error < 1e-4, f"{error:.2e} with {pieces} pieces"
