"""Largest first, with near-equal sizes in a fixed order: the ranking of sources and terms.

Two error sources of one size (the x and y accelerometer biases of a level vehicle at rest) get
shares that differ only by rounding, and rounding differs between CPUs and BLAS kernels; a plain
sort would then rank them one way on one machine and the other way on the next. Here sizes
within :data:`RANK_TIE` of each other rank as equal and are ordered by a key the caller gives
(the spec's order of the sources, where there is one).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

RANK_TIE = 1e-9
"""Shares closer than this (relative to the larger, or to the largest of all near zero) rank as
equal: sources of equal size (the x and y accelerometer biases of a level vehicle at rest) then
keep a fixed order instead of one decided by rounding, which differs between CPUs."""


def ranked(values: Sequence[float], tiebreak: Sequence) -> list[int]:
    """Indices of ``values`` from the largest to the smallest; values within :data:`RANK_TIE` of
    the next larger one rank as equal and are sorted among themselves by ``tiebreak`` (a key per
    value: its position in the spec, say). An infinite value ranks first and sets no scale."""
    values = [float(v) for v in values]
    floor = RANK_TIE * max((abs(v) for v in values if math.isfinite(v)), default=0.0)
    descending = sorted(range(len(values)), key=lambda i: -values[i])
    ranks, level = [0] * len(values), 0
    for larger, smaller in zip(descending, descending[1:]):
        scale = max((abs(values[k]) for k in (larger, smaller) if math.isfinite(values[k])),
                    default=0.0)
        if values[larger] - values[smaller] > RANK_TIE * scale + floor:   # inf - inf: a tie
            level += 1
        ranks[smaller] = level
    return sorted(range(len(values)), key=lambda i: (ranks[i], tiebreak[i]))
