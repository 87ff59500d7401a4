"""The ``budget`` command: parse the arguments, call the core, print, return the exit code.

Exit codes: 0 every requirement met, 1 a requirement failed, 2 bad input or usage. A bug (any
exception that is not the user's mistake) prints its traceback and exits 3, so that a crash is
never mistaken for a failed requirement.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from budget import __version__, blas
from budget.errors import BAD_INPUT, INTERNAL_ERROR, OK, BudgetError

EXAMPLES = """\
examples:
  budget run specs/transport-nav-grade.toml --json results.json
  budget report specs/transport-nav-grade.toml            # -> reports/transport-nav-grade/
  budget check specs/*.toml --junit budget-junit.xml
  budget model specs/stationary-4h.toml --out model.mat --at "30 min"
  budget compare specs/uav-selection.toml --imu navigation --imu tactical
  budget validate specs/transport-nav-grade.toml --runs 1000 --seed 1 --json validate.json
  budget imus
  budget allan static.csv --rate 200Hz --sensor gyro --unit deg/s -o imu.toml --plot adev.svg

exit codes: 0 all requirements met, 1 a requirement failed, 2 bad input or usage,
            3 internal error (a bug, with its traceback)
"""

# subcommand -> module holding its `command(args) -> int`
COMMANDS = {name: f"budget.commands.{name}"
            for name in ("run", "report", "check", "model", "compare", "imus", "allan",
                         "validate")}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors and exit code 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        raise _UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


class _UsageError(Exception):
    pass


def build_parser() -> argparse.ArgumentParser:
    """The whole command line, every subcommand with its options."""
    parser = _Parser(
        prog="budget",
        description="Covariance analysis and error budgets for inertial navigation systems.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"ins-budget {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run = sub.add_parser("run", help="propagate the covariance and print the budget")
    run.add_argument("spec", help="spec file (TOML)")
    run.add_argument("--json", metavar="FILE", help="write results.json here")

    report = sub.add_parser("report", help="write the HTML and PDF report")
    report.add_argument("spec", help="spec file (TOML)")
    report.add_argument("-o", "--output", metavar="DIR",
                        help="report folder (default: reports/<spec name>/)")
    report.add_argument("--templates", metavar="DIR", help="templates overriding the built-in ones")
    report.add_argument("--no-pdf", action="store_true", help="skip the PDF")
    report.add_argument("--validate", metavar="N",
                        help="add a section holding the budget against N nonlinear runs")
    report.add_argument("--seed", default="1", metavar="S",
                        help="random seed of --validate (default 1)")

    check = sub.add_parser("check", help="check requirements; exit 1 when one fails")
    check.add_argument("specs", nargs="+", metavar="SPEC", help="spec files (TOML)")
    check.add_argument("--junit", metavar="FILE", help="write JUnit XML here")
    check.add_argument("--json", metavar="FILE", help="write the verdicts as JSON here")
    check.add_argument("--baseline", metavar="RESULTS_JSON", action="extend", nargs="+",
                       help="results.json of an earlier run to compare against (repeatable, "
                            "matched to specs by title)")
    check.add_argument("--tolerance", default="5%", metavar="PCT",
                       help="allowed growth against the baseline (default 5%%)")

    model = sub.add_parser("model", help="export the linear error model")
    model.add_argument("spec", help="spec file (TOML)")
    model.add_argument("--out", required=True, metavar="FILE", help=".json, .npz or .mat")
    model.add_argument("--at", default="0 s", metavar="TIME",
                       help='mission time of the linearisation point, or "end" (default "0 s")')

    compare = sub.add_parser("compare", help="compare candidate IMUs on one mission")
    compare.add_argument("spec", help="spec file (TOML) with the mission and requirements")
    compare.add_argument("--imu", action="append", required=True, metavar="NAME_OR_FILE",
                         help="catalogue preset or IMU file (repeatable)")
    compare.add_argument("-o", "--output", metavar="DIR",
                         help="report folder (default: reports/<spec name>-compare/)")
    compare.add_argument("--templates", metavar="DIR", help="templates overriding the built-in ones")
    compare.add_argument("--no-pdf", action="store_true", help="skip the PDF")

    sub.add_parser("imus", help="list the built-in IMU presets")

    allan = sub.add_parser("allan", help="fit the Allan deviation of a static IMU record")
    allan.add_argument("data", metavar="DATA", help="CSV (header x,y,z or t,x,y,z) or .npy (N, 3)")
    allan.add_argument("--rate", required=True, metavar="RATE", help='sampling rate ("200 Hz")')
    allan.add_argument("--sensor", required=True, choices=("gyro", "accel"))
    allan.add_argument("--unit", required=True, metavar="UNIT",
                       help='unit of the samples ("deg/s", "rad/s", "mg", "m/s^2")')
    allan.add_argument("-o", "--output", metavar="IMU_TOML", help="write an IMU file here")
    allan.add_argument("--json", metavar="FILE", help="write the fit (SI) as JSON here")
    allan.add_argument("--plot", metavar="SVG", help="write the Allan deviation figure here")
    allan.add_argument("--tau", metavar="TIME",
                       help="correlation time of the Gauss-Markov equivalent (default: the "
                            "fitted curve's minimum / 1.89)")

    validate = sub.add_parser("validate", help="hold the linear budget against a Monte Carlo of "
                              "the nonlinear equations; exit 1 where it departs")
    validate.add_argument("spec", help="spec file (TOML)")
    validate.add_argument("--runs", required=True, metavar="N", help="number of nonlinear runs")
    validate.add_argument("--seed", required=True, metavar="S", help="random seed (integer)")
    validate.add_argument("--json", metavar="FILE", help="write the validation JSON here")
    validate.add_argument("--tolerance", default="0.05", metavar="T",
                          help="widening of the 99%% band, a fraction of the linear sigma "
                               "(default 0.05)")
    return parser


def main(argv: Sequence[str] | None = None, *, whole_process: bool = False) -> int:
    """Run the command line; return the exit code.

    whole_process : this call is the process's whole life (the ``budget`` command,
    ``python -m budget``; see :func:`run`), not one call among others (a test).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as error:
        print(error, file=sys.stderr)
        return BAD_INPUT
    if not args.command:
        parser.print_help(sys.stderr)
        return BAD_INPUT
    try:
        try:
            blas.hold_loaded()
        except ValueError as problem:
            raise BudgetError(str(problem)) from None
        command = importlib.import_module(COMMANDS[args.command]).command
        if whole_process:
            gc.freeze()   # the modules just imported live as long as the process
        return command(args)
    except BudgetError as error:
        print(f"budget: {error}", file=sys.stderr)
        return BAD_INPUT
    except BrokenPipeError:  # the reader went away (`budget run ... | head`): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return OK
    except Exception:  # a bug: keep the traceback, never exit 1 ("requirement failed")
        traceback.print_exc()
        print("budget: internal error (the traceback above is a bug of ins-budget)",
              file=sys.stderr)
        return INTERNAL_ERROR


def run() -> int:
    """The ``budget`` process (console script and ``python -m budget``): :func:`main` with the
    cyclic garbage collector spared the work that a short-lived process does not need.

    The objects of the imported modules (numpy, scipy, matplotlib, WeasyPrint: hundreds of
    thousands) are moved out of the collector's view once imported, so that the collections
    the command triggers scan only what the command made; and at the end everything is
    frozen, so that the interpreter's exit does not collect a heap the system is about to take
    back whole. Files are written and closed, and the output flushed, as on any exit.
    """
    code = main(whole_process=True)
    gc.freeze()
    return code
