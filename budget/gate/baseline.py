"""Regression against a baseline: what grew since an earlier results.json.

A requirement metric regresses when its value grew by more than the tolerance, even while it
still meets its limit. A budget source regresses when its equivalent sigma, the horizontal
position error it causes alone, sqrt(north_var_m2 + east_var_m2) [m], grew by more than the
tolerance. Sources below ``SIGNIFICANT_SHARE`` of DRMS² in the new results are not compared:
their relative changes are noise. The variance share alone is not a criterion: improving one
source raises the share of every other one though none of them got worse.

Growth is decided at the precision it is shown (one decimal of a per cent), so the message and
the exit code never disagree; the values in a message have three significant digits of their own.
Only the keys of the results.json contract are read.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from budget.engine.budget import budget_at, same_time
from budget.engine.verdict import Verdict
from budget.errors import BudgetError
from budget.gate import format as fmt
from budget.spec.units import from_si

SIGNIFICANT_SHARE = 0.01
"""Sources with a smaller part of DRMS² [-] are left out of the regression check."""

_PERCENT = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*%\s*$")
_FRACTION = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*$")


@dataclass(frozen=True)
class Finding:
    """Something that grew beyond the tolerance.

    subject : requirement label ("cep50 at 1 h") or source name ("gyro.bias.x");
    at_s : mission time [s]; quantity : "value" or "equivalent_sigma_m";
    old, new : the two values [SI]; growth : (new - old) / old [-], inf from zero;
    message : one line naming what moved and by how much.
    """

    subject: str
    at_s: float
    quantity: str
    old: float
    new: float
    growth: float
    message: str


def parse_tolerance(text: str) -> float:
    """Read ``--tolerance``: "5%", "5 %" or a fraction "0.05"; return the fraction [-].

    A bare number of 1 or more is refused as ambiguous ("5" could be 5 % or 500 %).
    """
    percent = _PERCENT.match(text)
    if percent:
        return float(percent.group(1)) / 100.0
    fraction = _FRACTION.match(text)
    if fraction and float(fraction.group(1)) < 1.0:
        return float(fraction.group(1))
    if fraction:
        raise BudgetError(f'--tolerance: "{text}" is ambiguous; write "{text}%" or a fraction '
                          'below 1 such as "0.05"')
    raise BudgetError(f'--tolerance: "{text}" is not a tolerance; expected a percentage such '
                      'as "5%" or a fraction such as "0.05"')


def percent_text(fraction: float) -> str:
    """A tolerance as the user reads it: 0.05 -> "5 %"."""
    return f"{100.0 * fraction:g} %"


def load_baseline(path: str | Path) -> dict:
    """Read and validate a results.json used as a baseline.

    Raises
    ------
    BudgetError (one line naming the file) when it cannot be read or breaks the contract.
    """
    name = str(path)
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BudgetError(f"{name}: no such file; expected a baseline results.json") from None
    except (OSError, UnicodeDecodeError) as error:
        raise BudgetError(f"{name}: cannot be read as a baseline ({error})") from None
    except json.JSONDecodeError as error:
        raise BudgetError(f"{name}: is not JSON ({error.msg}, line {error.lineno}); expected "
                          "a results.json from 'budget run SPEC --json FILE'") from None
    _validate(name, document)
    return document


def _validate(name: str, document: object) -> None:
    def fail(problem: str) -> BudgetError:
        return BudgetError(f"{name}: {problem}; expected a results.json from "
                           "'budget run SPEC --json FILE'")

    if not isinstance(document, dict):
        raise fail(f"holds a JSON {type(document).__name__}")
    if "specs" in document and "title" not in document:
        raise fail("is the output of 'budget check --json'")
    if document.get("schema_version") != 1:
        raise fail(f"schema_version is {document.get('schema_version')!r}, not 1")
    if not isinstance(document.get("title"), str):
        raise fail("has no title")
    checks = (("requirements", ("metric", "at_s", "value")), ("budgets", ("at_s", "sources")))
    for key, fields in checks:
        items = document.get(key)
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise fail(f"{key} is not a list of objects")
        for i, item in enumerate(items):
            missing = [f for f in fields if f not in item]
            if missing:
                raise fail(f"{key}[{i}] has no {missing[0]}")
    for i, item in enumerate(document["requirements"]):
        if not _number(item["at_s"]) or not (item["value"] is None or _number(item["value"])):
            raise fail(f"requirements[{i}] has at_s or value that is not a number")
    for i, entry in enumerate(document["budgets"]):
        if not _number(entry["at_s"]) or not isinstance(entry["sources"], list):
            raise fail(f"budgets[{i}] has at_s that is not a number or sources not a list")
        for j, source in enumerate(entry["sources"]):
            for field in ("name", "north_var_m2", "east_var_m2", "drms_share"):
                if not isinstance(source, dict) or field not in source:
                    raise fail(f"budgets[{i}].sources[{j}] has no {field}")
                if field != "name" and not _number(source[field]):
                    raise fail(f"budgets[{i}].sources[{j}].{field} is not a number")


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def match_baselines(baselines: Mapping[str, dict], titles: Sequence[str]
                    ) -> tuple[dict[str, str], tuple[str, ...]]:
    """Pair baselines with specs by title.

    Returns
    -------
    {spec title: baseline path}, and one-line problems: two baselines with one title, a title
    shared by two specs, a baseline that matches none of the specs (a stale or misnamed
    baseline must not skip the check silently).
    """
    paired: dict[str, str] = {}
    problems = []
    for path, document in baselines.items():
        title = document["title"]
        if title in paired:
            problems.append(f'{path}: has the same title as {paired[title]} ("{title}"); '
                            "expected one baseline per spec")
        elif titles.count(title) > 1:
            problems.append(f'{path}: its title "{title}" is the title of several specs; '
                            "baselines are matched to specs by title")
        elif title not in titles:
            problems.append(f'{path}: its title "{title}" matches none of the specs checked; '
                            "baselines are matched to specs by title")
        else:
            paired[title] = path
    return paired, tuple(problems)


def growth(old: float, new: float) -> float:
    """Relative growth (new - old) / old [-]; inf when something grew from zero."""
    if old == new:
        return 0.0
    if old <= 0.0:
        return math.inf if new > old else -math.inf
    return (new - old) / old


def grew_beyond(change: float, tolerance: float) -> bool:
    """Whether a growth exceeds the tolerance as both are shown, to 0.1 %."""
    return round(100.0 * change, 1) > round(100.0 * tolerance, 6)


def _growth_text(change: float) -> str:
    return "from zero" if math.isinf(change) else fmt.percent(change)


def requirement_label(verdict: Verdict) -> str:
    """A requirement as every output names it: "cep50 at 1 h", "up at end (2 h)"."""
    row = fmt.verdict_row(verdict)
    return f"{row['metric']} at {row['at']}"


def _metric_findings(verdicts: Sequence[Verdict], baseline: dict, tolerance: float
                     ) -> list[Finding]:
    findings = []
    for verdict in verdicts:
        requirement = verdict.requirement
        old = next((r["value"] for r in baseline["requirements"]
                    if r["metric"] == requirement.metric and same_time(r["at_s"], requirement.at)),
                   None)
        if old is None:                     # not in the baseline, or not finite there
            continue
        old = float(old)
        change = growth(old, verdict.value)
        if not grew_beyond(change, tolerance):
            continue
        before, after = (fmt.significant(from_si(v, verdict.unit)) for v in (old, verdict.value))
        message = (f"{requirement_label(verdict)} grew {_growth_text(change)} ({before} -> "
                   f"{after} {verdict.unit}), tolerance {percent_text(tolerance)}")
        findings.append(Finding(requirement_label(verdict), requirement.at, "value", old,
                                verdict.value, change, message))
    return findings


def equivalent_sigma(source: Mapping) -> float:
    """The horizontal position error a budget source causes alone [m]."""
    return math.sqrt(max(0.0, source["north_var_m2"] + source["east_var_m2"]))


def _source_findings(results: dict, baseline: dict, tolerance: float) -> list[Finding]:
    findings = []
    for entry in results["budgets"]:
        old_entry = budget_at(baseline, entry["at_s"])
        if old_entry is None:
            continue
        old_sources = {s["name"]: s for s in old_entry["sources"]}
        at_text = fmt.duration(entry["at_s"])
        for source in entry["sources"]:
            if source["drms_share"] < SIGNIFICANT_SHARE:
                continue
            old_source = old_sources.get(source["name"])
            old = equivalent_sigma(old_source) if old_source else 0.0
            new = equivalent_sigma(source)
            change = growth(old, new)
            if not grew_beyond(change, tolerance):
                continue
            old_share = fmt.percent(old_source["drms_share"]) if old_source else "absent"
            message = (f"{source['name']} at {at_text}: equivalent sigma grew "
                       f"{_growth_text(change)} ({fmt.significant(old)} -> {fmt.significant(new)} m, "
                       f"share {old_share} -> {fmt.percent(source['drms_share'])}), tolerance "
                       f"{percent_text(tolerance)}")
            findings.append(Finding(source["name"], entry["at_s"], "equivalent_sigma_m", old,
                                    new, change, message))
    return findings


def compare(results: dict, verdicts: Sequence[Verdict], baseline: dict, tolerance: float
            ) -> tuple[Finding, ...]:
    """Everything that grew beyond ``tolerance`` [-] since ``baseline``, requirements first.

    Parameters
    ----------
    results : the new results.json dict; verdicts : its requirements checked, spec order;
    baseline : an earlier results.json dict (validated by ``load_baseline``);
    tolerance : allowed relative growth [-], 0.05 for 5 %.
    """
    return tuple(_metric_findings(verdicts, baseline, tolerance)
                 + _source_findings(results, baseline, tolerance))
