"""The vehicle's attitude along the nominal route, for a strapdown IMU fixed to its body.

Body axes x forward, y right, z down (FRD). The attitude follows the route: heading psi is the
track (the segment's heading, clockwise from north), pitch theta the flight-path angle
atan2(climb rate, ground speed), roll phi the bank of a coordinated turn, atan(V r / g) with V
the ground speed, r the turn rate and g the local gravity of eq. (1) at the nominal point
(``attitude = "coordinated"``), or zero (``"level"``, a ground vehicle). A mission without
segments sits at ``start.heading``, level.

With the Euler angles, body to north/east/down is C = R3(psi) R2(theta) R1(phi); the product's
navigation frame is east/north/up, so ``body_to_nav`` = T C with T swapping north and east and
turning down into up. The body rate relative to the local-level frame follows from the Euler
rates; the gyros sense it plus the frame's absolute rate (Earth rate and transport rate).

At a segment boundary the attitude and the velocity may step. The sensors see that as an
impulse; ``boundary_arcs`` describes each step as the body turning uniformly through the
rotation vector theta (body axes) while its velocity in body axes goes linearly from before to
after (the arc of docs/model.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from budget.physics.earth import gravity, gravity_latitude_slope, radii
from budget.physics.navigation import absolute_rate
from budget.physics.trajectory import Trajectory

NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""North/east/down coordinates to east/north/up ones (a proper rotation, its own inverse)."""

STEP_TOLERANCE = 1e-12
"""Smallest attitude step [rad] or velocity step [m/s] at a boundary that makes an arc."""


@dataclass(frozen=True)
class Attitude:
    """The body's attitude at N times.

    euler : (N, 3) roll, pitch, heading [rad]; body_to_nav : (N, 3, 3) body (FRD) to east/north/
    up; body_rate : (N, 3) rate of the body relative to the local-level frame, body axes [rad/s];
    gyro_rate : (N, 3) what ideal body gyros sense, omega_ib in body axes [rad/s];
    specific_force : (N, 3) what ideal body accelerometers sense, in body axes [m/s²].
    """

    euler: np.ndarray
    body_to_nav: np.ndarray
    body_rate: np.ndarray
    gyro_rate: np.ndarray
    specific_force: np.ndarray


def euler_to_ned(roll, pitch, heading) -> np.ndarray:
    """C = R3(heading) R2(pitch) R1(roll), body FRD to north/east/down, (..., 3, 3)."""
    sr, cr = np.sin(roll), np.cos(roll)
    sp, cp = np.sin(pitch), np.cos(pitch)
    sh, ch = np.sin(heading), np.cos(heading)
    return np.stack([
        np.stack([ch * cp, ch * sp * sr - sh * cr, ch * sp * cr + sh * sr], axis=-1),
        np.stack([sh * cp, sh * sp * sr + ch * cr, sh * sp * cr - ch * sr], axis=-1),
        np.stack([-sp, cp * sr, cp * cr], axis=-1)], axis=-2)


def _leg_angles(trajectory: Trajectory, leg: np.ndarray, times: np.ndarray):
    """Euler angles (N, 3) [rad], their rates (N, 3) [rad/s] and the nominal in legs ``leg``
    at ``times``."""
    nominal = trajectory.sample(times, leg)
    speed0, heading0, climb, turn, accel = trajectory.legs[leg].T
    tau = times - trajectory.segment_times[leg]
    speed, heading = speed0 + accel * tau, heading0 + turn * tau
    pitch = np.arctan2(climb, speed)
    pitch_rate = -climb * accel / np.where(speed**2 + climb**2 > 0, speed**2 + climb**2, 1.0)
    coordinated = np.array([trajectory.segments[k].attitude == "coordinated" for k in leg])
    b, h = nominal.latitude, nominal.altitude
    g = gravity(b, h, trajectory.earth)
    meridian, _ = radii(b, h, trajectory.earth)
    g_rate = (gravity_latitude_slope(b, h, trajectory.earth) * speed * np.cos(heading) / meridian
              - 2.0 * g / (trajectory.earth.a + h) * climb)
    u = speed * turn / g
    u_rate = accel * turn / g - speed * turn * g_rate / g**2
    roll = np.where(coordinated, np.arctan(u), 0.0)
    roll_rate = np.where(coordinated, u_rate / (1.0 + u**2), 0.0)
    return (np.stack([roll, pitch, heading], axis=-1),
            np.stack([roll_rate, pitch_rate, turn], axis=-1), nominal)


def _attitude(euler, rates, nominal, earth) -> Attitude:
    roll, pitch, heading = np.moveaxis(euler, -1, 0)
    droll, dpitch, dheading = np.moveaxis(rates, -1, 0)
    body_to_nav = NED_TO_ENU @ euler_to_ned(roll, pitch, heading)
    sr, cr, sp, cp = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    body_rate = np.stack([droll - dheading * sp, dpitch * cr + dheading * cp * sr,
                          -dpitch * sr + dheading * cp * cr], axis=-1)
    frame_rate = absolute_rate(nominal.velocity, nominal.latitude, nominal.altitude, earth)
    nav_to_body = np.swapaxes(body_to_nav, -1, -2)
    gyro = np.einsum("...ij,...j->...i", nav_to_body, frame_rate) + body_rate
    force = np.einsum("...ij,...j->...i", nav_to_body, nominal.specific_force)
    return Attitude(euler, body_to_nav, body_rate, gyro, force)


def attitude_series(trajectory: Trajectory, times: np.ndarray,
                    leg: np.ndarray | None = None) -> Attitude:
    """The attitude at many mission times (N,) [s]; leg as ``Trajectory.sample`` (by default
    the leg flown, the later one at a boundary)."""
    times = np.atleast_1d(np.asarray(times, dtype=float))
    leg = trajectory.segment_index(times) if leg is None else np.broadcast_to(leg, times.shape)
    euler, rates, nominal = _leg_angles(trajectory, leg, times)
    return _attitude(euler, rates, nominal, trajectory.earth)


def attitude_at(trajectory: Trajectory, t: float, leg: int | None = None) -> Attitude:
    """The attitude at one time [s], fields without the leading axis."""
    series = attitude_series(trajectory, np.array([float(t)]),
                             None if leg is None else np.array([leg]))
    return Attitude(*(field[0] for field in (series.euler, series.body_to_nav, series.body_rate,
                                              series.gyro_rate, series.specific_force)))


@dataclass(frozen=True)
class Arc:
    """A step of attitude and velocity at a boundary, flown as a uniform turn of the body.

    time [s]; start : (3, 3) body to nav before; rotation : (3,) rotation vector theta of the
    step in body axes [rad] (after = start expm([theta x])); velocity_before, velocity_after :
    (3,) body-axis velocity [m/s]; nav_step : (3,) the nominal velocity step, east/north/up
    [m/s].
    """

    time: float
    start: np.ndarray
    rotation: np.ndarray
    velocity_before: np.ndarray
    velocity_after: np.ndarray
    nav_step: np.ndarray

    def sensed(self, s: np.ndarray):
        """Body-to-nav attitude (K, 3, 3) and the specific-force impulse density in body axes
        (K, 3) [m/s per unit s] at fractions s (K,) of the arc: f = theta x v(s) + dv, with
        v(s) = before + s (after - before). Their product integrates to ``nav_step``."""
        from scipy.spatial.transform import Rotation  # 0.06 s a platform analysis never needs

        s = np.asarray(s, dtype=float)
        turn = Rotation.from_rotvec(s[:, None] * self.rotation).as_matrix()
        change = self.velocity_after - self.velocity_before
        velocity = self.velocity_before + s[:, None] * change
        return self.start @ turn, np.cross(self.rotation, velocity) + change


def boundary_arcs(trajectory: Trajectory) -> tuple[Arc, ...]:
    """The attitude and velocity steps at segment boundaries inside the mission."""
    from scipy.spatial.transform import Rotation

    times, steps = trajectory.velocity_steps()
    arcs = []
    for t, step in zip(times, steps):
        after_leg = int(trajectory.segment_index(np.array([t]))[0])
        before_leg = after_leg - 1
        at = np.array([t])
        ends = []
        for leg in (before_leg, after_leg):
            euler, rates, nominal = _leg_angles(trajectory, np.array([leg]), at)
            velocity = trajectory.leg_velocity(np.array([leg]), at)[0]
            ends.append((NED_TO_ENU @ euler_to_ned(*euler[0]), velocity))
        (c0, w0), (c1, w1) = ends
        rotation = Rotation.from_matrix(c0.T @ c1).as_rotvec()
        if max(np.abs(rotation).max(), np.abs(step).max()) <= STEP_TOLERANCE:
            continue
        arcs.append(Arc(float(t), c0, rotation, c0.T @ w0, c1.T @ w1, w1 - w0))
    return tuple(arcs)


def left_jacobian(rotation: np.ndarray) -> np.ndarray:
    """The integral over s in [0, 1] of expm(s [theta x]) for a rotation vector theta [rad]:
    I + (1 - cos a)/a² [theta x] + (a - sin a)/a³ [theta x]², a = |theta|."""
    a = float(np.linalg.norm(rotation))
    x, y, z = rotation
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    if a < 1e-8:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return np.eye(3) + (1 - np.cos(a)) / a**2 * K + (a - np.sin(a)) / a**3 * K @ K
