"""results.json rounds every number to SIGNIFICANT digits by array arithmetic (``rounded``); the
numbers must be those of Python's own correctly rounded formatting, float(f"{v:.12g}"), bit
for bit, or two versions of the tool would write different bytes for the same analysis."""

import math
from fractions import Fraction

import numpy as np

from budget.engine.results import SIGNIFICANT, _plain_floats, rounded


def formatted(values: np.ndarray) -> np.ndarray:
    """The reference: each element through its decimal string."""
    return np.array([float(f"{v:.{SIGNIFICANT}g}") if math.isfinite(v) else v
                     for v in values.tolist()])


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return np.array_equal(a.view(np.int64), b.view(np.int64))


def test_random_values_over_every_decade_round_as_their_decimal_strings():
    rng = np.random.default_rng(7)
    values = rng.uniform(-10.0, 10.0, 200_000) * 10.0 ** rng.integers(-320, 300, 200_000)
    assert same_bits(rounded(values), formatted(values))


def test_doubles_nearest_to_a_half_in_the_last_digit_round_as_their_decimal_strings():
    # the double nearest to (m + 1/2) 10^-k lies a hair above or below the tie; scaling it by
    # 10^k in binary64 may land on the tie itself or across it, and the digit then depends on
    # the scaling's rounding, not on the value
    rng = np.random.default_rng(11)
    digits = rng.integers(10 ** (SIGNIFICANT - 1), 10**SIGNIFICANT, 5000)
    powers = rng.integers(-10, 30, 5000)
    values = np.array([float(Fraction(2 * int(m) + 1, 2) / Fraction(10) ** int(k))
                       for m, k in zip(digits, powers)])
    assert same_bits(rounded(values), formatted(values))
    assert same_bits(rounded(-values), formatted(-values))


def test_ties_decade_edges_and_special_values_round_as_their_decimal_strings():
    decades = 10.0 ** np.arange(-30, 31)
    ties = np.array([1234567890125.0, 1234567890135.0, 2.5e15 + 2.0 ** 1, 0.5, 1.5, 2.5,
                     100000000000.5, 99999999999.5, 999999999999.5, 9999999999995.0])
    edges = np.concatenate([decades, np.nextafter(decades, 0.0), np.nextafter(decades, np.inf),
                            decades * (1.0 - 5e-13), decades * (1.0 + 5e-13)])
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, 1.7976931348623157e308,
                        2.2250738585072014e-308])
    values = np.concatenate([ties, -ties, edges, -edges, special])
    expected = formatted(values)
    got = rounded(values)
    finite = np.isfinite(values)
    assert same_bits(got[finite], expected[finite])
    assert np.isnan(got[np.isnan(values)]).all()
    assert math.copysign(1.0, rounded(np.array([-0.0]))[0]) == -1.0


def test_plain_floats_keeps_the_shape_and_writes_none_where_not_finite():
    values = np.array([[1.0 / 3.0, np.nan], [np.inf, 2.0e-7 / 3.0]])
    assert _plain_floats(values) == [[float(f"{1.0 / 3.0:.{SIGNIFICANT}g}"), None],
                                     [None, float(f"{2.0e-7 / 3.0:.{SIGNIFICANT}g}")]]
    assert all(type(v) is float for v in _plain_floats(np.array([0.1, 2.0])))


def test_arrays_in_any_memory_order_are_rounded_alike():
    values = np.arange(1.0, 13.0).reshape(3, 4) / 7.0
    expected = formatted(values.ravel()).reshape(3, 4)
    for layout in (values, np.asfortranarray(values), values.T.copy().T, values[:, ::-1][:, ::-1]):
        assert same_bits(rounded(layout), expected)
    assert _plain_floats(values.T) == expected.T.tolist()
