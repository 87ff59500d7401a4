"""Every BLAS the tool loads runs one thread, numpy's and scipy's, in the command and in its
workers; BUDGET_BLAS_THREADS chooses another count, and a bad value is a one-line error.

Each case runs a real command in a fresh interpreter and then reads threadpoolctl's account of
the libraries that process loaded.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "uav-tactical-10min.toml"

AFTER_A_COMMAND = """
import json, sys
{first}
from budget.cli import main
code = main(sys.argv[2:])
from threadpoolctl import threadpool_info
with open(sys.argv[1], "w") as out:
    json.dump({{"code": code, "libraries": threadpool_info()}}, out)
"""

IN_THE_WORKERS = """
import json, sys
from budget.parallel import ordered_map

def libraries(_):
    import scipy.linalg  # noqa: F401  (scipy's OpenBLAS, loaded in the worker)
    from threadpoolctl import threadpool_info
    return threadpool_info()

import numpy  # noqa: F401
with open(sys.argv[1], "w") as out:
    json.dump(ordered_map(libraries, [1, 2]), out)
"""


def _run(tmp_path: Path, script: str, *argv: str, **environment: str):
    """Run ``script`` in a fresh interpreter with ``environment`` added; what it wrote."""
    record = tmp_path / "record.json"
    env = {**os.environ, **environment}
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = "2"    # a user's setting that would give threads; the tool holds them to one
    subprocess.run([sys.executable, "-c", script, str(record), *argv], cwd=tmp_path,
                   check=True, capture_output=True, env=env)
    return json.loads(record.read_text())


def _threads(libraries) -> dict[str, int]:
    return {Path(lib["filepath"]).name: lib["num_threads"] for lib in libraries
            if lib["user_api"] == "blas"}


@pytest.mark.parametrize("first", ["", "import numpy, scipy.linalg  # a host program's imports"])
def test_a_command_leaves_every_blas_at_one_thread(tmp_path, first):
    record = _run(tmp_path, AFTER_A_COMMAND.format(first=first), "run", str(SPEC))
    assert record["code"] == 0
    threads = _threads(record["libraries"])
    assert len(threads) >= 2, f"numpy's and scipy's BLAS are both loaded: {threads}"
    assert set(threads.values()) == {1}, threads


def test_budget_blas_threads_chooses_another_count(tmp_path):
    record = _run(tmp_path, AFTER_A_COMMAND.format(first=""), "run", str(SPEC), BUDGET_BLAS_THREADS="2")
    assert set(_threads(record["libraries"]).values()) == {2}


def test_pool_workers_run_one_blas_thread(tmp_path):
    for libraries in _run(tmp_path, "import budget\n" + IN_THE_WORKERS, BUDGET_WORKERS="2"):
        threads = _threads(libraries)
        assert len(threads) >= 2 and set(threads.values()) == {1}, threads


def test_a_bad_thread_count_is_one_line_and_exit_2():
    env = {**os.environ, "BUDGET_BLAS_THREADS": "two"}
    done = subprocess.run([sys.executable, "-m", "budget", "run", str(SPEC)], capture_output=True,
                          text=True, env=env)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ['budget: BUDGET_BLAS_THREADS: "two" is not a number of '
                                                'threads; expected a positive integer such as 1']
    assert done.stdout == ""
