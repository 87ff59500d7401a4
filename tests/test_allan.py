"""``budget allan``: the fit of a static record's Allan deviation against records of known terms.

The records are synthesised here from the terms' own definitions (two-sided densities): white
rate noise N has sample variance N² rate; a random walk K has increments of variance K² / rate;
flicker noise B has the two-sided PSD B² / (2 pi |f|), whose Allan variance (IEEE Std 952
annex C) is the floor (2 ln 2 / pi) B²; a first-order Gauss-Markov process (sigma, tau) is the
exact discrete recursion. The Allan deviation of a Gauss-Markov process peaks at 0.6174 sigma
at 1.893 tau (domain notes), a fact independent of the fit.
"""

import json
import math

import numpy as np
import pytest

from budget.characterise.allan import SELECTION_MARGIN, allan_curve, fit_curve
from budget.cli import main
from budget.spec.loader import load_spec, parse_imu_file

DEG_PER_H = math.pi / 180 / 3600          # rad/s
ARW_UNIT = math.pi / 180 / 60             # 1 deg/sqrt(h) in rad/sqrt(s)
MG = 9.80665e-3                           # m/s²


def white(rng, n, rate, density):
    return rng.standard_normal(n) * density * math.sqrt(rate)


def walk(rng, n, rate, density):
    return np.cumsum(rng.standard_normal(n)) * density / math.sqrt(rate)


def flicker(rng, n, rate, b):
    frequency = np.fft.rfftfreq(n, 1.0 / rate)
    amplitude = np.zeros_like(frequency)
    amplitude[1:] = np.sqrt(b**2 / (2 * math.pi * frequency[1:]) * rate * n)
    spectrum = amplitude * (rng.standard_normal(len(frequency))
                            + 1j * rng.standard_normal(len(frequency))) / math.sqrt(2)
    if n % 2 == 0:
        spectrum[-1] = amplitude[-1] * rng.standard_normal()
    return np.fft.irfft(spectrum, n)


def gauss_markov(rng, n, rate, sigma, tau):
    phi = math.exp(-1.0 / (rate * tau))
    drive = rng.standard_normal(n) * sigma * math.sqrt(1 - phi**2)
    drive[0] = rng.standard_normal() * sigma
    from scipy.signal import lfilter

    return lfilter([1.0], [1.0, -phi], drive)


def _gm_avar(taus, sigma, tau):
    """Allan variance of a first-order Gauss-Markov process, IEEE Std 952 eq. C.9."""
    x = np.asarray(taus, dtype=float) / tau
    return sigma**2 / x**2 * (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x))


def _run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# --- the fit against records of known terms ----------------------------------------------------

def test_white_noise_alone_is_recovered_within_5_percent_and_nothing_is_invented():
    rate, n = 50.0, 10_000                      # 200 s
    rng = np.random.default_rng(11)
    for density in (1e-4, 3e-6, 0.02):
        fit = fit_curve(allan_curve(white(rng, n, rate, density), rate))
        assert fit.values["white"] == pytest.approx(density, rel=0.05)
        assert fit.values["bias_instability"] is None
        assert fit.values["random_walk"] is None
        assert fit.markov_sigma is None
    constant = fit_curve(allan_curve(np.full(n, 7.29e-5), rate))   # Earth rate, no noise at all
    assert all(value is None for value in constant.values.values())


def test_three_terms_are_recovered_within_the_uncertainty_the_fit_reports():
    # white crosses the flicker floor near 60 s, the random walk crosses it near 10 min
    rate, n = 10.0, 72_000 * 2                  # 4 h
    truth = {"white": 1e-4, "bias_instability": 2e-5, "random_walk": 1.5e-6}
    pulls = {term: [] for term in truth}
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        record = (white(rng, n, rate, truth["white"]) + flicker(rng, n, rate, truth["bias_instability"])
                  + walk(rng, n, rate, truth["random_walk"]))
        fit = fit_curve(allan_curve(record, rate))
        assert fit.values["white"] == pytest.approx(truth["white"], rel=0.05)
        for term, value in truth.items():
            got = fit.values[term]
            if got is not None:
                pulls[term].append((got - value) / (fit.uncertainties[term] * got))
    for term, values in pulls.items():
        values = np.array(values)
        assert len(values) >= 10, term          # resolved on (nearly) every record
        assert np.all(np.abs(values) < 4.0), (term, values)
        # the reported 1 sigma is the spread of the errors: neither too small nor too large
        assert 0.4 < np.sqrt(np.mean(values**2)) < 1.5, (term, values)


def test_a_gauss_markov_record_peaks_where_the_domain_notes_say():
    sigma, tau, rate = 1e-4, 20.0, 10.0
    n = int(4 * 3600 * rate)
    curve = allan_curve(gauss_markov(np.random.default_rng(5), n, rate, sigma, tau), rate)
    peak = int(np.argmax(curve.adev))
    # octave points: the peak (1.893 tau = 38 s) falls between 25.6 s and 51.2 s
    assert 25.0 < curve.taus[peak] < 52.0
    # the analytic GM Allan variance at the octave points (IEEE 952 C.9)
    near = (curve.taus > 1.0) & (curve.taus < 400.0)
    assert np.allclose(curve.adev[near], np.sqrt(_gm_avar(curve.taus[near], sigma, tau)),
                       rtol=4 * curve.relative_error[near].max() + 0.02)
    x = np.geomspace(0.5, 5.0, 100001)
    fine = _gm_avar(x, sigma, 1.0)
    assert np.sqrt(fine.max()) == pytest.approx(0.6174 * sigma, rel=1e-3)
    assert x[np.argmax(fine)] == pytest.approx(1.893, rel=1e-3)


def test_the_fitted_curve_minimum_sets_the_markov_tau():
    rate, n = 20.0, 72_000
    rng = np.random.default_rng(7)
    record = white(rng, n, rate, 1e-4) + flicker(rng, n, rate, 2e-5) + walk(rng, n, rate, 6e-6)
    fit = fit_curve(allan_curve(record, rate))
    N, K = fit.values["white"], fit.values["random_walk"]
    grid = np.geomspace(fit.curve.taus[0], fit.curve.taus[-1], 20001)
    minimum = grid[np.argmin(fit.model_adev(grid))]     # numerically, against sqrt(3) N / K
    assert fit.minimum_tau == pytest.approx(minimum, rel=1e-3)
    assert fit.markov_tau == pytest.approx(minimum / 1.89, rel=1e-3)
    assert fit.markov_sigma == pytest.approx(1.076 * fit.values["bias_instability"])
    assert fit.tau_basis == "fit" and K > 0 and N > 0
    assert fit_curve(fit.curve, tau=600.0).markov_tau == 600.0


# --- a Gauss-Markov process is identified, not read as a floor ---------------------------------

def test_the_gauss_markov_shape_matches_its_closed_form_in_exact_arithmetic():
    from decimal import Decimal, getcontext

    from budget.characterise.allan import markov_shape

    getcontext().prec = 50
    ratios = np.geomspace(1e-5, 1e3, 97)
    exact = []
    for x in ratios:
        d = Decimal(float(x))
        exact.append(float((2 * d - 3 + 4 * (-d).exp() - (-2 * d).exp()) / d**2))
    assert np.allclose(markov_shape(ratios * 30.0, 30.0), exact, rtol=1e-9, atol=0)
    # its limits: a random walk K² = 2 sigma² / tau below tau, white noise N² = 2 sigma² tau above
    assert markov_shape(1e-3, 1.0) == pytest.approx(2e-3 / 3, rel=1e-3)
    assert markov_shape(1e4, 1.0) == pytest.approx(2e-4, rel=1e-3)


def _gm_record(seed, rate, hours, tau, sigma=1e-4, density=1e-4):
    rng = np.random.default_rng(seed)
    n = int(hours * 3600 * rate)
    return white(rng, n, rate, density) + gauss_markov(rng, n, rate, sigma, tau)


@pytest.mark.parametrize("rate, hours, tau", [(10.0, 2.0, 20.0), (1.0, 24.0, 300.0)])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_gauss_markov_record_gives_its_sigma_and_tau_back(rate, hours, tau, seed):
    sigma, density = 1e-4, 1e-4
    fit = fit_curve(allan_curve(_gm_record(seed, rate, hours, tau, sigma, density), rate))
    assert fit.model == "gauss-markov" and fit.tau_basis == "Gauss-Markov fit"
    assert fit.values["white"] == pytest.approx(density, rel=0.05)
    sigma_error = abs(fit.markov_sigma - sigma) / (fit.uncertainties["bias_instability"]
                                                   * fit.markov_sigma)
    tau_error = abs(fit.markov_tau - tau) / (fit.markov_tau_uncertainty * fit.markov_tau)
    assert sigma_error < 3.0 and tau_error < 3.0, (sigma_error, tau_error)
    assert fit.uncertainties["bias_instability"] < 0.2 and fit.markov_tau_uncertainty < 0.33
    # B is the floor-equivalent of the fitted sigma, so that sigma = 1.076 B still reads true
    assert fit.values["bias_instability"] == pytest.approx(fit.markov_sigma / 1.076)


def test_the_reported_gauss_markov_uncertainties_are_the_spread_of_the_errors():
    # 40 records of 1 h (180 correlation times): the normalised errors have an RMS of one
    sigma, tau, rate = 1e-4, 20.0, 10.0
    pulls = {"sigma": [], "tau": []}
    for seed in range(40):
        fit = fit_curve(allan_curve(_gm_record(700 + seed, rate, 1.0, tau, sigma), rate))
        assert fit.model == "gauss-markov", seed
        assert fit.values["white"] == pytest.approx(1e-4, rel=0.05)
        pulls["sigma"].append((fit.markov_sigma - sigma)
                              / (fit.uncertainties["bias_instability"] * fit.markov_sigma))
        pulls["tau"].append((fit.markov_tau - tau) / (fit.markov_tau_uncertainty * fit.markov_tau))
    for name, values in pulls.items():
        values = np.array(values)
        assert 0.5 < np.sqrt(np.mean(values**2)) < 2.0, (name, values)
        assert abs(values.mean()) < 3.0 / math.sqrt(len(values)), (name, values)    # unbiased


@pytest.mark.parametrize("case", ["white+flicker+walk 4 h", "white+flicker 24 h at 1 Hz",
                                  "white+walk", "white+flicker 6 h"])
def test_records_without_a_gauss_markov_process_keep_the_three_term_model(case):
    for seed in range(4):
        rng = np.random.default_rng(900 + seed)
        if case == "white+flicker+walk 4 h":
            rate, n = 10.0, 144_000
            record = (white(rng, n, rate, 1e-4) + flicker(rng, n, rate, 2e-5)
                      + walk(rng, n, rate, 1.5e-6))
        elif case == "white+flicker 24 h at 1 Hz":
            rate, n = 1.0, 86_400
            record = white(rng, n, rate, 1e-4) + flicker(rng, n, rate, 2e-5)
        elif case == "white+walk":
            rate, n = 10.0, 72_000
            record = white(rng, n, rate, 1e-4) + walk(rng, n, rate, 1e-6)
        else:
            rate, n = 10.0, 216_000
            record = white(rng, n, rate, 1e-4) + flicker(rng, n, rate, 2e-5)
        fit = fit_curve(allan_curve(record, rate))
        assert fit.model == "flicker", (case, seed, fit.evidence)
        assert fit.tau_basis != "Gauss-Markov fit" and fit.markov_tau_uncertainty is None


def test_a_given_tau_fits_the_gauss_markov_sigma_at_that_tau():
    sigma, tau, rate = 1e-4, 20.0, 10.0
    curve = allan_curve(_gm_record(4, rate, 2.0, tau, sigma), rate)
    fit = fit_curve(curve, tau=tau)
    assert fit.model == "gauss-markov" and fit.tau_basis == "given" and fit.markov_tau == tau
    assert fit.markov_tau_uncertainty is None
    assert abs(fit.markov_sigma - sigma) < 3 * fit.uncertainties["bias_instability"] * sigma
    # the fitted curve is the closed form of the fitted terms
    expected = np.sqrt(fit.values["white"] ** 2 / curve.taus + _gm_avar(curve.taus, fit.markov_sigma, tau))
    assert np.allclose(fit.model_adev(curve.taus), expected, rtol=1e-9)


def test_the_written_files_say_which_model_was_read(tmp_path, capsys):
    rate, n = 10.0, 72_000
    rng = np.random.default_rng(12)
    columns = [white(rng, n, rate, 1e-4) + gauss_markov(rng, n, rate, 1e-4, 20.0) for _ in range(2)]
    columns.append(white(rng, n, rate, 1e-4) + flicker(rng, n, rate, 2e-5))
    np.save(tmp_path / "gm.npy", np.degrees(np.column_stack(columns)))
    out, fit_path = tmp_path / "imu.toml", tmp_path / "fit.json"
    code, stdout, stderr = _run(capsys, "allan", str(tmp_path / "gm.npy"), "--rate", "10 Hz",
                                "--sensor", "gyro", "--unit", "deg/s", "-o", str(out),
                                "--json", str(fit_path), "--plot", str(tmp_path / "a.svg"))
    assert code == 0, stderr
    document = json.loads(fit_path.read_text())
    assert [document["axes"][a]["model"] for a in "xyz"] == ["gauss-markov"] * 2 + ["flicker"]
    text = out.read_text()
    assert "x gauss-markov, y gauss-markov, z flicker" in text
    assert "model gauss-markov on x, y" in text and "model flicker on z" in text
    assert "Gauss-Markov fit" in stdout
    fitted = parse_imu_file(out)
    for i, axis in enumerate("xyz"):
        entry = document["axes"][axis]
        assert fitted.gyro.markov.sigma[i] == pytest.approx(entry["markov"]["sigma"], rel=1e-3)
        assert fitted.gyro.markov.tau[i] == pytest.approx(entry["markov"]["tau"], rel=1e-3)
    for axis in "xy":
        entry = document["axes"][axis]
        assert entry["markov"]["tau"] == pytest.approx(20.0, rel=3 * entry["markov_tau_uncertainty"])
        assert entry["markov_tau_basis"] == "Gauss-Markov fit" and entry["aic_difference"] > SELECTION_MARGIN
    assert (tmp_path / "a.svg").read_bytes().startswith(b"<?xml")


def test_the_figure_draws_the_fitted_gauss_markov_curve():
    from budget.report import figures

    class Panel:
        def __init__(self):
            self.lines = {}

        def plot(self, x, y, *args, label=None, **kwargs):
            self.lines[label] = (np.asarray(x, dtype=float), np.asarray(y, dtype=float))

    entry = {"white": 1e-4, "random_walk": 1e-7, "markov": {"sigma": 2e-4, "tau": 30.0}}
    panel = Panel()
    figures._draw_markov(panel, entry, [0.1, 1000.0], 1.0)
    taus, fit = panel.lines["fit"]
    expected = np.sqrt(1e-8 / taus + _gm_avar(taus, 2e-4, 30.0) + 1e-14 * taus / 3)
    assert taus[0] == pytest.approx(0.1) and taus[-1] == pytest.approx(1000.0)
    assert np.allclose(fit, expected, rtol=1e-9)
    peak_tau, peak = panel.lines[None]
    assert peak_tau[0] == pytest.approx(1.893 * 30.0, rel=2e-3)
    assert peak[0] == pytest.approx(0.6174 * 2e-4, rel=1e-3)


# --- a preset's own figures come back -----------------------------------------------------------

STIM_RATE, STIM_HOURS = 10.0, 6


@pytest.fixture(scope="module")
def stim300_records(tmp_path_factory):
    """6 h records (10 Hz) made from the tactical-stim300 preset's figures: white noise of its
    ARW / VRW and flicker of B = sigma / 1.076 (the catalogue's stated mapping)."""
    folder = tmp_path_factory.mktemp("allan")
    preset = parse_imu_file("tactical-stim300")
    n = int(STIM_HOURS * 3600 * STIM_RATE)
    rng = np.random.default_rng(2024)
    paths = {}
    for sensor, errors, scale, unit in (("gyro", preset.gyro, math.pi / 180, "deg/s"),
                                        ("accel", preset.accel, MG, "mg")):
        columns = [white(rng, n, STIM_RATE, errors.white[i])
                   + flicker(rng, n, STIM_RATE, errors.markov.sigma[i] / 1.076)
                   for i in range(3)]
        data = np.column_stack(columns) / scale
        data[:, 2] += 1000.0 if sensor == "accel" else 0.0    # gravity on z: the mean is ignored
        path = folder / f"{sensor}.npy"
        np.save(path, data)
        paths[sensor] = (path, unit)
    return folder, preset, paths


@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_a_record_of_a_presets_figures_gives_them_back(stim300_records, sensor, capsys):
    folder, preset, paths = stim300_records
    path, unit = paths[sensor]
    out = folder / f"{sensor}.toml"
    fit_path = folder / f"{sensor}-fit.json"
    code, stdout, stderr = _run(capsys, "allan", str(path), "--rate", "10Hz", "--sensor", sensor,
                                "--unit", unit, "-o", str(out), "--json", str(fit_path),
                                "--tau", "1 h")
    assert code == 0, stderr
    fitted = parse_imu_file(out)
    document = json.loads(fit_path.read_text())
    ours, theirs = getattr(fitted, sensor), getattr(preset, sensor)
    assert ours.bias is None                    # a record's mean is not a turn-on bias
    assert ours.white == pytest.approx(theirs.white, rel=0.05)
    for i, axis in enumerate("xyz"):
        # within three of the 1-sigma uncertainties the fit reports (relative to its value)
        spread = document["axes"][axis]["markov_uncertainty"] * ours.markov.sigma[i]
        assert abs(ours.markov.sigma[i] - theirs.markov.sigma[i]) < 3 * spread
    assert ours.markov.tau == theirs.markov.tau == (3600.0,) * 3
    assert "sigma = 1.076 B" in out.read_text()
    assert path.name in out.read_text()


def test_the_written_imu_file_is_a_preset_of_a_spec(stim300_records, capsys, tmp_path):
    folder, _, paths = stim300_records
    path, unit = paths["gyro"]
    (tmp_path / "imus").mkdir()
    out = tmp_path / "imus" / "fitted.toml"
    fit_path = tmp_path / "fit.json"
    code, _, stderr = _run(capsys, "allan", str(path), "--rate", "10 Hz", "--sensor", "gyro",
                           "--unit", unit, "-o", str(out), "--json", str(fit_path))
    assert code == 0, stderr
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text('[mission]\nduration = "10 min"\nstart = { latitude = "45 deg" }\n'
                         '[imu]\npreset = "imus/fitted.toml"\n[imu.accel]\nbias = "1 mg"\n')
    spec = load_spec(spec_path)
    document = json.loads(fit_path.read_text())
    for i, axis in enumerate("xyz"):
        entry = document["axes"][axis]
        assert spec.imu.gyro.white[i] == pytest.approx(entry["white"], rel=1e-3)
        assert spec.imu.gyro.markov.sigma[i] == pytest.approx(entry["markov"]["sigma"], rel=1e-3)
        assert spec.imu.gyro.markov.tau[i] == pytest.approx(entry["markov"]["tau"], rel=1e-3)
        assert entry["markov"]["sigma"] == pytest.approx(1.076 * entry["bias_instability"])
        assert entry["duration_s"] == pytest.approx(STIM_HOURS * 3600.0)
    assert spec.imu.accel.bias == (1 * MG,) * 3     # the spec's own keys still win
    assert spec.imu.preset == "imus/fitted.toml"


# --- the figure ---------------------------------------------------------------------------------

def test_the_allan_figure_is_deterministic_svg(capsys, tmp_path):
    rng = np.random.default_rng(3)
    data = np.column_stack([white(rng, 20_000, 100.0, 1e-3) for _ in range(3)])
    np.save(tmp_path / "r.npy", data)
    args = ["allan", str(tmp_path / "r.npy"), "--rate", "100 Hz", "--sensor", "gyro",
            "--unit", "rad/s", "--plot"]
    assert _run(capsys, *args, str(tmp_path / "a.svg"))[0] == 0
    assert _run(capsys, *args, str(tmp_path / "b.svg"))[0] == 0
    first = (tmp_path / "a.svg").read_bytes()
    assert first.startswith(b"<?xml") and b"<svg" in first
    assert first == (tmp_path / "b.svg").read_bytes()


# --- bad input: exit 2, one line, nothing written -----------------------------------------------

def _csv(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(str(c) for c in row) for row in rows) + "\n")
    return path


@pytest.fixture()
def good_rows():
    rng = np.random.default_rng(0)
    return [(i / 10, *rng.standard_normal(3)) for i in range(1100)]        # 110 s at 10 Hz


BAD = [
    ("wrong columns", "t,x,y", None, "10 Hz", "deg/s", 'expected columns "x,y,z"'),
    ("rate not a frequency", "t,x,y,z", None, "10 deg/s", "deg/s", "expected a frequency"),
    ("unit of the wrong kind", "t,x,y,z", None, "10 Hz", "mg", "needs an angular rate"),
    ("non-numeric cell", "t,x,y,z", (5, "abc"), "10 Hz", "deg/s", '"abc" is not a number'),
    ("too short", "t,x,y,z", "short", "10 Hz", "deg/s", "expected at least 100 s"),
    ("t off the rate", "t,x,y,z", None, "10.5 Hz", "deg/s", "column t"),
    ("a row too short", "t,x,y,z", (7, None), "10 Hz", "deg/s", "line 9: 3 cells; expected 4"),
]


@pytest.mark.parametrize("case, header, damage, rate, unit, message", BAD,
                         ids=[case[0] for case in BAD])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, good_rows, case, header, damage,
                                         rate, unit, message):
    rows = [list(r) for r in good_rows]
    if header == "t,x,y":
        rows = [r[:3] for r in rows]
    if damage == "short":
        rows = rows[:900]
    elif damage is not None:
        index, cell = damage
        rows[index] = rows[index][:3] if cell is None else rows[index][:2] + [cell] + rows[index][3:]
    data = _csv(tmp_path / "r.csv", header, rows)
    out = tmp_path / "imu.toml"
    code, stdout, stderr = _run(capsys, "allan", str(data), "--rate", rate, "--sensor", "gyro",
                                "--unit", unit, "-o", str(out), "--json", str(tmp_path / "f.json"))
    assert code == 2
    assert stderr.count("\n") == 1 and message in stderr, stderr
    assert not out.exists() and not (tmp_path / "f.json").exists()


def test_a_good_csv_with_a_time_column_is_accepted(tmp_path, capsys, good_rows):
    data = _csv(tmp_path / "r.csv", "t,x,y,z", good_rows)
    code, stdout, _ = _run(capsys, "allan", str(data), "--rate", "10Hz", "--sensor", "accel",
                           "--unit", "m/s^2")
    assert code == 0 and "1100 samples" in stdout


def test_an_npy_of_the_wrong_shape_is_refused(tmp_path, capsys):
    np.save(tmp_path / "r.npy", np.zeros((5000, 2)))
    code, _, stderr = _run(capsys, "allan", str(tmp_path / "r.npy"), "--rate", "10 Hz",
                           "--sensor", "gyro", "--unit", "deg/s")
    assert code == 2 and "expected (N, 3)" in stderr and stderr.count("\n") == 1


# --- the spec side: acceleration random walk and preset paths -----------------------------------

SPEC = '[mission]\nduration = "10 min"\nstart = { latitude = "45 deg" }\n[imu]\n'


def test_acceleration_random_walk_is_a_spec_term(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SPEC + '[imu.accel]\nrandom_walk = "0.09 mg/sqrt(h)"\n')
    assert load_spec(path).imu.accel.random_walk == pytest.approx((0.09 * MG / 60,) * 3)


@pytest.mark.parametrize("body, message", [
    ('[imu.accel]\nrandom_walk = "20 ug/sqrt(Hz)"\n', "expected an acceleration random walk"),
    ('preset = "missing.toml"\n', "no such IMU file"),
    ('preset = "navigaton"\n', 'did you mean "navigation"'),
])
def test_spec_imu_errors_are_one_line(tmp_path, capsys, body, message):
    path = tmp_path / "s.toml"
    path.write_text(SPEC + body)
    code, _, stderr = _run(capsys, "run", str(path))
    assert code == 2 and message in stderr and stderr.count("\n") == 1, stderr


# --- the report draws the fit behind a preset ---------------------------------------------------

def test_a_report_of_a_spec_built_from_a_fit_shows_its_allan_deviation(tmp_path, capsys):
    rng = np.random.default_rng(9)
    record = tmp_path / "unit<i>.npy"                   # a name that must be escaped in HTML
    np.save(record, np.column_stack([white(rng, 20_000, 100.0, 1e-3) for _ in range(3)]))
    (tmp_path / "imus").mkdir()
    code, _, stderr = _run(capsys, "allan", str(record), "--rate", "100 Hz", "--sensor", "gyro",
                           "--unit", "rad/s", "-o", str(tmp_path / "imus" / "unit.toml"),
                           "--json", str(tmp_path / "fit.json"))
    assert code == 0, stderr
    assert 'allan = "../fit.json"' in (tmp_path / "imus" / "unit.toml").read_text()
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC + 'preset = "imus/unit.toml"\n')
    out = tmp_path / "report"
    code, _, stderr = _run(capsys, "report", str(spec), "-o", str(out), "--no-pdf")
    assert code == 0, stderr
    html = (out / "index.html").read_text()
    assert 'id="allan"' in html and 'src="figures/allan-0.svg"' in html
    assert "unit&lt;i&gt;.npy" in html and "unit<i>" not in html
    assert (out / "figures" / "allan-0.svg").read_bytes().startswith(b"<?xml")


def test_a_broken_fit_file_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "fit.json").write_text('{"axes": {"x": {}}, "sensor": "gyro"}')
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC + 'allan = "fit.json"\n[imu.gyro]\narw = "0.1 deg/sqrt(h)"\n')
    code, _, stderr = _run(capsys, "run", str(spec))
    assert code == 2 and "imu.allan" in stderr and "not a fit written by budget allan" in stderr
    assert stderr.count("\n") == 1


def test_csv_chunks_give_the_same_record_and_line_numbers_as_one_read(tmp_path, monkeypatch,
                                                                      good_rows):
    from budget.characterise import record as record_module
    from budget.errors import BudgetError

    path = _csv(tmp_path / "r.csv", "t,x,y,z", good_rows)
    whole = record_module.read_record(path, 10.0, "deg/s", "gyro")
    monkeypatch.setattr(record_module, "CHUNK_ROWS", 97)
    chunked = record_module.read_record(path, 10.0, "deg/s", "gyro")
    for a, b in zip(whole.axes, chunked.axes):
        assert np.array_equal(a, b)
    assert np.allclose(whole.axes[0], np.radians([r[1] for r in good_rows]), rtol=1e-12)
    rows = [list(r) for r in good_rows]
    rows[97 * 3][0] += 0.05                     # the first row of the fourth chunk: line 293
    with open(tmp_path / "r.csv", "a") as handle:
        handle.write("\n\n")                    # trailing blank lines are not rows
    path = _csv(tmp_path / "s.csv", "t,x,y,z", rows)
    with pytest.raises(BudgetError, match=r"line 293, column t: step 0\.15 s"):
        record_module.read_record(path, 10.0, "deg/s", "gyro")
    assert record_module.read_record(tmp_path / "r.csv", 10.0, "deg/s", "gyro").samples == 1100


def test_npy_blocks_give_the_array_and_a_broken_npy_is_refused(tmp_path, monkeypatch, capsys):
    from budget.characterise import record as record_module

    data = np.random.default_rng(4).standard_normal((3001, 3))
    monkeypatch.setattr(record_module, "CHUNK_ROWS", 250)
    for name, array in (("c.npy", data), ("f.npy", np.asfortranarray(data)),
                        ("s.npy", data.astype(">f4"))):
        np.save(tmp_path / name, array)
        read = record_module.read_record(tmp_path / name, 10.0, "rad/s", "gyro")
        assert all(np.array_equal(axis, array[:, i].astype(float)) for i, axis in enumerate(read.axes))
    whole = (tmp_path / "c.npy").read_bytes()
    (tmp_path / "t.npy").write_bytes(whole[: len(whole) - 100])
    np.save(tmp_path / "o.npy", np.array([["a", "b", "c"]] * 2000, dtype=object))
    for name, message in (("t.npy", "stops short"), ("o.npy", "expected numbers")):
        code, _, stderr = _run(capsys, "allan", str(tmp_path / name), "--rate", "10 Hz",
                               "--sensor", "gyro", "--unit", "rad/s")
        assert code == 2 and message in stderr and stderr.count("\n") == 1, stderr
