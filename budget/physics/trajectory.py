"""The nominal trajectory: the mission's segments flown over the ellipsoid.

Each segment flies at constant rates from its own starting speed and heading: ground speed
``s = s0 + acceleration * tau``, heading ``psi = psi0 + turn_rate * tau`` (clockwise from
north), climb rate constant, with ``tau`` the time since the segment's start. The velocity in
the geodetic trihedron is ``(s sin psi, s cos psi, climb_rate)``; latitude and longitude follow
block 2 (eq. 2) on the ellipsoid (a constant heading is a rhumb line); the specific force is
block 1 (eq. 1) solved for the accelerometer readings. Altitude, velocity and specific force are
analytic in time; latitude and longitude are integrated on a grid that contains every segment
boundary (by four-point Gauss collocation, all nodes of a leg at once; by an adaptive
integrator on straight legs of more than STRAIGHT_NODES nodes, where a leg reaches the polar
band or where the collocation does not settle) and are
interpolated between nodes by cubic Hermite polynomials with the exact slopes
of eq. (2), so ``Trajectory.at`` is accurate between nodes too.

At a boundary time the later segment applies (velocity may jump there); at the mission end the
last one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from budget.physics.earth import WGS84, Earth, radii
from budget.physics.navigation import position_rate, specific_force
from budget.physics.nominal import Nominal
from budget.spec.types import Mission, Segment, StartPoint

POLE_STOP = math.radians(89.99)
"""Latitude where the position integration stops [rad]: at the pole the longitude rate of
eq. (2) is infinite. A trajectory that reaches it ends there; ``budget.engine.analysis``
refuses any path past the polar band anyway."""

NORTH_SPEED_TOLERANCE = 1e-9
"""A segment whose north speed is below this [m/s] keeps its latitude (due east/west flight)."""


@dataclass(frozen=True)
class Trajectory:
    """A nominal trajectory on a time grid, with exact evaluation between nodes.

    Attributes
    ----------
    earth : the Earth model used.
    segments : the legs flown (a stationary mission holds one stationary leg).
    segment_times : (S+1,) start time of each segment and the mission end [s].
    segment_altitudes : (S,) altitude at each segment's start [m].
    times : (N,) grid [s], segment boundaries included.
    latitude, longitude, altitude : (N,) on the grid [rad], [rad], [m].
    velocity, specific_force : (N, 3) on the grid [m/s], [m/s²].
    constant_stretches : ((t0, t1), ...) time intervals [s] over which the nominal, and so the
        error model's F, is constant: stationary, or level unaccelerated straight flight due
        east or west.
    legs : (S, 5) each segment's speed, heading, climb rate, turn rate, acceleration [SI].
    """

    earth: Earth
    segments: tuple[Segment, ...]
    segment_times: np.ndarray
    segment_altitudes: np.ndarray
    times: np.ndarray
    latitude: np.ndarray
    longitude: np.ndarray
    altitude: np.ndarray
    velocity: np.ndarray
    specific_force: np.ndarray
    constant_stretches: tuple[tuple[float, float], ...]
    legs: np.ndarray

    @property
    def duration(self) -> float:
        """Mission duration [s]."""
        return float(self.segment_times[-1])

    def velocity_steps(self) -> tuple[np.ndarray, np.ndarray]:
        """Segment boundaries inside the mission [s] and the nominal velocity step at each,
        (K, 3) east/north/up [m/s]: the later segment's start minus the earlier one's end."""
        times = np.unique(self.segment_times[1:-1])
        before = np.searchsorted(self.segment_times, times, side="left") - 1
        after = np.searchsorted(self.segment_times, times, side="right") - 1
        return times, _kinematics(self, after, times)[0] - _kinematics(self, before, times)[0]

    def breakpoints(self, max_turn: float) -> np.ndarray:
        """The segment boundaries [s], and inside each turning segment the times that cut it
        into equal parts turning by at most ``max_turn`` [rad] each."""
        cuts = [self.segment_times]
        for (t0, t1), turn in zip(zip(self.segment_times[:-1], self.segment_times[1:]),
                                  self.legs[:, 3]):
            parts = int(np.ceil(abs(turn) * (t1 - t0) / max_turn * (1 - 1e-12)))
            if parts > 1:
                cuts.append(np.linspace(t0, t1, parts + 1)[1:-1])
        return np.unique(np.concatenate(cuts))

    def at(self, t: float) -> Nominal:
        """The nominal at mission time ``t`` [s], 0 <= t <= duration."""
        series = self.sample(np.array([float(t)]))
        return Nominal(float(t), series.velocity[0], series.specific_force[0],
                       float(series.latitude[0]), float(series.longitude[0]),
                       float(series.altitude[0]))

    def sample(self, times: np.ndarray, leg: np.ndarray | None = None) -> Nominal:
        """The nominal at many times (N,) [s]: a Nominal whose fields have a leading axis N.

        leg : (N,) the legs to evaluate (a leg at its end time: the nominal just before a
        boundary); by default the leg flown at each time, the later one at a boundary.
        """
        times = np.asarray(times, dtype=float)
        if np.any(times < -1e-9) or np.any(times > self.duration * (1 + 1e-12) + 1e-9):
            raise ValueError(f"times outside the mission [0, {self.duration}] s")
        leg = self._segment_index(times) if leg is None else np.broadcast_to(leg, times.shape)
        velocity, acceleration, altitude = _kinematics(self, leg, times)
        node = np.clip(np.searchsorted(self.times, times, side="right") - 1, 0,
                       len(self.times) - 2)
        t0, t1 = self.times[node], self.times[node + 1]
        v0, _, h0 = _kinematics(self, leg, t0)
        v1, _, h1 = _kinematics(self, leg, t1)
        ends = [(self.latitude[node], v0, h0), (self.latitude[node + 1], v1, h1)]
        slopes = [position_rate(v, b, h, self.earth) for b, v, h in ends]
        dt = t1 - t0
        x = (times - t0) / dt
        latitude = _hermite(x, dt, self.latitude[node], self.latitude[node + 1],
                            slopes[0][:, 0], slopes[1][:, 0])
        longitude = _hermite(x, dt, self.longitude[node], self.longitude[node + 1],
                             slopes[0][:, 1], slopes[1][:, 1])
        force = specific_force(velocity, acceleration, latitude, altitude, self.earth)
        return Nominal(times, velocity, force, latitude, longitude, altitude)

    def is_constant_between(self, t0: float, t1: float) -> bool:
        """Whether the nominal is the same at every time of [t0, t1] [s] (so is F)."""
        return any(a <= t0 and t1 <= b for a, b in self.constant_stretches)

    def segment_index(self, times: np.ndarray) -> np.ndarray:
        """The leg flown at each time (N,) [s]: the later one at a boundary."""
        return self._segment_index(np.asarray(times, dtype=float))

    def leg_velocity(self, leg: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Velocity (N, 3) east/north/up [m/s] of legs ``leg`` at ``times`` [s] (a leg may be
        evaluated at its end: the velocity before a boundary)."""
        return _kinematics(self, np.asarray(leg), np.asarray(times, dtype=float))[0]

    def _segment_index(self, times: np.ndarray) -> np.ndarray:
        index = np.searchsorted(self.segment_times, times, side="right") - 1
        return np.clip(index, 0, len(self.segments) - 1)


def _hermite(x, dt, y0, y1, d0, d1):
    """Cubic Hermite interpolation on [0, 1] with slopes per unit time and interval dt."""
    x2, x3 = x * x, x * x * x
    return ((2 * x3 - 3 * x2 + 1) * y0 + (x3 - 2 * x2 + x) * dt * d0
            + (-2 * x3 + 3 * x2) * y1 + (x3 - x2) * dt * d1)


def _kinematics(trajectory: Trajectory, leg: np.ndarray, times: np.ndarray):
    """Velocity (N, 3) [m/s], its rate (N, 3) [m/s²] and altitude (N,) [m] in legs ``leg``."""
    speed0, heading0, climb, turn, accel = trajectory.legs[leg].T
    tau = times - trajectory.segment_times[leg]
    speed, heading = speed0 + accel * tau, heading0 + turn * tau
    sin, cos = np.sin(heading), np.cos(heading)
    velocity = np.stack([speed * sin, speed * cos, climb], axis=-1)
    rate = np.stack([accel * sin + speed * turn * cos, accel * cos - speed * turn * sin,
                     np.zeros_like(speed)], axis=-1)
    return velocity, rate, trajectory.segment_altitudes[leg] + climb * tau


def _is_constant(segment: Segment) -> bool:
    return (segment.turn_rate == 0.0 and segment.acceleration == 0.0
            and segment.climb_rate == 0.0
            and abs(segment.speed * np.cos(segment.heading)) <= NORTH_SPEED_TOLERANCE)


def _constant_stretches(segments, boundaries) -> tuple[tuple[float, float], ...]:
    stretches: list[list[float]] = []
    previous = None
    for segment, t0, t1 in zip(segments, boundaries[:-1], boundaries[1:]):
        if not _is_constant(segment):
            previous = None
            continue
        velocity = (segment.speed * np.sin(segment.heading), 0.0)
        if previous is not None and velocity == previous:
            stretches[-1][1] = float(t1)
        else:
            stretches.append([float(t0), float(t1)])
        previous = velocity
    return tuple((a, b) for a, b in stretches)


def _grid(t0: float, t1: float, step: float) -> np.ndarray:
    nodes = np.arange(t0, t1, step)
    if t1 - nodes[-1] < 1e-6 * step:
        nodes = nodes[:-1]
    return np.append(nodes, t1)


def build_trajectory(mission: Mission, step: float = 1.0, earth: Earth = WGS84) -> Trajectory:
    """Fly the mission's segments into a nominal trajectory.

    Parameters
    ----------
    mission : duration, start point and segments (none: stationary for the whole duration).
    step : grid spacing [s] of the latitude/longitude integration (segment boundaries are
        nodes too); between nodes the interpolation error is below a millimetre for steps up to
        10 s in turns (it scales as step⁴).
    earth : the Earth model.

    Returns
    -------
    Trajectory.
    """
    if step <= 0:
        raise ValueError(f"step must be positive, got {step}")
    segments = mission.segments or (Segment(duration=mission.duration, speed=0.0,
                                            heading=mission.start.heading),)
    boundaries = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
    altitudes = mission.start.altitude + np.concatenate(
        [[0.0], np.cumsum([s.climb_rate * s.duration for s in segments])[:-1]])
    legs = np.array([[s.speed, s.heading, s.climb_rate, s.turn_rate, s.acceleration]
                     for s in segments], dtype=float)
    shell = Trajectory(earth, tuple(segments), boundaries, altitudes, np.array([]), np.array([]),
                       np.array([]), np.array([]), np.zeros((0, 3)), np.zeros((0, 3)), (), legs)
    times, latitude, longitude = _integrate_position(shell, mission.start, step)
    leg = shell._segment_index(times)
    velocity, acceleration, altitude = _kinematics(shell, leg, times)
    force = specific_force(velocity, acceleration, latitude, altitude, earth)
    return Trajectory(earth, tuple(segments), boundaries, altitudes, times, latitude, longitude,
                      altitude, velocity, force, _constant_stretches(segments, boundaries), legs)


def _integrate_position(shell: Trajectory, start: StartPoint, step: float):
    """Latitude and longitude [rad] on the grid, eq. (2) integrated leg by leg."""
    times, latitude, longitude = [], [], []
    position = np.array([start.latitude, start.longitude])
    for index in range(len(shell.segments)):
        t0, t1 = shell.segment_times[index], shell.segment_times[index + 1]
        nodes = _grid(t0, t1, step)
        speed0, heading0, climb, turn, accel = (float(x) for x in shell.legs[index])
        altitude0 = float(shell.segment_altitudes[index])

        def rhs(t, y, t0=t0, speed0=speed0, heading0=heading0, climb=climb, turn=turn,
                accel=accel, altitude0=altitude0):
            # eq. (2) with the leg's velocity (``_kinematics``) in scalars: the integrator
            # calls this thousands of times in a long turn, where arrays of one cost 40 us
            tau = t - t0
            speed, heading = speed0 + accel * tau, heading0 + turn * tau
            meridian, prime = radii(y[0], altitude0 + climb * tau, shell.earth)
            return (speed * math.cos(heading) / meridian,
                    speed * math.sin(heading) / (prime * math.cos(y[0])))

        stopped = False
        collocated = _collocated(nodes, position, shell.legs[index], t0, altitude0, shell.earth)
        if collocated is not None:
            values = collocated
        elif t1 > t0:
            from scipy.integrate import solve_ivp  # a long straight leg, the polar band

            solution = solve_ivp(rhs, (t0, t1), position, method="DOP853", t_eval=nodes,
                                 rtol=1e-12, atol=1e-15, events=_at_pole)
            if solution.status < 0:
                raise ValueError(f"position integration failed: {solution.message}")
            stopped = solution.status == 1               # reached POLE_STOP
            nodes = np.append(solution.t, solution.t_events[0]) if stopped else nodes
            values = np.vstack([solution.y.T, solution.y_events[0]]) if stopped else \
                solution.y.T
        else:
            values = position[None, :]
            nodes = nodes[:1]
        start_node = 1 if times else 0
        times.append(nodes[start_node:])
        latitude.append(values[start_node:, 0])
        longitude.append(values[start_node:, 1])
        position = values[-1]
        if stopped:
            break
    return np.concatenate(times), np.concatenate(latitude), np.concatenate(longitude)


COLLOCATION = np.polynomial.legendre.leggauss(4)
"""Gauss-Legendre nodes and weights on [-1, 1] of the position integration (order 8)."""

TURN_PER_PART = 0.5
"""Most heading turned over one collocation interval [rad]: the interval's relative error is
then about 2e-12 (four-point Gauss integrates a sinusoid turning by x over the interval with
a relative error of about x^8 (4!)^4 / (9 (8!)^3) = 5.6e-10 x^8)."""

STRAIGHT_NODES = 50_000
"""Most nodes of a straight leg integrated by collocation [-] (14 h on a 1 s grid): a longer
one takes the adaptive integrator, which crosses it in long steps (72 h on a 1 s grid:
18 ms against 335 ms and three times the memory), and imports it only then."""

RUNNING_BLOCK = 512
"""Terms per block of the running sums along a leg [-]: the sums are taken within blocks and
the blocks' totals summed apart, so that the rounding grows with the number of blocks plus
the block length, not with the number of terms (a 4 h leg has 57 600)."""

COLLOCATION_CHANGE = 1e-15
"""Largest change of latitude [rad] between two fixed-point sweeps at which they stop."""

COLLOCATION_SWEEPS = 40
"""Most fixed-point sweeps before the leg is left to the adaptive integrator."""


def _collocation_matrix() -> np.ndarray:
    """A (4, 4): the integral from an interval's start to its node i of the Lagrange
    polynomial through the nodes that is 1 at node j, per unit length."""
    nodes = 0.5 * (COLLOCATION[0] + 1.0)
    rows = []
    for j in range(len(nodes)):
        basis = np.polynomial.polynomial.polyfit(nodes, np.eye(len(nodes))[j], len(nodes) - 1)
        rows.append(np.polynomial.polynomial.polyval(
            nodes, np.polynomial.polynomial.polyint(basis)))
    return np.array(rows).T


_FRACTIONS = 0.5 * (COLLOCATION[0] + 1.0)
_WEIGHTS = 0.5 * COLLOCATION[1]
_INTEGRALS_TO_NODES = _collocation_matrix()


def _collocated(nodes: np.ndarray, position: np.ndarray, leg: np.ndarray, t0: float,
                altitude0: float, earth: Earth) -> np.ndarray | None:
    """Latitude and longitude (N, 2) [rad] at the ``nodes`` [s] of one leg from ``position``
    at nodes[0], by four-point Gauss-Legendre collocation (order 8) on every interval between
    nodes, cut into parts turning at most TURN_PER_PART: eq. (2)'s latitude rate depends on
    the latitude only through the radius of curvature, so fixed-point sweeps over the whole
    leg at once converge in a few (each gains a factor of about the leg's duration times
    1e-7/s); the longitude then follows by quadrature. None where the leg reaches
    POLE_STOP or the sweeps do not settle, and on a straight leg of more than STRAIGHT_NODES
    nodes: the adaptive integrator takes it. A leg without motion keeps its position."""
    if len(nodes) < 2:
        return None
    speed0, heading0, climb, turn, accel = (float(x) for x in leg)
    if speed0 == 0.0 and accel == 0.0:
        return np.tile(np.asarray(position, dtype=float), (len(nodes), 1))
    if turn == 0.0 and len(nodes) > STRAIGHT_NODES:
        return None
    gaps = np.diff(nodes)
    parts = np.maximum(1, np.ceil(abs(turn) * gaps / TURN_PER_PART)).astype(int)
    lengths = np.repeat(gaps / parts, parts)                                    # (E,)
    edges = np.concatenate([[nodes[0]], nodes[0] + np.cumsum(lengths)])
    at_node = np.concatenate([[0], np.cumsum(parts)])
    edges[at_node] = nodes                                       # the nodes exactly
    lengths = np.diff(edges)
    tau = edges[:-1, None] + _FRACTIONS * lengths[:, None] - t0                 # (E, 4)
    speed, heading = speed0 + accel * tau, heading0 + turn * tau
    north, east, altitude = speed * np.cos(heading), speed * np.sin(heading), altitude0 + climb * tau

    def along(rate: np.ndarray, start: float) -> tuple[np.ndarray, np.ndarray]:
        """The integral of ``rate`` (E, 4) from ``start``: at the edges and at the nodes."""
        at_edges = start + _running_sum((rate @ _WEIGHTS) * lengths)
        return at_edges, at_edges[:-1, None] + (rate @ _INTEGRALS_TO_NODES.T) * lengths[:, None]

    latitude = np.full(tau.shape, float(position[0]))
    for _ in range(COLLOCATION_SWEEPS):
        lat_edges, swept = along(north / radii(latitude, altitude, earth)[0], position[0])
        change = np.abs(swept - latitude).max()
        latitude = swept
        if change <= COLLOCATION_CHANGE:
            break
    else:
        return None
    lat_edges, latitude = along(north / radii(latitude, altitude, earth)[0], position[0])
    if not (np.all(np.isfinite(latitude)) and np.abs(latitude).max() < POLE_STOP
            and np.abs(lat_edges).max() < POLE_STOP):
        return None
    prime = radii(latitude, altitude, earth)[1]
    lon_edges, _ = along(east / (prime * np.cos(latitude)), position[1])
    return np.stack([lat_edges[at_node], lon_edges[at_node]], axis=-1)


def _running_sum(terms: np.ndarray) -> np.ndarray:
    """0 and the running sums of ``terms`` (E,) -> (E + 1,), summed in blocks of
    RUNNING_BLOCK."""
    count = len(terms)
    padded = np.zeros(-(-count // RUNNING_BLOCK) * RUNNING_BLOCK)
    padded[:count] = terms
    within = np.cumsum(padded.reshape(-1, RUNNING_BLOCK), axis=1)
    before = np.concatenate([[0.0], np.cumsum(within[:, -1])[:-1]])
    return np.concatenate([[0.0], (before[:, None] + within).ravel()[:count]])


def _at_pole(t: float, y: np.ndarray, *_) -> float:
    """Zero where the latitude y[0] [rad] reaches POLE_STOP: ends the integration."""
    return POLE_STOP - abs(y[0])


_at_pole.terminal = True
