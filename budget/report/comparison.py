"""``budget compare``: several candidate IMUs on one mission, and the baseline's allowable terms.

The spec's own IMU is the baseline and the first candidate; each ``--imu`` (a catalogue preset
or an IMU file) replaces it on the same mission, alignment and requirements. Candidates are
ranked by their margin against each requirement and overall by their smallest margin. For the
baseline, each error term gets its allowable value: the largest that, everything else
unchanged, still meets each requirement (see ``budget.allowable``).

Exit code: 0 when at least one candidate meets every requirement, 1 when none does.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from budget import __version__
from budget.engine import allowable
from budget.engine.budget import budget_at
from budget.gate import format as fmt
from budget.report import figures
from budget.report import terms as terms_
from budget.report.format import VERTICAL_MODES, mission_line
from budget.report.render import Templates, assets, pdf
from budget.spec.types import Imu, Spec
from budget.spec.units import from_si

# headline figures: (label, unit, getter of the SI triple or None)
HEADLINES = (
    ("gyro bias", "deg/h", lambda imu: imu.gyro.bias),
    ("gyro drift σ", "deg/h", lambda imu: imu.gyro.markov and imu.gyro.markov.sigma),
    ("gyro drift τ", "min", lambda imu: imu.gyro.markov and imu.gyro.markov.tau),
    ("ARW", "deg/sqrt(h)", lambda imu: imu.gyro.white),
    ("rate random walk", "deg/h/sqrt(h)", lambda imu: imu.gyro.random_walk),
    ("accel bias", "ug", lambda imu: imu.accel.bias),
    ("accel drift σ", "ug", lambda imu: imu.accel.markov and imu.accel.markov.sigma),
    ("accel drift τ", "min", lambda imu: imu.accel.markov and imu.accel.markov.tau),
    ("VRW", "ug/sqrt(Hz)", lambda imu: imu.accel.white),
)


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One IMU on the mission: its label, where it came from, and the analysis."""

    label: str
    origin: str
    analysis: object

    @property
    def all_met(self) -> bool:
        return all(v.passed for v in self.analysis.verdicts)

    @property
    def worst_margin(self) -> float:
        return min((v.margin for v in self.analysis.verdicts), default=math.inf)


def _axes_text(values) -> str:
    if values is None:
        return "–"
    return "/".join(values) if len(set(values)) > 1 else values[0]


def headline(imu: Imu) -> list[str]:
    """The headline figures of an IMU in datasheet units, "–" where absent."""
    cells = []
    for _, unit, getter in HEADLINES:
        values = getter(imu)
        cells.append(_axes_text(None if not values else
                                [fmt.significant(from_si(v, unit)) for v in values]))
    return cells


def headline_rows(candidates: Sequence[Candidate]) -> list[dict]:
    """One row per headline figure (and cost), one cell per candidate."""
    columns = [headline(c.analysis.spec.imu) for c in candidates]
    rows = [{"name": f"{label} [{unit}]", "cells": [column[i] for column in columns]}
            for i, (label, unit, _) in enumerate(HEADLINES)]
    rows.append({"name": "cost", "cells": [c.analysis.spec.imu.cost or "–" for c in candidates]})
    return rows


def allowable_rows(analysis) -> tuple[list[str], list[dict]]:
    """Per error term of the baseline: its value as written and the allowable per requirement."""
    spec, results = analysis.spec, analysis.results
    requirements = [v.requirement for v in analysis.verdicts]
    headers = [f"{fmt.METRIC_NAMES.get(r.metric, r.metric)} ≤ {r.limit_text} at {r.at_text}"
               for r in requirements]
    terms = sorted({terms_.term_of(s["name"]) for b in results["budgets"] for s in b["sources"]})
    columns = [_allowable_column(spec, results, r, terms) for r in requirements]
    rows = [{"term": term, "key": terms_.TERM_KEYS.get(term, term),
             "current": " / ".join(terms_.written(spec, term)) or "–",
             "cells": [column[i] for column in columns]} for i, term in enumerate(terms)]
    return headers, rows


def _allowable_column(spec: Spec, results: Mapping, requirement, terms: Sequence[str]
                      ) -> list[str]:
    """The allowable value of every term against one requirement, formatted."""
    budget = budget_at(results, requirement.at)
    if requirement.metric not in allowable.SUPPORTED or budget is None:
        return ["n/a"] * len(terms)
    parts = terms_.term_parts(budget)
    zero = allowable.Part(np.zeros((2, 2)), 0.0)
    chosen = [parts.get(term, zero) for term in terms]
    scales = allowable.allowable_scales(requirement.metric, requirement.limit,
                                        terms_.part(budget["total"]), chosen)
    return [terms_.allowable_text(spec, term, scale) for term, scale in zip(terms, scales)]


def _requirement_tables(candidates: Sequence[Candidate]) -> list[dict]:
    tables = []
    for index, verdict in enumerate(candidates[0].analysis.verdicts):
        entries = sorted(((c, c.analysis.verdicts[index]) for c in candidates),
                         key=lambda cv: -cv[1].margin)
        row = fmt.verdict_row(verdict)
        tables.append({
            "title": f"{row['what']} ≤ {row['limit']} at {row['at']}",
            "rows": [dict(fmt.verdict_row(v), rank=str(rank + 1), candidate=c.label)
                     for rank, (c, v) in enumerate(entries)],
        })
    return tables


def context(candidates: Sequence[Candidate], generated: str, command_line: str) -> dict:
    """Everything the comparison template shows, formatted."""
    baseline = candidates[0].analysis
    spec = baseline.spec
    ranked = sorted(candidates, key=lambda c: (not c.all_met, -c.worst_margin))
    headers, rows = allowable_rows(baseline)
    winners = [c.label for c in ranked if c.all_met]
    return {
        "kind": "compare",
        "title": f"Sensor selection: {spec.title}",
        "description": spec.description,
        "generated": generated,
        "overall": (f"{len(winners)} of {len(candidates)} candidates meet every requirement; "
                    f"best: {winners[0]}." if winners else
                    f"None of the {len(candidates)} candidates meets every requirement."),
        "overall_css": "pass" if winners else "fail",
        "mission": mission_line(spec),
        "ranking": [{
            "rank": str(rank + 1), "candidate": c.label, "origin": c.origin,
            "met": f"{sum(v.passed for v in c.analysis.verdicts)} of "
                   f"{len(c.analysis.verdicts)}",
            "worst": (f"{100.0 * c.worst_margin:+.1f} %" if math.isfinite(c.worst_margin)
                      else "–"),
            "css": "pass" if c.all_met else "fail",
            "cost": c.analysis.spec.imu.cost or "–",
        } for rank, c in enumerate(ranked)],
        "requirement_tables": _requirement_tables(candidates),
        "candidates": [c.label for c in candidates],
        "headlines": headline_rows(candidates),
        "allowable_headers": headers,
        "allowable": rows,
        "baseline": candidates[0].label,
        "warnings": sorted({f"{c.label}: {w}" for c in candidates
                            for w in c.analysis.results.get("warnings", [])}),
        "states": [],
        "vertical_mode": VERTICAL_MODES.get(spec.vertical.mode, spec.vertical.mode),
        "tool_version": __version__,
        "spec_name": Path(spec.path).name,
        "spec_sha256": spec.sha256,
        "command": command_line,
    }


def render(candidates: Sequence[Candidate], templates: Templates, generated: str,
           command_line: str, with_pdf: bool = True) -> dict[str, bytes]:
    """The comparison folder in memory: relative file name -> bytes."""
    baseline = candidates[0].analysis.results
    files = dict(assets(templates))
    files["figures/cep50.svg"] = figures.cep_overlay(
        baseline["times_s"], [(c.label, c.analysis.results["sigma"]["cep50_m"])
                              for c in candidates], baseline["requirements"])
    html = templates.render("compare.html.j2", context(candidates, generated, command_line))
    files["index.html"] = html.encode("utf-8")
    if with_pdf:
        files["report.pdf"] = pdf(html, files)
    return files


