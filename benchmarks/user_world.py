"""A world written as an outsider would (issues 23 and 24): raw MJCF text, nothing from `dcbf_zoo`.

Objects `item0`, `item1`, ... (cylinders, boxes, bottles with a neck), a 2.5 cm mocap sphere
`pusher`, a table off the origin. Only the writing: `benchmarks/user_loop.py` runs the filter.

A task is laid out with the travel along +x (start left of the objects, goal right of them, the
straight path through them), then turned about the table's centre by the task's heading, given in
degrees (or a name of `HEADINGS`). The writer draws no heading: a "random" one is the runner's
(`user_loop.task_heading`, the package's heading stream), passed here in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from table_mjcf import PUSHER_RADIUS, START_MARGIN, TABLE_FRICTION, TIMESTEP, exact, table_mjcf  # noqa: F401 (the writers' shared table)
PATH_FRACTION = 0.6  # Start and goal lie across the middle 60% of the area's width.
PLACEMENT_GAP = 0.005  # Least clearance between two objects as placed, m.
HEADINGS = {"+x": 0.0, "+y": 90.0, "45": 45.0, "-x": 180.0}  # the issue tables' names, degrees ("random": the runner's)

SHAPES = ("cylinder", "box", "necked")
NECK_RADIUS = 0.38  # A necked bottle's neck radius, as a share of its body's radius.
BODY_SHARE = 0.62  # A necked bottle's body cylinder, as a share of its height (the neck is the rest).
NECK_MASS = 0.12  # The share of a necked bottle's mass in its neck.


@dataclass(frozen=True)
class ItemKind:
    """One kind of object: each object of the kind draws its size and mass uniformly from these ranges."""

    shape: str = "cylinder"  # cylinder; box (two half sides drawn apart, turned about its axis); necked (two geoms)
    radius: tuple[float, float] = (0.04, 0.04)  # a cylinder's or a bottle body's radius, a box's half sides, m
    height: tuple[float, float] = (0.2, 0.2)  # m
    mass: tuple[float, float] = (1.0, 1.0)  # kg
    share: float = 1.0  # relative frequency among a family's objects


@dataclass(frozen=True)
class UserFamily:
    """A family of user scenes: its kinds of objects, how many, where they stand, where the pusher meets them."""

    name: str
    kinds: tuple[ItemKind, ...]
    n_objects: int
    area: tuple[float, float]  # (along the travel, across it) of the rectangle holding every footprint, m
    push_height: float  # the pusher's centre above the table, m
    friction: tuple[float, float] = (0.5, 0.7)  # range of each object's sliding coefficient
    layout: str = "uniform"  # or clusters: objects gathered about `clusters` centres, `spread` m apart
    clusters: int = 3
    spread: float = 0.08
    centre: tuple[float, float] = (0.6, -0.1)  # the table's centre in the world, m


FAMILIES: dict[str, UserFamily] = {f.name: f for f in (
    UserFamily("thin-tall-bottles", (ItemKind(radius=(0.035, 0.035), height=(0.28, 0.28), mass=(0.6, 0.9)),), 30, (1.0, 0.8), push_height=0.12),
    UserFamily("four-sizes", (
        ItemKind(radius=(0.030, 0.035), height=(0.26, 0.29), mass=(0.5, 0.9)),  # slim
        ItemKind(radius=(0.048, 0.052), height=(0.19, 0.21), mass=(1.2, 1.8)),  # standard
        ItemKind(radius=(0.042, 0.048), height=(0.125, 0.145), mass=(0.8, 1.3)),  # squat
        ItemKind(radius=(0.055, 0.060), height=(0.21, 0.23), mass=(1.5, 2.0)),  # wide
    ), 30, (1.0, 0.9), push_height=0.12),
    UserFamily("short-jars", (ItemKind(radius=(0.04, 0.04), height=(0.14, 0.14), mass=(0.8, 1.2)),), 24, (0.9, 0.8), push_height=0.10),
    UserFamily("cartons", (ItemKind("box", radius=(0.033, 0.045), height=(0.18, 0.25), mass=(0.5, 1.0)),), 26, (1.0, 0.8), push_height=0.10),
    UserFamily("light-plastic", (ItemKind(radius=(0.035, 0.045), height=(0.20, 0.26), mass=(0.15, 0.3)),), 24, (0.9, 0.8), push_height=0.10),
    UserFamily("soda-cans", (ItemKind(radius=(0.033, 0.033), height=(0.122, 0.122), mass=(0.36, 0.40)),), 30, (0.9, 0.8), push_height=0.06),
    UserFamily("wine-cluster", (
        ItemKind("necked", radius=(0.036, 0.038), height=(0.29, 0.30), mass=(1.2, 1.4)),  # bordeaux
        ItemKind("necked", radius=(0.039, 0.041), height=(0.28, 0.29), mass=(1.3, 1.5)),  # burgundy
        ItemKind("necked", radius=(0.043, 0.045), height=(0.29, 0.30), mass=(1.5, 1.8)),  # sparkling
    ), 20, (1.0, 0.8), push_height=0.11, layout="clusters"),
    UserFamily("training-size-bottles", (ItemKind(radius=(0.05, 0.05), height=(0.20, 0.20), mass=(1.3, 2.0)),), 20, (1.0, 0.8), push_height=0.12),
)}
"""The families of the issue tables (issue 23's seven; issue 24's training-size bottles, the paper's
bottle written as a user would). Sizes in metres, masses in kg."""


def user_family(family: str | UserFamily) -> UserFamily:
    """A family by name (`FAMILIES`), or the one given."""
    if isinstance(family, UserFamily) or family in FAMILIES:
        return family if isinstance(family, UserFamily) else FAMILIES[family]
    raise ValueError(f"user scene family {family!r}: expected one of {', '.join(FAMILIES)}")


@dataclass(frozen=True)
class UserTask:
    """One scene and its reach task, in world coordinates. N objects."""

    family: UserFamily
    seed: int
    heading_deg: float  # the layout's turn, degrees counter-clockwise (0: travel along +x)
    shape: tuple[str, ...]  # (N,) `SHAPES`
    size: np.ndarray  # (N, 3) half sides along the object's own x and y (a radius twice), height, m
    mass: np.ndarray  # (N,) kg
    friction: np.ndarray  # (N,) sliding coefficients
    positions: np.ndarray  # (N, 2) each object's axis on the table, m
    yaw: np.ndarray  # (N,) each object's turn about its own axis, rad
    start: np.ndarray  # (2,) m
    goal: np.ndarray  # (2,) m
    centre: np.ndarray  # (2,) the table's centre, the point tasks turn about, m

    def __post_init__(self) -> None:
        for name in ("size", "mass", "friction", "positions", "yaw", "start", "goal", "centre"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))

    @property
    def n_objects(self) -> int:
        return len(self.positions)


def _footprint(shape: tuple[str, ...], size: np.ndarray) -> np.ndarray:
    """(N,) a box's half diagonal, a round object's radius."""
    return np.where(np.array(shape) == "box", np.hypot(size[:, 0], size[:, 1]), size[:, 0])


def turned(task: UserTask, degrees: float) -> UserTask:
    """The task turned about its table's centre by `degrees` counter-clockwise, objects' own turns too."""
    a = math.radians(degrees)
    turn = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    about = lambda p: (np.asarray(p) - task.centre) @ turn.T + task.centre  # noqa: E731 - (..., 2) -> (..., 2)
    return replace(task, heading_deg=task.heading_deg + degrees, positions=about(task.positions), yaw=task.yaw + a, start=about(task.start), goal=about(task.goal))


def heading_degrees(heading: float | str) -> float:
    """Degrees: those given, or those named in `HEADINGS`. ValueError for anything else ("random" too:
    the writer draws nothing; the runner resolves it to degrees)."""
    heading = HEADINGS.get(heading, heading) if isinstance(heading, str) else heading
    try:
        degrees = float(heading)
    except (TypeError, ValueError):
        degrees = math.nan
    if math.isfinite(degrees):
        return degrees
    raise ValueError(f"heading {heading!r}: expected finite degrees or one of {', '.join(HEADINGS)}")


def make_task(family: str | UserFamily, seed: int, heading: float | str = 0.0) -> UserTask:
    """The task of `seed` in `family` (the same layout at every heading), turned by `heading`
    degrees counter-clockwise (or a name of `HEADINGS`: `heading_degrees`)."""
    fam = user_family(family)
    rng = np.random.default_rng(seed)
    shares = np.array([k.share for k in fam.kinds], dtype=np.float64)
    which = rng.choice(len(fam.kinds), size=fam.n_objects, p=shares / shares.sum())
    shape = tuple(fam.kinds[k].shape for k in which)
    size, mass = _draw_sizes(fam, which, rng)
    friction = rng.uniform(*fam.friction, size=fam.n_objects)
    yaw = np.where(np.array(shape) == "box", rng.uniform(0.0, math.pi, size=fam.n_objects), 0.0)
    local = _place(_footprint(shape, size), fam, rng)
    start, goal = _path(local, _footprint(shape, size), fam, rng)
    centre = np.array(fam.centre, dtype=np.float64)
    task = UserTask(fam, seed, 0.0, shape, size, mass, friction, local + centre, yaw, start + centre, goal + centre, centre)
    return turned(task, heading_degrees(heading))


def _draw_sizes(fam: UserFamily, which: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) sizes and (N,) masses, each uniform in its kind's ranges; a box's two sides drawn apart."""
    kinds = [fam.kinds[k] for k in which]
    bounds = lambda name: np.array([getattr(k, name) for k in kinds]).T  # noqa: E731 - (2, N) low, high
    half_x = rng.uniform(*bounds("radius"))
    half_y = np.where([k.shape == "box" for k in kinds], rng.uniform(*bounds("radius")), half_x)
    height = rng.uniform(*bounds("height"))
    return np.column_stack([half_x, half_y, height]), rng.uniform(*bounds("mass"))


def _place(footprint: np.ndarray, fam: UserFamily, rng: np.random.Generator, batch: int = 128, batches: int = 60) -> np.ndarray:
    """(N, 2) places about the area's centre, inside it, PLACEMENT_GAP apart; largest first; uniform or clustered."""
    n, half = len(footprint), np.array(fam.area) / 2
    if fam.layout == "clusters":
        centres = rng.uniform(-half * 0.6, half * 0.6, size=(fam.clusters, 2))[rng.integers(fam.clusters, size=n)]
    placed = np.full((n, 2), np.nan)
    for i in np.argsort(-footprint, kind="stable"):
        bound = half - footprint[i]
        if np.any(bound <= 0):
            raise ValueError(f"UserFamily {fam.name!r}: area {fam.area} is smaller than an object of footprint {footprint[i]:.3f} m")
        done = ~np.isnan(placed[:, 0])
        for attempt in range(batches):
            if fam.layout == "clusters":
                spread = fam.spread * (1 + 0.25 * attempt)  # a full cluster grows outwards
                tries = np.clip(centres[i] + rng.normal(0.0, spread, size=(batch, 2)), -bound, bound)
            else:
                tries = rng.uniform(-bound, bound, size=(batch, 2))
            gaps = np.linalg.norm(tries[:, None] - placed[done][None], axis=-1) - footprint[done] - footprint[i]
            fits = np.flatnonzero(np.all(gaps >= PLACEMENT_GAP, axis=1))
            if len(fits):
                placed[i] = tries[fits[0]]
                break
        else:
            raise ValueError(f"UserFamily {fam.name!r}: could not place {n} objects in {fam.area} m; enlarge the area")
    return placed


def _path(local: np.ndarray, footprint: np.ndarray, fam: UserFamily, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal at heading 0 beyond the area's ends, redrawn until the straight path would hit an object."""
    end, across = fam.area[0] / 2 + START_MARGIN, PATH_FRACTION * fam.area[1] / 2
    for _ in range(1000):
        start = np.array([-end, rng.uniform(-across, across)])
        goal = np.array([end, rng.uniform(-across, across)])
        ab = goal - start
        t = np.clip((local - start) @ ab / float(ab @ ab), 0.0, 1.0)
        if np.any(np.linalg.norm(local - (start + t[:, None] * ab), axis=1) < 0.8 * (footprint + PUSHER_RADIUS)):
            return start, goal
    return np.array([-end, local[0, 1]]), np.array([end, local[0, 1]])  # straight through the first object


def task_mjcf(task: UserTask) -> str:
    """The scene: a table top, a mocap sphere `pusher` at the start, free bodies `item0..` (origins at mid-height)."""
    fam = task.family
    items = "\n    ".join(_item_xml(i, task, exact) for i in range(task.n_objects))
    return table_mjcf(f"user_{fam.name}", fam.area, task.centre, task.start, fam.push_height, items)


def _item_xml(i: int, task: UserTask, g) -> str:
    (x, y), (a, b, h), yaw = task.positions[i], task.size[i], task.yaw[i]
    quat = f"{g(math.cos(yaw / 2))} 0 0 {g(math.sin(yaw / 2))}"
    props = f'friction="{g(task.friction[i])} 0.005 0.0001" rgba="0.75 0.3 0.2 1"'
    shape, m = task.shape[i], task.mass[i]
    if shape == "box":
        geoms = f'<geom type="box" size="{g(a)} {g(b)} {g(h / 2)}" mass="{g(m)}" {props}/>'
    elif shape == "cylinder":
        geoms = f'<geom type="cylinder" size="{g(a)} {g(h / 2)}" mass="{g(m)}" {props}/>'
    else:  # a body cylinder from the base, a neck above it
        body, neck = BODY_SHARE * h, (1 - BODY_SHARE) * h
        geoms = (f'<geom type="cylinder" pos="0 0 {g(body / 2 - h / 2)}" size="{g(a)} {g(body / 2)}" mass="{g((1 - NECK_MASS) * m)}" {props}/>'
                 f'<geom type="cylinder" pos="0 0 {g(h / 2 - neck / 2)}" size="{g(NECK_RADIUS * a)} {g(neck / 2)}" mass="{g(NECK_MASS * m)}" {props}/>')
    return f'<body name="item{i}" pos="{g(x)} {g(y)} {g(h / 2)}" quat="{quat}"><freejoint/>{geoms}</body>'
