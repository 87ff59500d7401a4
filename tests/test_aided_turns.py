"""The aided filter of a strapdown IMU in a turn, against a Kalman loop of its own.

In a turn a strapdown IMU's noises turn with the body, so that the noise a step takes in
depends on where the step lies, not only on its length; where the noises differ per body
axis, a step that takes the noise as constant misses how the noise that enters late is spread
less by F. The loop here shares nothing with the product's steps: between fixes it integrates
dP/dt = F P + P F' + G Qc G' with ``solve_ivp`` (DOP853, rtol 1e-10), F and G at each time
from the model, and at each fix it makes the Joseph update with the textbook gain.
"""

import numpy as np
from scipy.integrate import solve_ivp
from test_propagation_property import GENERATED_STRAPDOWN

from budget.engine.analysis import build_model, nominal_trajectory, propagate_aided, time_grids
from budget.engine.filter import fix_times
from budget.model.aiding import gnss_measurements
from budget.spec.loader import load_spec


def kalman_loop(gnss, times: np.ndarray, fixes: np.ndarray,
                boundaries: np.ndarray = np.array([])) -> np.ndarray:
    """P at ``times`` [s] (before the fix at that time), from solve_ivp steps and Joseph
    updates at the ``fixes`` [s]; the integration also stops at the segment ``boundaries``
    [s], where F jumps, and applies the model's jumps of the state."""
    model = gnss.model
    n = len(model.states)
    R = np.diag(gnss.R)

    def rhs(t, y, start, end):
        # F and G of the interval itself: at a segment boundary the later segment applies
        at = np.array([min(max(t, start), end - 1e-9 * (end - start))])
        F, G = model.F_series(at)[0], model.G_series(at)[0]
        P = y.reshape(n, n)
        return (F @ P + P @ F.T + G @ model.Qc @ G.T).ravel()

    jumps = {float(t): J for t, J in model.jumps if times[0] < t < times[-1]}
    inside = boundaries[(boundaries > times[0]) & (boundaries < times[-1])]
    events = np.union1d(np.union1d(times, fixes), np.union1d(inside, list(jumps)))
    P = np.array(model.P0, dtype=float)
    out = {}
    for i, t in enumerate(events.tolist()):
        if t in jumps:
            P = jumps[t] @ P @ jumps[t].T
        if t in times:
            out[t] = P.copy()
        if t in fixes:
            H = gnss.H_series(np.array([t]))[0]
            K = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
            A = np.eye(n) - K @ H
            P = A @ P @ A.T + K @ R @ K.T
        if i + 1 < len(events):
            solution = solve_ivp(rhs, (t, events[i + 1]), P.ravel(), method="DOP853",
                                 rtol=1e-10, atol=1e-30, args=(t, events[i + 1]))
            assert solution.status == 0
            P = solution.y[:, -1].reshape(n, n)
            P = 0.5 * (P + P.T)
    return np.array([out[t] for t in times.tolist()])


def test_aided_orbit_with_noises_unequal_per_axis_follows_a_kalman_loop(tmp_path):
    # 30 m/s at 6 deg/s for 2 min, fixes at 1 Hz: the pieces are the 1 s between fixes, over
    # which the body turns 6 deg. The steps once took a piece's noise as constant (the mean of
    # its values at two Gauss points): 1.1e-4 off here; with G at every node of a step's
    # quadrature, 2.5e-8.
    path = tmp_path / "orbit.toml"
    path.write_text('title = "aided orbit"\n[mission]\nduration = "2 min"\n'
                    'output_step = "1 s"\nstart = { latitude = "45 deg", longitude = "10 deg",'
                    ' altitude = "500 m" }\n[[mission.segments]]\nduration = "2 min"\n'
                    'speed = "30 m/s"\nheading = "0 deg"\nturn_rate = "6 deg/s"\n'
                    + GENERATED_STRAPDOWN +
                    '[aiding]\nrate = "1 Hz"\nposition = "1.5 m"\nvelocity = "0.05 m/s"\n')
    spec = load_spec(str(path))
    gnss = gnss_measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)
    assert gnss.model.varies_G
    times, share_times, _ = time_grids(spec)
    result = propagate_aided(gnss, spec, times, share_times)
    reference = kalman_loop(gnss, times, fix_times(spec.aiding, spec.mission.duration))
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    got = np.sqrt(np.clip(np.diagonal(result.P, axis1=1, axis2=2), 0.0, None))[1:]
    reached = expected > 1e-9 * expected.max(axis=0, keepdims=True)
    error = np.abs(got[reached] / expected[reached] - 1).max()
    assert error < 1e-6, f"{error:.2e}"


def test_outputs_and_fixes_inside_pieces_follow_a_kalman_loop(tmp_path):
    # A turn at -5 deg/s, then a speed step into a turn at 4 deg/s; fixes at 0.7 Hz with a
    # 30 s outage, outputs every 0.3 s: fixes and outputs fall inside the pieces. A step to a
    # time inside a piece once took the piece's constant F, wrong at first order in F's
    # variation, and each fix inside a piece restarted that error: 1.8e-4 off here (1.1e-3
    # on the shipped uav-selection-aided example). With the steps mapped by inner_step_maps
    # and the residual judged over the piece's quarters: 1.9e-5, within the tolerance 1e-4.
    path = tmp_path / "inside.toml"
    path.write_text('title = "fixes inside pieces"\n[mission]\nduration = "100 s"\n'
                    'output_step = "0.3 s"\nstart = { latitude = "45 deg", longitude = "10 deg",'
                    ' altitude = "500 m" }\n'
                    '[[mission.segments]]\nduration = "60 s"\nspeed = "10 m/s"\n'
                    'heading = "0 deg"\nturn_rate = "-5 deg/s"\n'
                    '[[mission.segments]]\nduration = "40 s"\nspeed = "25 m/s"\n'
                    'heading = "0 deg"\nturn_rate = "4 deg/s"\n'
                    + GENERATED_STRAPDOWN +
                    '[aiding]\nrate = "0.7 Hz"\nposition = "1.5 m"\nvelocity = "0.05 m/s"\n'
                    'outages = [{ start = "40 s", duration = "30 s" }]\n')
    spec = load_spec(str(path))
    trajectory = nominal_trajectory(spec)
    gnss = gnss_measurements(build_model(spec, trajectory), spec.aiding)
    times, share_times, _ = time_grids(spec)
    result = propagate_aided(gnss, spec, times, share_times)
    fixes = fix_times(spec.aiding, spec.mission.duration)
    inside = [p for p in result.pieces
              if np.any((fixes > p.start) & (fixes < p.end)) and p.D.any()]
    assert inside, "no fix falls inside a piece whose F varies: the case tests nothing"
    reference = kalman_loop(gnss, times, fixes, np.asarray(trajectory.segment_times))
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    got = np.sqrt(np.clip(np.diagonal(result.P, axis1=1, axis2=2), 0.0, None))[1:]
    reached = expected > 1e-9 * expected.max(axis=0, keepdims=True)
    error = np.abs(got[reached] / expected[reached] - 1).max()
    assert error < 1e-4, f"{error:.2e}"
