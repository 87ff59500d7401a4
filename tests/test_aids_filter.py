"""The aided filter with the aids beyond GNSS, against a Kalman loop of its own.

The loop shares nothing with the product's propagation, measurement rows or fix schedule;
only the error model's F, G, Qc, P0 and state jumps are taken from the product (they are
proven elsewhere). Its own parts:

- the schedule, from the spec's values alone: every aid on its own grid t = k / rate from 0
  and before the mission's end, an outage [start, end) removing the aids it lists (GNSS by
  default), ZUPT rows only at fix times strictly inside a mission segment of zero speed,
  climb and acceleration (a mission without segments is one such segment);
- the rows, by central differences of the nonlinear measurement function of
  ``tests/test_aid_rows.py`` (the antenna at the spec's lever arm, the odometer's scale
  factor, the body velocity, the Euler heading), about zero error at each fix's nominal;
- between events, dP/dt = F P + P F' + G Qc G' by ``solve_ivp`` (DOP853, rtol 1e-10), F and
  G Qc G' taken from the model at the Chebyshev points of the interval and interpolated (an
  interval never spans a segment boundary, where F jumps; the interpolation is checked at the
  interval's middle);
- at each fix every row taken then in one Joseph update, R from the spec's sigmas.

The product's state sigmas at its output times (just before the fixes there) are held against
the loop's to 1e-6 relative, where a sigma is not negligible beside the largest of its state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import BarycentricInterpolator
from test_aid_rows import STEP, measured

from budget.engine.analysis import build_model, nominal_trajectory, propagate_aided, time_grids
from budget.model.aiding import measurements
from budget.physics.attitude import attitude_at
from budget.spec.loader import parse_spec

NODES = 10
"""Chebyshev points per interval at which the loop samples F and G Qc G'."""

SLACK = 1e-9
"""Time slack of the loop's own grid and outage comparisons [s]."""


@dataclass(frozen=True)
class Fix:
    """One fix of the loop: its time [s], the names of the rows taken (``measured``'s keys)
    and their white-noise variances."""

    time: float
    rows: tuple[str, ...]
    variances: tuple[float, ...]


def aid_rows(aiding) -> dict[str, list[tuple[str, float]]]:
    """Per aid kind, (row, variance) from the spec's sigmas (free vertical: every axis)."""
    axes = ("east", "north", "up")
    rows: dict[str, list[tuple[str, float]]] = {}
    if aiding.rate is not None:
        rows["gnss"] = [(f"position.{a}", s**2) for a, s in zip(axes, aiding.position)]
        if aiding.velocity is not None:
            rows["gnss"] += [(f"velocity.{a}", s**2) for a, s in zip(axes, aiding.velocity)]
    if aiding.odometer is not None:
        rows["odometer"] = [("odometer", aiding.odometer.sigma**2)]
    if aiding.nhc is not None:
        rows["nhc"] = [(f"nhc.{a}", s**2) for a, s in zip("yz", aiding.nhc.sigma)]
    if aiding.zupt is not None:
        rows["zupt"] = [(f"zupt.{a}", s**2) for a, s in zip(axes, aiding.zupt.sigma)]
    if aiding.heading is not None:
        rows["heading"] = [("heading", aiding.heading.sigma**2)]
    return rows


def aid_rate(aiding, kind: str) -> float:
    """The fix rate [1/s] of one aid kind of the spec."""
    return aiding.rate if kind == "gnss" else getattr(aiding, kind).rate


def removed(aiding, kind: str, t: float) -> bool:
    """Whether an outage of the spec removes the aid ``kind`` at ``t`` (a dual-antenna
    heading goes with GNSS)."""
    names = {kind}
    if kind == "heading" and aiding.heading.source == "gnss":
        names.add("gnss")
    return any(names & set(o.aids) and o.start - SLACK <= t < o.end - SLACK
               for o in aiding.outages)


def standstills(mission) -> list[tuple[float, float]]:
    """(start, end) [s] of the mission's segments of zero speed, climb and acceleration."""
    if not mission.segments:
        return [(0.0, mission.duration)]
    edges = np.concatenate([[0.0], np.cumsum([s.duration for s in mission.segments])])
    return [(a, b) for a, b, s in zip(edges[:-1], edges[1:], mission.segments)
            if s.speed == 0 and s.climb_rate == 0 and s.acceleration == 0]


def fix_plan(spec) -> list[Fix]:
    """Every fix of the spec's aids, in time order, each with all the rows taken then."""
    aiding, duration = spec.aiding, spec.mission.duration
    still = standstills(spec.mission)
    taken: dict[float, list[tuple[str, float]]] = {}
    for kind, rows in aid_rows(aiding).items():
        rate = aid_rate(aiding, kind)
        for k in range(int(np.ceil(duration * rate - SLACK))):
            t = k / rate
            if removed(aiding, kind, t):
                continue
            if kind == "zupt" and not any(a + SLACK < t < b - SLACK for a, b in still):
                continue
            taken.setdefault(round(t, 9), []).extend(rows)
    return [Fix(t, tuple(r for r, _ in rows), tuple(v for _, v in rows))
            for t, rows in sorted(taken.items())]


def jacobian_rows(model, trajectory, arm, t: float, rows: tuple[str, ...]) -> np.ndarray:
    """(len(rows), n): central differences of ``measured`` about zero error at time t."""
    states = model.states
    nominal, attitude = trajectory.at(t), attitude_at(trajectory, t)
    radius = trajectory.earth.a
    H = np.zeros((len(rows), len(states)))
    for c, state in enumerate(states):
        if not (c < 9 or state.startswith(("gnss.lever_arm", "odometer.", "heading."))):
            continue                                     # a sensor state: no aid reads it
        h = STEP.get(state, 1e-5)
        x = np.zeros(len(states))
        x[c] = h
        plus = measured(states, x, nominal, attitude, radius, arm)
        minus = measured(states, -x, nominal, attitude, radius, arm)
        H[:, c] = [(plus[r] - minus[r]) / (2 * h) for r in rows]
    return H


def boundaries(mission) -> np.ndarray:
    """The segment boundaries inside the mission [s]."""
    return np.cumsum([s.duration for s in mission.segments])[:-1]


def kalman_loop(spec, model, times: np.ndarray) -> np.ndarray:
    """P (N, n, n) at ``times`` [s], each before the fix at that time, from the spec's own
    schedule and rows, solve_ivp between events and Joseph updates at the fixes: a strapdown
    IMU (``measured`` turns the error into a body attitude), a vertical channel with its up
    rows, no GNSS Markov error (``measured`` has none)."""
    assert spec.imu.mechanisation == "strapdown" and spec.vertical.mode != "reference"
    assert spec.aiding.position_markov is None
    trajectory = model.trajectory
    n = len(model.states)
    arm = np.zeros(3) if spec.aiding.lever_arm is None else np.array(spec.aiding.lever_arm)
    plan = {fix.time: fix for fix in fix_plan(spec)}
    jumps = {float(t): J for t, J in model.jumps if times[0] < t < times[-1]}
    events = np.unique(np.concatenate([times, list(plan), boundaries(spec.mission),
                                       list(jumps)]))
    P = np.array(model.P0, dtype=float)
    out = {}
    for t, after in zip(events.tolist(), [*events[1:].tolist(), None]):
        if t in jumps:
            P = jumps[t] @ P @ jumps[t].T
        out[t] = P.copy()
        fix = plan.get(round(t, 9))
        if fix is not None:
            H = jacobian_rows(model, trajectory, arm, t, fix.rows)
            R = np.diag(fix.variances)
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            A = np.eye(n) - K @ H
            P = A @ P @ A.T + K @ R @ K.T
        if after is not None:
            P = _step(model, P, t, after)
    return np.array([out[t] for t in times.tolist()])


def _step(model, P: np.ndarray, start: float, end: float) -> np.ndarray:
    """P at ``end`` from P at ``start`` [s] by solve_ivp, F and G Qc G' interpolated between
    the interval's Chebyshev points (checked against the model at its middle)."""
    n = len(P)
    middle = 0.5 * (start + end)
    nodes = middle + 0.5 * (end - start) * np.cos(np.pi * (np.arange(NODES) + 0.5) / NODES)
    at = np.append(nodes, middle)
    F, G = model.F_series(at), model.G_series(at)
    Q = G @ model.Qc @ np.swapaxes(G, 1, 2)
    F_of = BarycentricInterpolator(nodes, F[:-1].reshape(NODES, -1))
    Q_of = BarycentricInterpolator(nodes, Q[:-1].reshape(NODES, -1))
    for of, exact in ((F_of, F[-1]), (Q_of, Q[-1])):
        assert np.allclose(of(middle).reshape(n, n), exact, rtol=1e-11,
                           atol=1e-11 * np.abs(exact).max())

    def rhs(t, y):
        F_t, P_t = F_of(t).reshape(n, n), y.reshape(n, n)
        return (F_t @ P_t + P_t @ F_t.T).ravel() + Q_of(t)

    solution = solve_ivp(rhs, (start, end), P.ravel(), method="DOP853", rtol=1e-10,
                         atol=1e-30)
    assert solution.status == 0
    P = solution.y[:, -1].reshape(n, n)
    return 0.5 * (P + P.T)


def aided_run(spec, **options):
    """The product's aided propagation of a spec at its output times: (times, Propagation,
    Measurements); options go to ``propagate_aided``."""
    aided = measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)
    times, share_times, _ = time_grids(spec)
    return times, propagate_aided(aided, times, share_times, **options), aided


def agreement(spec) -> tuple[float, object]:
    """The largest relative difference of the product's state sigmas from the loop's at the
    output times (where a sigma exceeds 1e-9 of its state's largest), and the product's aided
    measurements."""
    times, result, aided = aided_run(spec, tolerance=TOLERANCE)
    reference = kalman_loop(spec, aided.model, times)
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    got = np.sqrt(np.clip(np.diagonal(result.P, axis1=1, axis2=2), 0.0, None))[1:]
    reached = expected > 1e-9 * expected.max(axis=0, keepdims=True)
    return float(np.abs(got[reached] / expected[reached] - 1).max()), aided


TOLERANCE = 1e-6
"""The product's piece tolerance in these comparisons (its default, 1e-4 per hour, is looser
than the 1e-6 they assert)."""

START = {"latitude": "45 deg", "longitude": "10 deg", "altitude": "200 m"}

IMU = {"mechanisation": "strapdown",
       "gyro": {"bias": "10 deg/h", "arw": ["0.2 deg/sqrt(h)", "0.3 deg/sqrt(h)",
                                           "0.1 deg/sqrt(h)"]},
       "accel": {"bias": "1 mg", "vrw": "100 ug/sqrt(Hz)"}}

ALIGNMENT = {"tilt": "0.1 deg", "azimuth": "1 deg", "velocity": "0.1 m/s", "position": "1 m"}


def car(segments: list[dict], aiding: dict, imu: dict = IMU, **extra):
    """A strapdown spec of level segments (durations in seconds, "N s") with the aiding
    given; ``extra``: more top-level tables (requirements, ...)."""
    duration = sum(float(s["duration"].split()[0]) for s in segments)
    document = {"mission": {"duration": f"{duration} s", "output_step": "1 s",
                            "start": START,
                            "segments": [{"attitude": "level", **s} for s in segments]},
                "imu": imu, "alignment": ALIGNMENT, "aiding": aiding, **extra}
    return parse_spec(document, "inline.toml")


TURNING_CAR = [{"duration": "30 s", "speed": "15 m/s", "heading": "0 deg"},
               {"duration": "30 s", "speed": "15 m/s", "heading": "0 deg", "turn_rate": "6 deg/s"},
               {"duration": "30 s", "speed": "15 m/s", "heading": "180 deg"}]


def test_odometer_nhc_and_gnss_in_a_turn_with_an_outage_follow_a_kalman_loop():
    """A level car turning 180 deg at 15 m/s: GNSS position and velocity at 1 Hz (lost from
    35 to 65 s), an odometer with a scale factor at 2 Hz and NHC at 2.5 Hz (fixes apart from
    GNSS's and from each other; both lost from 70 to 78 s); state sigmas against the loop to
    1e-6."""
    spec = car(TURNING_CAR, {"rate": "1 Hz", "position": "1.5 m", "velocity": "0.05 m/s",
                             "odometer": {"rate": "2 Hz", "sigma": "0.05 m/s",
                                          "scale_factor": "0.5 %"},
                             "nhc": {"rate": "2.5 Hz", "sigma": ["0.1 m/s", "0.2 m/s"]},
                             "outages": [{"start": "35 s", "duration": "30 s"},
                                         {"start": "70 s", "duration": "8 s",
                                          "aids": ["odometer", "nhc"]}]})
    error, aided = agreement(spec)
    assert "odometer.scale_factor" in aided.model.states
    assert error < 1e-6, f"{error:.2e}"


def test_zupt_at_a_stop_in_a_gnss_outage_follows_a_kalman_loop():
    """A car drives, brakes to a stop, stands 30 s and drives off; GNSS at 1 Hz is lost from
    25 to 75 s, over the whole stop, and ZUPT at 2 Hz acts only while it stands (not at the
    stop's ends, nor while braking or pulling away); magnetometer heading fixes at 0.5 Hz with
    a Markov error, lost from 40 to 50 s; state sigmas against the loop to 1e-6."""
    spec = car([{"duration": "20 s", "speed": "10 m/s", "heading": "30 deg"},
                {"duration": "10 s", "speed": "10 m/s", "heading": "30 deg",
                 "acceleration": "-1 m/s^2"},
                {"duration": "30 s", "speed": "0 m/s", "heading": "30 deg"},
                {"duration": "10 s", "speed": "0 m/s", "heading": "30 deg",
                 "acceleration": "1 m/s^2"},
                {"duration": "20 s", "speed": "10 m/s", "heading": "30 deg"}],
               {"rate": "1 Hz", "position": "1.5 m", "velocity": "0.05 m/s",
                "zupt": {"rate": "2 Hz", "sigma": ["0.01 m/s", "0.01 m/s", "0.02 m/s"]},
                "heading": {"rate": "0.5 Hz", "sigma": "0.5 deg",
                            "markov": {"sigma": "1 deg", "tau": "1 min"}},
                "outages": [{"start": "25 s", "duration": "50 s"},
                            {"start": "40 s", "duration": "10 s", "aids": ["heading"]}]})
    zupts = [fix.time for fix in fix_plan(spec) if "zupt.east" in fix.rows]
    assert zupts[0] == 30.5 and zupts[-1] == 59.5 and len(zupts) == 59
    error, _ = agreement(spec)
    assert error < 1e-6, f"{error:.2e}"


def test_a_lever_arm_and_its_uncertainty_in_turns_follow_a_kalman_loop():
    """A level car in an S of turns at 12 m/s with GNSS position fixes only (1 Hz), the
    antenna 1.2 m forward, 0.4 m right and 1.5 m above the IMU, the arm uncertain by 5 cm
    per axis (estimated); state sigmas against the loop to 1e-6."""
    spec = car([{"duration": "20 s", "speed": "12 m/s", "heading": "0 deg"},
                {"duration": "15 s", "speed": "12 m/s", "heading": "0 deg",
                 "turn_rate": "6 deg/s"},
                {"duration": "30 s", "speed": "12 m/s", "heading": "90 deg",
                 "turn_rate": "-6 deg/s"},
                {"duration": "25 s", "speed": "12 m/s", "heading": "-90 deg"}],
               {"rate": "1 Hz", "position": "1.5 m",
                "lever_arm": ["1.2 m", "0.4 m", "-1.5 m"], "lever_arm_uncertainty": "5 cm"})
    error, aided = agreement(spec)
    assert "gnss.lever_arm.z" in aided.model.states
    assert error < 1e-6, f"{error:.2e}"
