"""What each aid buys: the analysis run again without each aid kind, exactly.

Each entry of results.json "aid_value" is held against an analysis of the same spec written
without that aid (the spec's own aids less one), and a removal that leaves a spec the tool
refuses is reported in its row instead of failing the spec.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from budget.commands.run import summary
from budget.engine import analysis as engine
from budget.errors import SpecError
from budget.spec.loader import load_spec

CAR = "specs/car-urban-canyon.toml"


@pytest.fixture(scope="module")
def car():
    spec = load_spec(CAR)
    return spec, engine.analyse(spec)


def test_each_row_is_the_spec_analysed_without_that_aid(car):
    spec, analysis = car
    entries = analysis.results["aid_value"]
    assert [e["without"] for e in entries] == list(spec.aiding.kinds) == ["gnss", "odometer", "nhc"]
    for entry in entries:
        alone = engine.analyse(replace(spec, aiding=spec.aiding.without(entry["without"])))
        assert entry["error"] is None
        assert [r["value"] for r in entry["requirements"]] == [v.value for v in alone.verdicts]
        assert [r["pass"] for r in entry["requirements"]] == [v.passed for v in alone.verdicts]
        assert [o["drms_m"]["end"] for o in entry["outages"]] == \
            [o["drms_m"]["end"] for o in alone.results["outages"]]
    gnss = entries[0]
    assert all(r["value"] > v.value for r, v in zip(gnss["requirements"], analysis.verdicts))


def test_a_removal_the_tool_refuses_is_said_in_its_row(monkeypatch):
    """Without GNSS a long free vertical channel may be refused; the spec itself is not."""
    spec = load_spec(CAR)
    refuse = engine.check_free_vertical

    def refusing(spec_, model, span=None):
        if not spec_.aiding.gnss:
            raise SpecError(spec_.path, "vertical.mode", "a free vertical channel overflows")
        return refuse(spec_, model, span)

    monkeypatch.setenv("BUDGET_WORKERS", "1")
    monkeypatch.setattr(engine, "check_free_vertical", refusing)
    analysis = engine.analyse(spec)
    gnss, *others = analysis.results["aid_value"]
    assert gnss["error"].endswith("vertical.mode: a free vertical channel overflows")
    assert gnss["requirements"] == [] and all(e["error"] is None for e in others)
    assert "gnss        not analysed: " in summary(analysis)
