"""``budget check SPEC ...``: every requirement of every spec, one table, an exit code for CI.

The specs are analysed on every core (``budget.parallel``); the output is the same, in the
same order, as one after the other.

Exit codes: 0 every requirement met and nothing regressed, 1 a requirement failed or something
grew beyond the tolerance against its baseline, 2 a spec or a baseline could not be used. Every
spec is checked and reported before the command exits; 2 takes precedence over 1.
"""

from __future__ import annotations

import argparse
import sys

from budget.engine.analysis import analyse
from budget.errors import BudgetError
from budget.files import write_atomic
from budget.gate.baseline import compare, load_baseline, match_baselines, parse_tolerance
from budget.gate.junit import junit_xml
from budget.gate.outcomes import (
    Outcome,
    append_step_summary,
    exit_code,
    junit_suites,
    markdown_summary,
    report_text,
    verdicts_json,
)
from budget.parallel import ordered_map, workers
from budget.progress import progress_bar
from budget.spec.loader import load_spec
from budget.spec.types import Spec


def _load(path: str) -> Spec | Outcome:
    try:
        return load_spec(path)
    except BudgetError as error:
        return Outcome(path=path, error=str(error))


def check_spec(spec: Spec, baseline: tuple[str, dict] | None, tolerance: float,
               show_progress: bool = True) -> Outcome:
    """Analyse one spec and compare it with its baseline (path, results dict), if any."""
    try:
        if show_progress:
            with progress_bar(spec.path) as advance:
                analysis = analyse(spec, advance, aid_values=False)
        else:
            analysis = analyse(spec, aid_values=False)
    except BudgetError as error:
        return Outcome(path=spec.path, title=spec.title, sha256=spec.sha256, error=str(error))
    findings = () if baseline is None else compare(analysis.results, analysis.verdicts,
                                                   baseline[1], tolerance)
    return Outcome(path=spec.path, title=spec.title, sha256=spec.sha256,
                   verdicts=tuple(analysis.verdicts), results=analysis.results,
                   baseline=None if baseline is None else baseline[0], findings=findings)


def _check_job(job: tuple[Spec, tuple[str, dict] | None, float]) -> Outcome:
    """check_spec in a worker process: no progress bars (they would interleave)."""
    return check_spec(*job, show_progress=False)


def command(args: argparse.Namespace) -> int:
    """Run ``budget check``; return the exit code."""
    tolerance = parse_tolerance(args.tolerance)
    baselines = {path: load_baseline(path) for path in args.baseline or ()}
    loaded = [_load(path) for path in args.specs]
    titles = [item.title for item in loaded if isinstance(item, Spec)]
    pairing, problems = match_baselines(baselines, titles)
    jobs = [(item, None if pairing.get(item.title) is None
             else (pairing[item.title], baselines[pairing[item.title]]), tolerance)
            for item in loaded if isinstance(item, Spec)]
    checked = iter(ordered_map(_check_job, jobs) if workers(len(jobs)) > 1
                   else [check_spec(*job) for job in jobs])
    outcomes = [item if isinstance(item, Outcome) else next(checked) for item in loaded]
    sys.stdout.write(report_text(outcomes, tolerance, problems))
    for outcome in outcomes:
        for warning in outcome.results.get("warnings", ()):
            print(f"budget: warning: {outcome.path}: {warning}", file=sys.stderr)
    for message in [o.error for o in outcomes if o.error is not None] + list(problems):
        print(f"budget: {message}", file=sys.stderr)
    if args.junit:
        write_atomic(args.junit, junit_xml(junit_suites(outcomes, tolerance), "budget check"))
    if args.json:
        write_atomic(args.json, verdicts_json(outcomes, tolerance, problems))
    append_step_summary(markdown_summary(outcomes, problems))
    return exit_code(outcomes, problems)
