"""analyse, results.json and ``budget run``."""

import json
from pathlib import Path

import numpy as np
import pytest

from budget.cli import main
from budget.engine.analysis import analyse
from budget.engine.results import results_json_bytes
from budget.spec import units
from budget.spec.loader import load_spec, parse_spec

SPEC = """
title = "Pipeline check"
[mission]
duration = "30 min"
output_step = "10 s"
start = { latitude = "50 deg", longitude = "30 deg", altitude = "5 km" }
[[mission.segments]]
duration = "15 min"
speed = "200 m/s"
heading = "90 deg"
[[mission.segments]]
duration = "15 min"
speed = "200 m/s"
heading = "0 deg"
[imu]
preset = "navigation"
[alignment]
tilt = "5 arcsec"
azimuth = "1 arcmin"
velocity = "0.02 m/s"
position = "5 m"
[vertical]
mode = "reference"
[[requirements]]
metric = "cep50"
at = "1234.5 s"
limit = "1 nmi"
[[requirements]]
metric = "drms"
at = "end"
limit = "10 m"
[[requirements]]
metric = "velocity_horizontal"
at = "20 min"
limit = "5 m/s"
"""

SIGMA_KEYS = {"north_m", "east_m", "up_m", "velocity_north_mps", "velocity_east_mps",
              "velocity_up_mps", "tilt_x_rad", "tilt_y_rad", "azimuth_rad", "drms_m", "cep50_m",
              "r95_m"}


@pytest.fixture(scope="module")
def spec_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("specs") / "pipeline.toml"
    path.write_text(SPEC)
    return path


@pytest.fixture(scope="module")
def analysis(spec_path):
    return analyse(load_spec(str(spec_path)))


def test_results_follow_the_contract(analysis):
    results = json.loads(results_json_bytes(analysis.results))
    assert results["schema_version"] == 1
    assert results["spec_sha256"] == analysis.spec.sha256
    times = results["times_s"]
    assert set(results["sigma"]) == SIGMA_KEYS
    assert all(len(v) == len(times) for v in results["sigma"].values())
    assert 1234.5 in times and times[-1] == 1800.0 and times[0] == 0.0
    assert [b["at_s"] for b in results["budgets"]] == [1200.0, 1234.5, 1800.0]
    for budget in results["budgets"]:
        k = times.index(budget["at_s"])
        for axis in ("north", "east", "up"):
            total = sum(s[f"{axis}_var_m2"] for s in budget["sources"])
            assert total == pytest.approx(results["sigma"][f"{axis}_m"][k] ** 2, rel=1e-9)
        assert sum(s["drms_share"] for s in budget["sources"]) == pytest.approx(1.0, rel=1e-9)
        assert budget["total"]["cep50_m"] == pytest.approx(results["sigma"]["cep50_m"][k])
    assert [r["metric"] for r in results["requirements"]] == ["cep50", "drms",
                                                             "velocity_horizontal"]
    assert [r["pass"] for r in results["requirements"]] == [True, False, True]
    first = results["requirements"][0]
    assert first["value"] == pytest.approx(
        results["sigma"]["cep50_m"][times.index(1234.5)], rel=1e-9)
    assert first["unit"] == "nmi" and first["at_text"] == "1234.5 s"
    assert results["share_history"]["times_s"][-1] == 1800.0
    assert set(results["share_history"]["sources"]) == {s.name for s in analysis.model.sources}
    trajectory = results["trajectory"]
    assert trajectory["heading_deg"][0] == pytest.approx(90.0)
    assert trajectory["heading_deg"][-1] == pytest.approx(0.0, abs=1e-6)
    assert results["warnings"] == []


def test_verdicts_in_spec_order(analysis):
    assert [v.requirement.metric for v in analysis.verdicts] == ["cep50", "drms",
                                                                 "velocity_horizontal"]
    assert [v.passed for v in analysis.verdicts] == [True, False, True]


def test_same_spec_same_bytes(spec_path, analysis):
    again = analyse(load_spec(str(spec_path)))
    assert results_json_bytes(again.results) == results_json_bytes(analysis.results)


def test_budget_run_prints_writes_and_returns_the_verdict(spec_path, tmp_path, capsys):
    target = tmp_path / "out" / "results.json"
    code = main(["run", str(spec_path), "--json", str(target)])
    assert code == 1                                    # the drms requirement fails
    printed = capsys.readouterr().out
    assert "cep50" in printed and "FAIL" in printed and "top contributors" in printed
    assert json.loads(target.read_text())["title"] == "Pipeline check"
    assert list(target.parent.iterdir()) == [target]    # no temporary file left behind


FREE = """
title = "Free vertical channel, parked for 2 h"
[mission]
duration = "2 h"
output_step = "60 s"
start = { latitude = "50 deg", longitude = "30 deg", altitude = "0 m" }
[imu]
preset = "navigation"
[alignment]
altitude = "10 m"
[vertical]
mode = "free"
"""


def test_a_diverging_free_vertical_channel_is_reported(tmp_path):
    path = tmp_path / "free.toml"
    path.write_text(FREE)
    analysis = analyse(load_spec(str(path)))
    assert analysis.verdicts == ()
    up = analysis.results["sigma"]["up_m"][-1]
    # 10 m of initial altitude error alone grows as cosh(t / 9.5 min)
    assert up > 10.0 * np.cosh(7200.0 / 570.0)
    warnings = analysis.results["warnings"]
    assert "9.5 min" in warnings[0] and "baro" in warnings[0]


@pytest.mark.parametrize("gyro_bias, flagged", [("0.1 deg/s", True), ("1 deg/h", False)])
def test_attitude_beyond_small_angles_is_flagged(gyro_bias, flagged):
    """A z gyro bias b turns the azimuth error as b t: 0.1 deg/s gives 6 deg after 60 s (beyond
    the small-angle range); 1 deg/h gives 0.017 deg (well inside)."""
    document = {"title": "attitude", "mission": {"duration": "60 s", "output_step": "5 s",
                                                 "start": {"latitude": "45 deg"}},
                "imu": {"gyro": {"bias": gyro_bias}}, "vertical": {"mode": "reference"}}
    analysis = analyse(parse_spec(document, "inline"))
    azimuth = analysis.results["sigma"]["azimuth_rad"][-1]
    expected = units.parse(gyro_bias, units.ANGULAR_RATE) * 60.0
    assert azimuth == pytest.approx(expected, rel=0.01)
    warned = any("small-angle" in w for w in analysis.results["warnings"])
    assert warned == flagged


@pytest.mark.parametrize("name", ["uav-tactical-10min.toml", "uav-gnss-outage-60s.toml"])
def test_a_looser_tolerance_reaches_the_propagation_and_holds(name):
    # analyse(tolerance=) is the pieces' allowance, unaided and aided: at 1e-2 the sigmas
    # move (the option arrives) but by less than 1e-2 of the default's (which are within
    # 1e-4 of solve_ivp, test_propagation_property)
    spec = load_spec(str(Path(__file__).resolve().parents[1] / "specs" / name))
    default, loose = analyse(spec).results["sigma"], analyse(spec, tolerance=1e-2).results["sigma"]
    worst = 0.0
    for key, values in default.items():
        values, other = np.array(values, dtype=float), np.array(loose[key], dtype=float)
        nonzero = values > 0
        worst = max(worst, float(np.max(np.abs(other[nonzero] - values[nonzero])
                                        / values[nonzero], initial=0.0)))
    assert 1e-6 < worst < 1e-2
