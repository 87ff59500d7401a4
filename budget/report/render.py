"""Rendering of the reports in memory: Jinja2 HTML, its local assets, and the WeasyPrint PDF.

A report is a mapping of relative file names to bytes (``index.html``, ``report.css``,
``figures/*.svg``, ``fonts/*.ttf``). The PDF is drawn from the same HTML with the print rules of
the CSS, and WeasyPrint may read nothing but these files: every other URL is refused.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import jinja2
import matplotlib
import weasyprint
from weasyprint.urls import URLFetcher, URLFetcherResponse, URLFetchingError

from budget.errors import BudgetError
from budget.report.folder import template_folders

BASE_URL = "file:///ins-budget-report/"
"""Base of the report's own files as WeasyPrint sees them; served from memory, never the disk."""

FONTS = ("DejaVuSans.ttf", "DejaVuSans-Bold.ttf")
"""Fonts embedded in every report, copied from matplotlib's own font folder."""

MIME_TYPES = {".svg": "image/svg+xml", ".css": "text/css", ".ttf": "font/ttf",
              ".png": "image/png", ".html": "text/html"}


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


class ReportFetcher(URLFetcher):
    """Serves the report's own files from memory and refuses every other URL; a figure is
    served as its print twin (``budget.report.figures.Drawing.printed``) when it has one.

    ``requested`` records every URL WeasyPrint asked for, in order.
    """

    def __init__(self, files: Mapping[str, bytes]):
        super().__init__(allowed_protocols=("file",))
        self.files = files
        self.requested: list[str] = []

    def fetch(self, url, headers=None):  # noqa: D401 - WeasyPrint API
        self.requested.append(url)
        name = url[len(BASE_URL):] if url.startswith(BASE_URL) else None
        if name is None or name not in self.files:
            raise URLFetchingError(f"refused: {url} is not a file of the report")
        content_type = MIME_TYPES.get(Path(name).suffix, "application/octet-stream")
        data = self.files[name]
        # a figure's print twin (text as text, set with the bundled font) when it has one
        return URLFetcherResponse(url, getattr(data, "printed", data),
                                  {"Content-Type": content_type})


def pdf(html: str, files: Mapping[str, bytes], fetcher: ReportFetcher | None = None) -> bytes:
    """The PDF of a report's HTML, its images and CSS taken from ``files`` only."""
    fetcher = fetcher or ReportFetcher(files)
    document = weasyprint.HTML(string=html, base_url=BASE_URL, url_fetcher=fetcher)
    return document.write_pdf()
