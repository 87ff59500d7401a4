"""The analysis report: results -> HTML (Jinja2) and PDF (WeasyPrint), and ``budget report``.

The report answers first, shows its evidence next and its inputs last: the first page holds
the verdicts, the error growth against the requirements and the budget at the deciding
requirement with what would have to improve (``budget.report.answer``); then the error growth,
the budgets and the trajectory; then an appendix (inputs as written beside SI, the sources as
the model uses them, the model, the seed paper and its errata, how to reproduce). Which
sections there are and in what order is the templates' business (``templates/report.html.j2``).
Every number is formatted here; the templates only lay them out.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from budget import __version__
from budget.engine.budget import same_time
from budget.engine.results import results_json_bytes
from budget.engine.validation import validation_json_bytes
from budget.gate import format as fmt
from budget.ranking import ranked
from budget.report import figures
from budget.report.aiding import aiding_section
from budget.report.answer import answer
from budget.report.format import VERTICAL_MODES, imu_line, length, mission_line, source_label
from budget.report.templates import Templates, assets
from budget.report.validation import figure_jobs as validation_jobs
from budget.report.validation import section as validation_section


def generated_line(now: _dt.datetime | None = None) -> str:
    """The report's one timestamp: "Generated 2025-01-31 12:00 UTC by ins-budget 0.1.0"."""
    now = now or _dt.datetime.now(_dt.timezone.utc)
    return f"Generated {now:%Y-%m-%d %H:%M} UTC by ins-budget {__version__}"



def _budget_section(index: int, budget: Mapping, results: Mapping, verdicts: Sequence) -> dict:
    at = budget["at_s"]
    rows = [fmt.verdict_row(v) for v in verdicts
            if same_time(v.requirement.at, at)]
    names = [f"{row['what']} ≤ {row['limit']}" for row in rows]
    end = same_time(at, results["times_s"][-1])
    title = f"Budget at {fmt.duration(at)}" + (" (end of mission)" if end else "")
    total = budget["total"]
    sources = [{
        "rank": str(s["rank"]),
        "name": source_label(s["name"], results.get("mechanisation", "platform")),
        "group": s["group"],
        "share": fmt.percent(s["drms_share"]),
        "sigma": length(s["equivalent_sigma_m"]),
        "cep_without": length(s["cep50_without_m"]),
    } for s in sorted(budget["sources"], key=lambda s: (s["rank"], s["name"]))]
    groups = [{"name": g["name"], "share": fmt.percent(g["drms_share"])}
              for g in (budget["groups"][i] for i in ranked(
                  [g["drms_share"] for g in budget["groups"]], range(len(budget["groups"]))))]
    return {
        "id": f"budget-{index}",
        "title": title,
        "requirements": names,
        "figure": f"figures/budget-{index}.svg",
        "rows": sources,
        "groups": groups,
        "total": {"drms": length(total["drms_m"]), "cep50": length(total["cep50_m"]),
                  "north": length(total["north_var_m2"] ** 0.5),
                  "east": length(total["east_var_m2"] ** 0.5),
                  "up": length(total["up_var_m2"] ** 0.5)},
    }


def figure_jobs(results: Mapping, first_page: Mapping) -> dict[str, tuple]:
    """Every figure of the report: file name -> (figure function, its arguments...)."""
    jobs = {
        "figures/overview.svg": (figures.overview, results),
        "figures/horizontal.svg": (figures.horizontal, results),
        "figures/vertical-velocity.svg": (figures.vertical_and_velocity, results),
        "figures/attitude.svg": (figures.attitude, results),
        "figures/shares.svg": (figures.shares_over_time, results["share_history"]),
        "figures/trajectory.svg": (figures.trajectory, results["trajectory"]),
    }
    if "outages" in results:
        jobs["figures/outages.svg"] = (figures.outages, results)
    for index, budget in enumerate(results["budgets"]):
        jobs[f"figures/budget-{index}.svg"] = (figures.pareto, budget)
    if first_page:
        jobs["figures/contributors.svg"] = (figures.contributors, first_page["bars"],
                                            first_page["basis_short"])
    return jobs


def figure_files(results: Mapping, first_page: Mapping) -> dict[str, bytes]:
    """Every figure of the report as SVG bytes, by report file name."""
    return figures.draw_all(figure_jobs(results, first_page))


def allan_sections(spec) -> list[dict]:
    """The Allan-deviation fits behind the IMU's terms (``allan`` in the IMU file or spec):
    figure file name and caption of each; the figures themselves come from allan_jobs."""
    sections = []
    for index, (path, fit) in enumerate(spec.imu.allan):
        duration = fit.get("duration_s")
        sections.append({
            "figure": f"figures/allan-{index}.svg",
            "sensor": str(fit.get("sensor", "")),
            "record": str(fit.get("record", Path(path).name)),
            "duration": fmt.duration(duration) if isinstance(duration, (int, float)) else "",
            "rate": f"{fit['rate_hz']:g} Hz" if isinstance(fit.get("rate_hz"), (int, float)) else "",
            "file": Path(path).name,
        })
    return sections


def allan_jobs(spec) -> dict[str, tuple]:
    return {f"figures/allan-{index}.svg": (figures.allan_deviation, fit)
            for index, (_, fit) in enumerate(spec.imu.allan)}


def _state_rows(model) -> list[dict[str, str]]:
    states = getattr(model, "states", ())
    state_units = getattr(model, "state_units", ("",) * len(states))
    return [{"name": name, "unit": unit} for name, unit in zip(states, state_units)]


def _source_rows(model) -> list[dict[str, str]]:
    """Each error source as the model uses it: the initial sigma of the states it starts and
    the white-noise intensity q (two-sided PSD, [unit² s]) of the inputs it drives."""
    rows = []
    for source in getattr(model, "sources", ()):
        variances = np.diag(source.P0)
        initial = [f"{model.states[i]}: σ = {np.sqrt(variances[i]):.4g} {model.state_units[i]}"
                   for i in np.flatnonzero(variances)]
        noise = [f"{model.inputs[j]}: q = {source.qc[j]:.4g} ({model.input_units[j]})²·s"
                 for j in np.flatnonzero(source.qc)]
        rows.append({"name": source.name, "initial": "; ".join(initial) or "–",
                     "noise": "; ".join(noise) or "–"})
    return rows


def context(analysis, generated: str, validation: Mapping | None = None) -> dict:
    """Everything the report template shows, as formatted strings and lists of them."""
    spec, results, verdicts = analysis.spec, analysis.results, analysis.verdicts
    rows = [fmt.verdict_row(v) for v in verdicts]
    failed = sum(1 for v in verdicts if not v.passed)
    if not verdicts:
        overall = "No requirements given."
    elif failed:
        overall = f"{failed} of {len(verdicts)} requirements FAILED."
    else:
        overall = f"All {len(verdicts)} requirements met."
    spec_name = Path(spec.path).name
    first_page = answer(analysis)
    return {
        "kind": "report",
        "title": spec.title,
        "description": spec.description,
        "generated": generated,
        "overall": overall,
        "overall_css": "fail" if failed else "pass",
        "requirements": rows,
        "answer": first_page,
        "mission": mission_line(spec),
        "imu": imu_line(spec),
        "warnings": list(results.get("warnings", [])),
        "inputs": [{"key": i.key, "written": i.written, "si": i.si, "origin": i.origin}
                   for i in spec.inputs],
        "model_sources": _source_rows(analysis.model),
        "budgets": [_budget_section(i, b, results, verdicts)
                    for i, b in enumerate(results["budgets"])],
        "states": _state_rows(analysis.model),
        "vertical_mode": VERTICAL_MODES.get(results.get("vertical_mode", spec.vertical.mode),
                                            spec.vertical.mode),
        "tool_version": results.get("tool_version", __version__),
        "spec_name": spec_name,
        "spec_sha256": spec.sha256,
        "command": f"budget report {spec_name}",
        "step": fmt.duration(spec.mission.output_step),
        "allan": allan_sections(spec),
        "validation": None if validation is None else validation_section(validation),
        "aiding": aiding_section(spec, results, verdicts),
    }


def render(analysis, templates: Templates, generated: str, with_pdf: bool = True,
           validation=None) -> dict[str, bytes]:
    """The whole report folder in memory: relative file name -> bytes.

    validation : a ``budget.engine.validation.Validation`` for the validation section, or None.
    """
    files = dict(assets(templates))
    results = None
    jobs = {}
    if validation is not None:
        results = validation.results
        jobs.update(validation_jobs(results, validation.sample.kept))
        files["validation.json"] = validation_json_bytes(validation)
    page = context(analysis, generated, results)
    jobs.update(figure_jobs(analysis.results, page["answer"]))
    jobs.update(allan_jobs(analysis.spec))
    drawn = figures.start_drawing(jobs)
    try:                        # while the figures are drawn: WeasyPrint imported, the HTML
        if with_pdf:
            from budget.report.render import pdf
        html = templates.render("report.html.j2", page)
        files["index.html"] = html.encode("utf-8")
        files["results.json"] = results_json_bytes(analysis.results)
    finally:                    # the drawing's workers end here, whatever happened
        files.update(drawn())
    if with_pdf:
        files["report.pdf"] = pdf(html, files)
    return files




def render_report(analysis, templates_folder: str | None, with_pdf: bool,
                  validation=None) -> dict[str, bytes]:
    """:func:`render` with the templates of ``templates_folder`` (``--templates``) before the
    built-in ones, stamped now: what ``budget report`` writes, made where it is called (the
    command calls it in a helper process that imported the drawing and PDF libraries while
    the analysis ran). Plain bytes: the figures' print twins have served the PDF, and the
    caller need not import the figures to take the files."""
    files = render(analysis, Templates(templates_folder), generated_line(), with_pdf=with_pdf,
                   validation=validation)
    return {name: bytes(data) for name, data in files.items()}
