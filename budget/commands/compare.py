"""``budget compare SPEC --imu NAME_OR_FILE ...``: candidate IMUs on one mission, one report.

Exit code: 0 when at least one candidate meets every requirement, 1 when none does.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from functools import partial
from pathlib import Path

from budget.parallel import ordered_map, workers
from budget.report.comparison import Candidate, render
from budget.report.document import generated_line
from budget.report.folder import default_folder, write_folder
from budget.report.render import Templates
from budget.spec.types import Imu, Spec


def analyse_candidates(spec: Spec, imus: Sequence[str], advance=None) -> list[Candidate]:
    """The baseline and each named IMU (preset or file) on the spec's mission, analysed on
    every core (``budget.parallel``), in that order. A candidate is mounted as the spec's IMU
    is (its mechanisation): a datasheet does not say how the vehicle carries the unit, and the
    body-axis aids (odometer, NHC, lever arm) need the spec's strapdown mounting. What each aid
    buys (``aid_value``) is left out: it re-runs every candidate once per aid, and the
    comparison does not show it."""
    from budget.engine.analysis import analyse
    from budget.spec.loader import parse_imu_file

    chosen = [(f"{spec.imu.name} (spec)", "spec", spec.imu)]
    for name in imus:
        imu = dataclasses.replace(parse_imu_file(name), mechanisation=spec.imu.mechanisation)
        origin = "preset" if imu.preset == name else Path(name).name
        chosen.append((imu.name, origin, imu))
    variants = [dataclasses.replace(spec, imu=imu) for _, _, imu in chosen]
    if workers(len(variants)) > 1:
        analyses = ordered_map(partial(analyse, aid_values=False), variants)
        if advance:
            advance(1.0)
    else:
        analyses = []
        for index, variant in enumerate(variants):
            def step(fraction: float, index=index) -> None:
                if advance:
                    advance((index + fraction) / len(chosen))
            analyses.append(analyse(variant, step, aid_values=False))
    candidates = []
    for (label, origin, imu), analysis in zip(chosen, analyses):
        warning = calibrated_bias_warning(imu)
        if warning:
            analysis.results["warnings"].append(warning)
        candidates.append(Candidate(label, origin, analysis))
    return candidates


def calibrated_bias_warning(imu: Imu) -> str | None:
    """The warning for an IMU without a gyro or accelerometer turn-on bias term: beside IMUs
    that carry one, the comparison then assumes its biases calibrated out."""
    missing = [sensor for sensor, errors in (("gyro", imu.gyro), ("accelerometer", imu.accel))
               if errors.bias is None]
    if not missing:
        return None
    return (f"{imu.name} has no {' or '.join(missing)} turn-on (run-to-run) bias term; the "
            "comparison then assumes its biases are calibrated out, which favours it over an "
            "IMU whose datasheet states one")


def command(args) -> int:
    """``budget compare SPEC --imu ...``: write the comparison; 0 if a candidate meets all."""
    from budget.progress import progress_bar
    from budget.spec.loader import load_spec

    spec = load_spec(args.spec)
    templates = Templates(getattr(args, "templates", None))
    with progress_bar("comparing") as advance:
        candidates = analyse_candidates(spec, args.imu, advance)
    for candidate in candidates:
        warning = calibrated_bias_warning(candidate.analysis.spec.imu)
        if warning:
            print(f"warning: {warning}", file=sys.stderr)
    command_line = "budget compare " + Path(args.spec).name + "".join(
        f" --imu {name}" for name in args.imu)
    files = render(candidates, templates, generated_line(), command_line,
                   with_pdf=not args.no_pdf)
    target = Path(args.output) if args.output else default_folder(args.spec, "-compare")
    write_folder(target, files)
    print(target / "index.html")
    return 0 if any(c.all_met for c in candidates) else 1
