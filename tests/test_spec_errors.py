"""Every rule of the spec format, broken on purpose: exit code 2, one line on stderr naming the
file, the key, what was expected and what was found, no traceback, nothing written."""

import subprocess
import sys

import pytest

from budget.cli import main

GOOD = """\
title = "Broken on purpose"

[mission]
duration = "10 min"
start = { latitude = "50 deg", longitude = "30 deg", altitude = "100 m" }

[[mission.segments]]
duration = "10 min"
speed = "100 m/s"
heading = "90 deg"

[imu.gyro]
bias = "0.01 deg/h"
markov = { sigma = "0.004 deg/h", tau = "30 min" }
arw = [ "0.002 deg/sqrt(h)", "0.002 deg/sqrt(h)", "0.002 deg/sqrt(h)" ]

[imu.accel]
bias = "25 ug"

[alignment]
tilt = "5 arcsec"

[vertical]
mode = "reference"

[[requirements]]
metric = "cep50"
at = "5 min"
limit = "1 nmi"
"""

# (case id, text replaced, replacement, key named in the message, words of the message)
BROKEN = [
    ("wrong dimension", 'bias = "25 ug"', 'bias = "25 m"', "imu.accel.bias",
     '"25 m" is a length; expected an acceleration such as "25 ug"'),
    ("bare number", 'bias = "25 ug"', "bias = 25", "imu.accel.bias", "bare number"),
    ("unknown key with hint", 'bias = "25 ug"', 'bais = "25 ug"', "imu.accel.bais",
     'did you mean "bias"'),
    ("unknown top-level key", 'title = "Broken on purpose"',
     'title = "Broken on purpose"\nmisson = 1', "misson", 'did you mean "mission"'),
    ("negative sigma", 'sigma = "0.004 deg/h"', 'sigma = "-0.004 deg/h"',
     "imu.gyro.markov.sigma", "negative"),
    ("zero tau", 'tau = "30 min"', 'tau = "0 min"', "imu.gyro.markov.tau", "greater than zero"),
    ("latitude out of range", 'latitude = "50 deg"', 'latitude = "95 deg"',
     "mission.start.latitude", "outside [-90, 90] deg"),
    ("segments do not add up", 'duration = "10 min"\nspeed', 'duration = "9 min"\nspeed',
     "mission.segments", "add up to 540 s; expected mission.duration = 600 s"),
    ("requirement after the end", 'at = "5 min"', 'at = "20 min"', "requirements[0].at",
     "after the end of the mission"),
    ("unknown metric", 'metric = "cep50"', 'metric = "cep"', "requirements[0].metric",
     'unknown metric "cep"'),
    ("per-axis list too short", 'arw = [ "0.002 deg/sqrt(h)", "0.002 deg/sqrt(h)", ',
     'arw = [ "0.002 deg/sqrt(h)", ', "imu.gyro.arw", "list of 2"),
    ("unknown unit", 'bias = "25 ug"', 'bias = "25 ugs"', "imu.accel.bias", "unknown unit"),
    ("unknown vertical mode", 'mode = "reference"', 'mode = "barometric"', "vertical.mode",
     'unknown mode "barometric"'),
    ("unknown preset", "[imu.gyro]", '[imu]\npreset = "navigaton"\n\n[imu.gyro]',
     "imu.preset", 'did you mean "navigation"'),
    ("limit of the wrong kind", 'limit = "1 nmi"', 'limit = "1 m/s"', "requirements[0].limit",
     "is a speed; expected a length"),
    ("title not a string", 'title = "Broken on purpose"', "title = 3", "title", "expected a string"),
    ("baro keys without baro mode", 'mode = "reference"',
     'mode = "reference"\nloop_time_constant = "100 s"', "vertical.loop_time_constant",
     'applies only with mode = "baro"'),
    ("latitude in the polar band", 'latitude = "50 deg"', 'latitude = "90 deg"',
     "mission.start.latitude", "polar band; expected at most 89 deg"),
    ("flight over the pole",
     'duration = "10 min"\nstart = { latitude = "50 deg", longitude = "30 deg", altitude = "100 m" }'
     '\n\n[[mission.segments]]\nduration = "10 min"\nspeed = "100 m/s"\nheading = "90 deg"',
     'duration = "1 h"\nstart = { latitude = "-84 deg", longitude = "30 deg", altitude = "100 m" }'
     '\n\n[[mission.segments]]\nduration = "1 h"\nspeed = "272 m/s"\nheading = "164.9 deg"'
     '\nturn_rate = "-0.006 deg/s"',
     "mission.segments", "passes 89 deg latitude"),
    ("altitude out of range", 'altitude = "100 m"', 'altitude = "-7000 km"',
     "mission.start.altitude", "outside the altitudes the model covers"),
    ("speed driven negative", 'heading = "90 deg"', 'heading = "90 deg"\nacceleration = "-1 m/s^2"',
     "mission.segments[0].acceleration", "the speed would reach -500 m/s"),
    ("climb below the range", 'heading = "90 deg"', 'heading = "90 deg"\nclimb_rate = "-10 m/s"',
     "mission.segments[0].climb_rate", "outside the altitudes"),
    ("baro sigma per axis", 'mode = "reference"',
     'mode = "baro"\nbaro = { markov = { sigma = ["1 m", "1 m", "1 m"], tau = "5 min" } }',
     "vertical.baro.markov.sigma", "expected a length as a string"),
    ("baro markov model", 'mode = "reference"',
     'mode = "baro"\nbaro = { markov = { sigma = "1 m", tau = "5 min", model = "white" } }',
     "vertical.baro.markov.model", "unknown key"),
    ("output step too fine", 'duration = "10 min"\nstart', 'duration = "10 min"\noutput_step = "1 ms"\nstart',
     "mission.output_step", "6e+05 output times; expected at most 200000"),
    ("table where a value belongs", 'tilt = "5 arcsec"', 'tilt = { x = "5 arcsec" }',
     "alignment.tilt", "found a table"),
    ("value where a table belongs", 'markov = { sigma = "0.004 deg/h", tau = "30 min" }',
     'markov = "0.004 deg/h"', "imu.gyro.markov", "expected a table, found a string"),
]


def run_cli(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(err, *words):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])


@pytest.mark.parametrize("case, old, new, key, words", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_spec_exits_2_with_one_line(case, old, new, key, words, tmp_path, capsys):
    assert old in GOOD, case
    spec = tmp_path / "broken.toml"
    spec.write_text(GOOD.replace(old, new, 1), encoding="utf-8")
    out = tmp_path / "out.json"
    code, _, err = run_cli(["run", str(spec), "--json", str(out)], capsys)
    assert code == 2
    assert_one_line_error(err, str(spec), f"{key}:", words)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.toml"]


@pytest.mark.parametrize("case, content, words", [
    ("malformed TOML", b'title = "x"\n[mission\n', ["not valid TOML", "line 2", "column"]),
    ("empty file", b"  \n", ["is empty"]),
    ("not UTF-8", b'title = "\xff\xfe caf\xe9"\n', ["not UTF-8"]),
])
def test_unreadable_file_exits_2(case, content, words, tmp_path, capsys):
    spec = tmp_path / "bad.toml"
    spec.write_bytes(content)
    code, _, err = run_cli(["run", str(spec)], capsys)
    assert code == 2
    assert_one_line_error(err, str(spec), *words)


def test_missing_file_exits_2(tmp_path, capsys):
    code, _, err = run_cli(["run", str(tmp_path / "nowhere.toml")], capsys)
    assert code == 2
    assert_one_line_error(err, "nowhere.toml", "no such file")


def test_usage_error_exits_2(capsys):
    code, _, err = run_cli(["run"], capsys)
    assert code == 2
    assert_one_line_error(err, "required")
    code, _, err = run_cli(["frobnicate"], capsys)
    assert code == 2


def test_real_process_prints_no_traceback(tmp_path):
    """End to end in a fresh interpreter: exit status and stderr as a user sees them."""
    spec = tmp_path / "broken.toml"
    spec.write_text(GOOD.replace('bias = "25 ug"', 'bias = "25 m"'), encoding="utf-8")
    done = subprocess.run([sys.executable, "-m", "budget", "run", str(spec)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stdout == ""
    assert_one_line_error(done.stderr, "imu.accel.bias", "is a length")


def test_help_shows_an_example():
    done = subprocess.run([sys.executable, "-m", "budget", "--help"], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0
    assert "budget report specs/" in done.stdout
    assert "exit codes" in done.stdout


def test_a_spec_without_any_error_source_exits_2(tmp_path, capsys):
    spec = tmp_path / "nothing.toml"
    spec.write_text('title = "t"\n[mission]\nduration = "1 h"\nstart = { latitude = "0 deg" }\n'
                    '[vertical]\nmode = "reference"\n', encoding="utf-8")
    code, _, err = run_cli(["run", str(spec)], capsys)
    assert code == 2
    assert_one_line_error(err, str(spec), "imu:", "no error source")
