"""The report's first page: which requirement decides, what limits it, what would change it.

The deciding requirement is the one of smallest margin (the worst failing one, else the
tightest passing one) among those the budget splits (position metrics); velocity, tilt and
azimuth requirements are not split by the budget and only decide when there is no other.
Its budget is shown by error term (the axes of a term summed), the largest named and the rest
summed as "others". One sentence then says:

* failing: the smallest single improvement of one term that meets it (its allowable value),
  or, when no single term can, the common factor on the fewest largest terms that does;
* passing: its margin and how far its largest term could grow before it fails.

With two or more aids, one more sentence when the analysis run again without an aid
(results.json "aid_value") turns the deciding requirement's verdict: "Without the odometer,
DRMS at outage 1 end would be 3.40 m against 3 m: it would fail."

All factors come from ``budget.engine.allowable`` (exact within the linear model).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from budget.engine import allowable
from budget.engine.budget import budget_at
from budget.engine.verdict import Verdict, evaluate
from budget.gate import format as fmt
from budget.ranking import ranked
from budget.report import terms
from budget.report.format import AID_NAMES
from budget.spec.units import from_si

BARS = 6
"""Bars of the first page's budget chart: at most five terms and "others"."""
SMALLEST_BAR = 0.005
"""Terms below this share [0..1] are summed into "others" rather than drawn alone."""


def deciding_index(verdicts: Sequence[Verdict]) -> int | None:
    """The requirement of smallest margin among those the budget splits, else among all."""
    split = [i for i, v in enumerate(verdicts) if v.requirement.metric in allowable.SUPPORTED]
    candidates = split or list(range(len(verdicts)))
    if not candidates:
        return None
    return min(candidates, key=lambda i: (verdicts[i].margin, i))


def tightest_index(verdicts: Sequence[Verdict]) -> int | None:
    """The requirement of smallest margin (the worst failing one when any fails)."""
    if not verdicts:
        return None
    return min(range(len(verdicts)), key=lambda i: (verdicts[i].margin, i))


def bars(shares: Sequence[tuple[str, float]]) -> list[tuple[str, float]]:
    """The largest shares (at most ``BARS - 1``, none below SMALLEST_BAR), the rest summed."""
    named = [item for item in shares[:BARS - 1] if item[1] >= SMALLEST_BAR]
    rest = shares[len(named):]
    if len(rest) == 1:
        return named + list(rest)
    return named + ([(f"others ({len(rest)})", sum(v for _, v in rest))] if rest else [])


def _in_unit(value: float, verdict: Verdict) -> str:
    return f"{fmt.significant(from_si(value, verdict.unit))} {verdict.unit}"


NUMBERS = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight",
           9: "nine"}


def _from_to(spec, term: str, factor: float) -> str:
    """"from 1 mg to 0.597 mg", in the units the value was written in."""
    written = terms.written(spec, term)
    if not written:
        return "from its present value by that factor"
    return f"from {' / '.join(written)} to {terms.scaled_values(spec, term, factor)}"


def _failing(spec, verdict: Verdict, budget) -> tuple[str, list[str], float]:
    requirement = verdict.requirement
    metric, limit = requirement.metric, requirement.limit
    row = fmt.verdict_row(verdict)
    state = f"{row['what']} at {row['at']} is {row['value']} against {row['limit']}"
    parts = terms.term_parts(budget)
    total = terms.part(budget["total"])
    names = list(parts)
    scales = allowable.allowable_scales(metric, limit, total, [parts[n] for n in names])
    best = ranked(scales, names)[0] if names else None
    if best is not None and scales[best] > 0.0:
        factor = math.sqrt(scales[best])
        return (f"{state}: to meet it, {names[best]} would have to improve "
                f"×{fmt.significant(factor)}, {_from_to(spec, names[best], factor)}, everything "
                f"else unchanged; no other single term needs less.", [names[best]], factor)
    largest = [name for name, _ in terms.shares(metric, budget)]
    top = largest[0]
    without = allowable.metric_value(metric, total.plus(parts[top], -1.0))
    combined = allowable.Part(np.zeros((2, 2)), 0.0)
    for count, name in enumerate(largest, start=1):
        combined = combined.plus(parts[name])
        (scale,) = allowable.allowable_scales(metric, limit, total, [combined])
        if scale > 0.0:
            factor = math.sqrt(scale)
            chosen = largest[:count]
            changes = "; ".join(f"{n} {_from_to(spec, n, factor)}" for n in chosen)
            return (f"{state}, and no single error term can meet it (even without {top} it "
                    f"would be {_in_unit(without, verdict)}): the {NUMBERS.get(count, count)} largest "
                    f"terms would have to improve together ×{fmt.significant(factor)}: "
                    f"{changes}; everything else unchanged.", chosen, factor)
    return (f"{state}, and improving the error terms of the budget cannot meet it.", [], 0.0)


def _passing(spec, verdict: Verdict, budget, share: tuple[str, float], label: str
             ) -> tuple[str, list[str], float]:
    requirement = verdict.requirement
    row = fmt.verdict_row(verdict)
    name, fraction = share
    parts = terms.term_parts(budget)
    (scale,) = allowable.allowable_scales(requirement.metric, requirement.limit,
                                          terms.part(budget["total"]), [parts[name]])
    head = (f"The {label} requirement, {row['what']} ≤ {row['limit']} at {row['at']}, is met "
            f"with {row['margin'].lstrip('+')} margin ({row['value']})")
    basis = terms.BASIS.get(requirement.metric, "DRMS²")
    if math.isinf(scale) or scale >= allowable.LARGEST_SCALE:
        return (f"{head}; no single error term can break it.", [], math.inf)
    factor = math.sqrt(scale)
    return (f"{head}: its largest term, {name} ({fmt.percent(fraction)} of the {basis}), could "
            f"grow ×{fmt.significant(factor)}, {_from_to(spec, name, factor)}, before it "
            f"fails, everything else unchanged.", [name], factor)


def _unsplit(verdict: Verdict) -> tuple[str, list[str], float]:
    row = fmt.verdict_row(verdict)
    state = f"met with {row['margin'].lstrip('+')} margin" if verdict.passed else \
        f"not met ({row['margin']})"
    return (f"{row['what']} ≤ {row['limit']} at {row['at']} is {state}; the budget splits "
            f"position errors only, so no allowable value is computed for it.", [], math.nan)


def aid_sentence(verdict: Verdict, index: int, aid_value: Sequence) -> str:
    """The sentence on the aids whose removal turns the verdict of requirement ``index``
    (``verdict``), from results.json's "aid_value" entries; "" when none does."""
    turned = []
    for entry in (e for e in aid_value if not e.get("error")):
        again = evaluate(verdict.requirement, entry["requirements"][index]["value"])
        if again.passed != verdict.passed:
            turned.append((AID_NAMES[entry["without"]], f"{again.value_shown} {again.unit}"))
    if not turned:
        return ""
    row = fmt.verdict_row(verdict)
    (first, value), others = turned[0], turned[1:]
    rest = "".join(f", and without {name} {shown}" for name, shown in others)
    outcome = "fail" if verdict.passed else "pass"
    ending = f"it would {outcome}" if not others else f"without any one of them it would {outcome}"
    return (f"Without {first}, {row['what']} at {row['at']} would be {value}{rest}"
            f"{',' if others else ''} against {row['limit']}: {ending}.")


def answer(analysis) -> dict:
    """The first page's deciding requirement, its budget by term and the sentence about it.

    ``terms`` and ``factor`` are the terms the sentence scales and the common factor on their
    values (empty and nan when it names none).
    """
    spec, results, verdicts = analysis.spec, analysis.results, analysis.verdicts
    index = deciding_index(verdicts)
    budget = None if index is None else budget_at(results, verdicts[index].requirement.at)
    if budget is None:
        return {}
    verdict = verdicts[index]
    split = verdict.requirement.metric in allowable.SUPPORTED
    metric = verdict.requirement.metric if split else "drms"
    shares = terms.shares(metric, budget)
    tightest = tightest_index(verdicts)
    label = ("tightest" if verdict.passed else "failing") + \
        ("" if tightest == index else " position")
    if not split:
        sentence, chosen, factor = _unsplit(verdict)
    elif verdict.passed:
        sentence, chosen, factor = _passing(spec, verdict, budget, shares[0], label)
    else:
        sentence, chosen, factor = _failing(spec, verdict, budget)
    note = ""
    if tightest != index:
        other = fmt.verdict_row(verdicts[tightest])
        note = (f"{other['what']} ≤ {other['limit']} at {other['at']} has a smaller margin "
                f"({other['margin']}); the budget does not split it.")
    basis = terms.BASIS.get(metric, "DRMS²")
    return {
        "requirement": fmt.verdict_row(verdict),
        "failing": not verdict.passed,
        "label": label,
        "basis": basis + ("" if split else " (the budget splits position only)"),
        "basis_short": basis,
        "at": fmt.duration(budget["at_s"]),
        "bars": bars(shares),
        "rows": [{"name": name, "share": fmt.percent(share)} for name, share in shares[:3]],
        "sentence": sentence,
        "note": note,
        "aids": aid_sentence(verdict, index, results.get("aid_value", ())),
        "terms": chosen,
        "factor": factor,
    }
