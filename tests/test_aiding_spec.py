"""[aiding] in the spec: what it reads (fix grid, outage numbering, requirement times) and every
bad input refused with exit 2, one line naming file and key, nothing written."""

import json

import numpy as np
import pytest

from budget.cli import main
from budget.engine.analysis import build_model, nominal_trajectory
from budget.model.aiding import measurements
from budget.spec.loader import load_spec

AIDED = """\
title = "Aided on purpose"

[mission]
duration = "10 min"
output_step = "10 s"
start = { latitude = "50 deg", longitude = "30 deg", altitude = "100 m" }

[imu.gyro]
bias = "1 deg/h"
arw = "0.1 deg/sqrt(h)"

[imu.accel]
bias = "1 mg"

[alignment]
tilt = "0.05 deg"
azimuth = "0.5 deg"

[vertical]
mode = "reference"

[aiding]
rate = "1 Hz"
position = "1.5 m"

[[aiding.outages]]
start = "5 min"
duration = "30 s"

[[aiding.outages]]
start = "2 min"
duration = "60.5 s"

[[requirements]]
metric = "drms"
at = "outage 1 + 20 s"
limit = "1 km"
"""

BROKEN = [
    ("outage after the end", 'start = "5 min"', 'start = "11 min"',
     "aiding.outages[0].start", "not before the end of the mission"),
    ("outage running past the end", 'duration = "30 s"', 'duration = "6 min"',
     "aiding.outages[0].duration", "ends after the mission"),
    ("overlapping outages", 'start = "5 min"', 'start = "150 s"',
     "aiding.outages[0].start", "overlaps the one from 120 s to 180.5 s"),
    ("rate of zero", 'rate = "1 Hz"', 'rate = "0 Hz"', "aiding.rate", "greater than zero"),
    ("rate of the wrong kind", 'rate = "1 Hz"', 'rate = "1 s"', "aiding.rate",
     "expected a frequency"),
    ("outage 3 of two", 'at = "outage 1 + 20 s"', 'at = "outage 3 + 10 s"',
     "requirements[0].at", "names outage 3, but [aiding] has 2 outages"),
    ("outage time past the mission", 'at = "outage 1 + 20 s"', 'at = "outage 2 + 9 min"',
     "requirements[0].at", "after the end of the mission"),
    ("outage offset not a time", 'at = "outage 1 + 20 s"', 'at = "outage 1 + 20 m"',
     "requirements[0].at", "is a length; expected a time"),
    ("no position noise", 'position = "1.5 m"', 'velocity = "0.1 m/s"', "aiding.position",
     "missing"),
    ("zero fix noise", 'position = "1.5 m"', 'position = "0 m"', "aiding.position",
     "greater than zero"),
    ("unknown aiding key", 'position = "1.5 m"', 'position = "1.5 m"\nvelocty = "0.1 m/s"',
     "aiding.velocty", 'did you mean "velocity"'),
    ("markov without tau", 'position = "1.5 m"',
     'position = "1.5 m"\nposition_markov = { sigma = "1 m" }', "aiding.position_markov.tau",
     "missing"),
]


def fix_times(spec):
    """Every fix time of a spec's aids along its trajectory [s], as the filter takes them."""
    return measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding).fixes


def test_an_aided_spec_reads_in_time_order(tmp_path):
    path = tmp_path / "aided.toml"
    path.write_text(AIDED, encoding="utf-8")
    spec = load_spec(path)
    first, second = spec.aiding.outages
    assert (first.start, first.end, first.resume) == (120.0, 180.5, 181.0)  # numbered in time
    assert (second.start, second.end, second.resume) == (300.0, 330.0, 330.0)
    assert spec.requirements[0].at == 140.0                     # outage 1 + 20 s
    fixes = fix_times(spec)
    expected = [t for t in range(600) if not (120 <= t < 180.5 or 300 <= t < 330)]
    np.testing.assert_array_equal(fixes, expected)               # the grid does not shift


def test_an_outage_ending_inside_the_next_resumes_after_both(tmp_path):
    text = AIDED.replace('start = "5 min"\nduration = "30 s"', 'start = "180.8 s"\nduration = "30 s"')
    path = tmp_path / "chained.toml"
    path.write_text(text, encoding="utf-8")
    first, second = load_spec(path).aiding.outages
    assert first.end == 180.5 and second.start == 180.8
    assert first.resume == second.resume == 211.0   # the fix at 181 s is hidden by outage 2


def test_rest_outage_and_end_requirement(tmp_path):
    text = AIDED.replace('start = "5 min"\nduration = "30 s"', 'start = "5 min"\nduration = "rest"')
    text = text.replace('at = "outage 1 + 20 s"', 'at = "outage 2 end"')
    path = tmp_path / "rest.toml"
    path.write_text(text, encoding="utf-8")
    spec = load_spec(path)
    assert spec.aiding.outages[1].rest and spec.aiding.outages[1].end == 600.0
    assert spec.requirements[0].at == 600.0
    assert fix_times(spec).max() == 299.0   # none once the rest begins


@pytest.mark.parametrize("case, old, new, key, words", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_aiding_exits_2_with_one_line(case, old, new, key, words, tmp_path, capsys):
    assert old in AIDED, case
    spec = tmp_path / "broken.toml"
    spec.write_text(AIDED.replace(old, new, 1), encoding="utf-8")
    out = tmp_path / "out.json"
    code = main(["run", str(spec), "--json", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in (str(spec), f"{key}:", words):
        assert word in lines[0], (word, lines[0])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.toml"]


def test_outages_in_results_json(tmp_path, capsys):
    """The "outages" key: offsets shorter than the outage only, "end" always, and a budget at
    each outage's end."""
    spec = tmp_path / "aided.toml"
    spec.write_text(AIDED, encoding="utf-8")
    out = tmp_path / "results.json"
    assert main(["run", str(spec), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    results = json.loads(out.read_text())
    first, second = results["outages"]
    assert (first["start_s"], first["end_s"]) == (120.0, 180.5)
    assert sorted(first["drms_m"]) == ["10", "30", "60", "end"]  # offsets under 60.5 s
    assert sorted(second["drms_m"]) == ["10", "end"]
    times = np.array(results["times_s"])
    drms = np.array(results["sigma"]["drms_m"])
    assert first["drms_m"]["30"] == drms[times == 150.0][0]
    assert first["drms_m"]["end"] == drms[times == 181.0][0]     # before the first fix after it
    assert {181.0, 330.0} <= {b["at_s"] for b in results["budgets"]}
    assert "outage" in printed and "+10 s" in printed


def test_reference_mode_has_no_up_rows_and_free_mode_is_held_by_fixes(tmp_path):
    """No gnss.*.up source where dv_up and dalt are held; a free vertical channel over 26 h
    is refused unaided but analysed when GNSS height fixes bound it."""
    text = AIDED.replace('position = "1.5 m"', 'position = "1.5 m"\nvelocity = "0.1 m/s"\n'
                         'position_markov = { sigma = "1 m", tau = "10 min" }')
    path = tmp_path / "reference.toml"
    path.write_text(text, encoding="utf-8")
    names = {s["name"] for s in json_run(path)["budgets"][0]["sources"]}
    assert {"gnss.position.east", "gnss.velocity.north", "gnss.position_markov.north"} <= names
    assert not {n for n in names if n.startswith("gnss.") and n.endswith(".up")}
    free = text.replace('mode = "reference"', 'mode = "free"')
    path.write_text(free, encoding="utf-8")
    names = {s["name"] for s in json_run(path)["budgets"][0]["sources"]}
    assert {"gnss.position.up", "gnss.velocity.up", "gnss.position_markov.up"} <= names
    long = free.replace('duration = "10 min"\noutput_step = "10 s"',
                        'duration = "26 h"\noutput_step = "1 h"')
    long = long.replace('rate = "1 Hz"', 'rate = "0.01 Hz"')
    path.write_text(long, encoding="utf-8")
    results = json_run(path)
    assert max(results["sigma"]["up_m"]) < 1e3          # held by the fixes
    unaided = long[:long.index("[aiding]")] + long[long.index("[[requirements]]"):]
    path.write_text(unaided.replace('at = "outage 1 + 20 s"', 'at = "end"'), encoding="utf-8")
    assert main(["run", str(path)]) == 2


def json_run(path):
    out = path.with_suffix(".json")
    assert main(["run", str(path), "--json", str(out)]) in (0, 1)
    return json.loads(out.read_text())
