"""The spec: what a user writes, read into frozen dataclasses in SI.

Owns the unit strings (``units``, the only module that knows unit names), the frozen types
(``types``), the typed access to a TOML document with its one-line errors (``reader``), the spec
file read whole (``loader``) and its [aiding] table (``aiding``), and the built-in IMU presets
(``catalog``). The bottom layer: imports nothing of ``budget`` but ``budget.errors``.
"""
