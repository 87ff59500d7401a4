"""The aids beyond GNSS in [aiding] (odometer, NHC, ZUPT, heading fixes, lever arm, the aids an
outage removes): what the spec reader makes of them in SI, the resume time of an outage on its
own aid's grid, and every bad input refused with exit 2 and one line naming file and key."""

import math

import pytest

from budget.spec.loader import load_spec
from budget.spec.types import Heading

EVERY_AID = """\
title = "Every aid"

[mission]
duration = "10 min"
output_step = "10 s"
start = { latitude = "48 deg", longitude = "11 deg", altitude = "500 m" }

[[mission.segments]]
duration = "9 min"
speed = "6 m/s"
heading = "0 deg"
attitude = "level"

[[mission.segments]]
duration = "1 min"
speed = "6 m/s"
heading = "0 deg"
acceleration = "-0.1 m/s^2"
attitude = "level"

[imu]
preset = "tactical-stim300"
mechanisation = "strapdown"

[alignment]
tilt = "0.05 deg"
azimuth = "0.5 deg"

[vertical]
mode = "reference"

[aiding]
rate = "1 Hz"
position = "1.5 m"
lever_arm = ["1.2 m", "0 m", "-1.5 m"]
lever_arm_uncertainty = "3 cm"

[aiding.odometer]
rate = "10 Hz"
sigma = "0.02 m/s"
scale_factor = "0.3 %"

[aiding.nhc]
rate = "5 Hz"
sigma = "0.05 m/s"

[aiding.zupt]
rate = "2 Hz"
sigma = ["0.005 m/s", "0.006 m/s", "0.01 m/s"]

[aiding.heading]
source = "magnetometer"
rate = "1 Hz"
sigma = "0.5 deg"
markov = { sigma = "1 deg", tau = "5 min" }

[[aiding.outages]]
start = "320.5 s"
duration = "0.55 s"
aids = ["odometer"]

[[aiding.outages]]
start = "5 min"
duration = "60 s"

[[requirements]]
metric = "drms"
at = "outage 1 end"
limit = "1 km"
"""

GNSS = 'rate = "1 Hz"\nposition = "1.5 m"\nlever_arm = ["1.2 m", "0 m", "-1.5 m"]\n' \
       'lever_arm_uncertainty = "3 cm"\n'
"""The receiver's keys of EVERY_AID."""
PLATFORM = [('mechanisation = "strapdown"', 'mechanisation = "platform"'),
            ('attitude = "level"\n', ""), ('attitude = "level"\n', "")]
"""Edits of EVERY_AID into a platform spec (no segment attitudes)."""
ODOMETER = '[aiding.odometer]\nrate = "10 Hz"\nsigma = "0.02 m/s"\nscale_factor = "0.3 %"\n'
NHC = '[aiding.nhc]\nrate = "5 Hz"\nsigma = "0.05 m/s"\n'
OUTAGES = EVERY_AID[EVERY_AID.index("[[aiding.outages]]"):EVERY_AID.index("[[requirements]]")]

NO_GNSS = (GNSS, "")
NO_LEVER_ARM = ('lever_arm = ["1.2 m", "0 m", "-1.5 m"]\nlever_arm_uncertainty = "3 cm"\n', "")
NO_OTHER_AIDS = (EVERY_AID[EVERY_AID.index("[aiding.odometer]"):EVERY_AID.index(OUTAGES)], "")


def edited(*edits: tuple[str, str]) -> str:
    """EVERY_AID with each (old, new) replaced once; each old must be there."""
    text = EVERY_AID
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def load(tmp_path, text):
    path = tmp_path / "aids.toml"
    path.write_text(text, encoding="utf-8")
    return load_spec(path)


def test_every_aid_reads_in_si(tmp_path):
    aiding = load(tmp_path, EVERY_AID).aiding
    assert aiding.gnss and (aiding.rate, aiding.position) == (1.0, (1.5, 1.5, 1.5))
    assert aiding.lever_arm == (1.2, 0.0, -1.5)
    assert aiding.lever_arm_uncertainty == pytest.approx((0.03, 0.03, 0.03))
    odometer = aiding.odometer
    assert (odometer.rate, odometer.sigma) == (10.0, 0.02)
    assert odometer.scale_factor == pytest.approx(0.003)              # "0.3 %"
    assert (aiding.nhc.rate, aiding.nhc.sigma) == (5.0, (0.05, 0.05))  # one value for y and z
    assert aiding.zupt.rate == 2.0 and aiding.zupt.sigma == (0.005, 0.006, 0.01)
    heading = aiding.heading
    assert (heading.source, heading.rate, heading.kind) == ("magnetometer", 1.0, "heading")
    assert heading.sigma == pytest.approx(math.radians(0.5))
    assert heading.markov.sigma == pytest.approx(math.radians(1.0))
    assert heading.markov.tau == 300.0
    first, second = aiding.outages                                     # in time order
    assert (first.start, second.start) == (300.0, 320.5)
    assert (first.aids, second.aids) == (("gnss",), ("odometer",))     # "gnss" by default


def test_other_spellings_and_defaults(tmp_path):
    text = edited(('scale_factor = "0.3 %"', 'scale_factor = "3000 ppm"'),
                  ('sigma = "0.05 m/s"', 'sigma = ["0.04 m/s", "0.1 m/s"]'),
                  ('sigma = ["0.005 m/s", "0.006 m/s", "0.01 m/s"]', 'sigma = "0.005 m/s"'),
                  ('source = "magnetometer"\n', ""),
                  ('markov = { sigma = "1 deg", tau = "5 min" }\n', ""),
                  ('aids = ["odometer"]', 'aids = ["zupt", "odometer"]'))
    aiding = load(tmp_path, text).aiding
    assert aiding.odometer.scale_factor == pytest.approx(0.003)        # "3000 ppm"
    assert aiding.nhc.sigma == (0.04, 0.1)                             # [y, z]
    assert aiding.zupt.sigma == (0.005, 0.005, 0.005)
    assert aiding.heading.source == "magnetometer" and aiding.heading.markov is None
    assert aiding.outages[1].aids == ("odometer", "zupt")              # in AID_KINDS order


def test_kinds_and_without(tmp_path):
    aiding = load(tmp_path, EVERY_AID).aiding
    assert aiding.kinds == ("gnss", "odometer", "nhc", "zupt", "heading")
    no_gnss = aiding.without("gnss")
    assert not no_gnss.gnss and no_gnss.position is None and no_gnss.lever_arm is None
    assert no_gnss.heading == aiding.heading                           # a magnetometer stays
    assert no_gnss.kinds == ("odometer", "nhc", "zupt", "heading")
    assert aiding.without("odometer").kinds == ("gnss", "nhc", "zupt", "heading")
    assert aiding.without("nhc").nhc is None and aiding.without("zupt").zupt is None
    assert aiding.without("heading").kinds == ("gnss", "odometer", "nhc", "zupt")
    dual = load(tmp_path, edited(('source = "magnetometer"', 'source = "gnss"'))).aiding
    assert dual.heading.kind == "gnss"
    assert dual.kinds == ("gnss", "odometer", "nhc", "zupt")
    assert dual.without("gnss").heading is None                        # lost with the receiver
    assert dual.without("gnss").kinds == ("odometer", "nhc", "zupt")
    assert dual.without("heading").heading is None and dual.without("heading").gnss


def test_an_odometer_dropout_resumes_on_the_odometer_grid(tmp_path):
    """An odometer outage inside a GNSS outage: it may overlap it, and it resumes at the next
    10 Hz odometer fix, not at the next 1 Hz GNSS fix."""
    spec = load(tmp_path, EVERY_AID)
    gnss, odometer = spec.aiding.outages
    assert (gnss.end, gnss.resume) == (360.0, 360.0)
    assert odometer.end == pytest.approx(321.05)
    assert odometer.resume == pytest.approx(321.1)                     # between fixes: next one
    assert spec.requirements[0].at == 360.0                            # "outage 1 end"


def test_resume_of_several_aids_and_of_chained_outages(tmp_path):
    """An outage of two aids resumes at the first fix of either; one whose next fix falls in a
    later outage of the same aid resumes after that one."""
    both = load(tmp_path, edited(('aids = ["odometer"]', 'aids = ["odometer", "zupt"]'),
                                 ('duration = "0.55 s"', 'duration = "0.65 s"')))
    assert both.aiding.outages[1].end == pytest.approx(321.15)
    assert both.aiding.outages[1].resume == pytest.approx(321.2)       # odometer; zupt at 321.5
    hidden = load(tmp_path, edited(('aids = ["odometer"]', 'aids = ["gnss"]'),
                                   ('start = "5 min"', 'start = "4 min"'),
                                   ('duration = "60 s"', 'duration = "80.4 s"')))
    first, second = hidden.aiding.outages                              # [240, 320.4), [320.5, ...)
    assert second.start == 320.5
    assert first.resume == second.resume == 322.0                      # 321 s hidden by outage 2


def test_a_dual_antenna_heading_without_a_receiver(tmp_path):
    """GNSS as only a dual-antenna heading at 0.4 Hz: a GNSS outage resumes on the heading's
    grid, and hides the heading fixes from a heading outage inside it."""
    text = edited((GNSS, ""), (ODOMETER, ""), (NHC, ""),
                  ('source = "magnetometer"', 'source = "gnss"'),
                  ('rate = "1 Hz"\nsigma = "0.5 deg"', 'rate = "0.4 Hz"\nsigma = "0.5 deg"'),
                  ('aids = ["odometer"]', 'aids = ["heading"]'),
                  ('duration = "60 s"', 'duration = "61 s"'))
    aiding = load(tmp_path, text).aiding
    assert not aiding.gnss and aiding.rate is None and aiding.position is None
    assert aiding.kinds == ("gnss", "zupt")
    gnss, heading = aiding.outages
    assert gnss.aids == ("gnss",) and gnss.end == 361.0
    assert gnss.resume == 362.5                                        # 0.4 Hz, not 1 Hz: 361 s
    assert heading.aids == ("heading",) and heading.resume == 362.5    # 322.5 s is in outage 1


def test_a_spec_without_gnss(tmp_path):
    text = edited((GNSS, ""), ('duration = "60 s"', 'duration = "60 s"\naids = ["zupt", "nhc"]'))
    aiding = load(tmp_path, text).aiding
    assert aiding.rate is aiding.position is None and aiding.lever_arm is None
    assert aiding.kinds == ("odometer", "nhc", "zupt", "heading")
    assert aiding.outages[0].aids == ("nhc", "zupt")


def test_zupt_and_heading_on_a_platform(tmp_path):
    text = edited(*PLATFORM, NO_LEVER_ARM, (ODOMETER, ""), (NHC, ""),
                  ('aids = ["odometer"]', 'aids = ["zupt"]'))
    aiding = load(tmp_path, text).aiding
    assert aiding.kinds == ("gnss", "zupt", "heading")
    assert isinstance(aiding.heading, Heading)


# (case id, edits of EVERY_AID, key named in the message, words of the message)
BROKEN = [
    ("position without rate", [('rate = "1 Hz"\nposition', "position")], "aiding.rate",
     "missing; expected a frequency"),
    ("rate without position", [('position = "1.5 m"\n', "")], "aiding.position",
     "missing; expected a length"),
    ("velocity without GNSS", [(GNSS, 'velocity = "0.1 m/s"\n')], "aiding.velocity",
     "expected aiding.rate and aiding.position beside it"),
    ("markov without GNSS", [(GNSS, 'position_markov = { sigma = "1 m", tau = "5 min" }\n')],
     "aiding.position_markov", "describes the GNSS receiver"),
    ("lever arm without GNSS", [(GNSS, 'lever_arm = ["1 m", "0 m", "0 m"]\n')],
     "aiding.lever_arm", "found neither"),
    ("arm uncertainty without GNSS", [(GNSS, 'lever_arm_uncertainty = "3 cm"\n')],
     "aiding.lever_arm_uncertainty", "describes the GNSS receiver"),
    ("arm uncertainty without arm", [('lever_arm = ["1.2 m", "0 m", "-1.5 m"]\n', "")],
     "aiding.lever_arm_uncertainty", "expected aiding.lever_arm beside it"),
    ("lever arm one value", [('lever_arm = ["1.2 m", "0 m", "-1.5 m"]', 'lever_arm = "1 m"')],
     "aiding.lever_arm", 'expected a list of 3 lengths [x, y, z]'),
    ("lever arm too short", [('["1.2 m", "0 m", "-1.5 m"]', '["1.2 m", "0 m"]')],
     "aiding.lever_arm", "found a list of 2"),
    ("zero arm uncertainty", [('lever_arm_uncertainty = "3 cm"', 'lever_arm_uncertainty = '
                                                                  '["3 cm", "0 cm", "3 cm"]')],
     "aiding.lever_arm_uncertainty[1]", '"0 cm" must be greater than zero'),
    ("no aid at all", [NO_GNSS, NO_OTHER_AIDS, (OUTAGES, "")], "aiding", "has no aid"),
    ("odometer on a platform", [*PLATFORM, NO_LEVER_ARM], "aiding.odometer",
     'applies only with imu.mechanisation = "strapdown"'),
    ("nhc on a platform", [*PLATFORM, NO_LEVER_ARM, (ODOMETER, ""),
                           ('aids = ["odometer"]', 'aids = ["zupt"]')],
     "aiding.nhc", 'found mechanisation = "platform"'),
    ("lever arm on a platform", PLATFORM, "aiding.lever_arm", "is measured in body axes"),
    ("arm uncertainty on a platform", [*PLATFORM, ('lever_arm = ["1.2 m", "0 m", "-1.5 m"]\n', "")],
     "aiding.lever_arm_uncertainty", "body axes"),
    ("odometer rate negative", [('rate = "10 Hz"', 'rate = "-10 Hz"')], "aiding.odometer.rate",
     '"-10 Hz" must be greater than zero'),
    ("odometer sigma zero", [('sigma = "0.02 m/s"', 'sigma = "0 m/s"')],
     "aiding.odometer.sigma", '"0 m/s" must be greater than zero'),
    ("odometer without sigma", [('sigma = "0.02 m/s"\n', "")], "aiding.odometer.sigma",
     "missing; expected a speed"),
    ("odometer without rate", [('[aiding.odometer]\nrate = "10 Hz"\n', "[aiding.odometer]\n")],
     "aiding.odometer.rate", "missing; expected a frequency"),
    ("scale factor zero", [('scale_factor = "0.3 %"', 'scale_factor = "0 %"')],
     "aiding.odometer.scale_factor", '"0 %" must be greater than zero'),
    ("scale factor a length", [('scale_factor = "0.3 %"', 'scale_factor = "3 mm"')],
     "aiding.odometer.scale_factor", '"3 mm" is a length; expected a scale factor'),
    ("odometer unknown key", [('sigma = "0.02 m/s"', 'sigam = "0.02 m/s"')],
     "aiding.odometer.sigam", 'unknown key "sigam"; did you mean "sigma"?'),
    ("nhc sigma negative", [('sigma = "0.05 m/s"', 'sigma = ["0.05 m/s", "-0.05 m/s"]')],
     "aiding.nhc.sigma[1]", '"-0.05 m/s" must be greater than zero'),
    ("nhc sigma of three", [('sigma = "0.05 m/s"', 'sigma = ["1 m/s", "1 m/s", "1 m/s"]')],
     "aiding.nhc.sigma", "expected one value or a list of 2 [y, z], found a list of 3"),
    ("nhc without sigma", [('sigma = "0.05 m/s"\n', "")], "aiding.nhc.sigma",
     "missing; expected a speed"),
    ("nhc rate zero", [('[aiding.nhc]\nrate = "5 Hz"', '[aiding.nhc]\nrate = "0 Hz"')],
     "aiding.nhc.rate", '"0 Hz" must be greater than zero'),
    ("zupt sigma zero", [('["0.005 m/s", "0.006 m/s", "0.01 m/s"]', '"0 m/s"')],
     "aiding.zupt.sigma", '"0 m/s" must be greater than zero'),
    ("zupt sigma of two", [('["0.005 m/s", "0.006 m/s", "0.01 m/s"]', '["1 m/s", "1 m/s"]')],
     "aiding.zupt.sigma", "a list of 3 [east, north, up], found a list of 2"),
    ("zupt unknown key", [('[aiding.zupt]\n', '[aiding.zupt]\nstandstill = "1 s"\n')],
     "aiding.zupt.standstill", 'unknown key "standstill"'),
    ("heading sigma zero", [('sigma = "0.5 deg"', 'sigma = "0 deg"')], "aiding.heading.sigma",
     '"0 deg" must be greater than zero'),
    ("heading sigma a length", [('sigma = "0.5 deg"', 'sigma = "0.5 m"')],
     "aiding.heading.sigma", '"0.5 m" is a length; expected an angle'),
    ("heading source unknown", [('source = "magnetometer"', 'source = "compass"')],
     "aiding.heading.source", 'unknown heading source "compass"; expected one of: '
                              "magnetometer, gnss"),
    ("heading source misspelt", [('source = "magnetometer"', 'source = "magnetometre"')],
     "aiding.heading.source", 'did you mean "magnetometer"?'),
    ("heading markov without tau", [('sigma = "1 deg", tau = "5 min"', 'sigma = "1 deg"')],
     "aiding.heading.markov.tau", "missing; expected a time"),
    ("heading markov without sigma", [('sigma = "1 deg", tau = "5 min"', 'tau = "5 min"')],
     "aiding.heading.markov.sigma", "missing; expected an angle"),
    ("heading markov sigma a rate", [('sigma = "1 deg", tau', 'sigma = "1 deg/s", tau')],
     "aiding.heading.markov.sigma", "expected an angle"),
    ("heading markov unknown key", [('tau = "5 min" }', 'tau = "5 min", model = "white" }')],
     "aiding.heading.markov.model", 'unknown key "model"'),
    ("heading unknown key", [('source = "magnetometer"', 'sourse = "magnetometer"')],
     "aiding.heading.sourse", 'did you mean "source"?'),
    ("outage aid unknown", [('aids = ["odometer"]', 'aids = ["odometr"]')],
     "aiding.outages[0].aids[0]", 'unknown aid "odometr"; did you mean "odometer"?'),
    ("outage aid the spec lacks", [(ODOMETER, "")],
     "aiding.outages[0].aids[0]", '"odometer" is not an aid of this spec; expected one of: '
                                  "gnss, nhc, zupt, heading"),
    ("outage aids empty", [('aids = ["odometer"]', "aids = []")], "aiding.outages[0].aids",
     "is empty; expected at least one aid"),
    ("outage aid repeated", [('aids = ["odometer"]', 'aids = ["odometer", "nhc", "odometer"]')],
     "aiding.outages[0].aids[2]", '"odometer" is given twice'),
    ("outage aids not a list", [('aids = ["odometer"]', 'aids = "odometer"')],
     "aiding.outages[0].aids", 'expected a list of aid names such as ["gnss"], found a string '
                               '"odometer"'),
    ("outage aid not a string", [('aids = ["odometer"]', 'aids = [3]')],
     "aiding.outages[0].aids[0]", "expected an aid name as a string, found a number 3"),
    ("default gnss outage without GNSS", [NO_GNSS], "aiding.outages[1].aids",
     "removes GNSS by default, and this spec has none"),
    ("overlapping outages of one aid", [('aids = ["odometer"]', 'aids = ["odometer", "gnss"]')],
     "aiding.outages[0].start",
     "overlaps the one from 300 s to 360 s (both remove gnss)"),
    ("outage unknown key", [('aids = ["odometer"]', 'aid = ["odometer"]')],
     "aiding.outages[0].aid", 'did you mean "aids"?'),
]


@pytest.mark.parametrize("case, edits, key, words", BROKEN, ids=[b[0] for b in BROKEN])
def test_broken_aids_exit_2_with_one_line(case, edits, key, words, refused):
    refused(edited(*edits), f"{key}:", words)
