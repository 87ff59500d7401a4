"""Van Loan steps and propagation on small canonical systems with known answers."""

import numpy as np
import pytest

from budget.engine.covariance import check_covariance, propagate, propagate_ode, stationary_variance
from budget.engine.piece_steps import column_noises
from budget.engine.pieces import DEFAULT_TOLERANCE, Piece, constant_pieces
from budget.engine.steps import unit_noises, van_loan


def constant(F):
    """F_series of a constant F."""
    return lambda times: np.broadcast_to(F, (len(times),) + F.shape).copy()


def test_gauss_markov_step_is_the_discrete_form():
    # x' = -x/tau + w, q = 2 sigma²/tau: Phi = exp(-dt/tau), Qd = sigma² (1 - exp(-2 dt/tau))
    sigma, tau, dt = 0.3, 600.0, 37.0
    phi, qd = van_loan(np.array([[-1 / tau]]), np.array([[2 * sigma**2 / tau]]), dt)
    assert phi[0, 0] == pytest.approx(np.exp(-dt / tau), rel=1e-14)
    assert qd[0, 0] == pytest.approx(sigma**2 * (1 - np.exp(-2 * dt / tau)), rel=1e-12)


def test_double_integrator_step():
    # position/velocity driven by white acceleration q: Qd = q [[dt³/3, dt²/2], [dt²/2, dt]]
    q, dt = 0.7, 3.0
    F = np.array([[0.0, 1.0], [0.0, 0.0]])
    phi, qd = van_loan(F, np.array([[0.0, 0.0], [0.0, q]]), dt)
    assert np.allclose(phi, [[1, dt], [0, 1]], rtol=1e-14)
    assert np.allclose(qd, q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]), rtol=1e-12)


def test_unit_noises_add_up_to_the_total():
    rng = np.random.default_rng(1)
    F = rng.normal(size=(4, 4)) * 0.1
    G = rng.normal(size=(4, 3))
    qc = np.array([0.5, 2.0, 0.1])
    _, parts = van_loan(F, unit_noises(G, np.arange(3)), 2.5)
    _, total = van_loan(F, G @ np.diag(qc) @ G.T, 2.5)
    assert np.allclose(np.einsum("j,jab->ab", qc, parts), total, rtol=1e-12, atol=1e-15)


def test_quadrature_of_rank_one_noises_matches_van_loan():
    # double integrator: q [[dt³/3, dt²/2], [dt²/2, dt]] per unit input; and a random system
    F = np.array([[0.0, 1.0], [0.0, 0.0]])
    phi, qd = column_noises(F, np.array([[0.0, 1.0]]), 7.0)
    assert np.allclose(phi, [[1, 7], [0, 1]], rtol=1e-14)
    assert np.allclose(qd[0], [[7**3 / 3, 7**2 / 2], [7**2 / 2, 7]], rtol=1e-12)
    rng = np.random.default_rng(2)
    F = rng.normal(size=(5, 5)) * 0.05 - 0.02 * np.eye(5)
    G = rng.normal(size=(5, 3))
    for dt in (1.0, 60.0):
        phi, qd = column_noises(F, G.T, dt)
        phi_vl, qd_vl = van_loan(F, unit_noises(G, np.arange(3)), dt)
        assert np.allclose(phi, phi_vl, rtol=1e-12, atol=1e-14)
        assert np.allclose(qd, qd_vl, rtol=1e-10, atol=1e-13 * np.abs(qd_vl).max())


def test_lyapunov_gives_the_gauss_markov_variance():
    sigma, tau = 2.5e-6, 1800.0
    assert stationary_variance(1 / tau, 2 * sigma**2 / tau) == pytest.approx(sigma**2, rel=1e-12)


def test_gauss_markov_settles_at_its_stationary_variance():
    sigma, tau = 0.2, 50.0
    times = np.arange(0.0, 2001.0, 10.0)
    result = propagate(constant(np.array([[-1 / tau]])), np.eye(1),
                       np.array([[2 * sigma**2 / tau]]), np.zeros((1, 1)), np.zeros((1, 1)),
                       np.array([[2 * sigma**2 / tau]]), times, times[::6])
    lyap = stationary_variance(1 / tau, 2 * sigma**2 / tau)
    assert result.P[-1, 0, 0] == pytest.approx(lyap, rel=1e-12)
    expected = sigma**2 * (1 - np.exp(-2 * times / tau))
    assert np.allclose(result.P[:, 0, 0], expected, rtol=1e-10, atol=0)


def schuler_toy(t):
    """A single-channel Schuler loop with a shaping state and a time-varying coupling (N,)."""
    w2 = 9.8 / 6.371e6
    t = np.asarray(t, dtype=float)
    F = np.zeros((len(t), 3, 3))
    F[:, 0, 1] = 1.0
    F[:, 1, 0] = -w2
    F[:, 1, 2] = 1.0 + 0.3 * np.sin(2 * np.pi * t / 1800.0)
    F[:, 2, 2] = -1.0 / 300.0
    return F


TOY_G = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
TOY_QC = np.diag([1e-6, 2 * (1e-4) ** 2 / 300.0])
TOY_P0 = np.diag([25.0, 0.01, 1e-8])
TOY_SOURCE_P0 = np.array([[25.0, 0, 0], [0, 0.01, 0], [0, 0, 1e-8], [0, 0, 0]])
TOY_SOURCE_QC = np.array([[0, 0], [0, 0], [0, TOY_QC[1, 1]], [TOY_QC[0, 0], 0]])


def propagate_toy(times, tolerance, source_times=None):
    return propagate(schuler_toy, TOY_G, TOY_QC, TOY_P0, TOY_SOURCE_P0, TOY_SOURCE_QC, times,
                     times if source_times is None else source_times, tolerance=tolerance)


def test_time_varying_system_against_solve_ivp():
    times = np.arange(0.0, 3601.0, 20.0)
    reference = propagate_ode(schuler_toy, TOY_G @ TOY_QC @ TOY_G.T, TOY_P0, times,
                              rtol=1e-12, atol=1e-18)
    result = propagate_toy(times, tolerance=1e-8)
    sigma = np.sqrt(np.diagonal(result.P, axis1=1, axis2=2))
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))
    assert np.allclose(sigma, expected, rtol=1e-6, atol=0)


def test_subdivision_converges_at_display_precision():
    # tightening the error tolerance (so shortening the pieces where F varies) brings the
    # sigmas ever closer to solve_ivp; at the default, within the tolerance, far below the
    # rounding step of three significant digits (5e-4 relative). The sources are kept every
    # 15 min only, since every source time cuts the pieces where F varies.
    times = np.arange(0.0, 3601.0, 20.0)
    reference = propagate_ode(schuler_toy, TOY_G @ TOY_QC @ TOY_G.T, TOY_P0, times,
                              rtol=1e-12, atol=1e-18)
    expected = np.sqrt(np.diagonal(reference, axis1=1, axis2=2))[1:]
    errors = []
    for factor in (512, 64, 8, 1, 1 / 8):
        result = propagate_toy(times, DEFAULT_TOLERANCE * factor, times[::45])
        sigma = np.sqrt(np.diagonal(result.P, axis1=1, axis2=2))[1:]
        errors.append(np.max(np.abs(sigma / expected - 1)))
    assert all(later < earlier for earlier, later in zip(errors[:-1], errors[1:]))
    assert errors[0] > 5e-4 and errors[3] < DEFAULT_TOLERANCE


def test_sources_add_up_to_the_total_at_every_time():
    times = np.arange(0.0, 3601.0, 20.0)
    result = propagate_toy(times, tolerance=DEFAULT_TOLERANCE)
    total = result.source_P.sum(axis=1)
    for i in range(3):
        assert np.allclose(total[:, i, i], result.P[:, i, i], rtol=1e-9, atol=0)


def test_pieces_cover_the_span_and_find_constant_stretches():
    F = np.array([[0.0, 1.0], [-1e-6, 0.0]])
    pieces = constant_pieces(constant(F), 0.0, 7200.0, breakpoints=(1000.0,))
    assert len(pieces) == 1 and (pieces[0].start, pieces[0].end) == (0.0, 7200.0)
    pieces = constant_pieces(schuler_toy, 0.0, 1800.0, tolerance=1e-7)
    assert pieces[0].start == 0.0 and pieces[-1].end == 1800.0
    assert all(a.end == b.start for a, b in zip(pieces[:-1], pieces[1:]))
    assert len(pieces) > 50


def test_covariance_check_catches_a_negative_eigenvalue():
    check_covariance(np.array([[4.0, 1.9], [1.9, 1.0]]))
    with pytest.raises(ValueError, match="positive semi-definite"):
        check_covariance(np.array([[4.0, 2.1], [2.1, 1.0]]))
    with pytest.raises(ValueError, match="symmetric"):
        check_covariance(np.array([[4.0, 1.0], [0.0, 1.0]]))


def test_sources_seen_through_rows_equal_the_full_matrices_seen_through_them(monkeypatch):
    # a constant F over a long run of equal source steps takes the projected route (row
    # products only); a time-varying one the general route; both must give R P_s R' of the
    # full propagation, and the sources must add up to R P R'
    from budget.engine import sources

    runs = []
    projected = sources._project_source_run
    monkeypatch.setattr(sources, "_project_source_run",
                        lambda *args: runs.append(len(args[4])) or projected(*args))
    rows = np.array([[1.0, 0.0, 0.0], [0.3, 0.0, 1.0]])
    times = np.arange(0.0, 7201.0, 30.0)
    for F_series in (constant(schuler_toy(np.array([0.0]))[0]), schuler_toy):
        full = propagate(F_series, TOY_G, TOY_QC, TOY_P0, TOY_SOURCE_P0, TOY_SOURCE_QC, times,
                         times[::2])
        seen = propagate(F_series, TOY_G, TOY_QC, TOY_P0, TOY_SOURCE_P0, TOY_SOURCE_QC, times,
                         times[::2], source_rows=lambda t: np.broadcast_to(rows, (len(t), 2, 3)))
        expected = np.einsum("an,ksnm,bm->ksab", rows, full.source_P, rows)
        scale = np.abs(expected).max(axis=(1, 2, 3))[:, None, None, None]
        assert np.allclose(seen.source_P / scale, expected / scale, rtol=0, atol=1e-11)
        total = np.einsum("an,knm,bm->kab", rows, full.P[::2], rows)
        assert np.allclose(seen.source_P.sum(axis=1), total, rtol=1e-9, atol=0)
    assert runs == [120]             # the constant F's whole run, projected


def test_a_subdivision_that_never_converges_stops_with_an_error(monkeypatch):
    # an error measure that never shrinks (every part fails at every level) would cut down to
    # the 1 ms floor in ever more parts; the level that would exceed the memory bound stops it
    from budget.engine import pieces

    def failing(samples, lengths, references, with_inner=True):
        return np.full(len(lengths), 1e6), np.zeros(len(lengths))

    monkeypatch.setattr(pieces, "piece_errors", failing)
    monkeypatch.setattr(pieces, "MAX_CANDIDATES", 5 * 9 * 8 * 5000)    # 5000 of 3 states
    with pytest.raises(RuntimeError, match="do not converge"):
        constant_pieces(schuler_toy, 0.0, 1800.0, interpolated=True)


def test_a_piece_with_its_own_G_takes_the_mean_noise_of_its_gauss_points():
    # A noise input turning by 40 deg between the Gauss points: each unit input's discrete
    # noise is the mean of the two Van Loan noises of G1 e_j e_j' G1' and G2 e_j e_j' G2'
    # (lifted by I + D), and the total noise G Qc G' the mean of the two; the noise of the
    # mean G would be cos^2(20 deg) = 0.88 of it in the turning plane.
    rng = np.random.default_rng(3)
    F = 0.05 * rng.standard_normal((4, 4))
    D = 0.01 * rng.standard_normal((4, 4))
    turn = np.radians(40.0)
    rotation = np.eye(4)
    rotation[:2, :2] = [[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]
    G1 = rng.standard_normal((4, 3))
    G2 = rotation @ G1
    Qc = np.diag([0.3, 1.2, 0.7])
    piece = Piece(0.0, 8.0, F, D, np.array([G1, G2]))
    inputs = np.array([0, 2])
    phi, unit = piece.unit_noises(np.zeros((4, 3)), inputs, 8.0)
    lift = np.eye(4) + D
    for j, noise in zip(inputs, unit):
        expected = np.mean([van_loan(F, lift @ np.outer(G[:, j], G[:, j]) @ lift.T, 8.0)[1]
                            for G in (G1, G2)], axis=0)
        np.testing.assert_allclose(noise, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_allclose(phi, van_loan(F, np.zeros((4, 4)), 8.0)[0], rtol=1e-12)
    # the total noise, one Van Loan step of the lifted input_noise, is the unit noises
    # weighted by the intensities (a second route: exponentials of 2n against quadrature)
    _, all_units = piece.unit_noises(np.zeros((4, 3)), np.arange(3), 8.0)
    _, total = van_loan(F, piece.noise(piece.input_noise(None, Qc)), 8.0)
    np.testing.assert_allclose(total, np.tensordot(np.diag(Qc), all_units, 1), rtol=1e-9,
                               atol=1e-12 * np.abs(total).max())


def test_steps_inside_a_piece_are_exact_to_first_order_in_the_variation_of_F():
    # F(t) = A + B sin(w t) over a 10 s piece: the piece's constant Magnus F takes a step
    # from its start to an inner time with an error first order in F's variation; mapped by
    # inner_step_maps, (I + C(x)) expm(F x h), it is exact to that order, and the maps vanish
    # at the piece's end, so steps chain to the piece's own transition.
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm

    from budget.engine.pieces import inner_step_maps, magnus_pieces, sampled

    rng = np.random.default_rng(3)
    A, B = 0.004 * rng.normal(size=(2, 4, 4))
    w, h = 0.1, 10.0

    def F_series(at):
        return A + np.sin(w * np.asarray(at))[:, None, None] * B

    samples = sampled(F_series, np.array([0.0]), np.array([h]))
    piece = magnus_pieces([(0.0, h)], samples)[0]
    for x in (0.25, 0.5, 0.8):
        exact = solve_ivp(lambda t, y: (F_series([t])[0] @ y.reshape(4, 4)).ravel(), (0.0, x * h),
                          np.eye(4).ravel(), rtol=1e-12, atol=1e-14).y[:, -1].reshape(4, 4)
        plain = expm(piece.F * x * h)
        _, after, _ = inner_step_maps(samples, np.array([h]), piece.D[None],
                                      np.array([0.0]), np.array([x]))
        mapped = after[0] @ plain
        plain_error = np.abs(plain - exact).max()
        assert plain_error > 1e-3
        assert np.abs(mapped - exact).max() < plain_error / 30      # 90x to 220x here
    _, at_end, _ = inner_step_maps(samples, np.array([h]), piece.D[None],
                                      np.array([0.0]), np.array([1.0]))
    np.testing.assert_allclose(at_end[0], np.eye(4), atol=1e-12)


@pytest.mark.parametrize("name", ["transport-nav-grade.toml", "car-city-loop-level.toml",
                                  "delivery-drone-strapdown.toml"])
def test_the_block_of_the_output_states_is_that_of_the_whole_propagation(name):
    """``output_states`` keeps at the outputs only the block of P that the outputs read; it
    must be that block of the whole propagation, through runs of equal steps, interpolated
    pieces, turns and velocity steps alike (a platform cruise with a turn, a strapdown car's
    city loop with its stops, a strapdown drone)."""
    from pathlib import Path

    from budget.engine.analysis import build_model, nominal_trajectory, propagate_model, time_grids
    from budget.spec.loader import load_spec

    spec = load_spec(str(Path(__file__).parents[1] / "specs" / name))
    model = build_model(spec, nominal_trajectory(spec))
    times, share_times, _ = time_grids(spec)
    whole = propagate_model(model, times, share_times)
    read = np.array([0, 2, 3, 5, 6, 7, 8])
    block = propagate_model(model, times, share_times, output_states=read)
    expected = whole.P[:, read[:, None], read]
    sigma = np.sqrt(np.diagonal(expected, axis1=1, axis2=2))
    scale = sigma[:, :, None] * sigma[:, None, :]
    assert block.P.shape == (len(times), len(read), len(read))
    assert (np.abs(block.P - expected) <= 1e-12 * scale).all()
    assert np.array_equal(block.source_P, whole.source_P)


@pytest.mark.parametrize("output_states", [None, [0], [0, 1]])
def test_a_covariance_that_is_not_psd_outside_the_kept_block_is_still_refused(output_states):
    # the check reads the whole P at sampled outputs, not the block kept for the outputs
    P0 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 2.0], [0.0, 2.0, 1.0]])   # not PSD in 1, 2
    times = np.arange(0.0, 11.0)
    with pytest.raises(ValueError, match="not positive semi-definite"):
        propagate(lambda t: np.zeros((np.size(t), 3, 3)), np.eye(3), np.diag([1e-4] * 3), P0,
                  np.zeros((1, 3)), np.zeros((1, 3)), times, times, output_states=output_states)
