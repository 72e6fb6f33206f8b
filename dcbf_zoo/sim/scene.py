"""A sampled scene: where each bottle stands and its (unobservable) physical properties.

`sample_scene` draws a :class:`SceneSpec` from a :class:`SceneConfig` and a seeded generator;
`scene_mjcf` turns a spec into the MJCF text that MuJoCo compiles. A spec is everything needed
to rebuild the scene exactly, which is what datasets store per episode (its heading, the one
scalar, a dataset recovers from the episode's seed and scene config: `dcbf_zoo.sim.heading`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import mujoco
import numpy as np

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError, friction_coefficient
from dcbf_zoo.sim.heading import yaw_quat
from dcbf_zoo.sim.object_library import mount
from dcbf_zoo.sim.others import hand_mjcf, hand_path

PLACEMENT_TRIES_PER_OBJECT = 400
_BATCH = 256


@dataclass(frozen=True)
class SceneSpec:
    """Per-object parameters of one scene. Arrays have shape (N,) or (N, 2)."""

    positions: np.ndarray
    """(N, 2) planar positions of the bottles' axes, m."""
    radius: np.ndarray
    """(N,) bottle radii, m."""
    height: np.ndarray
    """(N,) bottle heights, m."""
    mass: np.ndarray
    """(N,) masses, kg."""
    static_friction: np.ndarray
    """(N,) the paper's static friction draws."""
    dynamic_friction: np.ndarray
    """(N,) the paper's dynamic friction draws."""
    model: np.ndarray | None = None
    """(N,) int: each object's model, an index into its config's `library_objects()`; -1 (the
    default) for an object drawn by the package's own generator (a cylinder of radius and height)."""
    yaw: np.ndarray | None = None
    """(N,) radians each library object is turned by about its up (0, the default, for a cylinder)."""
    heading: float = 0.0
    """Radians the whole scene is turned by about the table's centre (`dcbf_zoo.sim.heading`): the
    table and each object's yaw (the positions above are already turned); 0 for the paper's scene."""

    def __post_init__(self) -> None:
        if not (isinstance(self.heading, (int, float, np.floating)) and math.isfinite(self.heading)):
            raise ValueError(f"SceneSpec.heading={self.heading!r}: expected a finite angle in radians")
        object.__setattr__(self, "heading", float(self.heading))
        n = len(self.positions)
        for name, missing in (("model", -1), ("yaw", 0.0)):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(n, missing))
        for name in SPEC_FIELDS:
            value = np.asarray(getattr(self, name), dtype=np.int64 if name == "model" else np.float64)
            expected = (n, 2) if name == "positions" else (n,)
            if value.shape != expected:
                raise ValueError(f"SceneSpec.{name} has shape {value.shape}, expected {expected}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"SceneSpec.{name} has non-finite values")
            object.__setattr__(self, name, value)
        if np.any(self.model < -1):
            raise ValueError(f"SceneSpec.model={self.model!r}: expected -1 (a generated cylinder) or a library object's index")

    @property
    def from_library(self) -> bool:
        """Whether any object is a library model (else every object is a generated cylinder)."""
        return bool(np.any(self.model >= 0))

    @property
    def n_objects(self) -> int:
        return len(self.positions)

    @property
    def friction(self) -> np.ndarray:
        """(N,) MuJoCo sliding coefficients (see `friction_coefficient`)."""
        return friction_coefficient(self.static_friction, self.dynamic_friction)

    @classmethod
    def uniform(cls, positions: np.ndarray, config: SceneConfig, mass: float = 1.6, friction: float = 0.5) -> SceneSpec:
        """A spec with given positions and the same mass and friction for every bottle (tests, probes)."""
        positions = np.atleast_2d(np.asarray(positions, dtype=np.float64))
        n = len(positions)
        return cls(
            positions=positions,
            radius=np.full(n, config.bottle_radius),
            height=np.full(n, config.bottle_height),
            mass=np.full(n, mass),
            static_friction=np.full(n, friction),
            dynamic_friction=np.full(n, friction),
        )


def scene_geometry(spec: SceneSpec, config: SceneConfig) -> np.ndarray:
    """(N, 3) float32 what a barrier may see of each object's geometry: radius, height, and the
    height above the table at which the end effector meets it."""
    return np.column_stack([spec.radius, spec.height, np.full(spec.n_objects, config.ee_height)]).astype(np.float32)


SPEC_FIELDS = tuple(f.name for f in fields(SceneSpec) if f.name != "heading")
"""The per-object arrays that rebuild an episode's scene, in order; a dataset stores each per episode."""


def place_discs(n: int, radius: float, gap: float, area: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """Random sequential placement of `n` non-overlapping discs whose whole disc lies in `area`.

    Returns (n, 2) centres. Candidates are drawn in batches and accepted one at a time against
    the discs already placed, so the cost is O(n * tries) vectorised distance checks.
    Raises SceneConfigError when the area fills up before `n` discs are placed.
    """
    half = np.array(area, dtype=np.float64) / 2 - radius
    if np.any(half < 0):
        raise SceneConfigError(f"SceneConfig.area={area} is smaller than one bottle of radius {radius} m")
    min_dist2 = (2 * radius + gap) ** 2
    placed = np.empty((n, 2))
    count = 0
    tries = 0
    budget = PLACEMENT_TRIES_PER_OBJECT * n
    while count < n:
        if tries >= budget:
            raise SceneConfigError(
                f"could not place {n} bottles of radius {radius} m in an area of {area[0]} x {area[1]} m "
                f"({count} placed after {tries} tries): enlarge SceneConfig.area or lower n_objects"
            )
        candidates = rng.uniform(-half, half, size=(_BATCH, 2))
        tries += _BATCH
        for c in candidates:
            if count == 0 or np.min(np.sum((placed[:count] - c) ** 2, axis=1)) >= min_dist2:
                placed[count] = c
                count += 1
                if count == n:
                    break
    return placed


def sample_scene(config: SceneConfig, rng: np.random.Generator) -> SceneSpec:
    """Draw bottle positions, masses and frictions for one episode."""
    if config.objects_from:
        return sample_library_scene(config, rng)
    if config.kinds or config.layout != "uniform":
        return _sample_family(config, rng)
    n = config.n_objects
    positions = place_discs(n, config.bottle_radius, config.placement_gap, config.area, rng)
    return SceneSpec(
        positions=positions,
        radius=np.full(n, config.bottle_radius),
        height=np.full(n, config.bottle_height),
        mass=rng.uniform(*config.mass_range, size=n),
        static_friction=rng.uniform(*config.static_friction_range, size=n),
        dynamic_friction=rng.uniform(*config.dynamic_friction_range, size=n),
    )


# -- scene families: object kinds and layouts -------------------------------------------


def _sample_family(config: SceneConfig, rng: np.random.Generator) -> SceneSpec:
    """A scene of a family: each object's kind, size and mass, its frictions, then the layout."""
    n = config.n_objects
    radius, height, mass = draw_objects(config, rng)
    static = rng.uniform(*config.static_friction_range, size=n)
    dynamic = rng.uniform(*config.dynamic_friction_range, size=n)
    positions = place_layout(radius, config, rng)
    return SceneSpec(positions=positions, radius=radius, height=height, mass=mass, static_friction=static, dynamic_friction=dynamic)


def place_layout(radius: np.ndarray, config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """(N, 2) centres of discs of `radius` (N,) placed as `config.layout` asks."""
    if config.layout == "rows":
        return place_rows(radius, config, rng)
    if config.layout == "clusters":
        return place_clusters(radius, config, rng)
    return place_sized_discs(radius, config.placement_gap, config.area, rng)


def draw_objects(config: SceneConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N,) radius, height and mass of each object: its kind drawn by share, then uniformly in the
    kind's ranges (no kinds: the config's bottle)."""
    n = config.n_objects
    if not config.kinds:
        return np.full(n, config.bottle_radius), np.full(n, config.bottle_height), rng.uniform(*config.mass_range, size=n)
    shares = np.array([kind.share for kind in config.kinds])
    which = rng.choice(len(config.kinds), size=n, p=shares / shares.sum())
    def draw(name: str) -> np.ndarray:  # uniform in each object's kind's (low, high)
        low, high = np.array([getattr(config.kinds[k], name) for k in which]).T
        return rng.uniform(low, high)

    return draw("radius"), draw("height"), draw("mass")


def place_sized_discs(radius: np.ndarray, gap: float, area: tuple[float, float], rng: np.random.Generator, centres=None, spread=None) -> np.ndarray:
    """Random sequential placement of discs of radii `radius` (N,), none overlapping, each whole
    disc in `area`: uniformly, or (with `centres` (N, 2) and `spread`) normally about each
    disc's own centre (wider with every batch that finds no room). Larger discs are placed first (they are the hardest to fit); raises
    SceneConfigError when the area fills up."""
    n = len(radius)
    half = np.array(area, dtype=np.float64) / 2
    placed = np.full((n, 2), np.nan)
    for i in np.argsort(-radius, kind="stable"):
        bound = half - radius[i]
        if np.any(bound < 0):
            raise SceneConfigError(f"SceneConfig.area={area} is smaller than one object of radius {radius[i]:.3f} m")
        done = ~np.isnan(placed[:, 0])
        for attempt in range(PLACEMENT_TRIES_PER_OBJECT // 16 + 1):
            if centres is None:
                candidates = rng.uniform(-bound, bound, size=(_BATCH, 2))
            else:  # a crowded cluster grows outwards, a quarter of its spread per failed batch
                candidates = np.clip(centres[i] + rng.normal(0.0, spread * (1 + 0.25 * attempt), size=(_BATCH, 2)), -bound, bound)
            if not done.any():
                placed[i] = candidates[0]
                break
            clear = np.hypot(*(candidates[:, None, :] - placed[done][None, :, :]).transpose(2, 0, 1)) >= radius[i] + radius[done] + gap
            fits = np.flatnonzero(clear.all(axis=1))
            if len(fits):
                placed[i] = candidates[fits[0]]
                break
        else:
            raise SceneConfigError(
                f"could not place {n} objects (radii {radius.min():.3f}-{radius.max():.3f} m) in an area of {area[0]} x {area[1]} m "
                f"({int(done.sum())} placed): enlarge SceneConfig.area or lower n_objects"
            )
    return placed


def place_rows(radius: np.ndarray, config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """A shelf: rows along y, across the tasks (which run along x, `sample_task`), so a task
    pushes through them. Objects stand one after another with a gap drawn from `row_gap`; rows
    are a gap drawn from `row_spacing` apart (from the widest object in each); the block of rows
    is centred in x and each row shifted by a random share of its free length."""
    n, (depth, width) = len(radius), config.area
    positions = np.zeros((n, 2))
    rows: list[list[int]] = [[]]
    used = 0.0
    for i in range(n):
        gap = rng.uniform(*config.row_gap) if rows[-1] else 0.0
        if rows[-1] and used + gap + 2 * radius[i] > width:
            rows.append([])
            gap, used = 0.0, 0.0
        if 2 * radius[i] > width:
            raise SceneConfigError(f"SceneConfig.area={config.area}: a row ({width} m along y) is shorter than one object of radius {radius[i]:.3f} m")
        positions[i, 0] = used + gap + radius[i]
        used += gap + 2 * radius[i]
        rows[-1].append(i)
    y = 0.0
    for r, members in enumerate(rows):
        widest = float(radius[members].max())
        y += (rng.uniform(*config.row_spacing) if r else 0.0) + widest
        positions[members, 1] = y
        y += widest
        row_end = float(positions[members[-1], 0] + radius[members[-1]])
        positions[members, 0] += rng.uniform(0.0, width - row_end) - width / 2
    if y > depth:
        raise SceneConfigError(
            f"SceneConfig.area={config.area}: {n} objects need {len(rows)} rows, {y:.2f} m deep along x; the area is {depth} m: "
            "enlarge the area's x size or lower n_objects"
        )
    positions[:, 1] -= y / 2
    return positions[:, ::-1].copy()  # (along the row, across rows) -> (x, y)


def place_clusters(radius: np.ndarray, config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """Clusters: `clusters` centres drawn uniformly in the area, each object assigned one at
    random and placed about it (normal, `cluster_spread`), none overlapping."""
    half = np.array(config.area) / 2 - config.largest_radius
    centres = rng.uniform(-half, half, size=(config.clusters, 2))
    assigned = centres[rng.integers(config.clusters, size=len(radius))]
    return place_sized_discs(radius, config.placement_gap, config.area, rng, centres=assigned, spread=config.cluster_spread)


# Low table friction so that MuJoCo's max-combination of the two geoms' coefficients picks the
# bottle's own coefficient; the end effector has priority and condim 1, so it pushes without
# friction and the push is horizontal, as the quasi-static criterion assumes.
_TABLE_FRICTION = 0.05


def scene_mjcf(spec: SceneSpec, config: SceneConfig, robot_xy: tuple[float, float] = (0.0, 0.0), end_effector: bool = True) -> str:
    """MJCF text for a table, a kinematic (mocap) spherical end effector and the spec's bottles;
    without the end effector when `end_effector` is False (a scene another robot is added to).
    A spec of library objects (`SceneSpec.model`) gets each model attached in its own body
    (`library_spec` below)."""
    if spec.from_library:
        return library_mjcf(spec, config, robot_xy, end_effector)
    tx, ty = (s / 2 for s in config.table_size)
    sleep_flag = '<flag sleep="enable"/>' if config.sleep else ""
    cone = f' cone="{config.friction_cone}"' if config.friction_cone != "pyramidal" else ""  # MuJoCo's default, written as before: not at all
    # a turned scene turns the table and every object's yaw too (at heading 0 nothing is written,
    # so the paper's scene compiles from the very text it always did)
    turn = f' quat="{" ".join(f"{q:.17g}" for q in yaw_quat(spec.heading))}"' if spec.heading else ""
    bottles = []
    for i in range(spec.n_objects):
        x, y = spec.positions[i]
        r, h = spec.radius[i], spec.height[i]
        bottles.append(
            f'<body name="bottle_{i}" pos="{x:.17g} {y:.17g} {h / 2:.17g}"{turn}>'
            f"<freejoint/>"
            f'<geom name="bottle_{i}" type="cylinder" size="{r:.17g} {h / 2:.17g}" mass="{spec.mass[i]:.17g}" '
            f'friction="{spec.friction[i]:.17g} 0.005 0.0001" rgba="0.2 0.45 0.85 1"/>'
            f"</body>"
        )
    return f"""<mujoco model="dcbf_clutter">
  <option timestep="{config.timestep:.17g}" integrator="implicitfast"{cone}>{sleep_flag}</option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="table" type="plane" size="{tx + 1:.6g} {ty + 1:.6g} 0.05" friction="{_TABLE_FRICTION} 0.005 0.0001"{turn}
          rgba="0.8 0.75 0.65 1"/>
    {_sphere_pusher(config, robot_xy) if end_effector else ""}{_others(spec, config, end_effector)}
    {"".join(bottles)}
  </worldbody>
</mujoco>"""


def _others(spec: SceneSpec, config: SceneConfig, end_effector: bool) -> str:
    """The bodies of what moves objects besides the robot (`dcbf_zoo.sim.others`): none in the
    paper's scene, whose text is then exactly what it always was."""
    path = hand_path(config, spec.heading)
    if path is None:
        return ""
    if not end_effector:
        raise SceneConfigError(
            f"SceneConfig.others={config.others!r}: only the sphere's world drives the hand (its mocap body follows the "
            "end effector's); use robot='sphere' or others='none'"
        )
    return "\n    " + hand_mjcf(path)


def _sphere_pusher(config: SceneConfig, robot_xy: tuple[float, float]) -> str:
    return f"""<body name="end_effector" mocap="true" pos="{robot_xy[0]:.17g} {robot_xy[1]:.17g} {config.ee_height:.17g}">
      <geom name="end_effector" type="sphere" size="{config.ee_radius:.17g}" condim="1" priority="1"
            rgba="0.9 0.2 0.2 1"/>
    </body>"""


# -- scenes of library objects (`SceneConfig.objects_from`) ------------------------------
#
#
# A scene draws each object's model uniformly from its config's `library_objects()`, a heading
# about its up (uniform over the circle), and its place as the layout asks, from the disc that
# holds its footprint (`LibraryObject.radius`, about the footprint's centre). Its `SceneSpec`
# records the model (`model`, an index into `library_objects()`) and the turn (`yaw`) of each
# object, with radius (the footprint's larger half-extent, the radius the filter reads of a
# user's model), height, mass and friction filled from the model as read, so every reader of a
# spec keeps working.
#
# Its MJCF is the package's own table and end effector with one free body per object, named
# `bottle_<i>` as the generated objects are (their free joints lead qpos, in object order), each
# holding its model attached (MjSpec attach, prefix `bottle_<i>/`) so that the model's up lies
# along the body's z and its footprint's centre, half way up, at the body's origin: the body's
# tilt is the object's tilt from upright, and its height is the centre's. The models come as
# modelled (collision geoms, masses and inertia, frictions, contact parameters); visual-only
# geoms are dropped, so a rendered library scene draws the collision geoms.


def sample_library_scene(config: SceneConfig, rng: np.random.Generator) -> SceneSpec:
    """One episode's objects: models drawn uniformly, headings about their up, places by layout."""
    objects = config.library_objects()
    n = config.n_objects
    which = rng.integers(len(objects), size=n)
    drawn = [objects[k] for k in which]
    friction = np.array([o.friction for o in drawn])
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    positions = place_layout(np.array([o.radius for o in drawn]), config, rng)  # the disc that holds each footprint
    return SceneSpec(  # radius: the footprint's larger half-extent, as MujocoSafetyFilter reads a user's object (runtime.model_reader)
        positions=positions, radius=np.array([o.footprint[0] for o in drawn]), height=np.array([o.height for o in drawn]), mass=np.array([o.mass for o in drawn]),
        static_friction=friction, dynamic_friction=friction.copy(), model=which, yaw=yaw,
    )


def library_spec(spec: SceneSpec, config: SceneConfig, robot_xy: tuple[float, float] = (0.0, 0.0), end_effector: bool = True) -> mujoco.MjSpec:
    """The MjSpec of a scene of library objects: the table and end effector of `scene_mjcf`, then
    one free body per object with its model mounted upright in it."""
    objects = config.library_objects()
    if int(spec.model.max(initial=-1)) >= len(objects) or np.any(spec.model < 0):
        raise ValueError(
            f"SceneSpec.model={spec.model.tolist()}: expected indices 0..{len(objects) - 1} into the {len(objects)} objects of "
            f"{', '.join(config.objects_from)}"
        )
    empty = replace(SceneSpec.uniform(np.zeros((0, 2)), config), heading=spec.heading)
    scene = mujoco.MjSpec.from_string(scene_mjcf(empty, config, robot_xy, end_effector))
    for i in range(spec.n_objects):
        x, y = spec.positions[i]
        body = scene.worldbody.add_body(
            name=f"bottle_{i}", pos=[float(x), float(y), float(spec.height[i]) / 2], quat=yaw_quat(spec.heading + float(spec.yaw[i])),
        )
        body.add_freejoint()
        found = objects[int(spec.model[i])]
        mount(body, found.spec(), found, f"bottle_{i}/")
        pad_bodies(body, max(len(o.inertials) for o in objects) - len(found.inertials))
    return scene


def pad_bodies(body: mujoco.MjsBody, count: int) -> None:
    """Give `body` `count` empty children (no geoms, no mass, no joint: welded, inert). MuJoCo's
    integration state holds an applied force per body, so a library whose models nest their geoms
    in different numbers of bodies would give each episode another state size, and a dataset part
    stores one; padded, every scene of n objects has the same."""
    for _ in range(count):
        body.add_body()


def library_mjcf(spec: SceneSpec, config: SceneConfig, robot_xy: tuple[float, float] = (0.0, 0.0), end_effector: bool = True) -> str:
    """`library_spec` as MJCF text (asset files by absolute path), what `scene_mjcf` returns for it."""
    return library_spec(spec, config, robot_xy, end_effector).to_xml()
