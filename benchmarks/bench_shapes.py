"""Analysis time by mission shape, and whole-process times of the commands, in one run.

For every shape of ``shapes.SHAPES`` (4 h on a 1 s grid, 72 h stationary on a 60 s grid,
every sensor term on every axis, baro-inertial vertical channel): the constant-coefficient
pieces and the median time of ``analyse`` (propagation, per-source budget, every metric,
results dict), and its ratio to the straight cruise; the same with no accuracy asked of the
pieces (tolerance 1e6: only the cuts the share grid, the segments and the 180 deg stretches
force), which is what the shape costs whatever the subdivision rule; and ``budget run`` of
the shape as a whole process (imports and results.json included, median of three), what a
user waits for, with its ratio to the cruise's. Then, as whole processes: ``budget run`` of
the 4 h benchmark mission, ``budget report`` of specs/transport-nav-grade.toml, ``budget
check specs/*.toml``, and ``budget run`` of a 24 h leg on a 1 s grid with its peak memory.
The strapdown GNSS-aided flight (``shapes.AIDED``: 13 680 fixes) and the 1 h car drive with
odometer and NHC at 10 Hz (``shapes.CAR``: 36 000 fix instants) have a table of their own:
``analyse`` in the process (without the re-runs of what each aid buys) and ``budget run`` as a
whole process (with them: the car's three aid kinds make three more analyses). Last, the 4 h cruise's
``budget run`` with a second ``budget run`` looping beside it (two CI jobs on one 2-core
machine), against the same run idle, side by side in alternating runs: with BLAS on one thread,
as the tool runs it, and with ``BUDGET_BLAS_THREADS=2``, to show what threads cost on a busy
core. Each row with a goal says whether it meets it. Run: ``python benchmarks/bench_shapes.py``
(about four minutes).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # small matrices: threads only contend

import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from machine import machine  # noqa: E402
from shapes import AIDED, BENCHMARK, CAR, LONG_LEG, SHAPES  # noqa: E402

from budget.engine.analysis import analyse, propagate_model, time_grids  # noqa: E402
from budget.engine.pieces import DEFAULT_TOLERANCE  # noqa: E402
from budget.spec.loader import load_spec  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
REPEATS = 3
ANALYSE_GOAL = 1.0           # [s] every shape
SPREAD_GOAL = 1.5            # slowest shape over straight cruise [-]
PROCESS_GOALS = {"run": 1.5, "report": 2.5, "check": 5.0}   # [s]
AIDED_GOALS = {"aided": 0.5, "car": 1.0}   # [s] analyse of the aided flight, the car drive
LOADED_GOAL = 1.5            # budget run beside a second one, over the same run idle [-]
UNASKED = 1e6
"""Tolerance that asks no accuracy of the pieces [-]: only the forced cuts remain."""


def median_time(function, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


PEAK_PROBE = """
import atexit, runpy, sys
def peak():
    with open("/proc/self/status") as status:
        line = next(line for line in status if line.startswith("VmHWM:"))
    sys.stderr.write("\\n" + line)
atexit.register(peak)
sys.argv = ["budget", *sys.argv[1:]]
runpy.run_module("budget", run_name="__main__")
"""
"""Runs ``budget ARGS`` and writes, as it exits, the high-water mark of its own resident
memory (VmHWM of the process image, not counting the parent it was forked from)."""


def process_peak(*args: str) -> tuple[float, float]:
    """Median wall time [s] and largest peak resident memory [MiB] of ``budget ARGS`` as a
    new process."""
    times, peaks = [], []
    for _ in range(REPEATS):
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", PEAK_PROBE, *args], cwd=ROOT,
                              capture_output=True, text=True, check=False)
        times.append(time.perf_counter() - start)
        peaks.append(float(done.stderr.rsplit("VmHWM:", 1)[1].split()[0]) / 1024.0)   # kB
    return statistics.median(times), max(peaks)


def process(*args: str) -> float:
    """Median wall time of ``budget ARGS`` as a new process [s]."""
    return process_peak(*args)[0]


def beside_a_loop(path: Path, environment: dict[str, str], pairs: int = REPEATS) -> tuple[float, float]:
    """Median wall time [s] of ``budget run PATH`` idle and with a second ``budget run PATH``
    looping beside it, in alternating runs (idle, loaded, idle, ...), in ``environment``."""
    command = [sys.executable, "-m", "budget", "run", str(path)]
    loop = [sys.executable, "-c", "import subprocess, sys\nwhile True:\n"
            "    subprocess.run(sys.argv[1:], capture_output=True)", *command]
    idle, loaded = [], []
    for _ in range(pairs):
        for times, load in ((idle, False), (loaded, True)):
            other = subprocess.Popen(loop, cwd=ROOT, env=environment) if load else None
            if other:
                time.sleep(1.0)                      # the loop's first run under way
            start = time.perf_counter()
            subprocess.run(command, cwd=ROOT, env=environment, capture_output=True, check=False)
            times.append(time.perf_counter() - start)
            if other:
                other.kill()
                other.wait()
    return statistics.median(idle), statistics.median(loaded)


def verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main() -> None:
    print(machine())
    with tempfile.TemporaryDirectory() as folder:
        paths = {}
        for name, text in SHAPES.items():
            paths[name] = Path(folder) / f"{len(paths)}.toml"
            paths[name].write_text(text)
        rows = []
        for name, path in paths.items():
            spec = load_spec(str(path))
            analysis = analyse(spec)                 # imports and caches warm
            times, share_times, _ = time_grids(spec)
            pieces = [len(propagate_model(analysis.model, times, share_times,
                                          tolerance=tolerance).pieces)
                      for tolerance in (DEFAULT_TOLERANCE, UNASKED)]
            rows.append((name, len(times), pieces,
                         median_time(lambda spec=spec: analyse(spec)),
                         median_time(lambda spec=spec: analyse(spec, tolerance=UNASKED)),
                         process("run", str(path), "--json", str(Path(folder) / "s.json"))))
        _, _, _, *cruise = rows[0]
        print(f"\n{'':52s} {'analyse':>24s} {'no accuracy asked':>24s} {'budget run':>16s}")
        print(f"{'shape':44s} {'outputs':>7s} {'pieces':>7s} {'[s]':>6s} {'/ cruise':>9s} "
              f"{'pieces':>7s} {'[s]':>6s} {'/ cruise':>9s} {'[s]':>6s} {'/ cruise':>9s}")
        for name, outputs, (pieces, forced), *seconds in rows:
            columns = [(pieces, seconds[0], cruise[0]), (forced, seconds[1], cruise[1])]
            print(f"{name:44s} {outputs:7d} "
                  + " ".join(f"{count:7d} {value:6.2f} {value / base:9.2f}"
                             for count, value, base in columns)
                  + f" {seconds[2]:6.2f} {seconds[2] / cruise[2]:9.2f}")
        slowest = max(row[3] for row in rows)
        print(f"goal analyse < {ANALYSE_GOAL:g} s for every shape: {verdict(slowest < ANALYSE_GOAL)}"
              f" (slowest {slowest:.2f} s); slowest within {SPREAD_GOAL:g}x of the cruise: "
              f"{verdict(slowest / cruise[0] <= SPREAD_GOAL)} ({slowest / cruise[0]:.1f}x); "
              f"with no accuracy asked {max(row[4] for row in rows) / cruise[1]:.1f}x; "
              f"budget run {max(row[5] for row in rows) / cruise[2]:.1f}x")
        benchmark = Path(folder) / "benchmark.toml"
        benchmark.write_text(BENCHMARK)
        report = Path(folder) / "report"
        measured = {
            "run": ("budget run (4 h benchmark mission, 1 s grid)",
                    process("run", str(benchmark), "--json", str(Path(folder) / "r.json"))),
            "report": ("budget report specs/transport-nav-grade.toml",
                       process("report", "specs/transport-nav-grade.toml", "-o", str(report))),
            "check": ("budget check specs/*.toml",
                      process("check", *sorted(str(p.relative_to(ROOT))
                                               for p in (ROOT / "specs").glob("*.toml")))),
        }
        aided_rows = {}
        for key, label, text in (("aided", "strapdown GNSS-aided benchmark mission (4 h)", AIDED),
                                 ("car", "car drive, odometer and NHC at 10 Hz (1 h)", CAR)):
            path = Path(folder) / f"{key}.toml"
            path.write_text(text)
            spec = load_spec(str(path))
            fixes = analyse(spec, aid_values=False).results["aiding"]["fixes"]
            aided_rows[key] = (label, fixes,
                               median_time(lambda spec=spec: analyse(spec, aid_values=False)),
                               process("run", str(path), "--json", str(Path(folder) / "a.json")))
        cruise_path = paths[next(iter(paths))]
        loaded = {label: beside_a_loop(cruise_path, {**os.environ, "BUDGET_BLAS_THREADS": threads})
                  for label, threads in (("BLAS on 1 thread (the tool's default)", "1"),
                                         ("BUDGET_BLAS_THREADS=2", "2"))}
        long_leg = Path(folder) / "long.toml"
        long_leg.write_text(LONG_LEG)
        long_time, long_peak = process_peak("run", str(long_leg), "--json",
                                            str(Path(folder) / "long.json"))
    print(f"\n{'whole process, median of 3':52s} {'time [s]':>9s} {'goal [s]':>9s}")
    for key, (label, seconds) in measured.items():
        print(f"{label:52s} {seconds:9.2f} {PROCESS_GOALS[key]:9.1f}  "
              f"{verdict(seconds < PROCESS_GOALS[key])}")
    print(f"{'budget run (24 h leg, 1 s grid, 86 401 outputs)':52s} {long_time:9.2f} "
          f"{'':9s}  peak {long_peak:.0f} MiB")
    for key, (label, fixes, seconds, whole) in aided_rows.items():
        print(f"\n{label:52s} {'time [s]':>9s} {'goal [s]':>9s}")
        print(f"{'analyse, ' + format(fixes, ',').replace(',', ' ') + ' fixes':52s} {seconds:9.2f} "
              f"{AIDED_GOALS[key]:9.1f}  {verdict(seconds < AIDED_GOALS[key])} "
              f"({1e6 * seconds / fixes:.0f} us a fix)")
        print(f"{'budget run, whole process':52s} {whole:9.2f} {PROCESS_GOALS['run']:9.1f}  "
              f"{verdict(whole < PROCESS_GOALS['run'])}")
    print(f"\n{'budget run of the 4 h cruise, median of 3 pairs':52s} {'idle [s]':>9s} "
          f"{'loaded [s]':>10s} {'ratio':>6s}")
    for label, (idle, busy) in loaded.items():
        goal = (f"goal <= {LOADED_GOAL:g}: {verdict(busy / idle <= LOADED_GOAL)}"
                if label.startswith("BLAS") else "")
        print(f"{label:52s} {idle:9.2f} {busy:10.2f} {busy / idle:6.2f}  {goal}")


if __name__ == "__main__":
    main()
