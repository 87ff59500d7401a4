"""The CI gate's outputs: verdict tables, JUnit XML, JSON, GitHub summaries, baselines.

Owns the outcomes of ``budget check`` and their formats (``outcomes``), the JUnit writer
(``junit``), the regression check against an earlier results.json (``baseline``) and the
numbers and verdict cells as shown (``format``), which the reports above it show too. May
import the engine and everything below it; never the report, nor a plotting or PDF library.
"""
