"""The spec as frozen dataclasses, every value in SI and radians.

Platform axes x, y, z are east, north, up (the seed paper's geodetic trihedron xi, eta, zeta).
A per-axis triple is always (x, y, z). ``None`` means the term is absent from the spec: no source
at all. A term given as zero is present, with a zero contribution.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

Axes = tuple[float, float, float]

VERTICAL_MODES = ("free", "baro", "reference")
"""How the vertical channel is treated: free inertial, baro-inertial loop, external reference."""

AXES = ("x", "y", "z")
"""Sensor axis names: platform east, north, up; strapdown body forward, right, down."""

MECHANISATIONS = ("platform", "strapdown")
"""How the sensors are mounted: on the local-level platform (the seed's) or on the body."""

ATTITUDES = ("coordinated", "level")
"""How a segment's roll follows its turn: coordinated bank, or none (a ground vehicle)."""

MISALIGNMENT_PAIRS = ("xy", "xz", "yx", "yz", "zx", "zy")
"""Entries of a misalignment: ij means axis i senses the input about (or along) axis j."""


@dataclass(frozen=True)
class StartPoint:
    """Where the mission starts: latitude, longitude [rad], altitude [m] above the ellipsoid;
    heading [rad] of the vehicle while stationary (a mission without segments)."""

    latitude: float
    longitude: float
    altitude: float
    heading: float = 0.0


@dataclass(frozen=True)
class Segment:
    """A leg flown at constant rates.

    duration [s]; speed [m/s] horizontal ground speed at the leg's start; heading [rad] true,
    clockwise from north, at the leg's start; climb_rate [m/s]; turn_rate [rad/s] (positive turns
    clockwise, to the right); acceleration [m/s²] along track; attitude "coordinated" (bank
    atan(V turn_rate / g)) or "level" (no bank: a ground vehicle).
    """

    duration: float
    speed: float
    heading: float
    climb_rate: float = 0.0
    turn_rate: float = 0.0
    acceleration: float = 0.0
    attitude: str = "coordinated"


@dataclass(frozen=True)
class Mission:
    """duration [s], output_step [s], start point, legs in order (empty: stationary)."""

    duration: float
    output_step: float
    start: StartPoint
    segments: tuple[Segment, ...]


@dataclass(frozen=True)
class Markov:
    """First-order Gauss-Markov process per axis (seed eq. 31).

    sigma : stationary standard deviation per axis [SI of the sensor: rad/s, m/s², m].
    tau : correlation time per axis [s] (1/mu of the paper).
    as_white : model it as white noise of intensity 2 sigma² tau (the paper's accelerometer
        model) instead of a Gauss-Markov state.
    """

    sigma: Axes
    tau: Axes
    as_white: bool = False


@dataclass(frozen=True)
class SensorErrors:
    """Error terms of one sensor triad (gyros or accelerometers), each None when absent.

    bias : random constant per axis, 1 sigma (seed eq. 30) [rad/s or m/s²].
    markov : in-run drift, first-order Gauss-Markov (seed eq. 31).
    white : white noise density, two-sided [rad/sqrt(s)] (ARW) or [m/s^1.5] (VRW).
    random_walk : bias random walk density [rad/s^1.5] or [m/s^2.5].
    scale_factor : random constant per axis, 1 sigma [-]: error = k (what the axis senses).
    misalignment : six random constants, 1 sigma [rad], in the order of MISALIGNMENT_PAIRS.
    """

    bias: Axes | None = None
    markov: Markov | None = None
    white: Axes | None = None
    random_walk: Axes | None = None
    scale_factor: Axes | None = None
    misalignment: tuple[float, float, float, float, float, float] | None = None


@dataclass(frozen=True)
class Imu:
    """The inertial measurement unit: a display name, the preset it came from, two triads,
    and how it is mounted (mechanisation "platform" or "strapdown")."""

    name: str
    preset: str | None
    gyro: SensorErrors
    accel: SensorErrors
    cost: str | None = None
    mechanisation: str = "platform"
    allan: tuple = field(default=(), compare=False)
    """Allan-deviation fits (``budget allan --json``) the IMU's terms came from, as
    (path, document) pairs; the report draws them."""


@dataclass(frozen=True)
class Alignment:
    """Initial errors, 1 sigma, independent; None when absent.

    tilt : (x, y) level errors of the platform, or in strapdown (roll, pitch) about the body
    x and y axes [rad]; azimuth [rad] (strapdown: the heading error, about the local vertical);
    velocity : (east, north, up) [m/s]; position : (east, north) [m]; altitude [m].
    """

    tilt: tuple[float, float] | None = None
    azimuth: float | None = None
    velocity: Axes | None = None
    position: tuple[float, float] | None = None
    altitude: float | None = None


@dataclass(frozen=True)
class Baro:
    """Barometric altimeter error: bias [m] 1 sigma, Gauss-Markov sigma [m] and tau [s]."""

    bias: float | None = None
    markov_sigma: float | None = None
    markov_tau: float | None = None


@dataclass(frozen=True)
class Vertical:
    """The vertical channel: mode "free", "baro" or "reference"; loop time constant [s]."""

    mode: str = "free"
    loop_time_constant: float = 100.0
    baro: Baro = field(default_factory=Baro)


AID_KINDS = ("gnss", "odometer", "nhc", "zupt", "heading")
"""The aid kinds, in the order they are listed and removed: GNSS (position, velocity and a
dual-antenna heading), odometer, non-holonomic constraint, zero-velocity updates, heading."""


@dataclass(frozen=True)
class Outage:
    """No fix of the aids it removes in [start, end) [s]; ``rest`` when it lasts to the end of
    the mission.

    aids : the aid kinds it removes (``AID_KINDS``; "gnss" by default).
    resume [s]: the first time at or after ``end`` at which a removed aid has a fix again (at
    most the mission's end): where its full drift shows, "outage N end".
    """

    start: float
    end: float
    resume: float
    rest: bool = False
    aids: tuple[str, ...] = ("gnss",)

    @property
    def duration(self) -> float:
        """Length of the outage [s]."""
        return self.end - self.start


@dataclass(frozen=True)
class GnssMarkov:
    """Time-correlated part of the GNSS position error per axis: sigma [m], tau [s]."""

    sigma: Axes
    tau: Axes


@dataclass(frozen=True)
class Odometer:
    """Forward speed along body x, (1 + k) v_x + w: rate [1/s], sigma of w [m/s], and the
    scale factor k's 1 sigma [-] (a random constant, a filter state) or None."""

    rate: float
    sigma: float
    scale_factor: float | None = None


@dataclass(frozen=True)
class Nhc:
    """Non-holonomic constraint: body y and z velocity measured as 0 + w; rate [1/s], sigma of
    w on (y, z) [m/s]."""

    rate: float
    sigma: tuple[float, float]


@dataclass(frozen=True)
class Zupt:
    """Zero-velocity updates at fix times strictly inside a standstill: velocity (east, north,
    up) measured as 0 + w; rate [1/s], sigma of w (east, north, up) [m/s]."""

    rate: float
    sigma: Axes


@dataclass(frozen=True)
class HeadingMarkov:
    """Time-correlated heading fix error (a local magnetic disturbance): sigma [rad], tau [s]."""

    sigma: float
    tau: float


@dataclass(frozen=True)
class Heading:
    """Heading fixes: the vehicle's heading + Markov + w. source "magnetometer" (kept in GNSS
    outages) or "gnss" (a dual antenna: an aid of the receiver, lost with it); rate [1/s];
    sigma of w [rad]; markov or None."""

    source: str
    rate: float
    sigma: float
    markov: HeadingMarkov | None = None

    @property
    def kind(self) -> str:
        """The aid kind that owns these fixes: "gnss" for a dual antenna, else "heading"."""
        return "gnss" if self.source == "gnss" else "heading"


@dataclass(frozen=True)
class Aiding:
    """The aids of an integrated system, each with its own fix grid t = k / rate from t = 0,
    skipping the outages that remove it.

    GNSS (loosely coupled): rate [1/s] and position, white 1 sigma per fix (east, north, up)
    [m], both None when there is no receiver; velocity (east, north, up) [m/s] or None;
    position_markov or None; lever_arm : the antenna from the IMU in body axes (x, y, z) [m]
    or None; lever_arm_uncertainty : 1 sigma of that arm per body axis [m] (random constants,
    filter states) or None. odometer, nhc, zupt, heading : the other aids, each None when
    absent. outages in time order.
    """

    rate: float | None
    position: Axes | None
    velocity: Axes | None = None
    position_markov: GnssMarkov | None = None
    outages: tuple[Outage, ...] = ()
    lever_arm: Axes | None = None
    lever_arm_uncertainty: Axes | None = None
    odometer: Odometer | None = None
    nhc: Nhc | None = None
    zupt: Zupt | None = None
    heading: Heading | None = None

    @property
    def gnss(self) -> bool:
        """Whether there is a GNSS receiver (position fixes)."""
        return self.rate is not None

    @property
    def kinds(self) -> tuple[str, ...]:
        """The aid kinds present, in ``AID_KINDS`` order (a dual-antenna heading is "gnss")."""
        present = {"gnss": self.gnss or (self.heading is not None and self.heading.kind == "gnss"),
                   "odometer": self.odometer is not None, "nhc": self.nhc is not None,
                   "zupt": self.zupt is not None,
                   "heading": self.heading is not None and self.heading.kind == "heading"}
        return tuple(kind for kind in AID_KINDS if present[kind])

    def without(self, kind: str) -> Aiding:
        """The same aiding with one aid kind removed ("gnss": the receiver, its dual-antenna
        heading included; "heading": every heading fix). The outages stay as they are."""
        if kind == "gnss":
            heading = self.heading if self.heading is not None and self.heading.kind != "gnss" else None
            return replace(self, rate=None, position=None, velocity=None, position_markov=None,
                           lever_arm=None, lever_arm_uncertainty=None, heading=heading)
        if kind == "heading":
            return replace(self, heading=None)
        return replace(self, **{kind: None})


@dataclass(frozen=True)
class Requirement:
    """One requirement: metric name, time [s], limit [SI], and both as the user wrote them."""

    metric: str
    at: float
    limit: float
    at_text: str
    limit_text: str

    @property
    def limit_unit(self) -> str:
        """The unit the user wrote the limit in, used to display values ("nmi")."""
        from budget.spec.units import unit_of

        return unit_of(self.limit_text)


@dataclass(frozen=True)
class InputLine:
    """A spec value as written beside what the model uses, for the report's inputs table."""

    key: str
    written: str
    si: str
    origin: str


@dataclass(frozen=True)
class Spec:
    """A whole analysis, in SI. ``path`` and ``sha256`` identify the file it came from."""

    path: str
    sha256: str
    title: str
    description: str
    mission: Mission
    imu: Imu
    alignment: Alignment
    vertical: Vertical
    requirements: tuple[Requirement, ...]
    inputs: tuple[InputLine, ...] = ()
    aiding: Aiding | None = None
