"""Nominal trajectory: kinematics of the segments, block 1 solved for the specific force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from budget.physics.earth import WGS84, gravity, radii
from budget.physics.navigation import position_rate, velocity_rate
from budget.physics.trajectory import build_trajectory
from budget.spec.types import Mission, Segment, StartPoint

DEG = math.pi / 180


def mission(segments, latitude=50.0, altitude=0.0, duration=None):
    duration = duration or sum(s.duration for s in segments) or 3600.0
    return Mission(duration, 10.0, StartPoint(latitude * DEG, 36.25 * DEG, altitude),
                   tuple(segments))


def test_stationary_feels_gravity_only():
    trajectory = build_trajectory(mission((), 50.0, 150.0))
    for t in (0.0, 1234.5, 3600.0):
        nominal = trajectory.at(t)
        np.testing.assert_array_equal(nominal.velocity, np.zeros(3))
        np.testing.assert_allclose(nominal.specific_force, [0, 0, gravity(50 * DEG, 150.0)],
                                   rtol=1e-15)
        assert nominal.latitude == 50 * DEG and nominal.longitude == 36.25 * DEG
    assert trajectory.constant_stretches == ((0.0, 3600.0),)
    assert trajectory.is_constant_between(0.0, 3600.0)


def test_constant_heading_east_is_a_rhumb_line():
    trajectory = build_trajectory(mission([Segment(3600.0, 250.0, 90 * DEG)], 45.0, 10000.0))
    end = trajectory.at(3600.0)
    assert end.latitude == pytest.approx(45 * DEG, abs=1e-15)
    _, prime = radii(45 * DEG, 10000.0)
    assert end.longitude - 36.25 * DEG == pytest.approx(250.0 * 3600 / (prime * math.cos(45 * DEG)),
                                                        rel=1e-12)
    assert trajectory.is_constant_between(100.0, 3000.0)


def test_north_flight_covers_the_meridian_arc():
    """Distance flown = integral of the meridian radius Q(B) dB (independent quadrature)."""
    trajectory = build_trajectory(mission([Segment(1800.0, 100.0, 0.0)], 80.0))
    end = trajectory.at(1800.0)
    arc, _ = quad(lambda b: radii(b, 0.0)[0], 80 * DEG, end.latitude, epsabs=1e-9)
    assert arc == pytest.approx(100.0 * 1800.0, abs=1e-4)
    assert not trajectory.is_constant_between(0.0, 10.0)


def test_specific_force_satisfies_block_1():
    """The trajectory's specific force put into eq. (1) gives back the velocity's rate,
    taken here by central differences of the velocity (a second method)."""
    segments = [Segment(600.0, 200.0, 45 * DEG, climb_rate=5.0, turn_rate=0.5 * DEG,
                        acceleration=0.3)]
    trajectory = build_trajectory(mission(segments, 60.0, 1000.0))
    for t in (10.0, 333.3, 590.0):
        n = trajectory.at(t)
        rate = (trajectory.at(t + 1e-3).velocity - trajectory.at(t - 1e-3).velocity) / 2e-3
        np.testing.assert_allclose(velocity_rate(n.velocity, n.specific_force, n.latitude,
                                                 n.altitude), rate, atol=1e-7)
        assert math.hypot(*n.velocity[:2]) == pytest.approx(200.0 + 0.3 * t, rel=1e-14)
        assert n.altitude == pytest.approx(1000.0 + 5.0 * t, rel=1e-14)


def test_turn_rate_positive_is_clockwise():
    trajectory = build_trajectory(mission([Segment(90.0, 100.0, 0.0, turn_rate=1 * DEG)]))
    np.testing.assert_allclose(trajectory.at(90.0).velocity, [100.0, 0.0, 0.0], atol=1e-12)


def test_between_nodes_matches_a_finer_grid():
    segments = [Segment(600.0, 230.0, 30 * DEG, turn_rate=0.2 * DEG),
                Segment(600.0, 230.0, 150 * DEG, climb_rate=-3.0)]
    coarse = build_trajectory(mission(segments, 50.0, 5000.0), step=10.0)
    fine = build_trajectory(mission(segments, 50.0, 5000.0), step=1.0)
    times = np.linspace(0.0, 1200.0, 97) + 0.37
    times[-1] = 1200.0
    a, b = coarse.sample(times), fine.sample(times)
    radius = WGS84.a
    assert np.abs(a.latitude - b.latitude).max() * radius < 1e-3       # [m]
    assert np.abs(a.longitude - b.longitude).max() * radius < 1e-3
    # the grid nodes follow eq. (2) exactly (slopes used by the interpolation)
    slope = (fine.at(700.5).latitude - fine.at(699.5).latitude)
    n = fine.at(700.0)
    assert slope == pytest.approx(position_rate(n.velocity, n.latitude, n.altitude)[0], rel=1e-8)


def test_segment_boundaries_and_constant_stretches():
    segments = [Segment(100.0, 0.0, 0.0), Segment(200.0, 250.0, 90 * DEG),
                Segment(100.0, 250.0, 90 * DEG), Segment(100.0, 250.0, 0.0)]
    trajectory = build_trajectory(mission(segments))
    np.testing.assert_array_equal(trajectory.segment_times, [0, 100, 300, 400, 500])
    assert trajectory.constant_stretches == ((0.0, 100.0), (100.0, 400.0))
    assert trajectory.at(100.0).velocity[0] == pytest.approx(250.0)   # later segment applies
    assert not trajectory.is_constant_between(50.0, 150.0)
    assert not trajectory.is_constant_between(350.0, 450.0)
    assert set(trajectory.segment_times) <= set(trajectory.times)


@pytest.mark.parametrize("segments, latitude, step", [
    ([Segment(1200.0, 120.0, 10 * DEG, climb_rate=1.0, turn_rate=1 * DEG)], 45.0, 1.0),
    ([Segment(300.0, 300.0, 200 * DEG, climb_rate=-20.0, turn_rate=-12 * DEG,
              acceleration=-0.5)], 84.0, 10.0),
    ([Segment(270.0, 230.0, 45 * DEG), Segment(30.0, 230.0, 45 * DEG, turn_rate=3 * DEG),
      Segment(500.0, 80.0, 135 * DEG, acceleration=0.2)], -70.0, 1.0),
    ([Segment(10800.0, 230.0, 225 * DEG, climb_rate=2.0)], 55.0, 1.0),
    ([Segment(86400.0, 12.0, 20 * DEG), Segment(3600.0, 280.0, 5 * DEG)], 60.0, 60.0),
])
def test_turning_legs_follow_eq_2_integrated_independently(segments, latitude, step):
    """Turns and straight legs of any length are integrated by collocation: at every node the
    position agrees with eq. (2) integrated at rtol 1e-13 by solve_ivp, leg by leg from the
    leg's own start (within 2e-12 rad, about 1e-5 m)."""
    from scipy.integrate import solve_ivp

    flight = mission(segments, latitude, 2000.0)
    trajectory = build_trajectory(flight, step=step)
    position = [flight.start.latitude, flight.start.longitude]
    for leg, (t0, t1) in enumerate(zip(trajectory.segment_times[:-1],
                                       trajectory.segment_times[1:])):
        nodes = trajectory.times[(trajectory.times >= t0) & (trajectory.times <= t1)]
        legs = np.full(1, leg)

        def rate(t, y, legs=legs, leg=leg, t0=t0):
            velocity = trajectory.leg_velocity(legs, np.array([t]))[0]
            altitude = trajectory.segment_altitudes[leg] + segments[leg].climb_rate * (t - t0)
            return position_rate(velocity, y[0], altitude)[:2]

        reference = solve_ivp(rate, (t0, t1), position, method="DOP853", t_eval=nodes,
                              rtol=1e-13, atol=1e-16)
        inside = np.isin(trajectory.times, nodes)
        assert np.abs(trajectory.latitude[inside] - reference.y[0]).max() < 2e-12
        assert np.abs(trajectory.longitude[inside] - reference.y[1]).max() < 2e-12
        position = [trajectory.latitude[inside][-1], trajectory.longitude[inside][-1]]


def test_a_long_leg_due_east_follows_its_closed_form_without_rounding_drift():
    """Due east at a constant altitude the longitude grows at v / (N cos B), a closed form.
    Its collocation sums 49 000 intervals of increments: summed one after the other their
    rounding grew with the square of the leg's length (2e-11 rad over 14 h at 85 N);
    summed in blocks it stays near the last place of the longitude."""
    flight = mission([Segment(49_000.0, 250.0, 90 * DEG)], 85.0)      # collocated: 49 001 nodes
    trajectory = build_trajectory(flight, step=1.0)
    prime = radii(flight.start.latitude, 0.0)[1]
    exact = flight.start.longitude + 250.0 * trajectory.times / (prime * math.cos(
        flight.start.latitude))
    assert np.abs(trajectory.longitude - exact).max() < 1e-12
    assert np.abs(trajectory.latitude - flight.start.latitude).max() < 1e-15


def test_breakpoints_cut_turns_into_equal_parts_of_at_most_the_turn_given():
    segments = [Segment(100.0, 50.0, 0.0), Segment(480.0, 60.0, 0.0, turn_rate=3 * DEG),
                Segment(45.0, 60.0, 0.0, turn_rate=-1 * DEG)]
    trajectory = build_trajectory(mission(segments))
    cuts = trajectory.breakpoints(math.pi / 2)
    # 1440 deg in 480 s: 16 parts of 30 s; 45 deg needs no cut; the boundaries stay
    np.testing.assert_allclose(cuts, [0.0, *np.linspace(100.0, 580.0, 17), 625.0], atol=1e-9)
    # each part of the orbit turns by 90 deg: the velocity at its end is perpendicular
    for t0, t1 in zip(cuts[1:17], cuts[2:18]):
        start, end = trajectory.at(t0).velocity[:2], trajectory.at(t1 - 1e-9).velocity[:2]
        assert start @ end == pytest.approx(0.0, abs=1e-6 * 60.0**2)
