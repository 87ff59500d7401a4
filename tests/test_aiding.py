"""The GNSS-aided covariance analysis against sources that share none of its numerics.

- a Kalman filter written here (the textbook P - K H P update, separate predict and update)
  run on the same discrete system (Phi, Qd, H, R) as the product: the outputs agree to 1e-9;
- scipy.linalg.solve_discrete_are: a stationary aided case reaches its steady state;
- additivity: the per-source covariances, propagated through the same closed loop, add up to
  the filter's covariance to 1e-9 at every output;
- a linear Monte Carlo with the filter in the loop (sampled initial error, process noise and
  GNSS noise; the estimate updated with the product's gains): the sample variance of the
  estimation error falls inside the 99.9 % chi-square interval of the product's variance, and
  a sigma inflated by 15 % falls outside it;
- physics: the position sigma during fixes stays below the fix sigma and near it; a stationary
  vehicle barely learns its azimuth in 10 minutes, an acceleration or a turn teaches it; in an
  outage the drift of an accelerometer bias grows about as t^2, that of a gyro bias as t^3.
"""

import dataclasses

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from budget.engine.analysis import analyse, nominal_trajectory, propagate_aided, time_grids
from budget.engine.covariance import covariance_references
from budget.engine.filter import Trace, aided_propagate
from budget.model.aiding import measurements
from budget.model.core import ALT, VU
from budget.model.platform import build_model
from budget.spec.loader import parse_spec

TACTICAL = {"gyro": {"bias": "1 deg/h", "arw": "0.1 deg/sqrt(h)"},
            "accel": {"bias": "1 mg", "vrw": "0.05 m/s/sqrt(h)"}}
ALIGNMENT = {"tilt": "0.05 deg", "azimuth": "1 deg", "velocity": "0.1 m/s", "position": "2 m"}


def make_spec(segments=(), imu=TACTICAL, aiding=None, duration="10 min", mode="reference",
              alignment=ALIGNMENT, output_step="10 s", vertical=None):
    document = {
        "title": "aided", "mission": {
            "duration": duration, "output_step": output_step, "segments": list(segments),
            "start": {"latitude": "50 deg", "longitude": "30 deg", "altitude": "100 m"}},
        "imu": imu, "alignment": alignment, "vertical": vertical or {"mode": mode},
        "aiding": aiding or {"rate": "1 Hz", "position": "1.5 m"}}
    return parse_spec(document, "aided.toml")


def aided(spec):
    """The aided model and its propagation on the spec's grids, with the discrete trace."""
    gnss = measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)
    times, share_times, _ = time_grids(spec)
    trace = Trace([])
    return gnss, propagate_aided(gnss, times, share_times, trace=trace), trace


FLIGHT = [{"duration": "2 min", "speed": "40 m/s", "heading": "10 deg", "climb_rate": "2 m/s"},
          {"duration": "1 min", "speed": "40 m/s", "heading": "10 deg", "turn_rate": "3 deg/s"},
          {"duration": "2 min", "speed": "55 m/s", "heading": "190 deg",        # a speed step
           "acceleration": "0.1 m/s^2"}]
FULL_IMU = {"gyro": {"bias": "1 deg/h", "markov": {"sigma": "0.5 deg/h", "tau": "10 min"},
                     "arw": "0.1 deg/sqrt(h)", "rate_random_walk": "0.5 deg/h/sqrt(h)"},
            "accel": {"bias": "1 mg", "markov": {"sigma": "0.1 mg", "tau": "5 min"},
                      "vrw": "0.05 m/s/sqrt(h)"}}
FULL_AIDING = {"rate": "1 Hz", "position": ["1.5 m", "1.5 m", "3 m"], "velocity": "0.05 m/s",
               "position_markov": {"sigma": "1 m", "tau": "10 min"},
               "outages": [{"start": "150 s", "duration": "45.5 s"}]}


@pytest.fixture(scope="module")
def flight():
    """A 5 min flight with climb, turn, speed step, baro loop, every term, one outage."""
    spec = make_spec(FLIGHT, imu=FULL_IMU, aiding=FULL_AIDING, duration="5 min",
                     output_step="1 s", alignment={**ALIGNMENT, "altitude": "5 m"},
                     vertical={"mode": "baro", "loop_time_constant": "60 s",
                               "baro": {"bias": "5 m", "markov": {"sigma": "1 m",
                                                                  "tau": "5 min"}}})
    return spec, *aided(spec)


def relative(A, B):
    """Largest |A - B| of covariance stacks in correlation units of B."""
    d = np.sqrt(np.clip(np.einsum("...ii->...i", B), 1e-300, None))
    return float(np.max(np.abs(A - B) / (d[..., :, None] * d[..., None, :])))


def test_independent_filter_agrees(flight):
    """A filter written here, on the product's Phi, Qd, H, R and jumps, in the textbook form."""
    spec, gnss, propagation, trace = flight
    P = gnss.model.P0.copy()
    outputs = {}
    for kind, first, second in trace.operations:
        if kind == "step":
            P = first @ P @ first.T + second
        elif kind == "fix":
            H, R = first, second
            K = np.linalg.solve(H @ P @ H.T + R, H @ P).T
            P = P - K @ H @ P
            P = 0.5 * (P + P.T)
        elif kind == "jump":
            P = first @ P @ first.T
        else:
            outputs[first] = P.copy()
    assert len(outputs) == len(propagation.times)
    assert any(kind == "jump" for kind, _, _ in trace.operations)
    mine = np.array([outputs[k] for k in range(len(propagation.times))])
    assert relative(propagation.P, mine) < 1e-9


def test_sources_add_up_to_the_filter(flight):
    spec, gnss, propagation, _ = flight
    at = np.searchsorted(propagation.times, propagation.source_times)
    assert len(gnss.model.sources) == 41
    names = {s.name for s in gnss.model.sources}
    assert {"gnss.position.up", "gnss.velocity.north", "gnss.position_markov.up"} <= names
    assert relative(propagation.source_P.sum(axis=1), propagation.P[at]) < 1e-9


def test_budget_adds_up_in_results(flight):
    spec = flight[0]
    results = analyse(spec).results
    times = np.array(results["times_s"])
    (outage,) = results["outages"]
    assert outage["end_s"] == 195.5 and sorted(outage["drms_m"]) == ["10", "30", "end"]
    ends = [b for b in results["budgets"] if b["at_s"] == 196.0]      # the first fix after it
    assert len(ends) == 1
    north = sum(s["north_var_m2"] for s in ends[0]["sources"])
    sigma = np.array(results["sigma"]["north_m"])[times == 196.0][0]
    assert north == pytest.approx(sigma**2, rel=1e-9)
    assert sum(s["drms_share"] for s in ends[0]["sources"]) == pytest.approx(1.0, abs=1e-9)


def test_stationary_case_reaches_the_riccati_steady_state():
    """Constant Phi, Qd, H, R: the priors converge to solve_discrete_are's solution.

    At rest the azimuth is learnt only through Earth rate (gyrocompassing), as fast as the
    vertical gyro's noise makes it forget: a noisy z gyro ([0.01, 0.01, 3] deg/sqrt(h)) and no
    accelerometer bias (inseparable from tilt at rest) make the steady state near in 30 min."""
    imu = {"gyro": {"arw": ["0.01 deg/sqrt(h)", "0.01 deg/sqrt(h)", "3 deg/sqrt(h)"],
                    "markov": {"sigma": "0.01 deg/h", "tau": "1 min"}},
           "accel": {"vrw": "0.05 m/s/sqrt(h)"}}
    spec = make_spec(imu=imu, duration="30 min", output_step="5 min",
                     aiding={"rate": "1 Hz", "position": "1 m", "velocity": "0.02 m/s"})
    gnss, propagation, trace = aided(spec)
    steps = [(a, b) for kind, a, b in trace.operations if kind == "step"]
    fixes = [(a, b) for kind, a, b in trace.operations if kind == "fix"]
    phi, qd = steps[-1]
    H, R = fixes[-1]
    assert all(np.array_equal(phi, p) for p, _ in steps[-100:])
    keep = np.setdiff1d(np.arange(len(phi)), [VU, ALT])     # held at zero in reference mode
    index = np.ix_(keep, keep)
    X = solve_discrete_are(phi[index].T, H[:, keep].T, qd[index], R)
    assert relative(propagation.P[-1][index], X) < 1e-9
    assert relative(propagation.P[1][index], X) > 1e-4     # 5 min in, not there yet


def test_monte_carlo_with_the_filter_in_the_loop():
    """Truth x and estimate xh run separately: x <- Phi x + w, z = H x + v, xh <- xh + K (z -
    H xh) with the product's gains, xh <- Phi xh; the error x - xh against the product's P."""
    spec = make_spec(FLIGHT, duration="5 min", output_step="1 s",
                     aiding={"rate": "1 Hz", "position": "1.5 m", "velocity": "0.1 m/s",
                             "outages": [{"start": "150 s", "duration": "60 s"}]})
    gnss, propagation, trace = aided(spec)
    runs, rng = 1200, np.random.default_rng(12)
    n = len(gnss.model.states)

    def root(M):
        values, vectors = np.linalg.eigh(0.5 * (M + M.T))
        return vectors * np.sqrt(np.clip(values, 0.0, None))

    x = rng.standard_normal((runs, n)) @ root(gnss.model.P0).T
    estimate = np.zeros((runs, n))
    errors = {}
    prior = None
    for kind, first, second in trace.operations:
        if kind == "output":
            prior = propagation.P[first]
            errors[first] = x - estimate
        elif kind == "fix":
            H, R = first, second
            K = prior @ H.T @ np.linalg.inv(H @ prior @ H.T + R)
            z = x @ H.T + rng.standard_normal((runs, len(R))) @ root(R).T
            estimate = estimate + (z - estimate @ H.T) @ K.T
        elif kind == "step":
            x = x @ first.T + rng.standard_normal((runs, n)) @ root(second).T
            estimate = estimate @ first.T
        else:
            x, estimate = x @ first.T, estimate @ first.T
    times = propagation.times
    C = gnss.model.C_series(times)
    low, high = chi2.ppf([0.0005, 0.9995], runs) / runs
    checked = 0
    for t in (140.0, 180.0, 210.0, 299.0):         # aided, in the outage, its end, re-aided
        k = int(np.searchsorted(times, t))
        for row in (0, 1):                          # north, east
            c = C[k, row]
            variance = c @ propagation.P[k] @ c
            sample = np.mean((errors[k] @ c) ** 2)
            assert low <= sample / variance <= high, (t, row, sample / variance)
            inflated = 1.15**2 * variance
            assert not low <= sample / inflated <= high, (t, row)
            checked += 1
    assert checked == 8


def test_position_sigma_during_fixes_is_near_the_fix_sigma():
    results = analyse(make_spec()).results
    times = np.array(results["times_s"])
    for key in ("north_m", "east_m"):
        sigma = np.array(results["sigma"][key])[times >= 60.0]
        assert np.all(sigma < 1.5) and np.all(sigma > 0.3 * 1.5), key   # fixes of 1.5 m


def azimuth_sigma(segments):
    results = analyse(make_spec(segments)).results
    azimuth = np.degrees(results["sigma"]["azimuth_rad"])
    return azimuth[0], azimuth[-1]


def test_azimuth_is_observable_only_with_a_manoeuvre():
    first, last = azimuth_sigma([])                          # stationary, 10 min of fixes
    assert first == pytest.approx(1.0) and last > 0.95
    accelerating = [{"duration": "4 min", "speed": "0 m/s", "heading": "0 deg"},
                    {"duration": "30 s", "speed": "0 m/s", "heading": "0 deg",
                     "acceleration": "2 m/s^2"},
                    {"duration": "330 s", "speed": "60 m/s", "heading": "0 deg"}]
    turning = [{"duration": "4 min", "speed": "30 m/s", "heading": "0 deg"},
               {"duration": "60 s", "speed": "30 m/s", "heading": "0 deg", "turn_rate": "3 deg/s"},
               {"duration": "5 min", "speed": "30 m/s", "heading": "180 deg"}]
    for segments in (accelerating, turning):
        assert azimuth_sigma(segments)[1] < 0.25


def test_outage_drift_grows_as_t2_and_t3():
    """20 s of fixes, then none: the accelerometer bias is hardly learnt and its row grows as
    b t^2 / 2, the level gyro bias's as g eps t^3 / 6 (Schuler bends both a little by 4 min)."""
    spec = make_spec([{"duration": "10 min", "speed": "60 m/s", "heading": "30 deg"}],
                     imu={"accel": {"bias": "1 mg"}, "gyro": {"bias": "1 deg/h"}},
                     alignment={"position": "2 m"},
                     aiding={"rate": "1 Hz", "position": "1.5 m",
                             "outages": [{"start": "20 s", "duration": "rest"}]})
    gnss = measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)
    offsets = np.array([120.0, 240.0])
    times = np.unique(np.concatenate([np.arange(0.0, 601.0, 10.0), 20.0 + offsets]))
    propagation = aided_propagate(gnss, times, times)
    k = np.searchsorted(times, 20.0 + offsets)
    C = gnss.model.C_series(times[k])[:, :2]
    names = [s.name for s in gnss.model.sources]

    def slope(name):
        Y = np.einsum("tin,tnm,tim->t", C, propagation.source_P[k, names.index(name)], C)
        return np.log(Y[1] / Y[0]) / 2 / np.log(offsets[1] / offsets[0])

    assert 1.7 < slope("accel.bias.x") < 2.1
    assert 2.6 < slope("gyro.bias.x") < 3.05


def test_no_fix_at_all_reproduces_the_unaided_analysis():
    """An outage over the whole mission: the sigmas and every source's budget row are those
    of the same spec without [aiding]. Both run the engine's pieces and steps; where F varies
    the filter cuts its pieces at its outputs while the unaided propagation interpolates
    them, two routes each within the 1e-4 tolerance of solve_ivp (here the unaided one to
    6e-8, the filter to 5e-5), so they agree to that tolerance, not to rounding."""
    aided_spec = make_spec(FLIGHT, imu=FULL_IMU, duration="5 min", output_step="1 s",
                           aiding={**FULL_AIDING, "outages": [{"start": "0 s",
                                                               "duration": "rest"}]})
    free = analyse(dataclasses.replace(aided_spec, aiding=None)).results
    results = analyse(aided_spec).results
    times = np.array(results["times_s"])
    kept = np.isin(times, free["times_s"])
    for key in ("north_m", "east_m", "azimuth_rad", "tilt_x_rad", "velocity_north_mps"):
        np.testing.assert_allclose(np.array(results["sigma"][key])[kept], free["sigma"][key],
                                   rtol=1e-4, atol=0)
    rows = {s["name"]: s for s in results["budgets"][-1]["sources"]}
    for row in free["budgets"][-1]["sources"]:
        assert rows[row["name"]]["north_var_m2"] == pytest.approx(row["north_var_m2"], rel=2e-4)
    assert all(rows[name]["north_var_m2"] == 0.0 for name in rows if name.startswith("gnss."))


def test_filter_references_leap_only_where_the_covariance_changes_slowly(monkeypatch):
    # The coarse run of the filter extrapolates a run of equal fix intervals once its
    # covariance changes slowly; fix by fix to the end (DRIFT = 0) it must give nearly the
    # same references: at the stretches' ends and around their middle fixes, before and
    # after (they are scales to judge pieces by: a few per cent is close enough).
    from budget.engine import filter_references as module

    spec = make_spec([{"duration": "20 min", "speed": "60 m/s", "heading": "30 deg"}],
                     duration="20 min", aiding={"rate": "1 Hz", "position": "1.5 m",
                                                "velocity": "0.1 m/s"})
    gnss = measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)
    model = gnss.model
    fixes = gnss.fixes
    bounds = np.array([[0.0, 100.0], [100.0, 700.0], [700.0, 1200.0]])
    noise = model.G @ model.Qc @ model.G.T

    updates = []
    update = module._update

    def counted(*args):
        updates.append(1)
        return update(*args)

    monkeypatch.setattr(module, "_update", counted)

    def run():
        updates.clear()
        references = module.filter_references(model.F_series, noise, model.P0, {}, fixes,
                                              gnss.stretch_H, gnss.R)(bounds)
        return references, len(updates)

    skipped, few = run()
    monkeypatch.setattr(module, "DRIFT", 0.0)
    stepped, every = run()
    assert every >= len(fixes) and few < 0.8 * every           # it did leap
    sigmas = [np.sqrt(np.diagonal(r, axis1=-2, axis2=-1)) for r in (skipped, stepped)]
    held = sigmas[1] > 0
    assert np.abs(sigmas[0][held] / sigmas[1][held] - 1).max() < 0.05     # 0.017 here
    # the fixes keep the position near the fix sigma, far below the unaided covariance's
    unaided = covariance_references(model.F_series, noise, model.P0)(bounds)
    east = model.states.index("dlon")
    assert stepped[2, 1, east, east] < 1e-2 * unaided[2, 1, east, east]
