"""Every example's results.json, HTML and SVG figures hold against their recording, on any CPU.

``tests/golden/outputs.py`` records the reports and says how they are compared: structure and
text exactly, numbers to 1e-9 relative (or one unit of a printed number's last digit), because
another CPU or BLAS kernel moves the last digits of a sum. The tests below show that the
comparison tolerates what another kernel changes and catches what a change of the output is;
and, apart from it, that two runs on one machine write the same bytes.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).with_name("golden")))
import outputs  # noqa: E402

SPECS = {spec.stem: spec for spec in outputs.example_specs()}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """Each example's report written once by this code, its compared files as text (lazily)."""
    scratch, texts = tmp_path_factory.mktemp("reports"), {}

    def texts_of(stem: str) -> dict[str, str]:
        if stem not in texts:
            texts[stem] = outputs.report_texts(SPECS[stem], scratch)
        return texts[stem]
    return texts_of


def test_every_example_is_recorded():
    assert sorted(p.name for p in outputs.RECORDED.glob("*.json.gz")) == \
        sorted(outputs.recording(spec).name for spec in SPECS.values())


@pytest.mark.parametrize("stem", sorted(SPECS))
def test_report_holds_against_its_recording(stem, written):
    recorded, texts = outputs.read_recording(SPECS[stem]), written(stem)
    assert sorted(texts) == sorted(recorded), "the set of report files changed"
    found = [line for name in recorded for line in outputs.differences(name, recorded[name], texts[name])]
    assert not found, f"{stem}: the report departs from its recording:\n" + "\n".join(found)


@pytest.mark.parametrize("stem", ["stationary-4h", "uav-selection-aided"])
def test_two_runs_on_one_machine_write_the_same_bytes(stem, written, tmp_path):
    """The promise of byte-identity: same machine, same versions (the README says so)."""
    again = outputs.report_texts(SPECS[stem], tmp_path)
    assert again == written(stem)


def test_another_blas_kernel_moves_the_digits_and_the_comparison_holds(tmp_path):
    """OpenBLAS's Sandybridge kernels sum in another order than the ones chosen for a current
    CPU: the written bytes of the 4 h stationary mission differ (its x and y sources are equal
    but for rounding, and their order used to flip), and the comparison still holds."""
    spec = SPECS["stationary-4h"]
    environment = {**os.environ, "OPENBLAS_CORETYPE": "Sandybridge"}
    folder = tmp_path / spec.stem
    subprocess.run([sys.executable, "-m", "budget", "report", str(spec), "-o", str(folder), "--no-pdf"],
                   cwd=outputs.ROOT, check=True, capture_output=True, env=environment)
    recorded = outputs.read_recording(spec)
    for name, text in recorded.items():
        other = outputs.TIMESTAMP.sub("Generated <time>", (folder / name).read_text("utf-8"))
        assert outputs.differences(name, text, other) == [], name


def _scaled(value, factor: float):
    """Every float of a JSON document multiplied by ``factor``."""
    if isinstance(value, dict):
        return {key: _scaled(item, factor) for key, item in value.items()}
    if isinstance(value, list):
        return [_scaled(item, factor) for item in value]
    return value * factor if isinstance(value, float) else value


@pytest.mark.parametrize("stem", sorted(SPECS))
def test_results_moved_by_rounding_hold_and_moved_by_a_change_do_not(stem):
    recorded = outputs.read_recording(SPECS[stem])["results.json"]
    document = json.loads(recorded)
    near = json.dumps(_scaled(document, 1.0 + 1e-13))
    far = json.dumps(_scaled(document, 1.0 + 1e-7))
    assert outputs.differences("results.json", recorded, near) == []
    assert outputs.differences("results.json", recorded, far) != []


def test_one_changed_number_or_word_of_results_is_caught():
    recorded = outputs.read_recording(SPECS["transport-nav-grade"])["results.json"]
    document = json.loads(recorded)
    document["sigma"]["drms_m"][100] *= 1.0 + 1e-7
    assert outputs.differences("results.json", recorded, json.dumps(document))
    document = json.loads(recorded)
    document["budgets"][0]["sources"][0]["rank"] += 1
    assert outputs.differences("results.json", recorded, json.dumps(document))
    document = json.loads(recorded)
    document["requirements"][0]["pass"] = not document["requirements"][0]["pass"]
    assert outputs.differences("results.json", recorded, json.dumps(document))


def test_a_near_zero_residue_is_judged_against_its_family():
    """A covariance zero by symmetry may come out as +-1e-13 of the largest of its kind."""
    recorded = {"budgets": [{"total": {"north_east_cov_m2": 2.0e-14, "north_var_m2": 400.0}},
                            {"total": {"north_east_cov_m2": 100.0, "north_var_m2": 900.0}}]}
    moved = json.loads(json.dumps(recorded))
    moved["budgets"][0]["total"]["north_east_cov_m2"] = -3.0e-14
    assert outputs.json_differences(recorded, moved) == []
    moved["budgets"][0]["total"]["north_east_cov_m2"] = 1.0e-8
    assert outputs.json_differences(recorded, moved) != []


def test_figures_hold_a_last_digit_flip_and_catch_a_real_change():
    recorded = outputs.read_recording(SPECS["transport-nav-grade"])["figures/horizontal.svg"]
    coordinate = re.compile(r"(?<=[ \"])(\d+\.\d{6})(?=[ \"])")
    assert len(coordinate.findall(recorded)) > 100
    flipped = coordinate.sub(lambda m: f"{float(m.group()) + 1e-6:.6f}", recorded)
    assert outputs.differences("horizontal.svg", recorded, flipped) == []
    moved = coordinate.sub(lambda m: f"{float(m.group()) * (1 + 1e-4):.6f}", recorded)
    assert outputs.differences("horizontal.svg", recorded, moved) != []
    ids = outputs.GENERATED_ID.findall(recorded)
    assert ids, "the figure has generated clip-path ids"
    renamed = recorded.replace(ids[0], "p0123456789")
    assert outputs.differences("horizontal.svg", recorded, renamed) == []
    assert outputs.differences("horizontal.svg", recorded, recorded.replace("time", "tine", 1)) != []


def test_page_catches_a_changed_figure_in_a_table():
    """A figure printed with decimals may move by one unit of its last digit (rounding on
    another CPU), not by three; a printed integer (658 m, a count) may not move at all."""
    recorded = outputs.read_recording(SPECS["transport-nav-grade"])["index.html"]
    for pattern, moves in ((r'<td class="num sigma">(\d+\.\d+) ', ((1, True), (3, False))),
                           (r'<td class="num sigma">(\d+) ', ((1, False),))):
        value = re.search(pattern, recorded)
        assert value, f"the budget table prints an equivalent sigma like {pattern}"
        printed = value.group(1)
        step = outputs.last_digit(printed)
        decimals = len(printed.partition(".")[2])
        for units, holds in moves:
            other = f"{float(printed) + units * step:.{decimals}f}"
            changed = recorded.replace(value.group(0), value.group(0).replace(printed, other), 1)
            assert (outputs.differences("index.html", recorded, changed) == []) is holds, other
