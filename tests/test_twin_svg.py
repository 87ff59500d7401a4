"""The figures' two SVGs from one draw: the screen SVG is matplotlib's own, the print twin holds
the same text as text, and the PDF is drawn from the twin (its figure labels are real text)."""

from __future__ import annotations

import html
import io
import pickle
import re
import xml.etree.ElementTree as ElementTree
from io import BytesIO
from pathlib import Path

import matplotlib
import pytest
from pypdf import PdfReader

from budget.engine.analysis import analyse
from budget.report import document as report
from budget.report import figures
from budget.report import render as report_render
from budget.spec.loader import load_spec

SPEC = Path(__file__).resolve().parent.parent / "specs" / "uav-tactical-10min.toml"
SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def results():
    return analyse(load_spec(SPEC)).results


def _matplotlib_svg(draw, height=figures.HEIGHT) -> bytes:
    """The figure as matplotlib's own SVG canvas writes it: the reference for the screen SVG."""
    with matplotlib.rc_context(figures.RC):
        figure = figures._figure(height)
        draw(figure)
        buffer = io.BytesIO()
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    return buffer.getvalue()


def _lines(figure):
    axes = figure.add_subplot()
    axes.plot([0, 1, 2], [0, 1, 4], label="σ north")
    axes.set(xlabel="time [min]", ylabel="position error [m]", title="ground ≤ 1 km")
    axes.legend()


def test_screen_svg_is_byte_for_byte_matplotlibs_own():
    drawing = figures._draw(_lines)
    assert bytes(drawing) == _matplotlib_svg(_lines)
    assert b"<text" not in drawing                      # the screen SVG keeps glyph outlines


def _comments(svg: bytes) -> list[str]:
    """The strings matplotlib notes before each text it draws as paths."""
    return [html.unescape(c) for c in re.findall(r"<!-- (.*?) -->", svg.decode())]


def test_print_twin_holds_the_same_texts_as_text(results):
    for drawing in (figures.horizontal(results), figures.pareto(results["budgets"][0]),
                    figures.trajectory(results["trajectory"])):
        root = ElementTree.fromstring(drawing.printed)
        texts = ["".join(t.itertext()) for t in root.iter(f"{SVG}text")]
        assert texts and sorted(texts) == sorted(_comments(drawing))
        assert not [p for p in root.iter(f"{SVG}path") if p.get("id", "").startswith("DejaVuSans")]
        # everything but the text is the same drawing: the same lines, markers and clip paths
        screen_paths = [p.get("d") for p in ElementTree.fromstring(drawing).iter(f"{SVG}path")
                        if not p.get("id", "").startswith("DejaVuSans")]
        assert screen_paths == [p.get("d") for p in root.iter(f"{SVG}path")]


def test_drawing_survives_a_trip_between_processes(results):
    drawing = figures.attitude(results)
    back = pickle.loads(pickle.dumps(drawing))
    assert back == drawing and back.printed == drawing.printed


def test_pdf_is_drawn_from_the_twin_with_the_bundled_font(results):
    analysis = analyse(load_spec(SPEC))
    templates = report_render.Templates()
    files = report.render(analysis, templates, "Generated now", with_pdf=False)
    fetcher = report_render.ReportFetcher(files)
    served = fetcher.fetch(report_render.BASE_URL + "figures/horizontal.svg").read()
    assert served == files["figures/horizontal.svg"].printed
    text = " ".join(p.extract_text() for p in PdfReader(BytesIO(
        report_render.pdf(files["index.html"].decode(), files))).pages)
    assert "position error [m]" in text and "time [min]" in text     # figure labels as text
    css = files["report.css"].decode()
    assert re.search(r'font-family: "DejaVu Sans"; src: url\("fonts/DejaVuSans.ttf"\)', css)


def test_figures_drawn_on_every_core_are_those_drawn_one_by_one(results, monkeypatch):
    from budget.report.document import figure_jobs
    jobs = figure_jobs(results, {})
    monkeypatch.setenv("BUDGET_WORKERS", "2")
    pooled = figures.draw_all(jobs)
    serial = {name: function(*arguments) for name, (function, *arguments) in jobs.items()}
    assert list(pooled) == list(serial)
    for name in serial:
        assert pooled[name] == serial[name] and pooled[name].printed == serial[name].printed, name
