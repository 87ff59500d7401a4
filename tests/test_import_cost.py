"""Commands import what they use: `budget run`, `check` and `model` load no plotting, PDF or
python-control library, and `budget --help` loads not even numpy.

Each command runs in a fresh interpreter, which then writes the names in ``sys.modules`` to a
file: what a user's process really loaded, not what a static reading of the imports suggests.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

SPEC = "minute.toml"
MINUTE = """\
[mission]
duration = "1 min"
start = { latitude = "45 deg", longitude = "0 deg", altitude = "0 m" }
[imu.gyro]
bias = "1 deg/h"
[[requirements]]
metric = "drms"
at = "end"
limit = "1 km"
"""
DRAWING = ("matplotlib", "weasyprint", "jinja2")
CONTROL = ("control", "scipy.signal")

PROBE = """
import json, sys
from budget.cli import main
try:
    code = main(sys.argv[2:])
except SystemExit as stop:
    code = stop.code
with open(sys.argv[1], "w") as out:
    json.dump({"code": code, "modules": sorted(sys.modules)}, out)
"""


def loaded(tmp_path: Path, *argv: str, workers: str | None = None) -> tuple[int, set[str]]:
    """Exit code of ``budget ARGV`` and the top-level and dotted module names it loaded
    (``workers``: BUDGET_WORKERS for the run)."""
    (tmp_path / SPEC).write_text(MINUTE)
    record = tmp_path / "modules.json"
    env = dict(os.environ)
    if workers is not None:
        env["BUDGET_WORKERS"] = workers
    subprocess.run([sys.executable, "-c", PROBE, str(record), *argv], cwd=tmp_path,
                   capture_output=True, check=True, env=env)
    data = json.loads(record.read_text())
    return data["code"], set(data["modules"])


@pytest.mark.parametrize("argv", [
    ("run", SPEC),
    ("check", SPEC),
    ("model", SPEC, "--out", "model.json"),
], ids=["run", "check", "model-json"])
def test_analysis_commands_load_no_drawing_pdf_or_control(tmp_path, argv):
    code, modules = loaded(tmp_path, *argv)
    assert code == 0
    assert "budget.engine.covariance" in modules or argv[0] == "model"
    assert not [m for m in DRAWING + CONTROL if m in modules]


FLIGHT = MINUTE.replace("[imu.gyro]", """[[mission.segments]]
duration = "40 s"
speed = "200 m/s"
heading = "30 deg"
[[mission.segments]]
duration = "20 s"
speed = "200 m/s"
heading = "30 deg"
turn_rate = "3 deg/s"
[imu.gyro]""")


def test_a_flight_loads_no_ode_integrator(tmp_path):
    """The nominal trajectory of straight legs and turns is integrated by collocation, so
    `budget run` of a flight loads neither scipy.integrate nor scipy.optimize, which it
    imports (0.13 s of a 1 s command): they are for legs into the polar band. Nor, on a
    platform IMU, scipy.spatial (0.06 s), whose rotations only a strapdown IMU's body
    attitude and the boundary arcs of a validation need."""
    (tmp_path / "flight.toml").write_text(FLIGHT)
    code, modules = loaded(tmp_path, "run", "flight.toml")
    assert code == 0 and "budget.physics.trajectory" in modules
    assert not {"scipy.integrate", "scipy.optimize", "scipy.spatial"} & modules
    strapdown = FLIGHT.replace("[imu.gyro]", '[imu]\nmechanisation = "strapdown"\n[imu.gyro]')
    (tmp_path / "strapdown.toml").write_text(strapdown)
    code, modules = loaded(tmp_path, "run", "strapdown.toml")
    assert code == 0 and "scipy.spatial" in modules


def test_help_loads_no_numpy(tmp_path):
    code, modules = loaded(tmp_path, "--help")
    assert code == 0
    assert not {"numpy", "scipy", "pint"} & modules


def test_report_does_load_what_it_draws_with(tmp_path):
    """The probe sees imports at all: the command that draws, run in one process, loads
    matplotlib and Jinja2 (and WeasyPrint only for a PDF)."""
    code, modules = loaded(tmp_path, "report", SPEC, "-o", "out", "--no-pdf", workers="1")
    assert code == 0
    assert {"matplotlib", "jinja2"} <= modules and "weasyprint" not in modules
    code, modules = loaded(tmp_path, "report", SPEC, "-o", "out", workers="1")
    assert code == 0 and "weasyprint" in modules


def test_report_draws_in_its_helper_process(tmp_path):
    """With two cores the report's drawing and PDF libraries are loaded by the helper process
    (while this one runs the analysis), never by the command's own process."""
    code, modules = loaded(tmp_path, "report", SPEC, "-o", "out", workers="2")
    assert code == 0 and (tmp_path / "out" / "report.pdf").is_file()
    assert "budget.engine.covariance" in modules
    assert not [m for m in DRAWING if m in modules]
