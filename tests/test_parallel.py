"""Analyses on every core: the same output, in the same order, as one after the other."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from budget.cli import main
from budget.commands.compare import analyse_candidates
from budget.engine.results import results_json_bytes
from budget.errors import BudgetError, SpecError
from budget.parallel import WORKERS_VARIABLE, ordered_map, workers
from budget.spec.loader import load_spec

SPECS = Path(__file__).parent / "specs"
EXAMPLES = Path(__file__).resolve().parent.parent / "specs"
CHECKED = [str(SPECS / f"check-{name}.toml") for name in ("fail", "pass", "broken")] + [
    str(EXAMPLES / "uav-tactical-10min.toml"), str(SPECS / "check-pass.toml")]


def _slow_square(value: int) -> int:
    time.sleep(0.05 * (4 - value))        # the first items finish last
    return value * value


def _refuse(value: int) -> int:
    if value % 2:
        raise SpecError(f"spec-{value}.toml", "mission.duration", "odd")
    return value


def test_order_is_that_of_the_inputs(monkeypatch):
    monkeypatch.setenv(WORKERS_VARIABLE, "3")
    assert workers(10) == 3 and workers(2) == 2
    assert ordered_map(_slow_square, range(5)) == [0, 1, 4, 9, 16]


def test_a_user_error_in_a_worker_keeps_its_message(monkeypatch):
    monkeypatch.setenv(WORKERS_VARIABLE, "2")
    with pytest.raises(BudgetError, match=r"^spec-1\.toml: mission\.duration: odd$"):
        ordered_map(_refuse, range(4))


@pytest.mark.parametrize("text", ["0", "two", "-1"])
def test_bad_worker_count_is_refused(monkeypatch, text):
    monkeypatch.setenv(WORKERS_VARIABLE, text)
    with pytest.raises(BudgetError, match=WORKERS_VARIABLE):
        workers(3)


def _check(monkeypatch, capsys, folder: Path, count: str) -> tuple:
    monkeypatch.setenv(WORKERS_VARIABLE, count)
    junit, verdicts = folder / f"junit-{count}.xml", folder / f"verdicts-{count}.json"
    code = main(["check", *CHECKED, "--junit", str(junit), "--json", str(verdicts)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err, junit.read_bytes(), verdicts.read_bytes()


def test_check_in_parallel_prints_and_writes_what_a_serial_run_does(monkeypatch, capsys,
                                                                     tmp_path):
    serial = _check(monkeypatch, capsys, tmp_path, "1")
    parallel = _check(monkeypatch, capsys, tmp_path, "3")
    assert serial[0] == 2                 # the broken spec is reported, the others checked
    assert "FAIL" in serial[1] and "PASS" in serial[1]
    assert parallel == serial


def test_compare_in_parallel_gives_the_serial_candidates(monkeypatch):
    spec = load_spec(EXAMPLES / "uav-selection.toml")
    runs = {}
    for count in ("1", "2"):
        monkeypatch.setenv(WORKERS_VARIABLE, count)
        runs[count] = analyse_candidates(spec, ["tactical", "consumer"])
    serial, parallel = runs["1"], runs["2"]
    assert [c.label for c in parallel] == [c.label for c in serial]
    assert [results_json_bytes(c.analysis.results) for c in parallel] == \
        [results_json_bytes(c.analysis.results) for c in serial]


# --- the helper process ---------------------------------------------------------------------

def _loaded(name: str) -> tuple[bool, int]:
    import os
    import sys
    return name in sys.modules, os.getpid()


def _fail_on_input(kind: str):
    if kind == "spec":
        raise SpecError("spec.toml", "mission.duration", "expected a duration, found soon")
    raise ZeroDivisionError("a bug")


def test_helper_imports_its_modules_and_runs_the_call_in_its_own_process(monkeypatch, tmp_path):
    import os
    import sys

    from budget.parallel import Helper
    (tmp_path / "helper_probe.py").write_text("LOADED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv(WORKERS_VARIABLE, "2")
    with Helper(["helper_probe"]) as helper:
        imported, pid = helper.call("test_parallel:_loaded", "helper_probe")
    assert imported and pid != os.getpid() and "helper_probe" not in sys.modules
    monkeypatch.setenv(WORKERS_VARIABLE, "1")      # one process: the same call, here
    with Helper(["json"]) as helper:
        assert helper.call("test_parallel:_loaded", "json") == (True, os.getpid())


def test_helper_errors_come_back_as_they_would_here(monkeypatch):
    from budget.parallel import Helper
    monkeypatch.setenv(WORKERS_VARIABLE, "2")
    with Helper([]) as helper:
        with pytest.raises(BudgetError) as error:
            helper.call("test_parallel:_fail_on_input", "spec")
    assert str(error.value) == "spec.toml: mission.duration: expected a duration, found soon"
    with Helper([]) as helper:
        with pytest.raises(RuntimeError, match="ZeroDivisionError: a bug"):
            helper.call("test_parallel:_fail_on_input", "bug")


def test_a_failed_block_ends_the_helper_at_once(monkeypatch):
    from budget.parallel import Helper
    monkeypatch.setenv(WORKERS_VARIABLE, "2")
    with pytest.raises(BudgetError):
        with Helper(["time"]) as helper:
            process = helper.process
            raise BudgetError("bad input before the call")
    assert process is not None and not process.is_alive()
