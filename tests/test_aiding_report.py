"""The report's "Aided navigation and outages" section, the outage figure, and the catalogue's
turn-on biases with compare's warning where a datasheet has none."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import pytest
from test_report_parse import cells, parse

from budget.commands.compare import analyse_candidates, calibrated_bias_warning
from budget.engine.analysis import analyse
from budget.gate import format as fmt
from budget.report import document as report
from budget.report import figures
from budget.report import format as phrases
from budget.report import render as report_render
from budget.spec import catalog
from budget.spec.loader import load_spec, parse_imu_file
from budget.spec.units import DEG_PER_HOUR

SPECS = Path(__file__).resolve().parent.parent / "specs"
STAMP = "Generated 2000-01-01 00:00 UTC by ins-budget test"


@pytest.fixture(scope="module")
def car():
    return analyse(load_spec(SPECS / "car-urban-canyon.toml"))


@pytest.fixture(scope="module")
def uav():
    return analyse(load_spec(SPECS / "uav-gnss-outage-60s.toml"))


def page_of(analysis):
    files = report.render(analysis, report_render.Templates(), STAMP, with_pdf=False)
    return files, parse(files["index.html"].decode("utf-8"))


def test_section_follows_the_growth_and_shows_the_outage_table(car):
    files, page = page_of(car)
    ids = [s.attrs.get("id") for s in page.find_all("section")]
    assert ids[:5] == ["summary", "growth", "aiding", "budgets", "trajectory"]   # evidence order
    assert ids[5] == "appendix" and "inputs" in ids[6:]
    rows = page.find("table", "outages").find_all("tr", "outage-row")
    outages = car.results["outages"]
    assert len(rows) == len(outages) == 3
    for row, outage, length in zip(rows, outages, ("30 s", "1 min", "45 s")):
        number, start, shown, removes, *into, end, top = cells(row)
        assert start == fmt.duration(outage["start_s"]) and shown == length
        assert removes == "GNSS"
        drms = outage["drms_m"]
        assert into == [phrases.length(drms[k]) if k in drms else "–"
                        for k in ("10", "30", "60", "120")]
        assert into[0] != "–" and into[2:] == ["–", "–"]     # not shorter than the outage
        assert end == phrases.length(drms["end"])
    section = page.find("section", id="aiding").text()
    assert "not a what-if" in section and "removing one source would change the gains" in section
    assert "figures/outages.svg" in files


def test_outage_figure_shades_each_outage_and_is_deterministic(car):
    svg = figures.outages(car.results)
    assert svg == figures.outages(car.results)
    ElementTree.fromstring(svg)
    shaded = re.findall(rb"fill: ?#e9a23b", svg)
    assert len(shaded) == 3 + 1                             # three spans and the legend's patch


def test_learnt_sentence_gives_prior_and_posterior_of_the_gyro_bias(uav):
    _, page = page_of(uav)
    sentence = page.find("p", "learnt").text()
    (estimated,) = [e for e in uav.results["aiding"]["estimated"]]
    gyro = {s["name"]: s for s in estimated["states"] if s["name"].startswith("gyro.bias")}
    assert set(gyro) == {"gyro.bias.x", "gyro.bias.y", "gyro.bias.z"}
    for state in gyro.values():
        prior = f"{fmt.significant(state['prior'] / DEG_PER_HOUR)} deg/h"
        posterior = f"{fmt.significant(state['posterior'] / DEG_PER_HOUR)} deg/h"
        assert prior == "1.00 deg/h"                         # the HG1700-class preset
        assert state["posterior"] < state["prior"]
        assert f"{prior} → {posterior}" in sentence
    level = gyro["gyro.bias.x"]["posterior"] / gyro["gyro.bias.x"]["prior"]
    vertical = gyro["gyro.bias.z"]["posterior"] / gyro["gyro.bias.z"]["prior"]
    assert level < vertical             # the level gyros are learnt through the tilts first


def test_a_spec_without_aiding_has_no_such_section(tmp_path):
    spec = tmp_path / "free.toml"
    spec.write_text('[mission]\nduration = "1 min"\nstart = { latitude = "45 deg" }\n'
                    '[imu]\npreset = "tactical"\n[vertical]\nmode = "reference"\n',
                    encoding="utf-8")
    analysis = analyse(load_spec(spec))
    assert "outages" not in analysis.results and "aiding" not in analysis.results
    page = report.context(analysis, STAMP)
    assert page["aiding"] == {}
    assert "figures/outages.svg" not in report.figure_files(analysis.results, page["answer"])


@pytest.mark.parametrize("name", catalog.names())
def test_every_preset_has_a_turn_on_bias_or_says_it_has_none(name):
    document = catalog.load(name)
    sources = document["sources"]
    has_both = all("bias" in document.get(sensor, {}) for sensor in ("gyro", "accel"))
    if has_both:
        assert "gyro.bias" in sources and "accel.bias" in sources
        assert calibrated_bias_warning(parse_imu_file(name)) is None
    else:
        assert sources["turn-on bias"].startswith("none"), name
        assert "calibrated" in calibrated_bias_warning(parse_imu_file(name))


def test_compare_carries_the_warning_into_the_candidates(tmp_path):
    spec = tmp_path / "short.toml"
    spec.write_text('[mission]\nduration = "1 min"\nstart = { latitude = "45 deg" }\n'
                    '[imu]\npreset = "tactical"\n[vertical]\nmode = "reference"\n',
                    encoding="utf-8")
    candidates = analyse_candidates(load_spec(spec), ["industrial"])
    assert not any("turn-on" in w for w in candidates[0].analysis.results["warnings"])
    assert any("assumes its biases are calibrated out" in w
               for w in candidates[1].analysis.results["warnings"])
