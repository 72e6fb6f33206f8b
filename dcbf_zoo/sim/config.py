"""Scene configuration: the table, the bottles' distributions, the end effector, the physics.

Every field is checked when the config is made; an out-of-range value raises
:class:`SceneConfigError` naming the field, its value and the allowed range.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

from dcbf_zoo.configs import from_known_fields
from dcbf_zoo.sim.heading import HEADING_LIMIT, NO_TURN
from dcbf_zoo.sim.object_library import LibraryError, library_objects, parse_up

# Random sequential placement of equal discs stalls well before the jamming limit (~0.547 of
# the area covered); 0.40 is reached in a few hundred tries per bottle at any N we allow.
MAX_COVERAGE = 0.40
MAX_OBJECTS = 2000


class SceneConfigError(ValueError):
    """A scene setting is out of its allowed range."""


def _check_range(name: str, value: float, low: float, high: float, owner: str = "SceneConfig") -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high):
        raise SceneConfigError(f"{owner}.{name}={value!r} is out of range: expected a number in [{low}, {high}]")


def _check_interval(name: str, value: tuple[float, float], low: float, high: float, owner: str = "SceneConfig") -> None:
    if len(value) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
        raise SceneConfigError(f"{owner}.{name}={value!r}: expected a pair (low, high) of finite numbers")
    if not (low <= value[0] <= value[1] <= high):
        raise SceneConfigError(
            f"{owner}.{name}={value!r} is out of range: expected low <= high, both in [{low}, {high}]"
        )


FRICTION_CONES = ("pyramidal", "elliptic")
"""MuJoCo's two friction cones (`SceneConfig.friction_cone`)."""

LAYOUTS = ("uniform", "rows", "clusters")
"""How objects stand: uniformly at random (the paper's), in rows with small gaps (a pantry
shelf), or in clusters."""


@dataclass(frozen=True)
class ObjectKind:
    """One kind of object in a scene family: each object is of a kind drawn by `share`, its
    radius, height and mass drawn uniformly from the kind's ranges, per object per episode."""

    radius: tuple[float, float] = (0.05, 0.05)
    """Range of radii, m."""
    height: tuple[float, float] = (0.20, 0.20)
    """Range of heights, m."""
    mass: tuple[float, float] = (1.3, 2.0)
    """Range of masses, kg."""
    share: float = 1.0
    """Relative frequency of this kind among a scene's objects."""

    def __post_init__(self) -> None:
        for name in ("radius", "height", "mass"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        _check_interval("radius", self.radius, 0.005, 0.5, owner="ObjectKind")
        _check_interval("height", self.height, 0.01, 2.0, owner="ObjectKind")
        _check_interval("mass", self.mass, 1e-3, 100.0, owner="ObjectKind")
        _check_range("share", self.share, 1e-9, 1e9, owner="ObjectKind")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ObjectKind:
        return from_known_fields(cls, values, SceneConfigError)


FAMILY_DEFAULTS: dict[str, Any] = {
    "kinds": (), "layout": "uniform", "row_gap": (0.005, 0.03), "row_spacing": (0.02, 0.04), "clusters": 3, "cluster_spread": 0.08,
    "objects_from": (), "object_names": (), "object_up": (),
}
"""The scene-family fields and their defaults. A config at these defaults is the paper's scene,
and its dict leaves them out, so that every config written before they existed reads, hashes
and collects as it did."""
TASK_DEFAULTS: dict[str, Any] = {"heading": NO_TURN, "friction_cone": "pyramidal", "path_length": 0.0, "path_band": (-0.6, 0.6)}
"""The task and physics fields added after the first datasets, and their defaults: left out of
the dict at them, as the scene-family fields are."""
OTHERS = ("none", "hand")
"""What moves objects besides the robot (`SceneConfig.others`): nothing (the paper's scene), or a
person's hand (a kinematic box) sweeping a lane of the table on a scripted path (`dcbf_zoo.sim.others`)."""
OTHERS_DEFAULTS: dict[str, Any] = {"others": "none", "hand_lane": 0.8, "hand_speed": 0.075}
"""The fields of what moves objects besides the robot, left out of the dict at their defaults."""
LATER_DEFAULTS: dict[str, Any] = {**FAMILY_DEFAULTS, **TASK_DEFAULTS, **OTHERS_DEFAULTS}
"""Every field a config's dict leaves out at its default."""


@dataclass(frozen=True)
class SceneConfig:
    """One clutter scene family. Lengths in metres, masses in kg, times in seconds."""

    n_objects: int = 4
    """Number of bottles on the table."""
    area: tuple[float, float] = (1.0, 1.0)
    """Size (x, y) of the rectangle, centred on the origin, that holds the bottles' centres' discs."""
    table_margin: float = 0.1
    """Table beyond the bottle area on each side; start and goal lie in this margin."""
    bottle_radius: float = 0.05
    """Radius of every bottle (stored per object, so later scenes may vary it)."""
    bottle_height: float = 0.20
    """Height of every bottle (stored per object)."""
    mass_range: tuple[float, float] = (1.3, 2.0)
    """Uniform range of each bottle's mass, drawn per bottle per episode."""
    static_friction_range: tuple[float, float] = (0.5, 0.7)
    """The paper's static friction range, drawn per bottle per episode."""
    dynamic_friction_range: tuple[float, float] = (0.3, 0.49)
    """The paper's dynamic friction range, drawn per bottle per episode."""
    placement_gap: float = 0.005
    """Minimum clearance between two bottles when they are placed."""
    ee_radius: float = 0.02
    """Radius of the spherical end effector."""
    ee_height: float = 0.12
    """Height of the end effector's centre above the table (where it pushes a bottle)."""
    max_step: float = 0.01
    """Longest waypoint displacement per control step; longer actions are clipped to it."""
    timestep: float = 0.002
    """MuJoCo integration timestep."""
    substeps: int = 20
    """MuJoCo steps per control step (control period = timestep * substeps)."""
    settle_steps: int = 50
    """MuJoCo steps run at reset so that the bottles rest on the table before the first action."""
    sleep: bool = False
    """Let MuJoCo put resting bottles to sleep: about 10x faster in large scenes, but a state
    restored with `set_state` then no longer replays bit for bit, so data collection keeps it off."""
    kinds: tuple[ObjectKind, ...] = ()
    """Kinds of objects drawn per object (sizes and masses from each kind's ranges); none: every
    object is a bottle of `bottle_radius`, `bottle_height` and a mass from `mass_range`."""
    layout: str = "uniform"
    """uniform, rows or clusters (`LAYOUTS`)."""
    row_gap: tuple[float, float] = (0.005, 0.03)
    """rows: range of the gap between neighbours in a row, drawn per gap, m."""
    row_spacing: tuple[float, float] = (0.02, 0.04)
    """rows: range of the gap between one row and the next, drawn per row, m."""
    clusters: int = 3
    """clusters: how many cluster centres, drawn uniformly in the area."""
    cluster_spread: float = 0.08
    """clusters: standard deviation of an object's position about its cluster's centre, m."""
    objects_from: tuple[str, ...] = ()
    """Object models to draw the objects from instead of `kinds`: folders of MJCF files or installed
    packages of them (e.g. libero:2), read by `dcbf_zoo.sim.object_library`; each object is one of
    them, drawn uniformly, with its geometry, mass and friction as modelled."""
    object_names: tuple[str, ...] = ()
    """With objects_from: the models to draw from, by name (default: every object the sources hold)."""
    object_up: tuple[str, ...] = ()
    """With objects_from: up axes stated per model, NAME=x,y,z in the model's frame (a pattern on the
    name or file may stand for NAME); otherwise each stands as it rests from its modelled pose."""
    heading: tuple[float, float] = NO_TURN
    """Range (low, high) of the heading a task is travelled at, degrees in [-360, 360]: the whole
    world turned about the table's centre, drawn per episode from its seed (`dcbf_zoo.sim.heading`);
    (0, 0) is the paper's, along +x, and (-180, 180) uniform over the circle."""
    friction_cone: str = "pyramidal"
    """MuJoCo's friction cone: pyramidal (MuJoCo's default and every shipped dataset's) has its
    edges along the world's x and y, so a bottle sliding along a diagonal drags with about 1/sqrt(2)
    of its friction and the physics depends on the heading; elliptic is the same at every heading."""
    path_length: float = 0.0
    """0: a task's start and goal lie in the margins on either side of the area, its path across the
    whole of it (the paper's); else the length, m, of the path along x, centred, its ends inside the
    area with every object moved clear of them (a long counter: `dcbf_zoo.sim.tasks`)."""
    path_band: tuple[float, float] = (-0.6, 0.6)
    """Range of the start's and the goal's y (each drawn on its own), as fractions of the area's half
    width: the middle 60% by default; a counter worked from its near side, e.g. (-0.9, -0.45)."""
    others: str = "none"
    """What moves objects besides the robot: none, or hand (`OTHERS`): a kinematic box, low on the
    table, sweeping the lane at y = hand_lane back and forth along the area's length at hand_speed."""
    hand_lane: float = 0.8
    """others=hand: the y of the hand's lane in the scene's frame (before its heading), m."""
    hand_speed: float = 0.075
    """others=hand: the hand's speed along its lane, m/s (0: it stands still at the lane's start)."""

    def __post_init__(self) -> None:
        if isinstance(self.n_objects, bool) or not isinstance(self.n_objects, int):
            raise SceneConfigError(f"SceneConfig.n_objects={self.n_objects!r}: expected an integer")
        self._check_family()
        self._check_task_and_others()
        if not isinstance(self.heading, (tuple, list)):
            raise SceneConfigError(f"SceneConfig.heading={self.heading!r}: expected a pair (low, high) of degrees")
        _check_interval("heading", tuple(self.heading), -HEADING_LIMIT, HEADING_LIMIT)
        object.__setattr__(self, "heading", tuple(float(v) for v in self.heading))
        if self.friction_cone not in FRICTION_CONES:
            raise SceneConfigError(f"SceneConfig.friction_cone={self.friction_cone!r}: expected one of {', '.join(FRICTION_CONES)}")
        object.__setattr__(self, "area", tuple(float(v) for v in self.area))
        for name in ("mass_range", "static_friction_range", "dynamic_friction_range"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        if len(self.area) != 2:
            raise SceneConfigError(f"SceneConfig.area={self.area!r}: expected a pair (x size, y size) in metres")
        _check_range("area[0]", self.area[0], 0.05, 20.0)
        _check_range("area[1]", self.area[1], 0.05, 20.0)
        _check_range("table_margin", self.table_margin, 0.0, 5.0)
        _check_range("bottle_radius", self.bottle_radius, 0.005, 0.5)
        _check_range("bottle_height", self.bottle_height, 0.01, 2.0)
        _check_interval("mass_range", self.mass_range, 1e-3, 100.0)
        _check_interval("static_friction_range", self.static_friction_range, 0.0, 5.0)
        _check_interval("dynamic_friction_range", self.dynamic_friction_range, 0.0, 5.0)
        _check_range("placement_gap", self.placement_gap, 0.0, 1.0)
        _check_range("ee_radius", self.ee_radius, 0.001, 0.5)
        _check_range("ee_height", self.ee_height, self.ee_radius, 2.0)
        _check_range("max_step", self.max_step, 1e-4, 0.01)
        _check_range("timestep", self.timestep, 1e-4, 0.01)
        _check_range("substeps", self.substeps, 1, 1000)
        _check_range("settle_steps", self.settle_steps, 0, 100000)
        if self.table_margin < 2 * self.ee_radius + 0.01:
            raise SceneConfigError(
                f"SceneConfig.table_margin={self.table_margin} is too small: start and goal lie in the middle of "
                f"the margin, so it must be at least 2 * ee_radius + 0.01 = {2 * self.ee_radius + 0.01:.3f} m"
            )
        capacity = self.capacity() if not self.objects_from else MAX_OBJECTS  # a library's sizes: placement says when they do not fit
        if not 1 <= self.n_objects <= min(capacity, MAX_OBJECTS):
            needed = math.sqrt(self.n_objects * self._footprint() / MAX_COVERAGE)
            raise SceneConfigError(
                f"SceneConfig.n_objects={self.n_objects} is out of range: an area of {self.area[0]} x {self.area[1]} m "
                f"holds 1 to {min(capacity, MAX_OBJECTS)} {'bottles of radius ' + str(self.bottle_radius) + ' m' if not self.kinds else 'objects of these kinds'}; "
                f"for {self.n_objects} bottles use an area of at least {needed:.2f} x {needed:.2f} m"
            )

    def _check_family(self) -> None:
        kinds = []
        for k, kind in enumerate(self.kinds if isinstance(self.kinds, (tuple, list)) else [self.kinds]):
            try:
                kinds.append(kind if isinstance(kind, ObjectKind) else ObjectKind.from_dict(dict(kind)))
            except (SceneConfigError, TypeError, ValueError) as error:
                text = str(error)
                named = text.replace("ObjectKind.", f"SceneConfig.kinds[{k}].")
                raise SceneConfigError(named if named != text else f"SceneConfig.kinds[{k}]: {text}") from None
        object.__setattr__(self, "kinds", tuple(kinds))
        if self.layout not in LAYOUTS:
            raise SceneConfigError(f"SceneConfig.layout={self.layout!r}: expected one of {', '.join(LAYOUTS)}")
        for name in ("row_gap", "row_spacing"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
            _check_interval(name, getattr(self, name), 0.0, 1.0)
        if isinstance(self.clusters, bool) or not isinstance(self.clusters, int) or not 1 <= self.clusters <= 100:
            raise SceneConfigError(f"SceneConfig.clusters={self.clusters!r} is out of range: expected an integer in [1, 100]")
        _check_range("cluster_spread", self.cluster_spread, 0.001, 10.0)
        self._check_library()

    def _check_library(self) -> None:
        """objects_from, object_names and object_up: tuples of non-empty strings, names once each,
        ups parseable; a library instead of kinds, never both."""
        for name in ("objects_from", "object_names", "object_up"):
            value = getattr(self, name)
            value = (value,) if isinstance(value, str) else value
            if not isinstance(value, (tuple, list)) or not all(isinstance(v, str) and v.strip() for v in value):
                raise SceneConfigError(f"SceneConfig.{name}={value!r}: expected a list of non-empty strings")
            object.__setattr__(self, name, tuple(value))
        if (self.object_names or self.object_up) and not self.objects_from:
            raise SceneConfigError("SceneConfig.object_names and object_up name models of a library: set SceneConfig.objects_from too")
        if self.objects_from and self.kinds:
            raise SceneConfigError("SceneConfig.objects_from and SceneConfig.kinds both say what the objects are: give one of them")
        if len(set(self.object_names)) != len(self.object_names):
            raise SceneConfigError(f"SceneConfig.object_names={self.object_names!r}: a name appears twice")
        try:
            parse_up(self.object_up)
        except LibraryError as error:
            raise SceneConfigError(f"SceneConfig.object_up: {error}") from None

    def _check_task_and_others(self) -> None:
        """path_length, path_band, others and the hand's lane and speed: in range, the path inside the
        area and the lane on the table."""
        if not isinstance(self.path_band, (tuple, list)):
            raise SceneConfigError(f"SceneConfig.path_band={self.path_band!r}: expected a pair (low, high) of fractions of the half width")
        object.__setattr__(self, "path_band", tuple(float(v) for v in self.path_band))
        _check_interval("path_band", self.path_band, -1.0, 1.0)
        _check_range("path_length", self.path_length, 0.0, 20.0)
        area = tuple(self.area) if isinstance(self.area, (tuple, list)) else ()
        if self.path_length and len(area) == 2 and self.path_length > area[0] - 2 * (self.ee_radius + 0.01):
            raise SceneConfigError(
                f"SceneConfig.path_length={self.path_length} m does not fit inside the area's {area[0]} m length: "
                f"expected at most {area[0] - 2 * (self.ee_radius + 0.01):.3f} m, or 0 for a path across the whole area"
            )
        if self.others not in OTHERS:
            raise SceneConfigError(f"SceneConfig.others={self.others!r}: expected one of {', '.join(OTHERS)}")
        _check_range("hand_speed", self.hand_speed, 0.0, 1.0)
        _check_range("hand_lane", self.hand_lane, -10.0, 10.0)
        if self.others != "none" and len(area) == 2 and abs(self.hand_lane) > area[1] / 2:
            raise SceneConfigError(
                f"SceneConfig.hand_lane={self.hand_lane} m is off the area: expected |hand_lane| <= {area[1] / 2:g} m (half the area's width)"
            )

    @property
    def largest_radius(self) -> float:
        """The largest radius an object of this family can have, m."""
        if self.objects_from:
            return max(o.radius for o in self.library_objects())
        return max((kind.radius[1] for kind in self.kinds), default=self.bottle_radius)

    @property
    def tallest(self) -> float:
        """The largest height an object of this family can have, m."""
        if self.objects_from:
            return max(o.height for o in self.library_objects())
        return max((kind.height[1] for kind in self.kinds), default=self.bottle_height)

    @property
    def shortest(self) -> float:
        """The smallest height an object of this family can have, m."""
        if self.objects_from:
            return min(o.height for o in self.library_objects())
        return min((kind.height[0] for kind in self.kinds), default=self.bottle_height)

    def library_objects(self) -> tuple:
        """The object models this family draws from (`objects_from`, `object_names`), in the order a
        scene's model index counts them; () without a library. Reads the library (once per process)."""
        if not self.objects_from:
            return ()
        try:
            return library_objects(self.objects_from, self.object_names, self.object_up)
        except LibraryError as error:
            raise SceneConfigError(str(error)) from None

    def _footprint(self) -> float:
        """The expected area an object takes with half the placement gap around it, m^2 (over the
        kinds' shares and uniform radii)."""
        c = self.placement_gap / 2
        if not self.kinds:
            return math.pi * (self.bottle_radius + c) ** 2

        def mean_square(a: float, b: float) -> float:  # E[(r + c)^2] for r uniform in [a, b]
            return (a + c) ** 2 if b - a < 1e-12 else ((b + c) ** 3 - (a + c) ** 3) / (3 * (b - a))

        shares = sum(kind.share for kind in self.kinds)
        return math.pi * sum(kind.share * mean_square(*kind.radius) for kind in self.kinds) / shares

    def capacity(self) -> int:
        """The most bottles this config's area holds (placement keeps coverage <= MAX_COVERAGE)."""
        return int(MAX_COVERAGE * self.area[0] * self.area[1] / self._footprint())

    @property
    def control_period(self) -> float:
        """Seconds of simulated time per control step."""
        return self.timestep * self.substeps

    @property
    def table_size(self) -> tuple[float, float]:
        """Full size (x, y) of the table top."""
        return (self.area[0] + 2 * self.table_margin, self.area[1] + 2 * self.table_margin)

    def with_objects(self, n_objects: int) -> SceneConfig:
        """The same scene family with another number of bottles."""
        return replace(self, n_objects=n_objects)

    def to_dict(self) -> dict[str, Any]:
        """Every field, but the scene-family and task fields at their defaults (`LATER_DEFAULTS`)."""
        values = asdict(self)
        for name, default in LATER_DEFAULTS.items():
            if getattr(self, name) == default:
                del values[name]
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SceneConfig:
        return from_known_fields(cls, values, SceneConfigError)


def friction_coefficient(static: float, dynamic: float) -> float:
    """MuJoCo's one sliding coefficient for a bottle with the paper's static and dynamic draws.

    MuJoCo's contact model uses one Coulomb coefficient both for sticking and for sliding. We
    use the midpoint of the two draws: a bottle at rest resists a push with slightly less than
    its static friction, and a sliding one drags with slightly more than its dynamic friction.
    With the paper's ranges this gives coefficients in [0.40, 0.595].
    """
    return 0.5 * (static + dynamic)

