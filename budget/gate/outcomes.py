"""``budget check``: every requirement of every spec, one table, an exit code for CI.

Exit codes: 0 every requirement met and nothing regressed, 1 a requirement failed or something
grew beyond the tolerance against its baseline, 2 a spec or a baseline could not be used. Every
spec is checked and reported before the command exits; 2 takes precedence over 1, because a
spec that was not checked may hide a failure.

The table, the ``--json`` file, the ``--junit`` file, the GitHub step summary and the exit code
are all made from the same Verdict objects, taken at display precision.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from budget import __version__
from budget.engine.budget import budget_at
from budget.engine.verdict import Verdict
from budget.errors import BAD_INPUT, OK, REQUIREMENT_FAILED, BudgetError
from budget.gate import format as fmt
from budget.gate.baseline import Finding, percent_text, requirement_label
from budget.gate.junit import Case, Suite
from budget.ranking import ranked
from budget.spec.types import Requirement

CONTRIBUTORS = 3
"""Largest budget sources named in a failure."""

HEADER = ("spec", "requirement", "value", "limit", "margin", "verdict")


@dataclass(frozen=True)
class Outcome:
    """One spec checked.

    path : the spec file as given; title, sha256 : of the spec; verdicts : spec order;
    results : the results.json dict; findings : growth beyond the tolerance against
    ``baseline`` (its path, None without one); error : one line when the spec could not be used.
    """

    path: str
    title: str = ""
    sha256: str = ""
    verdicts: tuple[Verdict, ...] = ()
    results: dict = field(default_factory=dict, compare=False)
    baseline: str | None = None
    findings: tuple[Finding, ...] = ()
    error: str | None = None

    @property
    def passed(self) -> bool:
        """Checked, every requirement met, nothing regressed."""
        return self.error is None and not self.findings and all(v.passed for v in self.verdicts)


# --- one verdict, formatted once for every output ----------------------------------------------

def verdict_line(verdict: Verdict) -> str:
    """One line: "cep50 at 1 h = 1.21 nmi > limit 1 nmi"."""
    relation = "<=" if verdict.passed else ">"
    row = fmt.verdict_row(verdict)
    return f"{requirement_label(verdict)} = {row['value']} {relation} limit {row['limit']}"


def verdict_cells(path: str, verdict: Verdict) -> tuple[str, ...]:
    """A table row, the columns of HEADER."""
    row = fmt.verdict_row(verdict)
    return (path, requirement_label(verdict), row["value"], row["limit"], row["margin"],
            row["verdict"])


def rows(outcomes: Sequence[Outcome]) -> list[tuple[str, ...]]:
    """Every row of the table, specs in the order given; one row for a spec without verdicts."""
    result = []
    for outcome in outcomes:
        if outcome.error is not None:
            result.append((outcome.path, "(not checked)", "", "", "", "ERROR"))
        elif not outcome.verdicts:
            result.append((outcome.path, "(no requirements)", "", "", "", "-"))
        result.extend(verdict_cells(outcome.path, v) for v in outcome.verdicts)
    return result


def top_contributors(results: dict, requirement: Requirement, count: int = CONTRIBUTORS
                     ) -> tuple[tuple[str, float], ...]:
    """The ``count`` largest sources behind a requirement, with their shares [-].

    Shares of DRMS² (drms_share) for the horizontal metrics; of the north, east or vertical
    variance for ``north``, ``east`` and ``up``, as in the report.
    """
    entry = budget_at(results, requirement.at)
    if entry is None:
        return ()
    shares = [fmt.source_share(s, requirement.metric, entry.get("total", {})) for s in entry["sources"]]
    names = [s["name"] for s in entry["sources"]]
    return tuple((names[i], shares[i]) for i in ranked(shares, range(len(names)))[:count])


def contributors_text(contributors: Sequence[tuple[str, float]]) -> str:
    """"gyro.bias.y 41.2 %, accel.bias.x 30.1 %"."""
    return ", ".join(f"{name} {fmt.percent(share)}" for name, share in contributors)


def summary_line(outcomes: Sequence[Outcome], problems: Sequence[str] = ()) -> str:
    """"3 specs, 7 requirements: 6 met, 1 failed; 2 regressions; 1 spec not checked"."""
    verdicts = [v for o in outcomes for v in o.verdicts]
    failed = sum(not v.passed for v in verdicts)
    parts = [f"{len(outcomes)} spec{'s' * (len(outcomes) != 1)}, {len(verdicts)} requirement"
             f"{'s' * (len(verdicts) != 1)}: {len(verdicts) - failed} met, {failed} failed"]
    regressions = sum(len(o.findings) for o in outcomes)
    if any(o.baseline for o in outcomes):
        parts.append(f"{regressions} regression{'s' * (regressions != 1)}")
    broken = sum(o.error is not None for o in outcomes)
    if broken:
        parts.append(f"{broken} spec{'s' * (broken != 1)} not checked")
    if problems:
        parts.append(f"{len(problems)} baseline problem{'s' * (len(problems) != 1)}")
    return "; ".join(parts)


def exit_code(outcomes: Sequence[Outcome], problems: Sequence[str] = ()) -> int:
    """2 when anything could not be used, else 1 when anything failed or regressed, else 0."""
    if problems or any(o.error is not None for o in outcomes):
        return BAD_INPUT
    return OK if all(o.passed for o in outcomes) else REQUIREMENT_FAILED


# --- the outputs ---------------------------------------------------------------------------------

def text_table(table_rows: Sequence[tuple[str, ...]]) -> str:
    """Rows under HEADER in aligned columns, numbers right-aligned."""
    every = [HEADER, *table_rows]
    widths = [max(len(row[i]) for row in every) for i in range(len(HEADER))]
    right = (False, False, True, True, True, False)
    lines = ["  ".join(cell.rjust(w) if r else cell.ljust(w)
                       for cell, w, r in zip(row, widths, right)).rstrip() for row in every]
    return "\n".join(lines)


def _finding_lines(outcome: Outcome) -> list[str]:
    return [f"{outcome.path}: {finding.message}" for finding in outcome.findings]


def report_text(outcomes: Sequence[Outcome], tolerance: float, problems: Sequence[str] = ()
                ) -> str:
    """What ``budget check`` prints: the table, regressions, and the summary line."""
    lines = [text_table(rows(outcomes)), ""]
    for outcome in outcomes:
        if outcome.baseline and not outcome.findings:
            lines.append(f"{outcome.path}: nothing grew beyond {percent_text(tolerance)} since "
                         f"{outcome.baseline}")
        lines.extend(f"regression: {line}" for line in _finding_lines(outcome))
    lines.append(summary_line(outcomes, problems))
    return "\n".join(lines) + "\n"


def _markdown_cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown_summary(outcomes: Sequence[Outcome], problems: Sequence[str] = ()) -> str:
    """The GitHub step summary: a heading, the verdict table, regressions and errors."""
    code = exit_code(outcomes, problems)
    status = {OK: "all met", REQUIREMENT_FAILED: "failed", BAD_INPUT: "could not check"}[code]
    lines = [f"### budget check: {status}", "", summary_line(outcomes, problems), "",
             "| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(_markdown_cell(c) for c in row) + " |" for row in rows(outcomes)]
    notes = [f"- regression: {_markdown_cell(line)}" for o in outcomes for line in _finding_lines(o)]
    notes += [f"- error: {_markdown_cell(o.error)}" for o in outcomes if o.error is not None]
    notes += [f"- error: {_markdown_cell(p)}" for p in problems]
    return "\n".join(lines + ([""] + notes if notes else [])) + "\n\n"


def _requirement_case(outcome: Outcome, verdict: Verdict) -> Case:
    line = verdict_line(verdict)
    name = requirement_label(verdict)
    classname = Path(outcome.path).stem
    if verdict.passed:
        return Case(name, classname, output=f"{line} (margin {verdict.margin_shown})")
    contributors = top_contributors(outcome.results, verdict.requirement)
    details = (f"{line} (margin {verdict.margin_shown})\n"
               f"top contributors: "
               f"{contributors_text(contributors)}")
    return Case(name, classname, failure=f"{line}; top: {contributors_text(contributors)}",
                details=details)


def junit_suites(outcomes: Sequence[Outcome], tolerance: float) -> list[Suite]:
    """One suite per spec: a case per requirement, one for the baseline, one for an error."""
    suites = []
    for outcome in outcomes:
        classname = Path(outcome.path).stem
        cases = [_requirement_case(outcome, v) for v in outcome.verdicts]
        if outcome.error is not None:
            cases.append(Case("spec", classname, error=outcome.error))
        if outcome.baseline:
            name = f"no growth beyond {percent_text(tolerance)} since {outcome.baseline}"
            lines = [f.message for f in outcome.findings]
            cases.append(Case(name, classname, failure=lines[0] if lines else None,
                              details="\n".join(lines)))
        properties = (("title", outcome.title), ("spec_sha256", outcome.sha256))
        suites.append(Suite(outcome.path, tuple(cases), properties, file=outcome.path))
    return suites


def _number(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _verdict_json(verdict: Verdict) -> dict:
    requirement = verdict.requirement
    return {"metric": requirement.metric, "at_s": requirement.at, "at_text": requirement.at_text,
            "limit": requirement.limit, "value": _number(verdict.value), "pass": verdict.passed,
            "value_shown": verdict.value_shown, "limit_shown": verdict.limit_shown,
            "unit": verdict.unit, "margin": _number(verdict.margin),
            "line": verdict_line(verdict)}


def _finding_json(finding: Finding) -> dict:
    return {"subject": finding.subject, "at_s": finding.at_s, "quantity": finding.quantity,
            "old": finding.old, "new": finding.new, "growth": _number(finding.growth),
            "message": finding.message}


def verdicts_json(outcomes: Sequence[Outcome], tolerance: float, problems: Sequence[str] = ()
                  ) -> bytes:
    """The ``--json`` file: every verdict and finding, machine-readable [UTF-8, sorted keys]."""
    specs = [{"path": o.path, "title": o.title, "spec_sha256": o.sha256, "passed": o.passed,
              "error": o.error, "requirements": [_verdict_json(v) for v in o.verdicts],
              "baseline": None if o.baseline is None else {
                  "path": o.baseline, "findings": [_finding_json(f) for f in o.findings]}}
             for o in outcomes]
    document = {"schema_version": 1, "tool_version": __version__,
                "exit_code": exit_code(outcomes, problems), "tolerance": tolerance,
                "summary": summary_line(outcomes, problems), "problems": list(problems),
                "specs": specs}
    return (json.dumps(document, indent=2, sort_keys=True, allow_nan=False) + "\n").encode()


def append_step_summary(text: str) -> None:
    """Append Markdown to the file named by GITHUB_STEP_SUMMARY, when it is set."""
    path = os.environ.get("GITHUB_STEP_SUMMARY")
    if not path:
        return
    try:
        with open(path, "a", encoding="utf-8") as stream:
            stream.write(text)
    except OSError as error:
        raise BudgetError(f"GITHUB_STEP_SUMMARY={path}: cannot be written "
                          f"({error.strerror})") from None


# --- the command ---------------------------------------------------------------------------------

