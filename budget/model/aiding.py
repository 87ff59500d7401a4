"""The aids as measurements of the error model (loosely coupled GNSS and the aids beyond it,
docs/aiding.md).

The model gains the states its aids need: the GNSS Markov position errors (first-order
Gauss-Markov per axis), the lever-arm errors (random constants per body axis), the odometer's
scale-factor error (a random constant) and the heading fixes' Markov error; each starts at its
stationary variance. The fix rows (``budget.model.aid_rows``) are, in this order: GNSS position
east, north, up, GNSS velocity east, north, up, odometer, NHC y and z, ZUPT east, north, up and
heading. In ``reference`` mode the rows that vanish identically (GNSS up, ZUPT up) are left
out, and so is the GNSS up Markov state.

Each aid has its own fix grid t = k / rate from t = 0; an outage removes the aids it names
there, and a ZUPT row is taken only strictly inside a standing segment. Every white-noise row
is a source of its own (``gnss.position.east``, ``odometer.noise``, ``nhc.noise.y``, ...) with
no part of P0 or Qc: its part of R is in ``source_r``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from budget.model import aid_rows
from budget.model.error_model import ErrorModel, Source
from budget.spec.aiding import EDGE
from budget.spec.aiding import removes as removes_aid
from budget.spec.types import Aiding, Outage

ENU = ("east", "north", "up")
BODY = ("x", "y", "z")
_POSITION_OUTPUT = {"east": "east", "north": "north", "up": "up"}
_VELOCITY_OUTPUT = {"east": "velocity_east", "north": "velocity_north", "up": "velocity_up"}


@dataclass(frozen=True)
class Row:
    """One measurement row: name ("position.east", "odometer", "nhc.y", "zupt.up", "heading"),
    the aid kind that owns it (``AID_KINDS``; a dual-antenna heading is "gnss"), its fix rate
    [1/s], its white-noise variance [m², m²/s² or rad²] and the source that variance belongs to."""

    name: str
    kind: str
    rate: float
    variance: float
    source: str


@dataclass(frozen=True)
class _Extra:
    """A state the aids add: name, unit, 1/tau [1/s] (0 for a random constant), initial and
    stationary variance [unit²]."""

    name: str
    unit: str
    decay: float
    variance: float


@dataclass(frozen=True, eq=False)
class Measurements:
    """The aided model, its fix rows and when each row is taken.

    model : the error model with the aids' states and sources appended; rows : the ``Row`` of
    every measurement; R : (k,) their white-noise variances; source_r : (S, k) each source's
    part of R; fixes : (F,) every time [s] at which at least one row is taken; taken : (F, k)
    which rows are taken then.
    """

    model: ErrorModel
    rows: tuple[Row, ...]
    R: np.ndarray
    source_r: np.ndarray
    fixes: np.ndarray
    taken: np.ndarray
    aiding: Aiding

    def H_series(self, times: np.ndarray) -> np.ndarray:
        """Every row's measurement matrix at many times (N,) [s]: (N, k, n)."""
        times = np.asarray(times, dtype=float)
        model, n = self.model, len(self.model.states)
        C = model.C_series(times)
        H = np.zeros((len(times), len(self.rows), n))
        names = [row.name for row in self.rows]
        positions = [i for i, name in enumerate(names) if name.startswith("position.")]
        body = [(i, BODY.index(name.split(".")[1]) if "." in name else 0)
                for i, name in enumerate(names) if name == "odometer" or name.startswith("nhc.")]
        arm = self.aiding.lever_arm is not None and positions
        frame = model.coupling.frame(times) if arm or body else None   # C_b^n: body-axis rows
        for index, name in enumerate(names):
            kind, _, axis = name.partition(".")
            if kind in ("position", "velocity", "zupt"):
                table = _POSITION_OUTPUT if kind == "position" else _VELOCITY_OUTPUT
                H[:, index] = C[:, model.outputs.index(table[axis])]
            elif kind == "heading":
                output = "heading" if "heading" in model.outputs else "azimuth"
                H[:, index] = C[:, model.outputs.index(output)]
        if arm:
            axes = [ENU.index(names[i].split(".")[1]) for i in positions]
            H[:, positions] += aid_rows.antenna_rows(frame.rotation,
                                                     np.asarray(self.aiding.lever_arm), n)[:, axes]
            if self.aiding.lever_arm_uncertainty is not None:
                first = model.states.index("gnss.lever_arm.x")
                H[:, positions, first:first + 3] += frame.rotation[:, axes]
        if body:
            velocity = model.trajectory.sample(times).velocity
            indices, axes = zip(*body)
            H[:, list(indices)] = aid_rows.body_velocity_rows(frame.rotation, velocity,
                                                              list(axes), n)
            if "odometer.scale_factor" in model.states:
                forward = aid_rows.body_velocity(frame.rotation, velocity)[:, 0]
                H[:, names.index("odometer"), model.states.index("odometer.scale_factor")] = forward
        for index, name in enumerate(names):
            markov = _markov_state(name)
            if markov in model.states:
                H[:, index, model.states.index(markov)] = 1.0
        return H

    def fix_H(self, chosen: slice | np.ndarray = slice(None)) -> np.ndarray:
        """(F', k, n) the rows at the ``chosen`` fix times (all by default), zero where a row is
        not taken then (a zero row with its own noise leaves P as it is, exactly: its gain
        column is zero)."""
        times, taken = self.fixes[chosen], self.taken[chosen]
        if not len(times):
            return np.zeros((0, len(self.rows), len(self.model.states)))
        return self.H_series(times) * taken[:, :, None]

    def stretch_H(self, bounds: np.ndarray) -> np.ndarray:
        """(K, k, n) for stretches (K, 2) [s]: the rows at each stretch's middle, of the aids
        that fix at least once inside it [start, end), zero for the others: what the coarse
        filter that judges the pieces applies at every fix of the stretch."""
        bounds = np.asarray(bounds, dtype=float)
        counts = np.concatenate([np.zeros((1, len(self.rows)), dtype=int),
                                 np.cumsum(self.taken, axis=0)])
        first = np.searchsorted(self.fixes, bounds[:, 0], side="left")
        last = np.searchsorted(self.fixes, bounds[:, 1], side="left")
        fixing = counts[last] - counts[first] > 0
        return self.H_series(bounds.mean(axis=1)) * fixing[:, :, None]


def _markov_state(row: str) -> str:
    """The Markov state a row also measures: "position.east" -> "gnss.position_markov.east",
    "heading" -> "heading.markov" (whether the model has it or not)."""
    if row.startswith("position."):
        return f"gnss.position_markov.{row.split('.')[1]}"
    return "heading.markov" if row == "heading" else ""


def _rows(aiding: Aiding, vertical_mode: str) -> list[Row]:
    """The fix rows of a spec's aids, in the module's order."""
    axes = ENU if vertical_mode != "reference" else ENU[:2]
    rows = []
    for kind, sigmas in (("position", aiding.position), ("velocity", aiding.velocity)):
        if aiding.gnss and sigmas is not None:
            rows += [Row(f"{kind}.{axis}", "gnss", aiding.rate, sigmas[ENU.index(axis)] ** 2,
                         f"gnss.{kind}.{axis}") for axis in axes]
    if aiding.odometer is not None:
        rows.append(Row("odometer", "odometer", aiding.odometer.rate,
                        aiding.odometer.sigma**2, "odometer.noise"))
    if aiding.nhc is not None:
        rows += [Row(f"nhc.{axis}", "nhc", aiding.nhc.rate, sigma**2, f"nhc.noise.{axis}")
                 for axis, sigma in zip(("y", "z"), aiding.nhc.sigma)]
    if aiding.zupt is not None:
        rows += [Row(f"zupt.{axis}", "zupt", aiding.zupt.rate,
                     aiding.zupt.sigma[ENU.index(axis)] ** 2, f"zupt.noise.{axis}")
                 for axis in axes]
    if aiding.heading is not None:
        rows.append(Row("heading", aiding.heading.kind, aiding.heading.rate,
                        aiding.heading.sigma**2, "heading.noise"))
    return rows


def _extras(aiding: Aiding, vertical_mode: str) -> list[_Extra]:
    """The states the aids add, in order: GNSS Markov axes, lever-arm errors, the odometer's
    scale factor, the heading Markov error."""
    axes = ENU if vertical_mode != "reference" else ENU[:2]
    extras = []
    markov = aiding.position_markov
    if aiding.gnss and markov is not None:
        extras += [_Extra(f"gnss.position_markov.{axis}", "m", 1.0 / markov.tau[ENU.index(axis)],
                          markov.sigma[ENU.index(axis)] ** 2) for axis in axes]
    if aiding.gnss and aiding.lever_arm_uncertainty is not None:
        extras += [_Extra(f"gnss.lever_arm.{axis}", "m", 0.0, sigma**2)
                   for axis, sigma in zip(BODY, aiding.lever_arm_uncertainty)]
    if aiding.odometer is not None and aiding.odometer.scale_factor is not None:
        extras.append(_Extra("odometer.scale_factor", "1", 0.0, aiding.odometer.scale_factor**2))
    if aiding.heading is not None and aiding.heading.markov is not None:
        extras.append(_Extra("heading.markov", "rad", 1.0 / aiding.heading.markov.tau,
                             aiding.heading.markov.sigma**2))
    return extras


def _augmented(model: ErrorModel, extras: list[_Extra]) -> tuple[ErrorModel, list[Source]]:
    """The model with the extra states (and a noise input for each Markov one), its own
    sources padded, and the extras' sources (initial variance, and driving noise
    2 sigma² / tau for a Markov state)."""
    n, m = len(model.states), len(model.inputs)
    driven = [e for e in extras if e.decay > 0]
    a, b = len(extras), len(driven)
    fixed = np.zeros((n + a, n + a))
    fixed[:n, :n] = model.fixed
    G = np.zeros((n + a, m + b))
    G[:n, :m] = model.G
    qc_total = np.concatenate([np.diag(model.Qc), [2.0 * e.variance * e.decay for e in driven]])
    own = [Source(s.name, np.pad(s.p0, [(0, a)] * np.ndim(s.p0)), np.pad(s.qc, (0, b)))
           for s in model.sources]
    added = []
    for j, extra in enumerate(extras):
        fixed[n + j, n + j] = -extra.decay
        p0, qc = np.zeros(n + a), np.zeros(m + b)
        p0[n + j] = extra.variance
        if extra.decay > 0:
            k = m + driven.index(extra)
            G[n + j, k] = 1.0
            qc[k] = qc_total[k]
        added.append(Source(extra.name, p0, qc))
    P0 = np.zeros((n + a, n + a))                  # strapdown's P0 has off-diagonal blocks
    P0[:n, :n] = model.P0
    P0[n + np.arange(a), n + np.arange(a)] = [e.variance for e in extras]
    aided = replace(model, states=model.states + tuple(e.name for e in extras),
                    inputs=model.inputs + tuple(e.name for e in driven),
                    state_units=model.state_units + tuple(e.unit for e in extras),
                    input_units=model.input_units + tuple(f"{e.unit}/s" for e in driven),
                    G=G, Qc=np.diag(qc_total), P0=P0, sources=tuple(own + added), fixed=fixed,
                    coupling=None if model.coupling is None else model.coupling.sized(n + a, m + b),
                    sensor_jumps=tuple((t, np.pad(A, (0, a))) for t, A in model.sensor_jumps),
                    _held=None)
    return aided, added


def measurements(model: ErrorModel, aiding: Aiding) -> Measurements:
    """Append the aids' states and sources to ``model``, build the fix rows and their
    schedule along the model's trajectory."""
    rows = _rows(aiding, model.vertical_mode)
    aided, added = _augmented(model, _extras(aiding, model.vertical_mode))
    own = list(aided.sources[:len(model.sources)])
    noise = [Source(row.source, np.zeros(len(aided.states)), np.zeros(len(aided.inputs)))
             for row in rows]
    gnss_noise = [s for s in noise if s.name.startswith("gnss.")]
    gnss_added = [s for s in added if s.name.startswith("gnss.")]
    others = [s for s in added if not s.name.startswith("gnss.")]
    other_noise = [s for s in noise if not s.name.startswith("gnss.")]
    sources = own + gnss_noise + gnss_added + _interleaved(other_noise, others)
    names = [s.name for s in sources]
    source_r = np.zeros((len(sources), len(rows)))
    for k, row in enumerate(rows):
        source_r[names.index(row.source), k] = row.variance
    aided = replace(aided, sources=tuple(sources))
    fixes, taken = schedule(rows, aiding.outages, aided.trajectory)
    return Measurements(aided, tuple(rows), np.array([row.variance for row in rows]),
                        source_r, fixes, taken, aiding)


def _interleaved(noise: list[Source], states: list[Source]) -> list[Source]:
    """Each aid's noise sources followed by its state sources, aid after aid (odometer.noise,
    odometer.scale_factor, nhc.noise.y, ..., heading.noise, heading.markov)."""
    out = []
    for aid in ("odometer", "nhc", "zupt", "heading"):
        out += [s for s in noise if s.name.split(".")[0] == aid]
        out += [s for s in states if s.name.split(".")[0] == aid]
    return out


def removes(outage: Outage, row: Row) -> bool:
    """Whether an outage removes a row (``budget.spec.aiding.removes`` of its aid)."""
    return removes_aid(outage, "heading" if row.name == "heading" else row.kind,
                       dual_antenna=row.kind == "gnss")


def _available(rows, outages, times: np.ndarray, trajectory) -> np.ndarray:
    """(N, k) whether each row's aid is outside every outage that removes it at ``times``,
    and a ZUPT row whether the vehicle stands still strictly inside a segment then."""
    times = np.asarray(times, dtype=float)
    available = np.ones((len(times), len(rows)), dtype=bool)
    for k, row in enumerate(rows):
        for outage in outages:
            if removes(outage, row):
                available[:, k] &= ~((times >= outage.start * (1 - EDGE))
                                     & (times < outage.end * (1 - EDGE)))
        if row.kind == "zupt":
            available[:, k] &= standing(trajectory, times)
    return available


def standing(trajectory, times: np.ndarray) -> np.ndarray:
    """(N,) whether the nominal vehicle stands still at ``times`` [s], strictly inside a
    segment of zero speed, climb and acceleration (a time on a boundary does not)."""
    times = np.asarray(times, dtype=float)
    leg = trajectory.segment_index(times)
    speed, _, climb, _, acceleration = trajectory.legs[leg].T
    edges = trajectory.segment_times
    slack = EDGE * max(trajectory.duration, 1.0)
    inside = (times > edges[leg] + slack) & (times < edges[leg + 1] - slack)
    return (speed == 0) & (climb == 0) & (acceleration == 0) & inside


def grid(rate: float, duration: float) -> np.ndarray:
    """Fix times k / rate [s], k = 0, 1, ..., before the mission's end ``duration`` [s]."""
    count = int(np.floor(duration * rate * (1 + EDGE))) + 1
    times = np.arange(count) / rate
    return times[times < duration * (1 - EDGE)]


def schedule(rows, outages, trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Every fix time (F,) [s], each at which some row is taken, and (F, k) which rows are
    taken then: on their aid's own grid, outside the outages that remove it, ZUPT standing."""
    duration = trajectory.duration
    grids = {row.rate: grid(row.rate, duration) for row in rows}
    if not grids:
        return np.zeros(0), np.zeros((0, 0), dtype=bool)
    times = np.unique(np.concatenate(list(grids.values())))
    on_grid = np.array([np.isin(times, grids[row.rate]) for row in rows]).T
    taken = on_grid & _available(rows, outages, times, trajectory)
    keep = taken.any(axis=1)
    return times[keep], taken[keep]

