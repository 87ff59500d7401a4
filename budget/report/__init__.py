"""The reports people read: figures (matplotlib), HTML (Jinja2), PDF (WeasyPrint), the folder.

Owns the report's phrases (``format``; the numbers and verdict cells it shares with
``budget check`` are ``budget.gate.format``'s), the SVG figures (``figures``), the
templates and the offline PDF renderer (``render``), the report folder written whole
(``folder``), and the contexts of the single-spec report (``document``) and the sensor
comparison (``comparison``). May import the gate and everything below it; plotting and PDF
libraries are imported here and nowhere below.
"""
