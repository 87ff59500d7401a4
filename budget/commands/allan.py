"""``budget allan DATA --rate R --sensor gyro|accel --unit U``: fit a static record's Allan
deviation and write the terms as an IMU file, JSON and a figure (docs/allan.md)."""

from __future__ import annotations

import os
from pathlib import Path

from budget.errors import BudgetError
from budget.files import write_atomic


def _summary(document: dict, sensor: str) -> str:
    from budget.characterise.export import SPEC_KEYS, TERM_NAMES
    from budget.spec.units import from_si

    lines = [f"{document['record']}: {document['samples']} samples at {document['rate_hz']:g} Hz "
             f"({document['duration_s'] / 3600:.3g} h), {sensor}", ""]
    rows = [("term", "unit", "x", "y", "z")]
    for term, (_, unit) in SPEC_KEYS[sensor].items():
        cells = []
        for entry in document["axes"].values():
            value = entry[term]
            cells.append("not resolved" if value is None else
                         f"{from_si(value, unit):.4g} +-{100 * entry[f'{term}_uncertainty']:.2g} %")
        rows.append((TERM_NAMES[term], unit, *cells))
    markov_unit = SPEC_KEYS[sensor]["bias_instability"][1]
    rows.append(("markov sigma", markov_unit, *(
        "-" if e["markov"] is None else f"{from_si(e['markov']['sigma'], markov_unit):.4g}"
        for e in document["axes"].values())))
    rows.append(("markov tau", "s", *(
        "-" if e["markov"] is None else f"{e['markov']['tau']:.4g}"
        + ("" if e["markov_tau_uncertainty"] is None else f" +-{100 * e['markov_tau_uncertainty']:.2g} %")
        + f" ({e['markov_tau_basis']})" for e in document["axes"].values())))
    rows.append(("model", "", *(e["model"] for e in document["axes"].values())))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in rows]
    return "\n".join(lines)


def command(args) -> int:
    """Read, fit, print the terms, write the requested files; 0 on success."""
    from budget.characterise.allan import allan_curve, fit_curve
    from budget.characterise.export import file_sha256, fit_json, fit_json_bytes, imu_toml
    from budget.characterise.record import parse_rate, read_record
    from budget.spec import units

    rate = parse_rate(args.rate)
    tau = None
    if args.tau is not None:
        try:
            tau = units.parse(args.tau, units.TIME)
        except units.UnitError as error:
            raise BudgetError(f"--tau: {error}") from None
        if not tau > 0:
            raise BudgetError(f"--tau: {units.quote(args.tau)} must be greater than zero")
    record = read_record(args.data, rate, args.unit, args.sensor)
    fits = [fit_curve(allan_curve(axis, rate), tau) for axis in record.axes]
    document = fit_json(record, args.sensor, fits)
    outputs = {}
    if args.output:
        fit_file = None if not args.json else os.path.relpath(
            os.path.abspath(args.json), os.path.dirname(os.path.abspath(args.output)))
        outputs[args.output] = imu_toml(record, args.sensor, fits, file_sha256(args.data),
                                        fit_file and Path(fit_file).as_posix()).encode("utf-8")
    if args.json:
        outputs[args.json] = fit_json_bytes(document)
    if args.plot:
        from budget.report.figures import allan_deviation

        outputs[args.plot] = allan_deviation(document)
    for path, data in outputs.items():
        write_atomic(path, data)
    print(_summary(document, args.sensor))
    return 0
