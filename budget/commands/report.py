"""``budget report SPEC [-o DIR]``: the HTML and PDF report folder of one spec.

The report's libraries (matplotlib, WeasyPrint, Jinja2) are imported by a helper process,
forked once the analysis's own are loaded, while this one runs the analysis
(``budget.parallel.Helper``); the helper then draws the figures (on every core) and the PDF,
and this process writes the folder.
"""

from __future__ import annotations

from pathlib import Path

from budget.commands.validate import positive_runs, seed_value
from budget.parallel import Helper
from budget.report.folder import default_folder, template_folders, write_folder

RENDERER = "budget.report.document"


def command(args) -> int:
    """``budget report SPEC [--validate N --seed S]``: write the report folder (with the
    validation section when asked); 0 when every requirement is met."""
    runs = getattr(args, "validate", None)
    if runs is not None:
        runs, seed = positive_runs(runs, "--validate"), seed_value(args.seed)
    templates = getattr(args, "templates", None)
    template_folders(templates)                     # a wrong --templates fails before any work
    from budget.engine.analysis import analyse
    from budget.engine.validation import validate
    from budget.progress import progress_bar
    from budget.spec.loader import load_spec

    with Helper([RENDERER]) as helper:    # it shares what is imported so far, and adds the rest
        spec = load_spec(args.spec)
        validation = None
        if runs is None:
            with progress_bar("propagating") as advance:
                analysis = analyse(spec, advance)
        else:
            with progress_bar(f"propagating, {runs} nonlinear runs") as advance:
                validation = validate(spec, runs, seed, advance=advance)
            analysis = validation.analysis
        files = helper.call(f"{RENDERER}:render_report", analysis, templates, not args.no_pdf,
                            validation)
    target = Path(args.output) if args.output else default_folder(args.spec)
    write_folder(target, files)
    written = [target / "index.html"] + ([] if args.no_pdf else [target / "report.pdf"])
    print(", ".join(str(path) for path in written))
    return 0 if all(v.passed for v in analysis.verdicts) else 1
