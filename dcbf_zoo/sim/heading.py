"""Tasks at any heading: the whole world turned about the table's centre.

Every task the sampler draws runs left to right, along +x (`dcbf_zoo.sim.tasks`). A task at
heading h is that task with the whole world turned by h about the vertical axis through the
table's centre (the origin): the table, the objects' positions and their yaw, the start and the
goal, so the robot travels at h. Gravity is vertical, so on a real table turning changes no
physics. MuJoCo keeps one thing fixed in the world: the tangent axes of every contact with the
table, along which its default (pyramidal) friction cone has its edges, so a bottle sliding along
a diagonal drags with 1/sqrt(2) of its friction. A turn by a multiple of 90 deg maps the pyramid
onto itself and changes only contacts' float order; any other turn is another world (at 45 deg
the package's own push slides a bottle it tips along +x, and going straight tips something in
20 of 30 ten-bottle tasks against 13 at 0 deg). `SceneConfig.friction_cone="elliptic"` is the
same at every heading (24 of 30 at each); `benchmarks/physics.py headings` measures both.

The heading of episode `seed` is drawn from its own random stream (`HEADING_STREAM`), never
from the scene's, and only when the config's range is not (0, 0): a heading-0 config samples
exactly the scenes and tasks it sampled before headings existed.
"""

from __future__ import annotations

import math

import numpy as np

HEADING_STREAM = 0x4845_4144  # "HEAD": the heading's stream, apart from the scene's `default_rng(seed)`
NO_TURN = (0.0, 0.0)
"""`SceneConfig.heading` of the paper's tasks: along +x, as every task ran before headings existed."""
FULL_CIRCLE = (-180.0, 180.0)
"""A heading range that is uniform over the circle."""
RANDOM = "random"
"""A benchmark's heading setting for one drawn per task from its seed, uniform over the circle."""
HEADING_LIMIT = 360.0
"""A heading, or either end of a heading range, lies in [-HEADING_LIMIT, HEADING_LIMIT] degrees."""


def episode_heading(heading_range: tuple[float, float], seed: int) -> float:
    """The heading (radians) of episode `seed` for a heading range in degrees: 0 for (0, 0), the
    one value of a range (h, h), else uniform in the range from the heading's own stream."""
    low, high = heading_range
    if low == high:
        return math.radians(low)
    return math.radians(float(np.random.default_rng([seed, HEADING_STREAM]).uniform(low, high)))


def rotation(angle: float) -> np.ndarray:
    """(2, 2) the planar rotation by `angle` radians (anticlockwise seen from above)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def turn_points(points: np.ndarray, angle: float) -> np.ndarray:
    """Planar points (..., 2) turned by `angle` radians about the origin (the table's centre). Returns (..., 2)."""
    return np.asarray(points, dtype=np.float64) @ rotation(angle).T


def yaw_quat(angle: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) the quaternion of a turn by `angle` radians about the vertical axis."""
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


def setting_range(setting: float | str) -> tuple[float, float]:
    """The `SceneConfig.heading` range of a heading setting: degrees h -> (h, h), "random" -> the
    full circle. ValueError naming the setting when it is neither (the CLI's `--heading`)."""
    if isinstance(setting, str) and setting.strip().lower() == RANDOM:
        return FULL_CIRCLE
    try:
        degrees = float(setting)
    except (TypeError, ValueError):
        raise ValueError(f"heading {setting!r}: expected degrees in [-{HEADING_LIMIT:g}, {HEADING_LIMIT:g}] or {RANDOM!r}") from None
    if not (math.isfinite(degrees) and -HEADING_LIMIT <= degrees <= HEADING_LIMIT):
        raise ValueError(f"heading {setting!r}: expected degrees in [-{HEADING_LIMIT:g}, {HEADING_LIMIT:g}] or {RANDOM!r}")
    return (degrees, degrees)


def heading_setting(setting: float | str) -> float | str:
    """A heading setting in its one written form: "random" or degrees as a float (checked as `setting_range` checks)."""
    low, high = setting_range(setting)
    return RANDOM if low != high else low
