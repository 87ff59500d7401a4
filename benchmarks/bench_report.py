"""What ``budget report`` takes: whole processes against the goal, and where the time goes.

Usage: python benchmarks/bench_report.py [RUNS] [SPEC ...]
(default 5 runs of specs/transport-nav-grade.toml, specs/uav-selection.toml and the 4 h
benchmark mission of shapes.py on its 1 s grid: 14 401 outputs a line in every time plot)

First, as whole processes (imports included), the median wall time of
``budget report SPEC -o DIR`` for each spec, once as the command runs (the helper process and
the figures on every core) and once with ``BUDGET_WORKERS=1`` (everything in one process, one
figure after the other). The runs are interleaved (A B A B ...), so a machine whose speed
drifts slows every row alike, and the ratio in the last column is taken run by run. The
navigation-grade example's row is held against its goal, 4 s on two cores.

Then, in this process with imports done, the parts of one report of the first spec: analysis,
figures and HTML, PDF, writing the folder.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import machine
from shapes import BENCHMARK

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SPECS = ("specs/transport-nav-grade.toml", "specs/uav-selection.toml")
GOAL = ("specs/transport-nav-grade.toml", 4.0)
"""The spec whose whole-process report has a goal, and the goal [s]."""


def wall(spec: str, folder: Path, workers: str | None) -> float:
    """Wall time [s] of one ``budget report SPEC -o FOLDER`` process."""
    env = dict(os.environ)
    env.pop("BUDGET_WORKERS", None)
    if workers is not None:
        env["BUDGET_WORKERS"] = workers
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "budget", "report", spec, "-o", str(folder)], cwd=ROOT,
                   env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - start


def whole_processes(specs: list[str], runs: int) -> None:
    rows = [(spec, label, workers) for spec in specs
            for label, workers in (("as it runs", None), ("one process", "1"))]
    times = {row: [] for row in rows}
    with tempfile.TemporaryDirectory() as scratch:
        for spec, _, workers in rows:
            wall(spec, Path(scratch) / "warm", workers)          # file cache, bytecode
        for _ in range(runs):
            for row in rows:
                times[row].append(wall(row[0], Path(scratch) / "report", row[2]))
    print(f"\nbudget report SPEC -o DIR, whole process, median of {runs} interleaved runs")
    print(f"{'spec':38s} {'how':12s} {'wall [s]':>9s} {'min [s]':>8s} {'vs one process':>15s}")
    for spec, label, workers in rows:
        measured = times[(spec, label, workers)]
        single = times[(spec, "one process", "1")]
        ratio = statistics.median(a / b for a, b in zip(measured, single))
        print(f"{Path(spec).name:38s} {label:12s} {statistics.median(measured):9.2f} "
              f"{min(measured):8.2f} {ratio:14.2f}x")
    spec, goal = GOAL
    if (spec, "as it runs", None) in times:
        seconds = statistics.median(times[(spec, "as it runs", None)])
        print(f"goal: {Path(spec).name} < {goal:g} s: {seconds:.2f} s, {seconds / goal:.2f} of "
              f"the goal, {'met' if seconds < goal else 'NOT met'}")


def parts(spec_path: Path) -> None:
    """The parts of one report in this process, imports done first."""
    from threadpoolctl import threadpool_limits

    from budget.engine.analysis import analyse
    from budget.report import document as report
    from budget.report.folder import write_folder
    from budget.report.render import Templates, pdf
    from budget.spec.loader import load_spec

    with threadpool_limits(limits=1, user_api="blas"):   # as the command line runs it
        marks = [("start", time.perf_counter())]
        analysis = analyse(load_spec(spec_path))
        marks.append(("analysis", time.perf_counter()))
        files = report.render(analysis, Templates(), report.generated_line(), with_pdf=False)
        marks.append(("figures + HTML", time.perf_counter()))
        files["report.pdf"] = pdf(files["index.html"].decode(), files)
        marks.append(("PDF", time.perf_counter()))
        with tempfile.TemporaryDirectory() as folder:
            write_folder(Path(folder) / "report", files)
        marks.append(("write", time.perf_counter()))
    print(f"\nparts of one report of {spec_path.name} in this process, imports done")
    for (_, before), (name, after) in zip(marks, marks[1:]):
        print(f"{name:>15}: {after - before:6.2f} s")
    print(f"{'total':>15}: {marks[-1][1] - marks[0][1]:6.2f} s")


def main(argv: list[str]) -> int:
    runs = int(argv[0]) if argv and argv[0].isdigit() else 5
    specs = [a for a in argv if not a.isdigit()]
    print(machine())
    with tempfile.TemporaryDirectory() as scratch:
        if not specs:
            mission = Path(scratch) / "benchmark-mission-4h-1s.toml"
            mission.write_text(BENCHMARK)
            specs = [*DEFAULT_SPECS, str(mission)]
        whole_processes(specs, runs)
    parts(ROOT / specs[0])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
