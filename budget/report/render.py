"""The WeasyPrint PDF of a report, drawn in memory from its HTML and its own files.

A report is a mapping of relative file names to bytes (``index.html``, ``report.css``,
``figures/*.svg``, ``fonts/*.ttf``). The PDF is drawn from the same HTML with the print rules of
the CSS, and WeasyPrint may read nothing but these files: every other URL is refused. The
templates and the assets (``budget.report.templates``) are offered here too.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import weasyprint
from weasyprint.urls import URLFetcher, URLFetcherResponse, URLFetchingError

from budget.report.templates import FONTS, Templates, assets  # noqa: F401  (the report's API)

BASE_URL = "file:///ins-budget-report/"
"""Base of the report's own files as WeasyPrint sees them; served from memory, never the disk."""

MIME_TYPES = {".svg": "image/svg+xml", ".css": "text/css", ".ttf": "font/ttf",
              ".png": "image/png", ".html": "text/html"}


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
