"""Aided analysis speed, side by side: 4 h of 1 Hz GNSS fixes against the same flight unaided.

The 4 h flight of ``bench_propagation.py`` (climb, cruise, a turn, descent; every sensor term on
every axis, baro-inertial vertical channel, every alignment error), once unaided and once with
[aiding]: position and velocity fixes at 1 Hz on every axis, a GNSS Markov position error and a
10 min outage, 14 400 fixes in all. Prints, for each, the analysis time in the process (best of
3) and the time of the whole ``budget run`` process (imports included), and their ratios.

The machine may be shared: absolute times are noisy; the ratios, measured side by side in one
run, are the figures to quote. Run: ``python benchmarks/bench_aiding.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # small matrices: threads only contend

import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from bench_propagation import SPEC  # noqa: E402
from shapes import GNSS_FIXES, outage  # noqa: E402

from budget.engine.analysis import analyse  # noqa: E402
from budget.spec.loader import load_spec  # noqa: E402

AIDING = GNSS_FIXES + outage("3 h", "10 min")


def timed(function, *args):
    start = time.perf_counter()
    value = function(*args)
    return value, time.perf_counter() - start


def process_time(path: Path) -> float:
    """Wall time of one ``budget run`` process on ``path`` [s], imports included."""
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "budget", "run", str(path)], check=False,
                   capture_output=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    return time.perf_counter() - start


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        paths = {"unaided": Path(folder) / "unaided.toml", "aided": Path(folder) / "aided.toml"}
        paths["unaided"].write_text(SPEC)
        paths["aided"].write_text(SPEC + AIDING)
        rows = {}
        for name, path in paths.items():
            spec = load_spec(str(path))
            analysis, _ = timed(analyse, spec)
            best = min(timed(analyse, spec)[1] for _ in range(3))
            rows[name] = (best, min(process_time(path) for _ in range(2)),
                          len(analysis.model.states), len(analysis.model.sources),
                          analysis.results.get("aiding", {}).get("fixes", 0))
    print(f"{'analysis':10s} {'states':>6s} {'sources':>7s} {'fixes':>6s} {'analyse [s]':>11s} "
          f"{'budget run [s]':>14s}")
    for name, (best, whole, n, sources, fixes) in rows.items():
        print(f"{name:10s} {n:6d} {sources:7d} {fixes:6d} {best:11.2f} {whole:14.2f}")
    aided, unaided = rows["aided"], rows["unaided"]
    print(f"aided / unaided: analyse x{aided[0] / unaided[0]:.1f}, whole process "
          f"x{aided[1] / unaided[1]:.1f}; cost per fix {1e6 * (aided[0] - unaided[0]) / aided[4]:.0f} us "
          "(times noisy on a shared machine; ratios measured side by side)")


if __name__ == "__main__":
    main()
