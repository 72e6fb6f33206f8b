"""Scenes a user writes, and the closed loop a user runs on them (issues 23 and 24).

Everything else in the package measures a barrier on the scenes `dcbf_zoo.sim` builds. A user's
scene is not one of those: its objects have other names (`item0`, `item1`, ...), other shapes
(boxes, bottles with a neck), another pusher (a mocap sphere called `pusher`, 2.5 cm), and a
table of its own. This module writes such scenes as raw MJCF text, without the package's scene
builder, and runs the loop a new user would: a nominal straight to the goal, 1 cm per 40 ms
control step, filtered by `MujocoSafetyFilter(barrier, model, data, end_effector="pusher",
objects="item")`, the pusher moved by setting `data.mocap_pos`.

A task is laid out with the robot travelling along +x (start left of the objects, goal right of
them, the straight path through them), then the whole layout is turned about the table's centre
by the task's heading. "random" draws the heading per task from its seed, from a stream of its
own, so a task at a random heading is the heading-0 task turned.

Perception (issue 24) sits between MuJoCo and the filter, where `MujocoSafetyFilter(...,
perception=...)` puts it: the filter reads what a perception model reports of the objects, the
tipping judgement reads MjData. Any object with `observe(observation) -> observation` will do
(`dcbf_zoo.runtime.perception.Perception`, or a test's stand-in); one with `reset(seed=...)` is
reseeded from each task's seed, so a task's noise depends on its seed alone.
"""

from __future__ import annotations

import copy
import inspect
import math
import warnings
from dataclasses import dataclass, replace
from typing import Any, Protocol

import mujoco
import numpy as np

from dcbf_zoo.evaluation.benchmark import wilson
from dcbf_zoo.evaluation.closed_loop import published_barrier
from dcbf_zoo.jobs import run_jobs
from dcbf_zoo.runtime.envelope import EnvelopeWarning
from dcbf_zoo.rollout.episode import REST_SPEED, STALL_MOTION, STALL_WINDOW
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, SAFETY_THRESHOLD_DEG, step_budget

# -- the physics and the robot, as a user's scene sets them ------------------------------

TIMESTEP = 0.002
"""MuJoCo timestep, s (implicitfast, multi-point CCD: cylinders on a table stay still at rest)."""
SUBSTEPS = 20
"""MuJoCo steps per control step: a 40 ms control period."""
MAX_STEP = 0.01
"""Longest pusher waypoint move per control step, m (1 cm per 40 ms)."""
PUSHER_RADIUS = 0.025
"""The pusher sphere's radius, m (the package's own is 2 cm)."""
SETTLE_STEPS = 100
"""MuJoCo steps the objects rest on the table before the first control step."""
TABLE_FRICTION = 0.3
"""Below every object's: MuJoCo takes the larger of two geoms' coefficients, so the object's own counts."""
START_MARGIN = 0.1
"""The start and the goal lie this far outside the object area's ends, m."""
PATH_FRACTION = 0.6
"""Start and goal lie across the middle 60% of the area's width."""
PLACEMENT_GAP = 0.005
"""Least clearance between two objects as placed, m."""

# -- what an episode is judged by: the package's own rules (`rollout.episode`, `sim.tasks`) --
# tipped past SAFETY_THRESHOLD_DEG; reached within REACH_TOLERANCE; the episode stops when the
# pusher went less than STALL_MOTION over STALL_WINDOW steps while every object rests (REST_SPEED).

FROZEN_PATH = 0.01
"""Frozen: not reached, and the pusher travelled less than this over the last STALL_WINDOW steps, m."""

HEADINGS = {"+x": 0.0, "+y": 90.0, "45": 45.0, "-x": 180.0, "random": "random"}
"""The headings of the issue tables, by the names the benchmark prints."""
LAYOUT_TURN_STREAM = 23
"""An outsider's own stream, not the package's `sim.heading.HEADING_STREAM`: a "random" user
task's turn is drawn from the generator seeded by (seed, 23), apart from its layout's (the
committed user-scene figures were drawn so)."""


# -- the families -------------------------------------------------------------------------

SHAPES = ("cylinder", "box", "necked")
NECK_RADIUS = 0.38
"""A necked bottle's neck radius, as a share of its body's radius."""
BODY_SHARE = 0.62
"""A necked bottle's body cylinder, as a share of its height (the neck is the rest)."""
NECK_MASS = 0.12
"""The share of a necked bottle's mass in its neck."""


@dataclass(frozen=True)
class ItemKind:
    """One kind of object: each object of the kind draws its size and mass uniformly from these ranges."""

    shape: str = "cylinder"
    """cylinder; box (a carton: two half sides drawn apart, a random turn about its axis); necked
    (a wine bottle: a body cylinder and a narrower neck, two geoms in one body)."""
    radius: tuple[float, float] = (0.04, 0.04)
    """Radius of a cylinder or a necked bottle's body; half of each side of a box, m."""
    height: tuple[float, float] = (0.2, 0.2)
    """Height, m."""
    mass: tuple[float, float] = (1.0, 1.0)
    """Mass, kg."""
    share: float = 1.0
    """Relative frequency of the kind among a family's objects."""

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"ItemKind.shape={self.shape!r}: expected one of {', '.join(SHAPES)}")
        for name, low, high in (("radius", 0.005, 0.3), ("height", 0.01, 1.0), ("mass", 0.01, 50.0)):
            lo, hi = getattr(self, name)
            if not (low <= lo <= hi <= high):
                raise ValueError(f"ItemKind.{name}={(lo, hi)!r}: expected low <= high, both in [{low}, {high}]")
        if not self.share > 0:
            raise ValueError(f"ItemKind.share={self.share!r}: expected a positive number")


@dataclass(frozen=True)
class UserFamily:
    """A family of user scenes: its kinds of objects, how many, where they stand, where the pusher meets them."""

    name: str
    kinds: tuple[ItemKind, ...]
    n_objects: int
    """Objects per scene."""
    area: tuple[float, float]
    """(along the travel, across it) of the rectangle that holds every object's footprint, m."""
    push_height: float
    """Height of the pusher's centre above the table, m."""
    friction: tuple[float, float] = (0.5, 0.7)
    """Range of each object's MuJoCo sliding coefficient, drawn per object."""
    layout: str = "uniform"
    """uniform, or clusters (objects gathered about a few centres)."""
    clusters: int = 3
    """clusters: how many."""
    spread: float = 0.08
    """clusters: standard deviation of an object's place about its cluster's centre, m."""
    centre: tuple[float, float] = (0.6, -0.1)
    """The table's centre in the world, m: a user's table need not stand at the origin."""

    def __post_init__(self) -> None:
        if not self.kinds:
            raise ValueError(f"UserFamily {self.name!r}: expected at least one kind of object")
        if not (isinstance(self.n_objects, int) and self.n_objects >= 1):
            raise ValueError(f"UserFamily.n_objects={self.n_objects!r}: expected an integer >= 1")
        if self.layout not in ("uniform", "clusters"):
            raise ValueError(f"UserFamily.layout={self.layout!r}: expected uniform or clusters")
        if not PUSHER_RADIUS < self.push_height < 1.0:
            raise ValueError(f"UserFamily.push_height={self.push_height!r}: expected a height in ({PUSHER_RADIUS}, 1) m")


THIN_TALL = ItemKind("cylinder", radius=(0.035, 0.035), height=(0.28, 0.28), mass=(0.6, 0.9))
SLIM = ItemKind("cylinder", radius=(0.030, 0.035), height=(0.26, 0.29), mass=(0.5, 0.9))
STANDARD = ItemKind("cylinder", radius=(0.048, 0.052), height=(0.19, 0.21), mass=(1.2, 1.8))
SQUAT = ItemKind("cylinder", radius=(0.042, 0.048), height=(0.125, 0.145), mass=(0.8, 1.3))
WIDE = ItemKind("cylinder", radius=(0.055, 0.060), height=(0.21, 0.23), mass=(1.5, 2.0))
JAR = ItemKind("cylinder", radius=(0.04, 0.04), height=(0.14, 0.14), mass=(0.8, 1.2))
CARTON = ItemKind("box", radius=(0.033, 0.045), height=(0.18, 0.25), mass=(0.5, 1.0))
PLASTIC = ItemKind("cylinder", radius=(0.035, 0.045), height=(0.20, 0.26), mass=(0.15, 0.3))
CAN = ItemKind("cylinder", radius=(0.033, 0.033), height=(0.122, 0.122), mass=(0.36, 0.40))
TRAINING_SIZE = ItemKind("cylinder", radius=(0.05, 0.05), height=(0.20, 0.20), mass=(1.3, 2.0))
BORDEAUX = ItemKind("necked", radius=(0.036, 0.038), height=(0.29, 0.30), mass=(1.2, 1.4))
BURGUNDY = ItemKind("necked", radius=(0.039, 0.041), height=(0.28, 0.29), mass=(1.3, 1.5))
SPARKLING = ItemKind("necked", radius=(0.043, 0.045), height=(0.29, 0.30), mass=(1.5, 1.8))

FAMILIES: dict[str, UserFamily] = {
    f.name: f
    for f in (
        UserFamily("thin-tall-bottles", (THIN_TALL,), 30, (1.0, 0.8), push_height=0.12),
        UserFamily("four-sizes", (SLIM, STANDARD, SQUAT, WIDE), 30, (1.0, 0.9), push_height=0.12),
        UserFamily("short-jars", (JAR,), 24, (0.9, 0.8), push_height=0.10),
        UserFamily("cartons", (CARTON,), 26, (1.0, 0.8), push_height=0.10),
        UserFamily("light-plastic", (PLASTIC,), 24, (0.9, 0.8), push_height=0.10),
        UserFamily("soda-cans", (CAN,), 30, (0.9, 0.8), push_height=0.06),
        UserFamily("wine-cluster", (BORDEAUX, BURGUNDY, SPARKLING), 20, (1.0, 0.8), push_height=0.11, layout="clusters"),
        UserFamily("training-size-bottles", (TRAINING_SIZE,), 20, (1.0, 0.8), push_height=0.12),
    )
}
"""The families of the issue tables (issue 23's seven; issue 24's training-size bottles, the paper's
bottle written as a user would). Sizes in metres, masses in kg."""


def user_family(family: str | UserFamily) -> UserFamily:
    """A family by name (`FAMILIES`), or the family given."""
    if isinstance(family, UserFamily):
        return family
    if family not in FAMILIES:
        raise ValueError(f"user scene family {family!r}: expected one of {', '.join(FAMILIES)}")
    return FAMILIES[family]


# -- one task: the layout, turned -----------------------------------------------------------


@dataclass(frozen=True)
class UserTask:
    """One scene and its reach task, in world coordinates. N objects."""

    family: UserFamily
    seed: int
    heading_deg: float
    """The turn of the layout, degrees counter-clockwise (0: start left of the objects, goal right of them, travel along +x)."""
    shape: tuple[str, ...]
    """(N,) each object's shape (`SHAPES`)."""
    size: np.ndarray
    """(N, 3) half side along the object's own x, half side along its y (a cylinder's radius
    twice), height, m."""
    mass: np.ndarray
    """(N,) kg."""
    friction: np.ndarray
    """(N,) MuJoCo sliding coefficients."""
    positions: np.ndarray
    """(N, 2) each object's axis on the table, m."""
    yaw: np.ndarray
    """(N,) each object's turn about its own axis, rad (a box shows it)."""
    start: np.ndarray
    """(2,) the pusher's start, m."""
    goal: np.ndarray
    """(2,) the goal, m."""
    centre: np.ndarray
    """(2,) the table's centre, the point tasks turn about, m."""

    def __post_init__(self) -> None:
        n = len(self.positions)
        expected = {"size": (n, 3), "mass": (n,), "friction": (n,), "positions": (n, 2), "yaw": (n,), "start": (2,), "goal": (2,), "centre": (2,)}
        for name, shape in expected.items():
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != shape or not np.all(np.isfinite(value)):
                raise ValueError(f"UserTask.{name}: expected finite values of shape {shape}, got shape {value.shape}")
            object.__setattr__(self, name, value)
        if len(self.shape) != n or any(s not in SHAPES for s in self.shape):
            raise ValueError(f"UserTask.shape={self.shape!r}: expected {n} names from {SHAPES}")

    @property
    def n_objects(self) -> int:
        return len(self.positions)

    @property
    def footprint(self) -> np.ndarray:
        """(N,) radius of the disc each object stands in, m."""
        return _footprint(self.shape, self.size)


def _footprint(shape: tuple[str, ...], size: np.ndarray) -> np.ndarray:
    """(N,) a box's half diagonal, a round object's radius."""
    return np.where(np.array(shape) == "box", np.hypot(size[:, 0], size[:, 1]), size[:, 0])


def turned(task: UserTask, degrees: float) -> UserTask:
    """The task turned about its table's centre by `degrees` counter-clockwise: objects (and their
    own turns), start and goal."""
    a = math.radians(degrees)
    turn = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    about = lambda p: (np.asarray(p) - task.centre) @ turn.T + task.centre  # noqa: E731 - (..., 2) -> (..., 2)
    return replace(
        task,
        heading_deg=task.heading_deg + degrees,
        positions=about(task.positions),
        yaw=task.yaw + math.radians(degrees),
        start=about(task.start),
        goal=about(task.goal),
    )


def task_heading(heading: float | str, seed: int) -> float:
    """Degrees: the heading given, or, for "random", one drawn uniformly over the circle from the seed."""
    if heading == "random":
        return float(np.random.default_rng([seed, LAYOUT_TURN_STREAM]).uniform(0.0, 360.0))
    if isinstance(heading, str):
        if heading in HEADINGS:
            return task_heading(HEADINGS[heading], seed)
        try:
            heading = float(heading)
        except ValueError:
            raise ValueError(f"heading {heading!r}: expected degrees, one of {', '.join(HEADINGS)}") from None
    if not (isinstance(heading, (int, float)) and math.isfinite(heading)):
        raise ValueError(f"heading {heading!r}: expected finite degrees or 'random'")
    return float(heading)


def make_task(family: str | UserFamily, seed: int, heading: float | str = 0.0) -> UserTask:
    """The task of `seed` in `family`, turned to `heading` (degrees, 0 = travel along +x, or
    "random"). The same seed always gives the same layout, whatever the heading."""
    fam = user_family(family)
    rng = np.random.default_rng(seed)
    which = rng.choice(len(fam.kinds), size=fam.n_objects, p=_shares(fam))
    shape = tuple(fam.kinds[k].shape for k in which)
    size, mass = _draw_sizes(fam, which, rng)
    friction = rng.uniform(*fam.friction, size=fam.n_objects)
    yaw = np.where(np.array(shape) == "box", rng.uniform(0.0, math.pi, size=fam.n_objects), 0.0)
    local = _place(_footprint(shape, size), fam, rng)
    start, goal = _path(local, _footprint(shape, size), fam, rng)
    centre = np.array(fam.centre, dtype=np.float64)
    task = UserTask(fam, seed, 0.0, shape, size, mass, friction, local + centre, yaw, start + centre, goal + centre, centre)
    return turned(task, task_heading(heading, seed))


def _shares(fam: UserFamily) -> np.ndarray:
    shares = np.array([k.share for k in fam.kinds], dtype=np.float64)
    return shares / shares.sum()


def _draw_sizes(fam: UserFamily, which: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) sizes and (N,) masses, each uniform in its kind's ranges; a box's two sides drawn apart."""
    kinds = [fam.kinds[k] for k in which]
    bounds = lambda name: np.array([getattr(k, name) for k in kinds]).T  # noqa: E731 - (2, N) low, high
    half_x = rng.uniform(*bounds("radius"))
    half_y = np.where([k.shape == "box" for k in kinds], rng.uniform(*bounds("radius")), half_x)
    height = rng.uniform(*bounds("height"))
    return np.column_stack([half_x, half_y, height]), rng.uniform(*bounds("mass"))


def _place(footprint: np.ndarray, fam: UserFamily, rng: np.random.Generator, batch: int = 128, batches: int = 60) -> np.ndarray:
    """(N, 2) places about the area's centre, each object's footprint inside the area and clear of
    the others by PLACEMENT_GAP; largest first. Uniform, or normal about a cluster centre each."""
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
    """Start and goal at heading 0, beyond the area's ends along x, redrawn until the straight path
    passes near enough some object for the pusher to hit it."""
    end, across = fam.area[0] / 2 + START_MARGIN, PATH_FRACTION * fam.area[1] / 2
    for _ in range(1000):
        start = np.array([-end, rng.uniform(-across, across)])
        goal = np.array([end, rng.uniform(-across, across)])
        if np.any(_distance_to_segment(local, start, goal) < 0.8 * (footprint + PUSHER_RADIUS)):
            return start, goal
    return np.array([-end, local[0, 1]]), np.array([end, local[0, 1]])  # straight through the first object


def _distance_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distance of (N, 2) points to the segment a-b."""
    ab = b - a
    t = np.clip((points - a) @ ab / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


# -- the MJCF ------------------------------------------------------------------------------


def task_mjcf(task: UserTask) -> str:
    """The task's scene as a user would write it: a table top, a mocap sphere `pusher` at the
    start, and free bodies `item0..` standing on the table, each body's origin at mid-height."""
    g = lambda v: f"{float(v):.17g}"  # noqa: E731 - exact round trip of every number
    fam = task.family
    reach = 0.5 * math.hypot(fam.area[0] + 2 * START_MARGIN, fam.area[1]) + 0.2  # any heading fits on the table
    items = "\n    ".join(_item_xml(i, task, g) for i in range(task.n_objects))
    cx, cy = task.centre
    return f"""<mujoco model="user_{fam.name}">
  <option timestep="{TIMESTEP}" integrator="implicitfast">
    <flag multiccd="enable"/>
  </option>
  <worldbody>
    <light pos="{g(cx)} {g(cy)} 2.5" dir="0 0 -1"/>
    <geom name="tabletop" type="box" pos="{g(cx)} {g(cy)} -0.02" size="{g(reach)} {g(reach)} 0.02" friction="{TABLE_FRICTION} 0.005 0.0001" rgba="0.55 0.4 0.3 1"/>
    <body name="pusher" mocap="true" pos="{g(task.start[0])} {g(task.start[1])} {g(fam.push_height)}">
      <geom type="sphere" size="{PUSHER_RADIUS}" condim="1" rgba="0.2 0.7 0.3 1"/>
    </body>
    {items}
  </worldbody>
</mujoco>"""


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
        geoms = (
            f'<geom type="cylinder" pos="0 0 {g(body / 2 - h / 2)}" size="{g(a)} {g(body / 2)}" mass="{g((1 - NECK_MASS) * m)}" {props}/>'
            f'<geom type="cylinder" pos="0 0 {g(h / 2 - neck / 2)}" size="{g(NECK_RADIUS * a)} {g(neck / 2)}" mass="{g(NECK_MASS * m)}" {props}/>'
        )
    return f'<body name="item{i}" pos="{g(x)} {g(y)} {g(h / 2)}" quat="{quat}"><freejoint/>{geoms}</body>'


# -- the closed loop ------------------------------------------------------------------------


class PerceptionModel(Protocol):
    """What the runner needs of a perception model: the observation the filter reads, made from the true one."""

    def observe(self, observation: dict[str, Any]) -> dict[str, Any]: ...


def user_filter(barrier, model, data, perception: PerceptionModel | None = None) -> MujocoSafetyFilter:
    """The filter a user attaches to the scene; with `perception`, the filter reads the objects
    through it while `data` (and the judgement of the episode) stays the world as it is."""
    return MujocoSafetyFilter(barrier, model, data, end_effector="pusher", objects="item", perception=perception)


def _reseed(perception: PerceptionModel | None, seed: int) -> None:
    """Start the perception's episode from the task's seed, where it can be told one."""
    reset = getattr(perception, "reset", None)
    if reset is None:
        return
    if "seed" in inspect.signature(reset).parameters:
        reset(seed=seed)
    else:
        reset()


def default_max_steps(task: UserTask) -> int:
    """The package's `step_budget` of the task's straight path."""
    return step_budget(float(np.linalg.norm(task.goal - task.start)), MAX_STEP)


class _Scene:
    """The compiled task: MjData and named accessors for what the loop reads and moves."""

    def __init__(self, task: UserTask) -> None:
        self.model = mujoco.MjModel.from_xml_string(task_mjcf(task))
        self.data = mujoco.MjData(self.model)
        self.items = np.array([mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"item{i}") for i in range(task.n_objects)])
        dofs = self.model.jnt_dofadr[self.model.body_jntadr[self.items]]
        self._dofs = (dofs[:, None] + np.arange(6)).ravel()
        self.pusher = self.model.body_mocapid[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "pusher")]

    def settle(self) -> None:
        """Let the objects come to rest on the table, then start the clock."""
        mujoco.mj_forward(self.model, self.data)
        for _ in range(SETTLE_STEPS):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0

    def pusher_xy(self) -> np.ndarray:
        """(2,) where the pusher is (a copy)."""
        return self.data.mocap_pos[self.pusher, :2].copy()

    def tilts_deg(self) -> np.ndarray:
        """(N,) true angle between each object's axis and world z, degrees."""
        return np.degrees(np.arccos(np.clip(self.data.xmat[self.items, 8], -1.0, 1.0)))

    def resting(self) -> bool:
        return bool(np.max(np.abs(self.data.qvel[self._dofs]), initial=0.0) < REST_SPEED)

    def move(self, u: np.ndarray) -> None:
        """The pusher's waypoint `u` (2,) ahead, reached at constant speed over the control period."""
        mocap = self.data.mocap_pos[self.pusher]
        start = mocap[:2].copy()
        for k in range(1, SUBSTEPS + 1):
            mocap[:2] = start + (k / SUBSTEPS) * u
            mujoco.mj_step(self.model, self.data)


def _clip(u: np.ndarray) -> np.ndarray:
    norm = float(np.linalg.norm(u))
    return u * (MAX_STEP / norm) if norm > MAX_STEP else u


def run_task(barrier, task: UserTask, perception: PerceptionModel | None = None, max_steps: int | None = None) -> dict[str, Any]:
    """One closed-loop episode of `task`: the nominal straight to the goal, through `barrier`'s
    filter (None: unfiltered, Do Nothing), the filter reading through `perception` if given. Ends
    at the goal, when nothing has moved for STALL_WINDOW steps, or after `max_steps`."""
    scene = _Scene(task)
    scene.settle()
    safety = None if barrier is None else user_filter(barrier, scene.model, scene.data, perception)
    _reseed(perception, task.seed)
    limit = default_max_steps(task) if max_steps is None else int(max_steps)
    path = [scene.pusher_xy()]
    peak = scene.tilts_deg()
    fallbacks = kept = untrusted = 0
    envelope: set[str] = set()
    reached = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # kept in the row instead, once per kind
        for _ in range(limit):
            u = _clip(task.goal - path[-1])
            if safety is not None:
                u, info = safety.filter(u)
                fallbacks += bool(info["fallback"])
                kept += bool(info["nominal_kept"])
                untrusted += info["untrusted"] is not None
                envelope.update(info["envelope"])
            scene.move(np.asarray(u, dtype=np.float64))
            path.append(scene.pusher_xy())
            peak = np.maximum(peak, scene.tilts_deg())
            if np.linalg.norm(path[-1] - task.goal) <= REACH_TOLERANCE:
                reached = True
                break
            if _travelled(path, STALL_WINDOW) < STALL_MOTION and scene.resting():
                break
    return _row(task, path, peak, reached, fallbacks, kept, untrusted, envelope, safety is not None)


def _travelled(path: list[np.ndarray], steps: int) -> float:
    """How far the pusher went over its last `steps` steps (inf before it has taken them)."""
    if len(path) <= steps:
        return math.inf
    return float(np.sum(np.linalg.norm(np.diff(np.array(path[-steps - 1 :]), axis=0), axis=1)))


def _row(task: UserTask, path, peak, reached, fallbacks, kept, untrusted, envelope, filtered) -> dict[str, Any]:
    safe = bool(np.all(peak < SAFETY_THRESHOLD_DEG))
    robot = np.array(path)
    return {
        "family": task.family.name,
        "seed": int(task.seed),
        "heading_deg": float(task.heading_deg % 360.0),
        "n_objects": task.n_objects,
        "density": task.n_objects / (task.family.area[0] * task.family.area[1]),
        "safe": safe,
        "reached": bool(reached),
        "safe_and_reach": bool(safe and reached),
        "frozen": bool(not reached and _travelled(path, STALL_WINDOW) < FROZEN_PATH),
        "max_tilt_deg": float(np.max(peak, initial=0.0)),
        "tipped": int(np.sum(peak >= SAFETY_THRESHOLD_DEG)),
        "start_distance": float(np.linalg.norm(task.goal - task.start)),
        "final_distance": float(np.linalg.norm(task.goal - robot[-1])),
        "path_length": float(np.sum(np.linalg.norm(np.diff(robot, axis=0), axis=1))),
        "steps": len(path) - 1,
        "fallbacks": int(fallbacks),
        "nominal_kept": int(kept) if filtered else len(path) - 1,
        "untrusted": int(untrusted),
        "envelope": sorted(envelope),
    }


def run_user_task(
    barrier,
    family: str | UserFamily,
    seed: int,
    heading: float | str = 0.0,
    perception: PerceptionModel | None = None,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """One seeded task of a user scene family at `heading` (degrees, 0 = along +x, or "random"),
    Do Nothing through `barrier` (a loaded barrier; None: unfiltered). The row: safe, reached,
    safe_and_reach, frozen, max_tilt_deg, tipped, start_distance, final_distance (to the goal),
    path_length, steps, fallbacks, nominal_kept, untrusted, envelope (the filter's ways outside the
    barrier's envelope), with the family, seed, heading asked for and heading_deg taken."""
    row = run_task(barrier, make_task(family, seed, heading), perception, max_steps)
    return {**row, "heading": heading}


# -- many tasks -----------------------------------------------------------------------------


@dataclass(frozen=True)
class UserSceneJob:
    """One row of `run_user_scenes`: picklable, so that it travels to a worker."""

    index: int
    barrier: str | None
    family: str | UserFamily
    heading: float | str
    seed: int
    perception: Any = None
    max_steps: int | None = None


NO_BARRIER = ("do-nothing", "do_nothing", "none")
"""Barrier names that mean no filter at all: the nominal straight to the goal."""


def _run_job(job: UserSceneJob) -> tuple[int, dict[str, Any]]:
    barrier = None if job.barrier is None or job.barrier in NO_BARRIER else published_barrier(job.barrier)
    perception = copy.deepcopy(job.perception)  # every task starts from the perception as given, in any order
    row = run_user_task(barrier, job.family, job.seed, job.heading, perception, job.max_steps)
    return job.index, {**row, "barrier": job.barrier or "do-nothing"}


def run_user_scenes(
    barrier_name: str | None,
    families: list[str | UserFamily] | tuple[str | UserFamily, ...],
    headings: list[float | str] | tuple[float | str, ...],
    seeds: list[int] | range,
    perception: PerceptionModel | None = None,
    workers: int = 1,
    max_steps: int | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """A row for every family x heading x seed (in that order), Do Nothing through the published
    barrier `barrier_name` (None or "do-nothing": unfiltered), in `workers` processes. The same
    arguments give the same rows, whatever the workers."""
    for family in families:
        user_family(family)  # refuse an unknown family before any work
    for heading in headings:
        task_heading(heading, 0)
    jobs = [
        UserSceneJob(k, barrier_name, family, heading, int(seed), perception, max_steps)
        for k, (family, heading, seed) in enumerate((f, h, s) for f in families for h in headings for s in seeds)
    ]
    found = dict(run_jobs(_run_job, jobs, workers=workers, progress=progress, desc="user scenes"))
    return [found[k] for k in range(len(jobs))]


def summarise(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One cell per (family, barrier, heading) of `run_user_scenes` rows, in the suite's schema
    (`evaluation.suite.suite_table`): rates with 95% Wilson intervals; a frozen episode is the
    suite's stall."""
    groups: dict[tuple[str, str, Any], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["family"], row["barrier"], row["heading"]), []).append(row)
    cells = []
    for (family, barrier, heading), group in groups.items():
        n = len(group)
        counts = {key: sum(r[key] for r in group) for key in ("safe_and_reach", "safe", "frozen")}
        cells.append({
            "family": family,
            "method": "do_nothing" if barrier in NO_BARRIER else f"ours:{barrier}",
            "heading": heading,
            "objects": group[0]["n_objects"],
            "density": group[0]["density"],
            "episodes": n,
            **{key: counts[key] / n for key in ("safe_and_reach", "safe")},
            **{f"{key}_ci": wilson(counts[key], n) for key in ("safe_and_reach", "safe")},
            "stall": counts["frozen"] / n,
            "stall_ci": wilson(counts["frozen"], n),
            "final_distance": float(np.mean([r["final_distance"] for r in group])),
        })
    return cells
