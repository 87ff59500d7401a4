"""What `budget report` writes for every example spec, recorded, and the comparison that holds it.

``python tests/golden/outputs.py`` rewrites the recordings in ``recorded/`` beside this file from
the current code: for each example spec one gzip file holding its results.json, index.html and
SVG figures as text. Do that only when a change of the output is meant (a new report section, a
more accurate propagation), and say so in the commit; a refactoring must leave them as they are.

The comparison is made to hold on any CPU. Another processor or BLAS kernel sums in another
order, so the last digits of a result move (by about 1e-12 relative, the 12-digit rounding of
results.json then flipping a digit); everything else must not move at all:

- results.json is compared as data: keys, their order, strings, booleans, integers and the
  shape of every list exactly; each float to :data:`RELATIVE` of the larger of the two, and a
  float near zero to :data:`ABSOLUTE` of the largest magnitude of the same quantity anywhere
  in the file (a small source's share is rounded against the total; a covariance that is zero
  by symmetry is a rounding residue of the others, of either sign).
- index.html and the SVG figures are compared as text: everything but the numbers exactly (the
  ids matplotlib derives from a hash of coordinates by their order of appearance), and each
  printed number to :data:`RELATIVE`, or within one unit of its last printed digit (a value
  printed to three digits, or an SVG coordinate to six decimals, can round either way when the
  value moves by 1e-12).

The report's one timestamp line is removed first. Reports are written by the command itself in
a subprocess, so the check does not depend on how the package is laid out inside.
"""

from __future__ import annotations

import gzip
import json
import math
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORDED = Path(__file__).with_name("recorded")
TIMESTAMP = re.compile(r"Generated \d{4}-\d\d-\d\d \d\d:\d\d UTC by ins-budget [^<\n]*")

RELATIVE = 1e-9
"""Relative tolerance of every number: about a thousand times what another CPU moves."""

ABSOLUTE = 1e-12
"""Tolerance of a float near zero in results.json, relative to the largest magnitude of its
family (the same quantity at every time and for every source: a source's variance is summed
with, and rounded against, the others')."""

NUMBER = re.compile(r"(?<![\w.])-?(?:\d+\.\d+|\.\d+|\d+)(?:[eE][-+]?\d+)?(?!\w|\.\d)")
"""A number printed in text: not a part of a name (``DejaVuSans-5b``, ``#1f77b4``, ``p3a9``); a
full stop after it ends a sentence ("x1.23.")."""


GENERATED_ID = re.compile(r"(?<![\w-])[pm][0-9a-f]{10}(?![\w-])")
"""An id matplotlib makes from a hash of a clip path or marker (``p3f2a9b1c0d``): a hash of
coordinates, so it changes with their last digits; ids are compared by order of appearance."""


def example_specs() -> list[Path]:
    """Every shipped example spec, passing and failing, in a fixed order."""
    return sorted((ROOT / "specs").glob("*.toml")) + sorted((ROOT / "specs" / "failing").glob("*.toml"))


def recording(spec: Path) -> Path:
    """Where a spec's recorded report lives."""
    return RECORDED / f"{spec.stem}.json.gz"


def compared_files(folder: Path) -> list[Path]:
    """The files of a report folder that must not change: results.json, index.html, figures."""
    return [folder / "results.json", folder / "index.html", *sorted((folder / "figures").glob("*.svg"))]


def report_texts(spec: Path, scratch: Path) -> dict[str, str]:
    """Run `budget report SPEC --no-pdf` into ``scratch``; its compared files as text, by name."""
    folder = scratch / spec.stem
    done = subprocess.run([sys.executable, "-m", "budget", "report", str(spec), "-o", str(folder),
                           "--no-pdf"], cwd=ROOT, check=False, capture_output=True, text=True)
    if done.returncode not in (0, 1):                 # 1: a requirement failed, as meant
        raise RuntimeError(f"budget report {spec.name} exited {done.returncode}:\n{done.stderr}")
    return {str(path.relative_to(folder)): TIMESTAMP.sub("Generated <time>", path.read_text("utf-8"))
            for path in compared_files(folder) if path.exists()}


def read_recording(spec: Path) -> dict[str, str]:
    """The recorded texts of a spec's report, by file name."""
    return json.loads(gzip.decompress(recording(spec).read_bytes()))


def write_recording(spec: Path, texts: dict[str, str]) -> None:
    """Record a report's texts (gzip without a time stamp, so the same texts give the same bytes)."""
    data = json.dumps(texts, indent=0, sort_keys=True, ensure_ascii=False).encode()
    recording(spec).write_bytes(gzip.compress(data, compresslevel=9, mtime=0))


def differences(name: str, recorded: str, written: str, most: int = 5) -> list[str]:
    """How one written file departs from its recording, at most ``most`` lines; [] if it holds."""
    if name.endswith(".json"):
        found = [f"{name}: {line}" for line in json_differences(json.loads(recorded), json.loads(written))]
    else:
        found = text_differences(recorded, written, name)
    return found[:most]


def close(a: float, b: float, beside: float = 0.0) -> bool:
    """Whether two floats agree to RELATIVE, or to ABSOLUTE of ``beside`` (the magnitude of
    their family: see :func:`families`)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= RELATIVE * max(abs(a), abs(b)) + ABSOLUTE * beside


def family(where: tuple) -> tuple:
    """A float's family: its path with list positions and source names ("gyro.bias.x", any key
    with a dot) left out, so that one quantity (``budgets/sources/east_var_m2``, every source's
    ``share_history``) is one family whatever the time, source or budget."""
    return tuple(key for key in where if isinstance(key, str) and "." not in key)


def families(document, where: tuple = (), found: dict | None = None) -> dict:
    """The largest finite magnitude of each family of floats in a JSON document."""
    found = {} if found is None else found
    if isinstance(document, dict):
        for key, value in document.items():
            families(value, (*where, key), found)
    elif isinstance(document, list):
        for index, value in enumerate(document):
            families(value, (*where, index), found)
    elif isinstance(document, float) and math.isfinite(document):
        name = family(where)
        found[name] = max(found.get(name, 0.0), abs(document))
    return found


def json_differences(recorded, written, where: tuple = (), scales: dict | None = None) -> list[str]:
    """Where two JSON values part, by path: structure exactly, floats by :func:`close` with the
    recorded family's magnitude beside them."""
    scales = families(recorded) if scales is None else scales
    path = "/".join(str(key) for key in where)
    differ = [f"{path}: {recorded!r} recorded, {written!r} written"]
    if type(recorded) is not type(written):
        return differ
    if isinstance(recorded, dict):
        if list(recorded) != list(written):
            return [f"{path}: keys {list(recorded)} recorded, {list(written)} written"]
        return [line for key in recorded
                for line in json_differences(recorded[key], written[key], (*where, key), scales)]
    if isinstance(recorded, list):
        if len(recorded) != len(written):
            return [f"{path}: {len(recorded)} items recorded, {len(written)} written"]
        return [line for index, (a, b) in enumerate(zip(recorded, written))
                for line in json_differences(a, b, (*where, index), scales)]
    if isinstance(recorded, float):
        return [] if close(recorded, written, scales.get(family(where), 0.0)) else differ
    return [] if recorded == written else differ


def _printed_float(text: str) -> bool:
    """Whether a printed number is a rounded float (a decimal point or an exponent), whose last
    digit may round either way, rather than a count or an integer, which must not move."""
    return "." in text or "e" in text.lower()


def last_digit(text: str) -> float:
    """One unit of a printed number's last digit: "3.25" -> 0.01, "1e-05" -> 1e-05, "198" -> 1."""
    mantissa, _, exponent = text.lower().lstrip("-").partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def numbered_ids(text: str) -> str:
    """The text with each generated id replaced by its number in order of first appearance."""
    numbers: dict[str, str] = {}
    return GENERATED_ID.sub(lambda m: numbers.setdefault(m.group(), f"id-{len(numbers)}"), text)


def text_differences(recorded: str, written: str, name: str) -> list[str]:
    """Where two texts part: the words between numbers exactly (generated ids by their order),
    each number by RELATIVE or one unit of its last printed digit. Reported by line number."""
    recorded, written = numbered_ids(recorded), numbered_ids(written)
    a_words, b_words = NUMBER.split(recorded), NUMBER.split(written)
    a_numbers, b_numbers = NUMBER.findall(recorded), NUMBER.findall(written)
    found = []
    if len(a_numbers) != len(b_numbers):
        found.append(f"{name}: {len(a_numbers)} numbers recorded, {len(b_numbers)} written")
    offset = 0
    for index, (a, b) in enumerate(zip(a_words, b_words)):
        if a != b:
            line = recorded.count("\n", 0, offset) + 1
            found.append(f"{name}, line {line}: text {a[:80]!r} recorded, {b[:80]!r} written")
            break
        offset += len(a)
        if index < len(a_numbers) and index < len(b_numbers):
            x, y = a_numbers[index], b_numbers[index]
            step = max(last_digit(x), last_digit(y)) if _printed_float(x) or _printed_float(y) else 0.0
            if x != y and not close(float(x), float(y)) and abs(float(x) - float(y)) > 1.000001 * step:
                line = recorded.count("\n", 0, offset) + 1
                found.append(f"{name}, line {line}: {x} recorded, {y} written")
            offset += len(x)
    return found


def record_all() -> None:
    """Rewrite every example's recording from the current code."""
    RECORDED.mkdir(exist_ok=True)
    for old in RECORDED.glob("*.json.gz"):
        old.unlink()
    with tempfile.TemporaryDirectory() as scratch:
        for spec in example_specs():
            write_recording(spec, report_texts(spec, Path(scratch)))


if __name__ == "__main__":
    record_all()
    print(f"wrote {RECORDED.relative_to(ROOT)}/")
