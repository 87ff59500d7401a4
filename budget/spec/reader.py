"""Typed access to a parsed TOML spec, every mistake a one-line ``SpecError``.

``Reader`` reads values of a document by key and dotted path (strings, numbers, tables, lists
of tables, quantities with units converted to SI, per-axis triples), checks their type, sign and
unit, and records every quantity it read as an ``InputLine`` (what the report's inputs table
shows). The messages name the file, the key, what was expected and what was found.
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Mapping
from typing import Any

from budget.errors import SpecError
from budget.spec import units
from budget.spec.types import InputLine
from budget.spec.units import Kind, quote

_SI_NAMES = {"": "", "m": "m", "s": "s", "m/s": "m/s", "m/s^2": "m/s²", "rad": "rad",
             "rad/s": "rad/s", "rad/s^0.5": "rad/√s", "rad/s^1.5": "rad/s^1.5",
             "m/s^1.5": "m/s^1.5", "m/s^2.5": "m/s^2.5"}


class Reader:
    """Typed access to a parsed TOML document, raising SpecError with the key's dotted path."""

    def __init__(self, path: str):
        self.path = path
        self.inputs: list[InputLine] = []

    def fail(self, key: str, problem: str) -> SpecError:
        return SpecError(self.path, key, problem)

    def _typed(self, data: Mapping, key: str, where: str, wanted: type, default, required):
        """data[key] when it is of the wanted type; default when absent and not required."""
        full = join(where, key)
        if key not in data:
            if required:
                raise self.fail(full, f"missing; expected {_TYPE_NAMES[wanted]}")
            return default
        value = data[key]
        if not isinstance(value, wanted):
            raise self.fail(full, f"expected {_TYPE_NAMES[wanted]}, found {type_name(value)}")
        return value

    def table(self, data: Mapping, key: str, where: str, allowed: tuple[str, ...],
              required: bool = False) -> dict | None:
        value = self._typed(data, key, where, dict, None, required)
        if value is not None:
            self.known_keys(value, join(where, key), allowed)
        return value

    def tables(self, data: Mapping, key: str, where: str, allowed: tuple[str, ...]
               ) -> list[tuple[str, dict]]:
        """An array of tables ([[key]]), each with its dotted name ("requirements[0]")."""
        full = join(where, key)
        items = data.get(key, [])
        if not isinstance(items, list):
            raise self.fail(full, f"expected [[{full}]] tables, found {type_name(items)}")
        named = []
        for index, item in enumerate(items):
            name = f"{full}[{index}]"
            if not isinstance(item, dict):
                raise self.fail(name, f"expected a table, found {type_name(item)}")
            self.known_keys(item, name, allowed)
            named.append((name, item))
        return named

    def known_keys(self, data: Mapping, where: str, allowed: tuple[str, ...]) -> None:
        for key in data:
            if key not in allowed:
                raise self.fail(join(where, key), unknown("key", key, allowed))

    def string(self, data: Mapping, key: str, where: str, default: str | None = None,
               required: bool = False) -> str | None:
        return self._typed(data, key, where, str, default, required)

    def quantity(self, data: Mapping, key: str, where: str, kind: Kind, *, required=False,
                 default: float | None = None, minimum: float | None = None,
                 strictly_positive=False, origin="spec") -> float | None:
        full = join(where, key)
        if key not in data:
            if required:
                raise self.fail(full, f"missing; expected {kind.name} such as {quote(kind.example)}")
            return default
        return self._one(data[key], full, kind, minimum, strictly_positive, origin)

    def axes(self, data: Mapping, key: str, where: str, kind: Kind, names: tuple[str, ...], *,
             nonnegative=False, strictly_positive=False, origin="spec") -> tuple | None:
        """A value for every axis: one string for all, or a list of len(names) strings."""
        full = join(where, key)
        if key not in data:
            return None
        value = data[key]
        minimum = 0.0 if nonnegative else None
        if isinstance(value, list):
            if len(value) != len(names):
                raise self.fail(full, f"expected one value or a list of {len(names)} "
                                      f"[{', '.join(names)}], found a list of {len(value)}")
            return tuple(self._one(item, f"{full}[{i}]", kind, minimum, strictly_positive, origin)
                         for i, item in enumerate(value))
        single = self._one(value, full, kind, minimum, strictly_positive, origin)
        return (single,) * len(names)

    def _one(self, value: Any, full: str, kind: Kind, minimum: float | None,
             strictly_positive: bool, origin: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.fail(full, f"expected {kind.name} as a string such as "
                                  f"{quote(kind.example)}, found {type_name(value)}")
        if kind is units.SCALE_FACTOR and not isinstance(value, str):
            value = repr(float(value))                       # a bare TOML number: a fraction
        if not isinstance(value, str):
            raise self.fail(full, f"{value!r} is a bare number; expected {kind.name} with a "
                                  f"unit, such as {quote(kind.example)}")
        try:
            si = units.parse(value, kind)
        except units.UnitError as error:
            raise self.fail(full, str(error)) from None
        if strictly_positive and not si > 0:
            raise self.fail(full, f"{quote(value)} must be greater than zero")
        if minimum is not None and si < minimum:
            raise self.fail(full, f"{quote(value)} is negative; expected a value >= 0")
        self.inputs.append(InputLine(full, value, f"{si:.6g} {_SI_NAMES.get(kind.si, kind.si)}"
                                     .strip(), origin))
        return si


def join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


_TYPE_NAMES = {bool: "a boolean", int: "a number", float: "a number", str: "a string",
               list: "a list", dict: "a table"}


def type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def found(value: Any) -> str:
    """A found value for messages, its type and itself: 'a string "1 m"', 'a number 5'."""
    return f"{type_name(value)} {json.dumps(value, ensure_ascii=False, default=str)}"


def unknown(what: str, value: str, choices) -> str:
    """'unknown metric "cep"; did you mean "cep50"? expected one of: ...' (one line)."""
    choices = list(choices)
    close = difflib.get_close_matches(value, choices, n=1, cutoff=0.5)
    hint = f'did you mean "{close[0]}"? ' if close else ""
    return f"unknown {what} {quote(value)}; {hint}expected one of: {', '.join(choices)}"
