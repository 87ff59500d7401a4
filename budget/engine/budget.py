"""The per-source error budget at one time: variances, shares, ranking, groups, CEP without.

The model is linear and its sources independent, so the covariance driven by each source alone
adds up to the total: the budget adds variances, never sigmas. A source's DRMS share is its part
of sN² + sE²; the shares add up to 1.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from budget.engine.metrics import cep50, drms
from budget.ranking import ranked

KINDS = {"bias": "bias", "markov": "markov", "arw": "noise", "vrw": "noise",
         "rate_random_walk": "noise", "random_walk": "noise",
         "position": "noise", "velocity": "noise", "position_markov": "markov"}
"""Kind of a sensor or GNSS source by its term name (a GNSS fix's white noise is "noise", its
Gauss-Markov part "markov"); every alignment source is of kind "initial"."""

GROUPS = ("gyro", "accel", "alignment", "baro")

KIND_NAMES = ("bias", "markov", "noise", "initial")


def group_of(name: str) -> str:
    """The group of a source name: "gyro.bias.x" -> "gyro"."""
    return name.split(".")[0]


def kind_of(name: str) -> str:
    """The kind of a source name: bias, markov, noise (ARW, VRW, random walks) or initial."""
    group, term = (name.split(".") + [""])[:2]
    if group == "alignment":
        return "initial"
    return KINDS.get(term, term)


@dataclass(frozen=True)
class SourceLine:
    """One row of a budget.

    north_var, east_var, up_var : the source's part of the position variances [m²];
    north_east_cov : its part of the north/east covariance [m²];
    drms_share : its part of DRMS² [-]; rank : 1 for the largest share; equivalent_sigma :
    sqrt(north_var + east_var) [m]; cep50_without : CEP50 of the total minus this source [m].
    """

    name: str
    group: str
    kind: str
    north_var: float
    east_var: float
    up_var: float
    north_east_cov: float
    drms_share: float
    rank: int
    equivalent_sigma: float
    cep50_without: float


@dataclass(frozen=True)
class Budget:
    """The budget at time ``at`` [s]: sources in model order, totals, group and kind shares.

    north_var, east_var, up_var, north_east_cov [m²], drms, cep50 [m] of the total; groups,
    kinds : (name,
    drms share) pairs in a fixed order.
    """

    at: float
    sources: tuple[SourceLine, ...]
    north_var: float
    east_var: float
    up_var: float
    north_east_cov: float
    drms: float
    cep50: float
    groups: tuple[tuple[str, float], ...]
    kinds: tuple[tuple[str, float], ...]


def position_covariance(C: np.ndarray, P: np.ndarray) -> np.ndarray:
    """North/east/up covariance (..., 3, 3) [m²] from output rows C (3, n) and P (..., n, n)."""
    return np.einsum("in,...nm,jm->...ij", C, P, C)


def drms_shares(Y: np.ndarray) -> np.ndarray:
    """Each source's part of sN² + sE² from per-source position covariances (..., S, 3, 3)."""
    horizontal = Y[..., 0, 0] + Y[..., 1, 1]
    total = horizontal.sum(axis=-1, keepdims=True)
    return np.divide(horizontal, total, out=np.zeros_like(horizontal), where=total > 0)


def compute_budget(names: tuple[str, ...], C: np.ndarray, source_P: np.ndarray,
                   at: float) -> Budget:
    """Split the position error at one time by source.

    Parameters
    ----------
    names : (S,) source names; C : (3, n) output rows north, east, up [m per state unit];
    source_P : (S, n, n) covariance driven by each source alone; at : the time [s].
    """
    return budget_of(names, position_covariance(C, source_P), at)


def budget_of(names: tuple[str, ...], Y: np.ndarray, at: float) -> Budget:
    """The budget at one time from each source's north/east/up covariance Y (S, 3, 3) [m²]."""
    total = Y.sum(axis=0)
    shares = drms_shares(Y)
    order = ranked(shares, range(len(names)))
    rank = np.empty(len(names), dtype=int)
    rank[order] = np.arange(1, len(names) + 1)
    without = cep50(total[None, :2, :2] - Y[:, :2, :2])
    lines = tuple(
        SourceLine(name=name, group=group_of(name), kind=kind_of(name),
                   north_var=float(Y[s, 0, 0]), east_var=float(Y[s, 1, 1]),
                   up_var=float(Y[s, 2, 2]), north_east_cov=float(Y[s, 0, 1]),
                   drms_share=float(shares[s]), rank=int(rank[s]),
                   equivalent_sigma=float(drms(Y[s, 0, 0], Y[s, 1, 1])),
                   cep50_without=float(without[s]))
        for s, name in enumerate(names))
    return Budget(at=float(at), sources=lines, north_var=float(total[0, 0]),
                  east_var=float(total[1, 1]), up_var=float(total[2, 2]),
                  north_east_cov=float(total[0, 1]),
                  drms=float(drms(total[0, 0], total[1, 1])), cep50=float(cep50(total[:2, :2])),
                  groups=_sum_by(lines, "group", GROUPS), kinds=_sum_by(lines, "kind", KIND_NAMES))


def _sum_by(lines: tuple[SourceLine, ...], attribute: str,
            order: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    """Summed DRMS shares by group or kind, known names first, others after, present ones only."""
    present = {getattr(line, attribute) for line in lines}
    names = [n for n in order if n in present] + sorted(present - set(order))
    return tuple((n, float(sum(line.drms_share for line in lines
                                if getattr(line, attribute) == n))) for n in names)


def same_time(a: float, b: float) -> bool:
    """Whether two mission times [s] are the same budget time (to 1e-6 relative)."""
    return abs(a - b) <= 1e-6 * max(1.0, abs(a), abs(b))


def budget_at(results: Mapping, at: float) -> Mapping | None:
    """The budget entry of a results dict (results.json) at mission time ``at`` [s], if any."""
    return next((b for b in results.get("budgets", ()) if same_time(b["at_s"], at)), None)
