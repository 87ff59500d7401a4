"""Ranking by size with near-equal sizes in a fixed order (budget.ranking)."""

import numpy as np

from budget.engine.budget import budget_of
from budget.ranking import RANK_TIE, ranked


def test_distinct_sizes_rank_largest_first():
    assert ranked([0.1, 0.5, 0.3, 0.0], ["a", "b", "c", "d"]) == [1, 2, 0, 3]


def test_sizes_equal_but_for_rounding_keep_the_given_order_either_way_round():
    for tiny in (1e-15, -1e-15, 1e-12, -1e-12):
        values = [0.2, 0.05 * (1 + tiny), 0.05, 0.7]
        assert ranked(values, ["w", "x", "y", "z"]) == [3, 0, 1, 2]
        assert ranked(values, ["w", "y", "x", "z"]) == [3, 0, 2, 1]


def test_a_real_difference_is_not_a_tie():
    values = [0.05, 0.05 * (1 + 100 * RANK_TIE)]
    assert ranked(values, ["a", "b"]) == [1, 0]


def test_an_infinite_size_ranks_first_and_the_rest_keep_their_scale():
    assert ranked([0.1, 0.5, 0.1 * (1 + 1e-13), float("inf")], [0, 1, 2, 3]) == [3, 1, 0, 2]


def test_rounding_residues_near_zero_tie_with_zero():
    values = [0.9, 3e-17, 0.0, -2e-17, 0.1]
    assert ranked(values, ["a", "b", "c", "d", "e"]) == [0, 4, 1, 2, 3]


def test_budget_ranks_equal_sources_in_spec_order_whichever_rounds_larger():
    """Two sources of one size at rest (the x and y accelerometer biases): rank by spec order."""
    Y = np.zeros((3, 3, 3))
    Y[:, 0, 0] = Y[:, 1, 1] = [4.0, 9.0, 4.0]
    for noise in (+1e-14, -1e-14):
        Z = Y.copy()
        Z[2, 0, 0] *= 1 + noise
        ranks = [s.rank for s in budget_of(("accel.bias.x", "gyro.bias.x", "accel.bias.y"), Z, 60.0).sources]
        assert ranks == [2, 1, 3]
