"""Every aid's measurement row equals the numerical Jacobian of what the aid measures.

The reference is nonlinear: ``budget.physics.strapdown.computed_state`` turns an error state
into the computed attitude (an exact rotation of the true C_b^n), velocity and position, and
the measurement functions below are written from their physical meaning alone: the antenna's
position r + C_b^n l (as east/north/up metres from the true point on the sphere the model
uses), the GNSS velocity, the body velocity C_n^b v times (1 + k) for the odometer and its y
and z components for the non-holonomic constraint, the velocity for a ZUPT, and the Euler
heading (by atan2 of the computed matrix) plus its Markov error. Each is differenced about
zero error in every state it depends on, at the five nominals of the strapdown Jacobian test
(parked, climbing, a banked accelerating turn, a level car turn, a descending turn: several
attitudes and velocities), and held against ``Measurements.H_series`` to 1e-6 relative.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_strapdown_jacobian import NOMINALS, euler_of, setting

from budget.engine.analysis import build_model
from budget.model.aiding import measurements
from budget.physics.strapdown import computed_state
from budget.spec.types import Aiding, Heading, HeadingMarkov, Nhc, Odometer, Zupt

ARM = np.array([1.2, 0.3, -1.5])                       # antenna in body axes [m]

AIDING = Aiding(rate=1.0, position=(1.5, 1.5, 3.0), velocity=(0.05, 0.05, 0.1),
                lever_arm=tuple(ARM), lever_arm_uncertainty=(0.03, 0.03, 0.03),
                odometer=Odometer(10.0, 0.02, 0.003), nhc=Nhc(10.0, (0.05, 0.1)),
                zupt=Zupt(1.0, (0.005, 0.005, 0.01)),
                heading=Heading("magnetometer", 1.0, 0.01, HeadingMarkov(0.02, 300.0)))


def enu_basis(latitude: float) -> np.ndarray:
    """Rows: the east, north and up unit vectors at a point of the sphere at longitude 0."""
    sb, cb = np.sin(latitude), np.cos(latitude)
    return np.array([[0.0, 1.0, 0.0], [-sb, 0.0, cb], [cb, 0.0, sb]])


def displacement(latitude, d_lat, d_lon, altitude, d_alt, radius):
    """Earth-fixed vector from (latitude, 0, altitude) to the point moved by d_lat, d_lon, d_alt
    on a sphere of ``radius`` [m], by differences of sines that keep their digits (the
    positions themselves are 6e6 m apart from the origin and would lose the millimetres)."""
    lat = latitude + d_lat
    d_unit = np.array([-2 * np.sin(latitude + d_lat / 2) * np.sin(d_lat / 2) * np.cos(d_lon)
                       - 2 * np.cos(latitude) * np.sin(d_lon / 2) ** 2,
                       np.cos(lat) * np.sin(d_lon),
                       2 * np.cos(latitude + d_lat / 2) * np.sin(d_lat / 2)])
    unit = np.array([np.cos(lat) * np.cos(d_lon), np.cos(lat) * np.sin(d_lon), np.sin(lat)])
    return d_alt * unit + (radius + altitude) * d_unit


def measured(states, x, nominal, attitude, radius, arm=ARM):
    """What the INS predicts each aid reads minus what it reads, nonlinear, for the error
    state ``x`` over ``states`` (the core nine first; an aid state the model lacks is zero)
    and an antenna at ``arm`` (3,) [m] in body axes."""
    value = {"gnss.lever_arm.x": 0.0, "gnss.lever_arm.y": 0.0, "gnss.lever_arm.z": 0.0,
             "odometer.scale_factor": 0.0, "heading.markov": 0.0, **dict(zip(states, x))}
    C = attitude.body_to_nav
    state = computed_state(x[:9], nominal, attitude)
    C_c, v_c, (lat_c, lon_c, alt_c) = state[:9].reshape(3, 3), state[9:12], state[12:15]
    arm_error = np.array([value[f"gnss.lever_arm.{a}"] for a in "xyz"])
    shift = enu_basis(nominal.latitude) @ displacement(
        nominal.latitude, lat_c - nominal.latitude, lon_c - nominal.longitude, nominal.altitude,
        alt_c - nominal.altitude, radius)
    antenna = shift + C_c @ arm - C @ (arm - arm_error)
    body_c, body = C_c.T @ v_c, C.T @ nominal.velocity
    out = {}
    for i, axis in enumerate(("east", "north", "up")):
        out[f"position.{axis}"] = antenna[i]
        out[f"velocity.{axis}"] = out[f"zupt.{axis}"] = v_c[i] - nominal.velocity[i]
    out["odometer"] = (1.0 + value["odometer.scale_factor"]) * body_c[0] - body[0]
    out["nhc.y"], out["nhc.z"] = body_c[1] - body[1], body_c[2] - body[2]
    out["heading"] = euler_of(C_c)[2] - euler_of(C)[2] + value["heading.markov"]
    return out


STEP = {"alpha": 1e-6, "beta": 1e-6, "gamma": 1e-6, "dv_east": 1e-4, "dv_north": 1e-4,
        "dv_up": 1e-4, "dlat": 1e-9, "dlon": 1e-9, "dalt": 1e-3}


@pytest.mark.parametrize("case", NOMINALS)
def test_every_aid_row_is_the_jacobian_of_its_measurement(case):
    spec, trajectory, nominal, attitude, earth = setting(case)
    aided = measurements(build_model(spec, trajectory), AIDING)
    states = aided.model.states
    H = aided.H_series(np.array([nominal.time]))[0]
    names = [row.name for row in aided.rows]
    assert names == ["position.east", "position.north", "position.up", "velocity.east",
                     "velocity.north", "velocity.up", "odometer", "nhc.y", "nhc.z",
                     "zupt.east", "zupt.north", "zupt.up", "heading"]
    columns = list(range(9)) + [states.index(s) for s in
                                ("gnss.lever_arm.x", "gnss.lever_arm.y", "gnss.lever_arm.z",
                                 "odometer.scale_factor", "heading.markov")]
    steps = [STEP.get(states[c], 1e-5) for c in columns]
    numeric = np.zeros((len(names), len(states)))
    for c, h in zip(columns, steps):
        x_plus, x_minus = np.zeros(len(states)), np.zeros(len(states))
        x_plus[c], x_minus[c] = h, -h
        plus = measured(states, x_plus, nominal, attitude, earth.a)
        minus = measured(states, x_minus, nominal, attitude, earth.a)
        numeric[:, c] = [(plus[n] - minus[n]) / (2 * h) for n in names]
    scale = np.abs(numeric).max(axis=1, keepdims=True)
    bad = np.abs(H - numeric) > 1e-6 * np.abs(numeric) + 1e-7 * scale
    assert not bad.any(), (f"{case}: rows differ from the Jacobian at "
                           f"{[(names[r], states[c]) for r, c in np.argwhere(bad)]}:\n"
                           f"{H[bad]}\n{numeric[bad]}")
    others = [c for c in range(len(states)) if c not in columns]
    assert not H[:, others].any(), "a row reads a state its measurement does not depend on"
