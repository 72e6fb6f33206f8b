"""A sampled scene: where each bottle stands and its (unobservable) physical properties.

`sample_scene` draws a :class:`SceneSpec` from a :class:`SceneConfig` and a seeded generator;
`scene_mjcf` turns a spec into the MJCF text that MuJoCo compiles. A spec is everything needed
to rebuild the scene exactly, which is what datasets store per episode.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError, friction_coefficient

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

    def __post_init__(self) -> None:
        n = len(self.positions)
        for name in (f.name for f in fields(self)):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            expected = (n, 2) if name == "positions" else (n,)
            if value.shape != expected:
                raise ValueError(f"SceneSpec.{name} has shape {value.shape}, expected {expected}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"SceneSpec.{name} has non-finite values")
            object.__setattr__(self, name, value)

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


SPEC_FIELDS = tuple(f.name for f in fields(SceneSpec))
"""What rebuilds an episode's scene, in order; a dataset stores each per episode."""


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


# Low table friction so that MuJoCo's max-combination of the two geoms' coefficients picks the
# bottle's own coefficient; the end effector has priority and condim 1, so it pushes without
# friction and the push is horizontal, as the quasi-static criterion assumes.
_TABLE_FRICTION = 0.05


def scene_mjcf(spec: SceneSpec, config: SceneConfig, robot_xy: tuple[float, float] = (0.0, 0.0), end_effector: bool = True) -> str:
    """MJCF text for a table, a kinematic (mocap) spherical end effector and the spec's bottles;
    without the end effector when `end_effector` is False (a scene another robot is added to)."""
    tx, ty = (s / 2 for s in config.table_size)
    sleep_flag = '<flag sleep="enable"/>' if config.sleep else ""
    bottles = []
    for i in range(spec.n_objects):
        x, y = spec.positions[i]
        r, h = spec.radius[i], spec.height[i]
        bottles.append(
            f'<body name="bottle_{i}" pos="{x:.17g} {y:.17g} {h / 2:.17g}">'
            f"<freejoint/>"
            f'<geom name="bottle_{i}" type="cylinder" size="{r:.17g} {h / 2:.17g}" mass="{spec.mass[i]:.17g}" '
            f'friction="{spec.friction[i]:.17g} 0.005 0.0001" rgba="0.2 0.45 0.85 1"/>'
            f"</body>"
        )
    return f"""<mujoco model="dcbf_clutter">
  <option timestep="{config.timestep:.17g}" integrator="implicitfast">{sleep_flag}</option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="table" type="plane" size="{tx + 1:.6g} {ty + 1:.6g} 0.05" friction="{_TABLE_FRICTION} 0.005 0.0001"
          rgba="0.8 0.75 0.65 1"/>
    {_sphere_pusher(config, robot_xy) if end_effector else ""}
    {"".join(bottles)}
  </worldbody>
</mujoco>"""


def _sphere_pusher(config: SceneConfig, robot_xy: tuple[float, float]) -> str:
    return f"""<body name="end_effector" mocap="true" pos="{robot_xy[0]:.17g} {robot_xy[1]:.17g} {config.ee_height:.17g}">
      <geom name="end_effector" type="sphere" size="{config.ee_radius:.17g}" condim="1" priority="1"
            rgba="0.9 0.2 0.2 1"/>
    </body>"""
