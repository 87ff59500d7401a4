"""Figures of the reports, drawn from results.json values with matplotlib (Agg, SVG).

Every function takes plain results values and returns SVG bytes (a :class:`Drawing`, which
also carries the text-as-text twin that the PDF is drawn from). The output is deterministic:
text is drawn as paths, the SVG hash salt is fixed and no date is written, so one spec gives the
same bytes on every run. Nothing here touches the disk.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402  (after the backend is chosen)

from budget.characterise.allan import (  # noqa: E402
    MARKOV_MODEL,
    MARKOV_PEAK,
    markov_shape,
    model_avar,
)
from budget.parallel import StartedMap  # noqa: E402
from budget.ranking import ranked  # noqa: E402
from budget.report import twin_svg  # noqa: E402
from budget.spec.units import DEG  # noqa: E402

EARTH_RADIUS = 6_371_000.0
"""Mean Earth radius [m], only to draw the ground track in kilometres from the start."""

RC = {
    "svg.hashsalt": "ins-budget",
    "svg.fonttype": "path",
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8.0,
    "legend.frameon": False,
}
"""Matplotlib settings of every figure (fixed salt and paths: byte-identical SVG)."""

COLOURS = ("#1f5fa8", "#d1495b", "#2a9d8f", "#e9a23b", "#6a4c93", "#6c757d", "#8ab17d",
           "#bc6c25", "#4ea8de", "#b5838d")
PASS_COLOUR, FAIL_COLOUR = "#2a9d8f", "#d1495b"
WIDTH, HEIGHT = 7.2, 2.9
"""Figure size [in]: fits the A4 text width of the PDF."""

HORIZONTAL_METRICS = {"north", "east", "drms", "2drms", "cep50", "r95"}
HEADROOM = 1.3
"""Top of a sigma axis over its largest value: room for the legend and requirement labels."""
LOG_RANGE = 1e-4
"""Bottom of a logarithmic axis relative to its top."""
OVERVIEW_HEIGHT = (3.6, 2.8, 2.4)
"""Height [in] of a row of the first page's error-growth figure: one panel, two, three."""
MAX_BARS = 12
MAX_BANDS = 7


# --- drawing many figures ----------------------------------------------------------------------

def _drawn(job: tuple) -> Drawing:
    function, *arguments = job
    return function(*arguments)


def start_drawing(jobs: Mapping[str, tuple]) -> Callable[[], dict[str, Drawing]]:
    """Begin drawing every figure of ``jobs`` (file name -> (figure function, its
    arguments...)) on every core (``budget.parallel``); calling what it returns waits for the
    figures by file name: the same bytes, in the same order, as drawn one by one."""
    names, started = list(jobs), StartedMap(_drawn, jobs.values())
    return lambda: dict(zip(names, started.result()))


def draw_all(jobs: Mapping[str, tuple]) -> dict[str, Drawing]:
    """Every figure of ``jobs``, drawn on every core (:func:`start_drawing`)."""
    return start_drawing(jobs)()


# --- scales ---------------------------------------------------------------------------------

def time_scale(duration: float) -> tuple[float, str]:
    """Divisor and unit of a time axis for a mission of ``duration`` [s]."""
    if duration <= 300.0:
        return 1.0, "s"
    if duration <= 3 * 3600.0:
        return 60.0, "min"
    return 3600.0, "h"


def length_scale(largest: float) -> tuple[float, str]:
    """Divisor and unit of a length axis whose largest value is ``largest`` [m]."""
    return (1000.0, "km") if largest >= 5000.0 else (1.0, "m")


def angle_scale(largest: float) -> tuple[float, str]:
    """Divisor and unit of an angle axis whose largest value is ``largest`` [rad]."""
    if largest >= 2 * DEG:
        return DEG, "deg"
    if largest >= DEG / 30.0:
        return DEG / 60.0, "arcmin"
    return DEG / 3600.0, "arcsec"


def _largest(*series: Sequence[float]) -> float:
    values = [abs(v) for s in series for v in s if math.isfinite(v)]
    return max(values, default=0.0)


# --- helpers --------------------------------------------------------------------------------

def _figure(height: float = HEIGHT) -> Figure:
    with matplotlib.rc_context(RC):
        figure = Figure(figsize=(WIDTH, height), layout="constrained")
    return figure


class Drawing(bytes):
    """A figure's SVG with its text as glyph outlines (what the HTML shows and the report folder
    holds), carrying ``printed``: the same drawing with its text as text, for the PDF."""

    printed: bytes


def _svg(figure: Figure) -> Drawing:
    """Both SVGs of ``figure`` from one draw (``budget.report.twin_svg``)."""
    screen, printed = io.BytesIO(), io.BytesIO()
    with matplotlib.rc_context(RC):
        figure.savefig(screen, format="svg", metadata={"Date": None}, backend=twin_svg.BACKEND,
                       text_svg=printed)
    drawing = Drawing(screen.getvalue())
    drawing.printed = printed.getvalue()
    return drawing


def _draw(draw, height: float = HEIGHT) -> Drawing:
    """Build a figure with ``draw(figure)`` under the product's settings; return its SVG."""
    with matplotlib.rc_context(RC):
        figure = _figure(height)
        draw(figure)
        return _svg(figure)


def _time_axis(results: Mapping) -> tuple[list[float], str]:
    times = results["times_s"]
    divisor, unit = time_scale(times[-1] if len(times) else 0.0)
    return [t / divisor for t in times], unit


def _mark_requirements(axes, requirements: Sequence[Mapping], metrics: set[str],
                       time_divisor: float, value_divisor: float) -> None:
    """A marker at (time, limit) for each requirement on these metrics; filled when met."""
    for requirement in requirements:
        if requirement["metric"] not in metrics:
            continue
        limit = requirement["limit"] / (2.0 if requirement["metric"] == "2drms" else 1.0)
        colour = PASS_COLOUR if requirement["pass"] else FAIL_COLOUR
        x, y = requirement["at_s"] / time_divisor, limit / value_divisor
        axes.plot([x], [y], marker="v", markersize=9, color=colour, linestyle="none",
                  clip_on=False, zorder=4)
        label = f"{requirement['metric']} ≤ {requirement.get('limit_text', '')}".strip()
        left, right = axes.dataLim.x0, axes.dataLim.x1
        early = right > left and (x - left) < 0.35 * (right - left)
        axes.annotate(label, (x, y), textcoords="offset points", xytext=(6 if early else -6, 7),
                      ha="left" if early else "right", fontsize=7.5, color=colour, zorder=5,
                      bbox={"boxstyle": "square,pad=0.1", "facecolor": "white",
                            "edgecolor": "none", "alpha": 0.85})


# --- error growth ---------------------------------------------------------------------------

def _series(axes, results: Mapping, series: Sequence[tuple[str, str]], metrics: set[str],
            scale, ylabel: str) -> None:
    """Plot sigma series on one axes, scaled together, with their requirements marked."""
    sigma = dict(results["sigma"])
    sigma["velocity_horizontal_mps"] = [math.hypot(n, e) for n, e in zip(
        sigma["velocity_north_mps"], sigma["velocity_east_mps"])]
    limits = [r["limit"] for r in results["requirements"] if r["metric"] in metrics]
    divisor, unit = scale(_largest(*(sigma[key] for key, _ in series), limits))
    times, time_unit = _time_axis(results)
    for colour, (key, label) in zip(COLOURS, series):
        axes.plot(times, [v / divisor for v in sigma[key]], color=colour, label=label,
                  linewidth=1.7 if key == "cep50_m" else 1.2)
    _mark_requirements(axes, results["requirements"], metrics,
                       time_scale(results["times_s"][-1])[0], divisor)
    axes.set(xlabel=f"time [{time_unit}]", ylabel=f"{ylabel} [{unit}]")
    top = _largest(*(sigma[key] for key, _ in series), limits) / divisor
    axes.set_ylim(0, HEADROOM * top if top > 0 else 1.0)
    if top == 0:
        axes.text(0.5, 0.5, "zero throughout", transform=axes.transAxes, ha="center",
                  color=COLOURS[5])
    axes.margins(x=0)
    axes.legend(loc="upper left")


def _speed_scale(largest: float) -> tuple[float, str]:
    return 1.0, "m/s"


PANELS = {
    "horizontal": ((("north_m", "north 1σ"), ("east_m", "east 1σ"), ("drms_m", "DRMS"),
                    ("cep50_m", "CEP50")), HORIZONTAL_METRICS, length_scale, "position error"),
    "vertical": ((("up_m", "up 1σ"),), {"up"}, length_scale, "vertical position error"),
    "velocity": ((("velocity_north_mps", "north"), ("velocity_east_mps", "east"),
                  ("velocity_up_mps", "up"), ("velocity_horizontal_mps", "horizontal")),
                 {"velocity_north", "velocity_east", "velocity_up", "velocity_horizontal"},
                 _speed_scale, "velocity error 1σ"),
    "tilt": ((("tilt_x_rad", "tilt x (east axis)"), ("tilt_y_rad", "tilt y (north axis)")),
             {"tilt"}, angle_scale, "level error 1σ"),
    "azimuth": ((("azimuth_rad", "azimuth"),), {"azimuth"}, angle_scale, "azimuth error 1σ"),
}
"""The error-growth panels: (sigma series, requirement metrics marked, scale, axis label)."""


def _panels(results: Mapping, names: Sequence[str], height: float = HEIGHT,
            per_row: int = 2) -> bytes:
    """The named panels side by side (``per_row`` to a row), requirements marked on each;
    ``height`` [in] is that of one row."""
    columns = min(len(names), per_row)
    rows = -(-len(names) // columns)

    def draw(figure: Figure) -> None:
        for index, name in enumerate(names):
            series, metrics, scale, label = PANELS[name]
            _series(figure.add_subplot(rows, columns, index + 1), results, series, metrics,
                    scale, label)
    return _draw(draw, height * rows)


def horizontal(results: Mapping) -> bytes:
    """Horizontal position error over time: north, east 1 sigma, DRMS, CEP50; requirements."""
    return _panels(results, ("horizontal",))


def vertical_and_velocity(results: Mapping) -> bytes:
    """Vertical position 1 sigma beside the velocity 1 sigmas (north, east, up)."""
    return _panels(results, ("vertical", "velocity"))


def attitude(results: Mapping) -> bytes:
    """Attitude error over time: the two level tilts beside the azimuth."""
    return _panels(results, ("tilt", "azimuth"))


def required_panels(requirements: Sequence[Mapping]) -> list[str]:
    """The panels that show the requirements: horizontal always, then those with one marked."""
    return ["horizontal"] + [name for name, (_, metrics, _, _) in PANELS.items()
                             if name != "horizontal"
                             and any(r["metric"] in metrics for r in requirements)]


def overview(results: Mapping) -> bytes:
    """The first page's error growth: the horizontal panel and every other panel on which a
    requirement is marked, up to three to a row, so that three panels still leave room on the
    first page for the budget's bar chart."""
    names = required_panels(results["requirements"])
    return _panels(results, names, OVERVIEW_HEIGHT[min(len(names), 3) - 1], per_row=3)


OUTAGE_COLOUR = "#e9a23b"


def outages(results: Mapping) -> bytes:
    """Aided errors over time with the outages shaded: horizontal DRMS and up 1 sigma
    (log scale: fixes hold metres, outages grow to kilometres)."""

    def draw(figure: Figure) -> None:
        axes = figure.add_subplot()
        sigma = results["sigma"]
        times, time_unit = _time_axis(results)
        divisor_t = time_scale(results["times_s"][-1])[0]
        series = [("drms_m", "horizontal DRMS")]
        if _largest(sigma["up_m"]) > 0:
            series.append(("up_m", "up 1σ"))
        divisor, unit = length_scale(_largest(*(sigma[key] for key, _ in series)))
        for number, outage in enumerate(results.get("outages", ()), start=1):
            axes.axvspan(outage["start_s"] / divisor_t, outage["end_s"] / divisor_t,
                         color=OUTAGE_COLOUR, alpha=0.22, linewidth=0,
                         label="outage" if number == 1 else None)
        for colour, (key, label) in zip(COLOURS, series):
            axes.plot(times, [v / divisor for v in sigma[key]], color=colour, label=label,
                      linewidth=1.2)
        top = _largest(*(sigma[key] for key, _ in series)) / divisor
        positive = [v / divisor for key, _ in series for v in sigma[key] if v > 0]
        if top > 0:
            axes.set_yscale("log")
            axes.set_ylim(max(min(positive), top * LOG_RANGE), top * 3.0)
        axes.set(xlabel=f"time [{time_unit}]", ylabel=f"position error [{unit}]")
        axes.margins(x=0)
        axes.legend(loc="upper left")
    return _draw(draw)


# --- budgets --------------------------------------------------------------------------------

def top(items: Sequence[tuple[str, float]], count: int) -> list[tuple[str, float]]:
    """The ``count - 1`` largest items and the rest lumped as "others (n)", largest first (equal
    sizes in the items' order)."""
    largest = [items[i] for i in ranked([v for _, v in items], range(len(items)))]
    if len(largest) <= count:
        return largest
    head, rest = largest[:count - 1], largest[count - 1:]
    return head + [(f"others ({len(rest)})", sum(v for _, v in rest))]


def pareto(budget: Mapping) -> bytes:
    """Ranked DRMS variance shares of one budget as bars, with the cumulative share."""
    bars = top([(s["name"], s["drms_share"]) for s in budget["sources"]], MAX_BARS)
    height = 1.2 + 0.24 * len(bars)

    def draw(figure: Figure) -> None:
        axes = figure.add_subplot()
        labels = [name for name, _ in bars]
        shares = [100.0 * share for _, share in bars]
        rows = range(len(bars))
        axes.barh(rows, shares, color=COLOURS[0], height=0.7)
        cumulative, total = [], 0.0
        for value in shares:
            total += value
            cumulative.append(total)
        axes.plot(cumulative, rows, color=COLOURS[1], marker="o", markersize=3, linewidth=0.8,
                  alpha=0.8, label="cumulative share")
        for row, value in zip(rows, shares):
            axes.annotate(f"{value:.1f} %", (value, row), textcoords="offset points",
                          xytext=(3, -3), fontsize=7)
        axes.set_yticks(list(rows), labels)
        axes.invert_yaxis()
        axes.set_xlim(0, 105)
        axes.set_xlabel("share of DRMS² [%]")
        axes.grid(axis="y", visible=False)
        axes.legend(loc="upper right")
    return _draw(draw, height)


def contributors(bars: Sequence[tuple[str, float]], basis: str) -> bytes:
    """The first page's budget: the largest terms' shares [0..1] of ``basis`` as bars."""
    height = 0.7 + 0.22 * len(bars)

    def draw(figure: Figure) -> None:
        axes = figure.add_subplot()
        rows = range(len(bars))
        shares = [100.0 * share for _, share in bars]
        axes.barh(rows, shares, color=[COLOURS[5] if name.startswith("others") else COLOURS[0]
                                       for name, _ in bars], height=0.68)
        for row, value in zip(rows, shares):
            axes.annotate(f"{value:.1f} %", (value, row), textcoords="offset points",
                          xytext=(3, -3), fontsize=7.5)
        axes.set_yticks(list(rows), [name for name, _ in bars])
        axes.invert_yaxis()
        axes.set_xlim(0, min(100.0, 1.15 * max(shares, default=0.0) + 8.0))
        axes.set_xlabel(f"share of {basis} [%]")
        axes.grid(axis="y", visible=False)
    return _draw(draw, height)


def shares_over_time(share_history: Mapping) -> bytes:
    """The DRMS variance shares over time, stacked to 100 %: the sources of largest peak share
    named, the rest lumped."""
    times = share_history["times_s"]
    sources = share_history["sources"]
    peak = [(name, max(values, default=0.0)) for name, values in sources.items()]
    named = [name for name, _ in top(peak, MAX_BANDS) if name in sources]
    others = [name for name in sources if name not in named]
    divisor, unit = time_scale(times[-1] if len(times) else 0.0)

    def draw(figure: Figure) -> None:
        axes = figure.add_subplot()
        bands = [[100.0 * v for v in sources[name]] for name in named]
        labels = list(named)
        if others:
            bands.append([100.0 * sum(sources[n][i] for n in others) for i in range(len(times))])
            labels.append(f"others ({len(others)})")
        axes.stackplot([t / divisor for t in times], bands, labels=labels,
                       colors=COLOURS[:len(bands)], linewidth=0)
        axes.set(xlabel=f"time [{unit}]", ylabel="share of DRMS² [%]", ylim=(0, 100))
        axes.margins(x=0)
        axes.legend(loc="center left", bbox_to_anchor=(1.01, 0.5))
    return _draw(draw)


# --- trajectory -----------------------------------------------------------------------------

def trajectory(track: Mapping) -> bytes:
    """Ground track in kilometres east and north of the start, beside the altitude profile."""
    latitude0 = track["latitude_deg"][0] * DEG
    longitude0 = track["longitude_deg"][0] * DEG
    east = [(lon * DEG - longitude0) * math.cos(latitude0) * EARTH_RADIUS / 1000.0
            for lon in track["longitude_deg"]]
    north = [(lat * DEG - latitude0) * EARTH_RADIUS / 1000.0 for lat in track["latitude_deg"]]
    divisor, unit = time_scale(track["times_s"][-1])

    def draw(figure: Figure) -> None:
        left, right = figure.subplots(1, 2)
        left.plot(east, north, color=COLOURS[0], linewidth=1.4)
        left.plot(east[:1], north[:1], marker="o", color=COLOURS[2], linestyle="none",
                  label="start")
        left.plot(east[-1:], north[-1:], marker="s", color=COLOURS[1], linestyle="none",
                  label="end")
        left.set(xlabel="east of start [km]", ylabel="north of start [km]", title="ground track")
        left.set_aspect("equal", adjustable="datalim")
        left.legend(loc="best")
        right.plot([t / divisor for t in track["times_s"]], track["altitude_m"],
                   color=COLOURS[0], linewidth=1.4)
        right.set(xlabel=f"time [{unit}]", ylabel="altitude [m]", title="altitude profile")
        right.margins(x=0)
    return _draw(draw)


# --- comparison -----------------------------------------------------------------------------

def cep_overlay(times: Sequence[float], curves: Sequence[tuple[str, Sequence[float]]],
                requirements: Sequence[Mapping]) -> bytes:
    """CEP50 over time of several candidates on one axes, with the requirements marked."""
    limits = [r["limit"] for r in requirements if r["metric"] in HORIZONTAL_METRICS]
    divisor, unit = length_scale(_largest(*(values for _, values in curves), limits))
    time_divisor, time_unit = time_scale(times[-1] if len(times) else 0.0)
    height = HEIGHT + 0.2 * ((len(curves) + 1) // 2)

    def draw(figure: Figure) -> None:
        axes = figure.add_subplot()
        for colour, (label, values) in zip(COLOURS * 3, curves):
            axes.plot([t / time_divisor for t in times], [v / divisor for v in values],
                      color=colour, label=label, linewidth=1.4)
        _mark_requirements(axes, requirements, {"cep50"}, time_divisor, divisor)
        axes.set(xlabel=f"time [{time_unit}]", ylabel=f"CEP50 [{unit}]", yscale="log")
        positive = [v / divisor for _, values in curves for v in values[1:] if v > 0]
        top = _largest(*(values for _, values in curves), limits) / divisor
        if positive and top > 0:
            axes.set_ylim(max(min(positive), top * LOG_RANGE), top * 2.0)
        axes.margins(x=0)
        axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    return _draw(draw, height)


# --- Allan deviation of a static record (budget allan) ----------------------------------------

_ALLAN_SCALES = {"gyro": (DEG / 3600.0, "deg/h"), "accel": (9.80665e-6, "µg")}
_ALLAN_FLOOR = 0.6643
"""Allan deviation floor of flicker noise over its coefficient B, sqrt(2 ln 2 / pi)."""


def _draw_markov(panel, entry: Mapping, taus: Sequence[float], divisor: float) -> None:
    """The fitted curve of white noise + Gauss-Markov + random walk, the Gauss-Markov term alone
    and its peak (0.6174 sigma at 1.89 tau), where sigma and tau were read."""
    import numpy as np

    sigma, tau = entry["markov"]["sigma"], entry["markov"]["tau"]
    fine = np.geomspace(taus[0], taus[-1], 200)
    model = model_avar(fine, entry.get("white"), None, entry.get("random_walk"), (sigma, tau))
    panel.plot(fine, np.sqrt(model) / divisor, color="black", linewidth=1.0, label="fit")
    panel.plot(fine, sigma * np.sqrt(markov_shape(fine, tau)) / divisor, "--", color=COLOURS[2],
               linewidth=0.9, label="Gauss-Markov σ, τ")
    peak = MARKOV_PEAK * tau
    panel.plot([peak], [sigma * math.sqrt(float(markov_shape(peak, tau))) / divisor], "s",
               color=COLOURS[2], markersize=4)


def allan_deviation(fit: Mapping) -> bytes:
    """Allan deviation per axis (one panel each) from a ``budget allan`` fit JSON: the measured
    curve with its 1-sigma band, the fitted curve, each resolved term's slope line and the point
    where it is read (white at 1 s, random walk at 3 s, the floor 0.664 B at the minimum)."""
    divisor, unit = _ALLAN_SCALES[fit["sensor"]]
    axes_fits = fit["axes"]

    def draw(figure: Figure) -> None:
        panels = figure.subplots(1, len(axes_fits), sharey=True, squeeze=False)[0]
        for panel, (name, entry) in zip(panels, axes_fits.items()):
            curve = entry["curve"]
            taus = curve["tau_s"]
            adev = [v / divisor for v in curve["adev"]]
            error = curve["relative_error"]
            panel.fill_between(taus, [a * (1 - e) for a, e in zip(adev, error)],
                               [a * (1 + e) for a, e in zip(adev, error)], color=COLOURS[0],
                               alpha=0.2, linewidth=0, label="1σ band")
            panel.plot(taus, adev, color=COLOURS[0], marker="o", markersize=2.5, linewidth=1.2,
                       label="measured")
            white, flicker, walk = (entry.get(k) or 0.0 for k in
                                    ("white", "bias_instability", "random_walk"))
            if entry.get("model") == MARKOV_MODEL and entry.get("markov"):
                _draw_markov(panel, entry, taus, divisor)
                flicker = 0.0               # B is the floor-equivalent of the fitted sigma
            else:
                model = [math.sqrt(white**2 / t + (_ALLAN_FLOOR * flicker) ** 2 + walk**2 * t / 3)
                         / divisor for t in taus]
                panel.plot(taus, model, color="black", linewidth=1.0, label="fit")
            if white:
                panel.plot(taus, [white / math.sqrt(t) / divisor for t in taus], "--",
                           color=COLOURS[1], linewidth=0.9, label="white (−1/2)")
                panel.plot([1.0], [white / divisor], "s", color=COLOURS[1], markersize=4)
            if flicker:
                panel.plot(taus, [_ALLAN_FLOOR * flicker / divisor] * len(taus), "--",
                           color=COLOURS[2], linewidth=0.9, label="0.664 B (0)")
                panel.plot([entry["minimum_tau_s"]], [_ALLAN_FLOOR * flicker / divisor], "s",
                           color=COLOURS[2], markersize=4)
            if walk:
                panel.plot(taus, [walk * math.sqrt(t / 3) / divisor for t in taus], "--",
                           color=COLOURS[3], linewidth=0.9, label="random walk (+1/2)")
                panel.plot([3.0], [walk / divisor], "s", color=COLOURS[3], markersize=4)
            panel.set(xscale="log", yscale="log", xlabel="cluster time τ [s]", title=f"axis {name}")
            positive = [a for a in adev if a > 0]
            if positive:
                panel.set_ylim(min(positive) / 3.0, max(positive) * 3.0)
        panels[0].set_ylabel(f"Allan deviation [{unit}]")
        panels[0].legend(loc="lower left", fontsize=6.5)
    return _draw(draw, HEIGHT + 0.4)

# --- validation -----------------------------------------------------------------------------

VALIDATION_PANELS = (
    ("position", (("north_m", "north"), ("east_m", "east"), ("up_m", "up"))),
    ("velocity", (("velocity_north_mps", "north"), ("velocity_east_mps", "east"),
                  ("velocity_up_mps", "up"))),
    ("attitude", (("tilt_x_rad", "tilt x"), ("tilt_y_rad", "tilt y"),
                  ("azimuth_rad", "azimuth"))),
)
"""The validation figure's panels: (title, ((channel key, label), ...))."""

LOG_RATIO = 3.0
"""Beyond this ratio of sample to linear sigma (or below its inverse) the axis is logarithmic."""


def _ratio(channel: Mapping, key: str) -> tuple[list[float], list[float]]:
    """Indices and values of ``key`` over the linear sigma where the linear sigma is nonzero."""
    linear = channel["linear"]
    used = [i for i, value in enumerate(linear) if value > 0]
    return used, [channel[key][i] / linear[i] for i in used]


def validation_ratios(validation: Mapping) -> bytes:
    """Sample sigma over linear sigma per channel, with the chi-square band (same for every
    channel: it depends on the number of runs only) and the band widened by the tolerance."""
    times = validation["times_s"]
    divisor, unit = time_scale(times[-1] if len(times) else 0.0)
    tolerance = validation["tolerance"]

    def draw(figure: Figure) -> None:
        panels = figure.subplots(1, len(VALIDATION_PANELS), sharey=True)
        values = [1.0]
        for axes, (title, channels) in zip(panels, VALIDATION_PANELS):
            shown = False
            for colour, (key, label) in zip(COLOURS, channels):
                channel = validation["channels"][key]
                used, ratio = _ratio(channel, "monte_carlo")
                if not used:
                    continue
                _, low = _ratio(channel, "low")
                _, high = _ratio(channel, "high")
                x = [times[i] / divisor for i in used]
                if not shown:
                    axes.fill_between(x, low, high, color=COLOURS[5], alpha=0.2, linewidth=0,
                                      label="simultaneous 99 % band")
                    axes.plot(x, [v - tolerance for v in low], color=COLOURS[5],
                              linewidth=0.7, linestyle="--", label=f"± {100 * tolerance:g} %")
                    axes.plot(x, [v + tolerance for v in high], color=COLOURS[5],
                              linewidth=0.7, linestyle="--")
                    shown = True
                axes.plot(x, ratio, color=colour, linewidth=1.1, label=label)
                values += ratio + [v + tolerance for v in high]
            axes.axhline(1.0, color="black", linewidth=0.6)
            axes.set(title=title, xlabel=f"time [{unit}]")
            axes.margins(x=0)
            axes.legend(loc="upper left", fontsize=7)
        panels[0].set_ylabel("sample σ / linear σ")
        top, bottom = max(values), min(values)
        if top > LOG_RATIO or (bottom > 0 and bottom < 1.0 / LOG_RATIO):
            panels[0].set_yscale("log")         # a departure by a factor: ratios on a log axis
        else:
            bottom = min(bottom, 2.0 - top)
            panels[0].set_ylim(max(0.0, bottom - 0.05), top + 0.05 * max(top - bottom, 0.1))
    return _draw(draw)


def sample_runs(times: Sequence[float], runs: Sequence[Sequence[Sequence[float]]],
                linear: Mapping[str, Sequence[float]]) -> bytes:
    """A few runs' north and east position errors over time, beside ± the linear sigma.

    runs : (T, K, 2) north and east errors [m] of K runs; linear : "north_m", "east_m" sigmas.
    """
    divisor, unit = time_scale(times[-1] if len(times) else 0.0)
    x = [t / divisor for t in times]

    def draw(figure: Figure) -> None:
        panels = figure.subplots(1, 2)
        for column, (axes, key, title) in enumerate(zip(panels, ("north_m", "east_m"),
                                                         ("north", "east"))):
            largest = _largest(linear[key], *([row[k][column] for row in runs]
                                             for k in range(len(runs[0]) if runs else 0)))
            scale, length_unit = length_scale(largest)
            sigma = [v / scale for v in linear[key]]
            axes.fill_between(x, [-v for v in sigma], sigma, color=COLOURS[5], alpha=0.2,
                              linewidth=0, label="± linear 1σ")
            for k in range(len(runs[0]) if runs else 0):
                axes.plot(x, [row[k][column] / scale for row in runs],
                          color=COLOURS[k % len(COLOURS)], linewidth=0.9)
            axes.set(title=f"{title} error of {len(runs[0]) if runs else 0} runs",
                     xlabel=f"time [{unit}]", ylabel=f"{title} error [{length_unit}]")
            axes.margins(x=0)
            axes.legend(loc="upper left")
    return _draw(draw)
