"""``budget run SPEC [--json FILE]``: analyse, print the verdicts and top contributors, write JSON."""

from __future__ import annotations

from budget.engine.analysis import OUTAGE_OFFSETS, Analysis, analyse
from budget.engine.results import results_json_bytes
from budget.engine.verdict import evaluate
from budget.files import write_atomic


def summary(analysis: Analysis, top: int = 5) -> str:
    """The short text table ``budget run`` prints: verdicts, then top contributors."""
    lines = [analysis.spec.title, ""]
    if analysis.verdicts:
        rows = [("metric", "at", "value", "limit", "margin", "verdict")]
        rows += [(v.requirement.metric, v.requirement.at_text, f"{v.value_shown} {v.unit}",
                  f"{v.limit_shown} {v.unit}", v.margin_shown, "pass" if v.passed else "FAIL")
                 for v in analysis.verdicts]
        lines += _table(rows)
    else:
        lines.append("no requirements")
    for budget in analysis.results["budgets"]:
        lines += ["", f"top contributors at {budget['at_s']:g} s "
                      f"(DRMS {budget['total']['drms_m']:.4g} m, "
                      f"CEP50 {budget['total']['cep50_m']:.4g} m)"]
        ranked = sorted(budget["sources"], key=lambda s: s["rank"])[:top]
        lines += _table([("source", "share", "sigma")] +
                        [(s["name"], f"{100 * s['drms_share']:.1f} %",
                          f"{s['equivalent_sigma_m']:.4g} m") for s in ranked])
    if analysis.results.get("outages"):
        lines += ["", "horizontal DRMS into each outage [m]"]
        lines += _table(outage_rows(analysis.results))
    if analysis.results.get("aid_value"):
        lines += ["", "what each aid buys: the analysis again without it"]
        lines += _table(aid_rows(analysis))
    lines += [f"warning: {w}" for w in analysis.results["warnings"]]
    return "\n".join(lines)


def outage_rows(results: dict) -> list[tuple[str, ...]]:
    """The outage table: one row per outage, DRMS [m] at 10, 30, 60, 120 s into it and at its
    end ("-" where the outage is not that long)."""
    keys = [f"{offset:g}" for offset in OUTAGE_OFFSETS]
    rows = [("outage", "start", *(f"+{k} s" for k in keys), "end")]
    for number, outage in enumerate(results["outages"], start=1):
        drms = outage["drms_m"]
        rows.append((str(number), f"{outage['start_s']:g} s",
                     *(f"{drms[k]:.4g}" if k in drms else "-" for k in keys),
                     f"{drms['end']:.4g} ({outage['end_s'] - outage['start_s']:g} s)"))
    return rows


def aid_rows(analysis: Analysis) -> list[tuple[str, ...]]:
    """The aid-value table: with every aid, then without each kind; each requirement's value
    and verdict, and each outage's end DRMS [m]."""
    verdicts, outages = analysis.verdicts, analysis.results["outages"]
    header = ("without", *(f"{v.requirement.metric} {v.requirement.at_text}" for v in verdicts),
              *(f"outage {n} end" for n in range(1, len(outages) + 1)))

    def cells(values, passes, ends):
        shown = [evaluate(v.requirement, value) for v, value in zip(verdicts, values)]
        return (*(f"{s.value_shown} {s.unit} {'pass' if ok else 'FAIL'}"
                  for s, ok in zip(shown, passes)), *(f"{end:.4g} m" for end in ends))

    rows = [header, ("(all aids)", *cells([v.value for v in verdicts],
                                          [v.passed for v in verdicts],
                                          [o["drms_m"]["end"] for o in outages]))]
    for entry in analysis.results["aid_value"]:
        if entry.get("error"):
            rows.append((entry["without"], f"not analysed: {entry['error']}",
                         *[""] * (len(header) - 2)))
            continue
        rows.append((entry["without"], *cells([r["value"] for r in entry["requirements"]],
                                              [r["pass"] for r in entry["requirements"]],
                                              [o["drms_m"]["end"] for o in entry["outages"]])))
    return rows


def _table(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]


def command(args) -> int:
    """``budget run SPEC [--json FILE]``: 0 when every requirement passes, else 1."""
    from budget.progress import progress_bar
    from budget.spec.loader import load_spec

    spec = load_spec(args.spec)
    with progress_bar("propagating") as advance:
        analysis = analyse(spec, advance)
    if getattr(args, "json", None):
        write_atomic(args.json, results_json_bytes(analysis.results))
    print(summary(analysis))
    return 0 if all(v.passed for v in analysis.verdicts) else 1
