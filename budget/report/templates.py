"""The report templates (Jinja2) and the files every report carries: stylesheet and fonts.

Apart from the PDF renderer (``budget.report.render``), so that a report's HTML can be made
before WeasyPrint is imported.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import jinja2
import matplotlib

from budget.errors import BudgetError
from budget.report.folder import template_folders

FONTS = ("DejaVuSans.ttf", "DejaVuSans-Bold.ttf")
"""Fonts embedded in every report, copied from matplotlib's own font folder."""


class Templates:
    """The report templates: an override folder first, then the built-in ones."""

    def __init__(self, override: str | None = None):
        self.folders = template_folders(override)
        self.environment = jinja2.Environment(
            loader=jinja2.FileSystemLoader([str(f) for f in self.folders]),
            autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True,
            lstrip_blocks=True, keep_trailing_newline=True)

    def render(self, name: str, context: Mapping) -> str:
        """Render a template; a broken template is the user's mistake (BudgetError)."""
        try:
            return self.environment.get_template(name).render(context)
        except jinja2.TemplateSyntaxError as error:
            raise BudgetError(f"template {error.filename or name}: line {error.lineno}: "
                              f"{error.message}") from None
        except jinja2.TemplateError as error:
            raise BudgetError(f"template {name}: {error}") from None

    def source(self, name: str) -> bytes:
        """A non-template file (the CSS) as it is, found like a template."""
        try:
            text, _, _ = self.environment.loader.get_source(self.environment, name)
        except jinja2.TemplateNotFound:
            raise BudgetError(f"template {name}: not found in "
                              f"{', '.join(str(f) for f in self.folders)}") from None
        return text.encode("utf-8")


def assets(templates: Templates) -> dict[str, bytes]:
    """The stylesheet and the embedded fonts, by report file name."""
    fonts = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
    files = {"report.css": templates.source("report.css")}
    for name in FONTS:
        files[f"fonts/{name}"] = (fonts / name).read_bytes()
    return files
