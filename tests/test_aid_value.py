"""What each aid buys: the analysis run again without each aid kind, exactly.

Each entry of results.json "aid_value" is held against an analysis of the same spec written
without that aid (the spec's own aids less one), and a removal that leaves a spec the tool
refuses is reported in its row instead of failing the spec.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import replace
from pathlib import Path

import pytest

from budget.commands.run import summary
from budget.engine import analysis as engine
from budget.errors import SpecError
from budget.spec.loader import load_spec, parse_spec

CAR = "specs/car-urban-canyon.toml"


@pytest.fixture(scope="module")
def car():
    spec = load_spec(CAR)
    return spec, engine.analyse(spec)


def test_each_row_is_the_spec_written_without_that_aid(car):
    """The odometer and NHC rows against the spec file with that table taken out of the TOML
    (not through ``Aiding.without``); the GNSS row, which no TOML can write while the outages
    remove GNSS, against ``Aiding.without``, and it must cost the most."""
    spec, analysis = car
    entries = {e["without"]: e for e in analysis.results["aid_value"]}
    assert list(entries) == list(spec.aiding.kinds) == ["gnss", "odometer", "nhc"]
    document = tomllib.loads(Path(CAR).read_text(encoding="utf-8"))
    for kind in ("odometer", "nhc"):
        written = copy.deepcopy(document)
        del written["aiding"][kind]
        alone = engine.analyse(parse_spec(written, CAR), aid_values=False)
        _assert_row(entries[kind], alone)
    alone = engine.analyse(replace(spec, aiding=spec.aiding.without("gnss")), aid_values=False)
    _assert_row(entries["gnss"], alone)
    assert all(r["value"] > v.value for r, v in zip(entries["gnss"]["requirements"], analysis.verdicts))


def _assert_row(entry: dict, alone) -> None:
    """An aid_value entry holds the requirement values, verdicts and outage ends of ``alone``."""
    assert entry["error"] is None
    assert [r["value"] for r in entry["requirements"]] == [v.value for v in alone.verdicts]
    assert [r["pass"] for r in entry["requirements"]] == [v.passed for v in alone.verdicts]
    assert [o["drms_m"]["end"] for o in entry["outages"]] == \
        [o["drms_m"]["end"] for o in alone.results["outages"]]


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
