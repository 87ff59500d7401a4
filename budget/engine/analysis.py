"""The analysis of one spec, read like the pipeline.

``analyse``: build_trajectory -> build_model -> propagate -> budget_of -> check, then the
results.json content of ``budget.engine.results``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from budget.engine.budget import budget_of
from budget.engine.covariance import Propagation, propagate
from budget.engine.filter import aided_propagate
from budget.engine.limits import check_free_vertical, warnings_for
from budget.engine.metrics import output_covariance, sigma_series
from budget.engine.pieces import DEFAULT_TOLERANCE, MAX_STRETCH_TURN
from budget.engine.results import results_dict
from budget.engine.verdict import Verdict, evaluate
from budget.errors import BudgetError, SpecError
from budget.model import platform, strapdown
from budget.model.aiding import Measurements, measurements
from budget.model.error_model import ErrorModel
from budget.parallel import ordered_map
from budget.physics.trajectory import Trajectory, build_trajectory
from budget.progress import Advance
from budget.spec.loader import MAX_LATITUDE, MAX_LATITUDE_DEG
from budget.spec.types import Spec

TRAJECTORY_STEP = 1.0
"""Grid of the nominal trajectory [s]."""

SHARE_STEP = 60.0
"""Grid of the per-source shares kept for plots [s] (budget times are added)."""

@dataclass(frozen=True)
class Analysis:
    """One spec analysed: the inputs, the results dict of results.json and the verdicts."""

    spec: Spec
    trajectory: Trajectory
    model: ErrorModel
    results: dict
    verdicts: tuple[Verdict, ...]


def time_grids(spec: Spec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Output times, share times and budget times [s], each sorted, budget times in both.

    With [aiding], each outage's end (its first fix after) is a budget time, and the outage
    table's times (outage_marks) are output times too."""
    end = spec.mission.duration
    outages = spec.aiding.outages if spec.aiding else ()
    budget_times = np.unique([r.at for r in spec.requirements] + [end]
                             + [o.resume for o in outages])
    marks = np.array([t for _, t in outage_marks(spec)])

    def grid(step: float, extra: np.ndarray) -> np.ndarray:
        regular = np.arange(0.0, end, step)
        kept = np.unique(np.concatenate([budget_times, extra]))
        near = np.abs(regular[:, None] - kept[None, :]).min(axis=1) <= 1e-6 * step
        return np.sort(np.concatenate([regular[~near], kept]))

    return (grid(spec.mission.output_step, marks), grid(SHARE_STEP, np.array([])),
            budget_times)


OUTAGE_OFFSETS = (10.0, 30.0, 60.0, 120.0)
"""Times into an outage [s] at which the outage table gives the horizontal DRMS."""


def outage_marks(spec: Spec) -> list[tuple[str, float]]:
    """(key, time [s]) of the outage table: each outage's start, the OUTAGE_OFFSETS shorter
    than it ("10", ...) and its end ("end", the first fix after it), outage after outage."""
    marks = []
    for outage in spec.aiding.outages if spec.aiding else ():
        marks.append(("start", outage.start))
        marks += [(f"{offset:g}", outage.start + offset) for offset in OUTAGE_OFFSETS
                  if offset < outage.duration]
        marks.append(("end", outage.resume))
    return marks


def propagate_model(model: ErrorModel, times: np.ndarray, source_times: np.ndarray,
                    **options) -> Propagation:
    """:func:`budget.engine.covariance.propagate` of a model's matrices and sources along its
    trajectory (F may jump at segment boundaries, the state at velocity steps: model.jumps,
    those inside ``times``; turns are cut into equal parts of at most MAX_STRETCH_TURN of
    heading); options: tolerance, max_piece, advance, source_rows, output_states."""
    jumps = tuple((t, J) for t, J in model.jumps if times[0] < t < times[-1])
    breakpoints = tuple(model.trajectory.breakpoints(MAX_STRETCH_TURN))
    n = len(model.states)
    p0 = np.array([s.P0 for s in model.sources]).reshape(len(model.sources), n, n)
    return propagate(model.F_series, model.G, model.Qc, model.P0, p0,
                     np.array([s.qc for s in model.sources]).reshape(len(model.sources),
                                                                     len(model.inputs)),
                     times, source_times,
                     breakpoints=breakpoints, jumps=jumps,
                     G_series=model.G_series if model.varies_G else None, **options)


def build_model(spec: Spec, trajectory: Trajectory) -> ErrorModel:
    """The error model of the spec's mechanisation (platform or strapdown)."""
    if spec.imu.mechanisation == "strapdown":
        return strapdown.build_model(spec, trajectory)
    return platform.build_model(spec, trajectory)


VERTICAL_ROWS = ("position.up", "velocity.up", "zupt.up", "nhc.z")
"""Fix rows that hold a free vertical channel."""


def free_span(aided: Measurements) -> float:
    """The longest stretch without a fix that holds the vertical channel [s]."""
    vertical = [k for k, row in enumerate(aided.rows) if row.name in VERTICAL_ROWS]
    held = aided.fixes[aided.taken[:, vertical].any(axis=1)] if vertical else np.zeros(0)
    duration = aided.model.trajectory.duration
    return float(np.max(np.diff(np.concatenate([[0.0], held, [duration]]))))


def propagate_aided(aided: Measurements, times: np.ndarray, source_times: np.ndarray,
                    **options) -> Propagation:
    """:func:`budget.engine.filter.aided_propagate` of the aided model along its trajectory,
    at its fix times, turns cut as in ``propagate_model``; options: tolerance, max_piece,
    advance, trace."""
    model = aided.model
    jumps = tuple((t, J) for t, J in model.jumps if times[0] < t < times[-1])
    breakpoints = tuple(model.trajectory.breakpoints(MAX_STRETCH_TURN))
    return aided_propagate(aided, times, source_times, breakpoints=breakpoints,
                           jumps=jumps, **options)


AIDED_STATES = ("gyro", "accel", "baro", "gnss", "odometer", "heading")
"""Groups of the states whose prior and posterior the "estimated" table gives."""


def aiding_results(spec: Spec, aided: Measurements, propagation: Propagation,
                   series: dict[str, np.ndarray]) -> dict:
    """results.json's "outages" (DRMS at the table's times) and "aiding" (what the filter had
    estimated at the start of each outage: prior and posterior sigma of each sensor state)."""
    times, model = propagation.times, aided.model
    outages = []
    for outage in spec.aiding.outages:
        at = {f"{offset:g}": outage.start + offset for offset in OUTAGE_OFFSETS
              if offset < outage.duration}
        at["end"] = outage.resume
        drms = {key: float(series["drms"][int(np.argmin(np.abs(times - t)))])
                for key, t in at.items()}
        outages.append({"start_s": outage.start, "end_s": outage.end, "resume_s": outage.resume,
                        "rest": outage.rest, "drms_m": drms})
    prior = np.sqrt(np.diag(model.P0))
    sensors = [i for i, name in enumerate(model.states) if name.split(".")[0] in
               AIDED_STATES and name != "baro.loop"]
    estimated = []
    for outage in spec.aiding.outages:
        k = int(np.argmin(np.abs(times - outage.start)))
        before = np.sqrt(np.clip(np.diag(propagation.P[k]), 0.0, None))
        estimated.append({"at_s": float(times[k]), "states": [
            {"name": model.states[i], "prior": float(prior[i]), "posterior": float(before[i])}
            for i in sensors]})
    return {"outages": outages,
            "aiding": {"rate_hz": spec.aiding.rate, "fixes": len(aided.fixes),
                       "estimated": estimated}}


def nominal_trajectory(spec: Spec, step: float = TRAJECTORY_STEP) -> Trajectory:
    """The spec's trajectory, refused (SpecError) where it leaves the latitudes the
    local-level model covers."""
    trajectory = build_trajectory(spec.mission, step=step)
    beyond = np.flatnonzero(np.abs(trajectory.latitude) > MAX_LATITUDE)
    if beyond.size:
        raise SpecError(spec.path, "mission.segments",
                        f"the flight passes {MAX_LATITUDE_DEG:g} deg latitude at "
                        f"t = {trajectory.times[beyond[0]] / 60:.4g} min; expected a path that "
                        "stays out of the polar band (the local-level model is singular at a "
                        "pole)")
    return trajectory


def analyse(spec: Spec, advance: Advance | None = None,
            tolerance: float = DEFAULT_TOLERANCE, aid_values: bool = True) -> Analysis:
    """Propagate, split by source and check the requirements of one spec.

    advance : progress callback taking the fraction done [0..1]; tolerance : the relative
    error of the state sigmas that the pieces' end errors may add up to in an hour, and an
    interpolated output may take [-] (``budget.engine.pieces.constant_pieces``); aid_values :
    with two or more aid kinds, also run the analysis once without each (``aid_value``).
    """
    trajectory = nominal_trajectory(spec)
    model = build_model(spec, trajectory)
    times, share_times, budget_times = time_grids(spec)
    if spec.aiding is None:
        check_free_vertical(spec, model)
        C = model.C_series(times)
        read = np.flatnonzero(np.any(C != 0, axis=(0, 1)))       # the states the outputs read
        C = C[..., read]
        propagation = propagate_model(model, times, share_times, advance=advance,
                                      tolerance=tolerance,
                                      source_rows=lambda t: model.C_series(t)[:, :3],
                                      output_states=read)
        positions = propagation.source_P
    else:
        aided = measurements(model, spec.aiding)
        check_free_vertical(spec, model, free_span(aided))
        model = aided.model
        propagation = propagate_aided(aided, times, share_times, advance=advance,
                                      tolerance=tolerance)
        positions = output_covariance(model.C_series(share_times)[:, None, :3],
                                      propagation.source_P)
        C = model.C_series(times)
    series = sigma_series(output_covariance(C, propagation.P))
    names = tuple(s.name for s in model.sources)
    budgets = tuple(budget_of(names, positions[k], share_times[k])
                    for k in np.searchsorted(share_times, budget_times))
    verdicts = check(spec, times, series)
    warnings = warnings_for(model, series)
    if spec.aiding is not None:
        warnings += aid_warnings(aided)
    results = results_dict(spec, model, propagation, series, budgets, verdicts, positions,
                           warnings)
    if spec.aiding is not None:
        results.update(aiding_results(spec, aided, propagation, series))
        if aid_values and len(spec.aiding.kinds) > 1:
            results["aid_value"] = aid_value(spec, tolerance)
    return Analysis(spec, trajectory, model, results, verdicts)


def aid_value(spec: Spec, tolerance: float = DEFAULT_TOLERANCE) -> list[dict]:
    """What each aid buys: the analysis run again without each aid kind of the spec (gains
    recomputed), its requirement values and each outage's end DRMS; results.json's
    "aid_value", one entry per kind in ``AID_KINDS`` order. The runs share the cores."""
    kinds = spec.aiding.kinds
    return ordered_map(partial(_without, spec, tolerance=tolerance), kinds)


def _without(spec: Spec, kind: str, tolerance: float = DEFAULT_TOLERANCE) -> dict:
    """One entry of ``aid_value``: the spec analysed without the aid ``kind``; where the spec
    cannot be analysed without it (a free vertical channel no fix holds any more), the reason
    in "error" and no values."""
    try:
        reduced = analyse(replace(spec, aiding=spec.aiding.without(kind)), tolerance=tolerance,
                          aid_values=False)
    except BudgetError as error:
        return {"without": kind, "requirements": [], "outages": [], "error": str(error)}
    return {"without": kind,
            "requirements": [{"metric": v.requirement.metric, "at_s": v.requirement.at,
                              "value": v.value, "pass": v.passed} for v in reduced.verdicts],
            "outages": [{"start_s": o["start_s"], "end_s": o["end_s"],
                         "drms_m": {"end": o["drms_m"]["end"]}}
                        for o in reduced.results["outages"]],
            "error": None}


def aid_warnings(aided: Measurements) -> list[str]:
    """Sentences about aids that never act: a ZUPT in a mission without a standstill."""
    zupt = [k for k, row in enumerate(aided.rows) if row.kind == "zupt"]
    if zupt and not aided.taken[:, zupt].any():
        return ["[aiding.zupt] takes no update: no ZUPT fix time falls strictly inside a segment "
                "where the vehicle stands still (speed, climb and acceleration zero) outside the "
                "outages that remove the ZUPT"]
    return []


def check(spec: Spec, times: np.ndarray, series: dict[str, np.ndarray]) -> tuple[Verdict, ...]:
    """One verdict per requirement, in spec order, at display precision."""
    verdicts = []
    for requirement in spec.requirements:
        k = int(np.argmin(np.abs(times - requirement.at)))
        verdicts.append(evaluate(requirement, float(series[requirement.metric][k])))
    return tuple(verdicts)


