"""One matplotlib draw, two SVGs: text as glyph outlines (screen) and text as text (print).

The HTML report shows SVG whose text is drawn as paths, so that every browser shows the same
glyphs without the fonts installed. WeasyPrint, drawing the PDF from the same SVG, would have
to parse every glyph outline at every use, about nine tenths of the points it reads; given the
SVG with ``<text>`` elements instead, it sets the text with the report's bundled font (the CSS
maps the figures' family to it) and the PDF gets real, selectable text. Both SVGs come from a
single draw of the figure: the renderer below forwards every drawing call to two SVG renderers,
the second of which writes text as text; layout and every query go to the first alone, so the
screen SVG is byte for byte what ``savefig(format="svg")`` writes.

Use: ``figure.savefig(buffer, format="svg", backend=BACKEND, text_svg=second_buffer)``.
"""

from __future__ import annotations

import codecs

import matplotlib
from matplotlib import cbook
from matplotlib.backends.backend_mixed import MixedModeRenderer
from matplotlib.backends.backend_svg import FigureCanvasSVG, RendererSVG

BACKEND = f"module://{__name__}"
"""The ``backend`` argument of ``savefig`` that writes the twin SVG."""

_TO_BOTH = {"open_group", "close_group", "start_rasterizing", "stop_rasterizing",
            "start_filter", "stop_filter", "finalize"}
"""Renderer calls other than ``draw_*`` that change what is written."""


class _TwinRenderer:
    """Forwards drawing calls to ``screen`` and ``text``, everything else to ``screen``."""

    def __init__(self, screen: RendererSVG, text: RendererSVG):
        self._screen, self._text = screen, text

    def __getattr__(self, name):
        first = getattr(self._screen, name)
        if not callable(first) or not (name.startswith("draw_") or name in _TO_BOTH):
            return first
        second = getattr(self._text, name)
        if name == "draw_text":
            def both(*args, **kwargs):
                first(*args, **kwargs)
                with matplotlib.rc_context({"svg.fonttype": "none"}):
                    second(*args, **kwargs)
        else:
            def both(*args, **kwargs):
                first(*args, **kwargs)
                second(*args, **kwargs)
        return both


class FigureCanvasTwinSVG(FigureCanvasSVG):
    """The SVG canvas whose ``print_svg`` also writes the text-as-text twin to ``text_svg``."""

    def print_svg(self, filename, *, bbox_inches_restore=None, metadata=None, text_svg=None,
                  **_print_figure_options):
        # print_figure also passes dpi, facecolor, edgecolor and orientation, which matplotlib
        # drops for its own SVG canvas: the figure already holds them
        if text_svg is None:   # the layout pass, or a plain save: one SVG as matplotlib writes it
            return super().print_svg(filename, bbox_inches_restore=bbox_inches_restore,
                                     metadata=metadata)
        with (cbook.open_file_cm(filename, "w", encoding="utf-8") as first,
              cbook.open_file_cm(text_svg, "w", encoding="utf-8") as second):
            first, second = (handle if cbook.file_requires_unicode(handle)
                             else codecs.getwriter("utf-8")(handle) for handle in (first, second))
            dpi = self.figure.dpi
            self.figure.dpi = 72
            width, height = self.figure.get_size_inches()
            screen, text = (RendererSVG(width * 72, height * 72, handle, image_dpi=dpi,
                                        metadata=metadata) for handle in (first, second))
            renderer = MixedModeRenderer(self.figure, width, height, dpi,
                                         _TwinRenderer(screen, text),
                                         bbox_inches_restore=bbox_inches_restore)
            self.figure.draw(renderer)
            renderer.finalize()


FigureCanvas = FigureCanvasTwinSVG
