"""The report with the aids beyond GNSS: every aid in words, the table of what each aid buys
(HTML and PDF, numbers from results.json's "aid_value"), the first page's sentence when a
removal turns the deciding verdict, and ``budget compare`` on a spec with odometer and NHC."""

from __future__ import annotations

from io import BytesIO
from pathlib import Path

import pytest
from pypdf import PdfReader
from test_report_parse import cells, parse

from budget.cli import main
from budget.commands.compare import analyse_candidates
from budget.engine.analysis import analyse
from budget.engine.verdict import evaluate
from budget.gate import format as fmt
from budget.report import answer as first_page
from budget.report import comparison
from budget.report import document as report
from budget.report import format as phrases
from budget.report import render as report_render
from budget.report.aiding import aids_text
from budget.spec.loader import load_spec

SPECS = Path(__file__).resolve().parent.parent / "specs"
STAMP = "Generated 2000-01-01 00:00 UTC by ins-budget test"

ROAD = """
title = "Test car"
description = "A straight road."

[mission]
duration = "2 min"
output_step = "1 s"
start = { latitude = "48 deg", longitude = "11 deg", altitude = "500 m" }

[[mission.segments]]
duration = "2 min"
speed = "12 m/s"
heading = "45 deg"
attitude = "level"

[imu]
preset = "industrial"
mechanisation = "strapdown"

[imu.accel]
bias = "1 mg"

[alignment]
tilt = "0.2 deg"
azimuth = "0.5 deg"
velocity = "0.1 m/s"
position = "3 m"

[vertical]
mode = "reference"
"""

GNSS = '\n[aiding]\nrate = "1 Hz"\nposition = "2 m"\n'
ODOMETER = '\n[aiding.odometer]\nrate = "5 Hz"\nsigma = "0.05 m/s"\n'
NHC = '\n[aiding.nhc]\nrate = "5 Hz"\nsigma = "0.1 m/s"\n'


def _outage(start: str, duration: str, aids: str = "") -> str:
    return (f'\n[[aiding.outages]]\nstart = "{start}"\nduration = "{duration}"\n'
            + (f"aids = {aids}\n" if aids else ""))


GNSS_ODOMETER = ROAD + GNSS + ODOMETER + _outage("60 s", "40 s")


def _write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def _requirement(at: str, limit: str) -> str:
    return f'\n[[requirements]]\nmetric = "drms"\nat = "{at}"\nlimit = "{limit}"\n'


def _render(analysis, with_pdf: bool = False):
    files = report.render(analysis, report_render.Templates(), STAMP, with_pdf=False)
    if with_pdf:
        fetcher = report_render.ReportFetcher(files)
        files["report.pdf"] = report_render.pdf(files["index.html"].decode(), files, fetcher)
    return files, parse(files["index.html"].decode("utf-8"))


@pytest.fixture(scope="module")
def car():
    return analyse(load_spec(SPECS / "car-urban-canyon.toml"))


@pytest.fixture(scope="module")
def car_files(car):
    return _render(car, with_pdf=True)


def _expected_rows(analysis) -> list[list[str]]:
    """The aid-value table as it should read, formatted from results.json."""
    results, verdicts = analysis.results, analysis.verdicts

    def row(label, shown, ends):
        return [label, *(f"{fmt.verdict_row(v)['value']} {fmt.verdict_row(v)['verdict']}"
                         for v in shown), *(phrases.length(e) for e in ends)]

    rows = [row("with every aid", verdicts, [o["drms_m"]["end"] for o in results["outages"]])]
    for entry in results["aid_value"]:
        shown = [evaluate(v.requirement, r["value"]) for v, r in zip(verdicts, entry["requirements"])]
        assert [s.passed for s in shown] == [r["pass"] for r in entry["requirements"]]
        rows.append(row(f"without {phrases.AID_NAMES[entry['without']]}", shown,
                        [o["drms_m"]["end"] for o in entry["outages"]]))
    return rows


def test_the_aid_value_table_follows_the_outage_table(car, car_files):
    _, page = car_files
    section = page.find("section", id="aiding")
    tables = section.find_all("table")
    classes = [t.classes for t in tables]
    assert "outages" in classes[0] and "aid-value" in classes[1]       # right after it
    table = tables[1]
    header = cells(table.find("thead").find("tr"))
    verdicts = car.verdicts
    assert header == ["aids", *(f"{fmt.verdict_row(v)['what']} ≤ {fmt.verdict_row(v)['limit']} "
                                f"at {fmt.verdict_row(v)['at']}" for v in verdicts),
                      "DRMS outage 1 end", "DRMS outage 2 end", "DRMS outage 3 end"]
    rows = [cells(r) for r in table.find_all("tr", "aid-row")]
    assert [e["without"] for e in car.results["aid_value"]] == ["gnss", "odometer", "nhc"]
    assert rows == _expected_rows(car)
    assert rows[2][3].endswith("FAIL") and rows[3][3].endswith("FAIL")   # the 3 m lane
    text = section.text()
    assert "exact re-run" in text and "not read off the budget" in text
    assert "gains recomputed" in text


def test_the_pdf_shows_the_table(car, car_files):
    files, _ = car_files
    reader = PdfReader(BytesIO(files["report.pdf"]))
    text = " ".join(" ".join(p.extract_text() for p in reader.pages).split())
    assert "What each aid buys" in text and "without the odometer" in text
    assert "with every aid" in text and "without the non-holonomic constraint" in text
    odometer = next(e for e in car.results["aid_value"] if e["without"] == "odometer")
    assert phrases.length(odometer["outages"][2]["drms_m"]["end"]) in text


def test_every_aid_is_described():
    car = aids_text(load_spec(SPECS / "car-urban-canyon.toml").aiding)
    assert car.startswith("GNSS position fixes at 1 Hz, 3 m / 3 m / 6 m (east, north, up) 1σ")
    assert "the antenna 1 m / 0 m / -1.3 m (body x, y, z) from the IMU, known to 0.05 m" in car
    assert "odometer speed along body x at 5 Hz, 0.05 m/s 1σ, scale factor 0.5 % 1σ" in car
    assert "non-holonomic constraint (body y and z velocity zero) at 5 Hz, 0.1 m/s 1σ" in car
    garage = aids_text(load_spec(SPECS / "car-parking-garage.toml").aiding)
    assert "zero-velocity updates (while the vehicle stands still) at 2 Hz, 0.01 m/s 1σ" in garage
    uav = aids_text(load_spec(SPECS / "uav-magnetometer.toml").aiding)
    assert ("magnetometer heading fixes at 1 Hz, 0.5 deg 1σ, with a time-correlated "
            "(Gauss-Markov) disturbance of 0.5 deg 1σ, τ = 5 min") in uav


def test_a_spec_without_gnss_has_its_section(tmp_path):
    text = (ROAD.replace('title = "Test car"', 'title = "<i>No sky</i>"') + ODOMETER
            + 'scale_factor = "0.2 %"\n'
            + NHC.replace('sigma = "0.1 m/s"', 'sigma = ["0.1 m/s", "0.2 m/s"]')
            + _outage("60 s", "10 s", '["odometer"]') + _requirement("outage 1 end", "1 km"))
    analysis = analyse(load_spec(_write(tmp_path, "dead-reckoning.toml", text)))
    files, page = _render(analysis)
    section = page.find("section", id="aiding")
    described = section.find("p", "aids").text()
    assert "GNSS" not in described
    assert "odometer speed along body x" in described
    assert "0.1 m/s / 0.2 m/s (y, z) 1σ" in described
    (row,) = page.find("table", "outages").find_all("tr", "outage-row")
    assert cells(row)[3] == "odometer"
    labels = [cells(r)[0] for r in page.find("table", "aid-value").find_all("tr", "aid-row")]
    assert labels == ["with every aid", "without the odometer",
                      "without the non-holonomic constraint"]
    html = files["index.html"].decode()
    assert "<i>No sky</i>" not in html and "&lt;i&gt;No sky&lt;/i&gt;" in html


@pytest.fixture(scope="module")
def odometer_values(tmp_path_factory):
    """DRMS [m] at the GNSS outage's end with and without the odometer."""
    folder = tmp_path_factory.mktemp("aid-sentence")
    analysis = analyse(load_spec(_write(folder, "base.toml", GNSS_ODOMETER
                                        + _requirement("outage 1 end", "1 km"))))
    assert analysis.verdicts[0].passed and not first_page_sentence(analysis)
    (without,) = [e for e in analysis.results["aid_value"] if e["without"] == "odometer"]
    return folder, analysis.verdicts[0].value, without["requirements"][0]["value"]


def first_page_sentence(analysis) -> str:
    """The first page's sentence on the aids, read from the rendered HTML ("" when absent)."""
    _, page = _render(analysis)
    found = [p.text() for p in page.find("section", id="summary").find_all("p", "aids")]
    assert len(found) <= 1
    return found[0] if found else ""


def test_the_first_page_says_when_a_removal_fails_the_deciding_requirement(odometer_values):
    folder, with_it, without_it = odometer_values
    assert without_it > 1.2 * with_it
    limit = f"{(with_it * without_it) ** 0.5:.3g} m"            # passes only with the odometer
    analysis = analyse(load_spec(_write(folder, "tight.toml", GNSS_ODOMETER
                                        + _requirement("outage 1 end", limit))))
    assert analysis.verdicts[0].passed
    shown = evaluate(analysis.verdicts[0].requirement, without_it)
    sentence = first_page_sentence(analysis)
    assert sentence.startswith("Without GNSS, DRMS at outage 1 end would be ")   # AID_KINDS order
    assert f", and without the odometer {shown.value_shown} m, against {limit}: without any " \
           "one of them it would fail." in sentence


def test_one_aid_that_turns_the_verdict_is_one_clause(car):
    index = first_page.deciding_index(car.verdicts)
    verdict = car.verdicts[index]
    value = 1.2 * verdict.requirement.limit
    shown = evaluate(verdict.requirement, value)
    entry = {"without": "zupt", "requirements": [{"value": value}] * len(car.verdicts)}
    row = fmt.verdict_row(verdict)
    assert first_page.aid_sentence(verdict, index, [entry]) == (
        f"Without the zero-velocity updates, {row['what']} at {row['at']} would be "
        f"{shown.value_shown} {shown.unit} against {row['limit']}: it would fail.")
    kept = {"without": "zupt", "requirements": [{"value": verdict.value}] * len(car.verdicts)}
    assert first_page.aid_sentence(verdict, index, [kept]) == ""


def test_no_sentence_when_the_deciding_requirement_keeps_its_verdict(odometer_values):
    folder, with_it, without_it = odometer_values
    limit = f"{(with_it * without_it) ** 0.5:.3g} m"
    tightest = _requirement("0 s", "4.3 m")     # the alignment's 4.24 m, whatever the aids
    analysis = analyse(load_spec(_write(folder, "decided-early.toml", GNSS_ODOMETER
                                        + _requirement("outage 1 end", limit) + tightest)))
    assert all(v.passed for v in analysis.verdicts)
    assert min(analysis.verdicts, key=lambda v: v.margin).requirement.at == 0.0
    (without,) = [e for e in analysis.results["aid_value"] if e["without"] == "odometer"]
    assert [r["pass"] for r in without["requirements"]] == [False, True]
    assert first_page_sentence(analysis) == ""


def test_compare_takes_a_spec_with_odometer_and_nhc(tmp_path):
    text = (ROAD + GNSS + 'lever_arm = ["1 m", "0 m", "-1 m"]\n' + ODOMETER
            + 'scale_factor = "0.5 %"\n' + NHC + _outage("60 s", "30 s")
            + _requirement("outage 1 end", "50 m"))
    path = _write(tmp_path, "car.toml", text)
    candidates = analyse_candidates(load_spec(path), ["tactical-stim300"])
    assert [c.analysis.spec.imu.mechanisation for c in candidates] == ["strapdown"] * 2
    assert all("aid_value" not in c.analysis.results for c in candidates)
    files = comparison.render(candidates, report_render.Templates(), STAMP,
                              "budget compare car.toml --imu tactical-stim300", with_pdf=False)
    rows = {cells(r)[0]: cells(r)
            for r in parse(files["index.html"].decode()).find("table", "allowable")
            .find_all("tr", "allowable-row")}
    assert rows["odometer.noise"][1] == "0.05 m/s"
    assert rows["odometer.scale_factor"][1] == "0.5 %" and rows["nhc.noise"][1] == "0.1 m/s"
    target = tmp_path / "compared"
    assert main(["compare", str(path), "--imu", "industrial", "--no-pdf", "-o", str(target)]) == 0
    assert (target / "index.html").is_file()


def test_a_spec_with_one_aid_has_no_aid_table():
    analysis = analyse(load_spec(SPECS / "uav-gnss-outage-60s.toml"))
    assert "aid_value" not in analysis.results
    _, page = _render(analysis)
    assert not page.find("section", id="aiding").find_all("table", "aid-value")
    assert first_page_sentence(analysis) == ""
