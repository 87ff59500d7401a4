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
from budget.model.aiding import measurements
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
    gnss = measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)
    assert gnss.model.varies_G
    times, share_times, _ = time_grids(spec)
    result = propagate_aided(gnss, times, share_times)
    reference = kalman_loop(gnss, times, gnss.fixes)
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
    # and the pieces judged by the residual against a coarse run of the filter: 2.7e-6.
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
    gnss = measurements(build_model(spec, trajectory), spec.aiding)
    times, share_times, _ = time_grids(spec)
    result = propagate_aided(gnss, times, share_times)
    fixes = gnss.fixes
    inside = [p for p in result.pieces
              if np.any((fixes > p.start) & (fixes < p.end)) and p.D.any()]
    assert inside, "no fix falls inside a piece whose F varies: the case tests nothing"
    reference = kalman_loop(gnss, times, fixes, np.asarray(trajectory.segment_times))
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    got = np.sqrt(np.clip(np.diagonal(result.P, axis1=1, axis2=2), 0.0, None))[1:]
    reached = expected > 1e-9 * expected.max(axis=0, keepdims=True)
    error = np.abs(got[reached] / expected[reached] - 1).max()
    assert error < 1e-4, f"{error:.2e}"


def _toy_step(variation: float, turning: bool, start: float, end: float):
    """The filter's step from the fraction ``start`` to ``end`` of one 10 s piece of a toy
    model, F(t) = variation (sin(0.05 t) B + (t / 10)² E), its noise input turning at
    0.05 rad/s or not, against solve_ivp of Phi' = F Phi and Q' = F Q + Q F' + G Qc G' from
    Q = 0: the largest errors of Phi and Qd, each relative to its largest entry."""
    import types

    from budget.engine.filter import _Steps
    from budget.engine.pieces import G_POINTS, magnus_pieces, sampled

    rng = np.random.default_rng(1)
    n, h = 4, 10.0
    B, E = rng.normal(size=(2, n, n))
    G0, G1 = rng.normal(size=(2, n, 2))
    Qc = np.diag([1.0, 0.5])

    def F_series(at):
        at = np.asarray(at, dtype=float)[:, None, None]
        return variation * (np.sin(0.05 * at) * B + (at / h) ** 2 * E)

    def G_series(at):
        at = np.asarray(at, dtype=float)[:, None, None]
        return np.cos(0.05 * at) * G0 + np.sin(0.05 * at) * G1 if turning else G0 + 0 * at

    samples = sampled(F_series, np.array([0.0]), np.array([h]))
    g = sampled(G_series, np.array([0.0]), np.array([h]), G_POINTS) if turning else None
    piece = magnus_pieces([(0.0, h)], samples, g)[0]
    model = types.SimpleNamespace(F_series=F_series, Qc=Qc, G=G0, G_series=G_series,
                                  varies_G=turning, states=list(range(n)))
    steps = _Steps((piece,), model)
    t, dt = start * h, (end - start) * h
    steps.prepare([(0, t, dt)])
    phi, _, qd, _ = steps(0, dt, t)

    def rhs(s, y):
        F, G = F_series([s])[0], G_series([s])[0]
        Phi, Q = y[:n * n].reshape(n, n), y[n * n:].reshape(n, n)
        return np.r_[(F @ Phi).ravel(), (F @ Q + Q @ F.T + G @ Qc @ G.T).ravel()]

    exact = solve_ivp(rhs, (t, t + dt), np.r_[np.eye(n).ravel(), np.zeros(n * n)],
                      method="DOP853", rtol=1e-12, atol=1e-15).y[:, -1]
    Phi, Q = exact[:n * n].reshape(n, n), exact[n * n:].reshape(n, n)
    return np.abs(phi - Phi).max() / np.abs(Phi).max(), np.abs(qd - Q).max() / np.abs(Q).max()


def test_a_step_inside_a_piece_is_exact_to_first_order_in_the_variation_of_F():
    # From 0.2 to 0.7 of the piece: halving F's variation must quarter the errors of the
    # step's transition and noise (second order), whether the noise input turns (steps by
    # quadrature, the noise mapped at every node) or not (the noise mapped once, K). A map
    # left out, or a wrong K, leaves a first-order error that only halves.
    for turning in (False, True):
        coarse = _toy_step(0.01, turning, 0.2, 0.7)
        fine = _toy_step(0.005, turning, 0.2, 0.7)
        for name, big, small in zip(("Phi", "Qd"), coarse, fine):
            assert big / small > 3.5, f"turning {turning}, {name}: {big:.2e} -> {small:.2e}"
