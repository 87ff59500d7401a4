"""The report's validation section: the linear budget against the nonlinear Monte Carlo.

``section`` formats what templates/validation.html.j2 shows; ``figure_jobs`` names its two
figures: the sample sigma over the linear sigma with the chi-square band, and a few runs'
horizontal errors beside the linear sigma.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from budget.engine.validation import CHANNEL_LABELS, verdict
from budget.gate import format as fmt
from budget.report import figures


def section(results: Mapping) -> dict:
    """The template's context of the validation section."""
    rows = []
    for key, (label, _) in CHANNEL_LABELS.items():
        if key not in results["channels"]:          # roll, pitch, heading: strapdown only
            continue
        channel = results["channels"][key]
        linear = np.asarray(channel["linear"], dtype=float)
        if not np.any(linear > 0):
            rows.append({"name": label, "largest": "held at zero", "end": "–"})
            continue
        used = linear > 0
        ratio = np.asarray(channel["monte_carlo"], dtype=float)[used] / linear[used]
        k = int(np.argmax(np.abs(ratio - 1.0)))
        rows.append({"name": label, "largest": f"{ratio[k]:.3f}",
                     "end": f"{ratio[-1]:.3f}"})
    return {"verdict": verdict(results), "holds": bool(results["holds"]),
            "runs": str(results["runs"]), "seed": str(results["seed"]),
            "points": str(results["points_compared"]),
            "step": fmt.duration(results["step_s"]), "rows": rows,
            "tolerance": f"{100 * results['tolerance']:g} %",
            "command": f"budget validate --runs {results['runs']} --seed {results['seed']}"}


def figure_jobs(results: Mapping, kept: np.ndarray) -> dict[str, tuple]:
    """The section's figures, file name -> (figure function, its arguments...); kept (T, K, 9)
    the kept runs' outputs."""
    return {"figures/validation.svg": (figures.validation_ratios, results),
            "figures/validation-runs.svg": (
                figures.sample_runs, list(results["times_s"]), np.asarray(kept)[:, :, :2].tolist(),
                {key: results["channels"][key]["linear"] for key in ("north_m", "east_m")})}

