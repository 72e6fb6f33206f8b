"""Seeded reach tasks whose straight path crosses the clutter.

The start lies in the table margin left of the bottle area and the goal in the margin right of
it, so the straight line from one to the other crosses the whole area; it is redrawn until it
passes close enough to some bottle for the end effector to touch it, so that going straight
is never trivially safe. A long counter (`SceneConfig.path_length`) has both ends inside the area
instead, and every object standing on either end moved clear of it (`clear_ends`). A config with a heading range then turns the whole episode about the
table's centre (`turn_episode`), so that the robot travels at a heading drawn per episode.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError
from dcbf_zoo.sim.heading import NO_TURN, episode_heading, turn_points
from dcbf_zoo.sim.scene import SceneSpec, sample_scene

TASK_TRIES = 1000
TASK_Y_FRACTION = 0.6
"""Start and goal lie in the middle 60% of the area's width, so the path crosses the thick of it."""
REACH_TOLERANCE = 0.02
"""An episode has reached its goal when the end effector is within 2 cm of it (two control steps)."""
SAFETY_THRESHOLD_DEG = 15.0
"""A task is failed the moment any object's tilt reaches this (the paper's threshold)."""


@dataclass(frozen=True)
class Task:
    start: np.ndarray
    """(2,) end-effector start position."""
    goal: np.ndarray
    """(2,) goal position."""

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(self.goal - self.start))


REFERENCE_PERIOD = 0.04
"""The default scene's control period: 1 cm per 40 ms, 0.25 m/s, the speed of the zoo's data."""


def step_budget(distance: float, max_step: float) -> int:
    """Control steps an episode may take: room for a path 2.5 times the straight `distance` (m) at
    `max_step` (m) a step, plus 50 steps. Every episode runner's budget (the package's worlds and
    a user's raw-MJCF scene)."""
    return int(2.5 * distance / max_step) + 50


def default_max_steps(task: Task, config: SceneConfig) -> int:
    """`step_budget` of the task at the scene's max_step; at control periods shorter than 40 ms, as
    much time as at 40 ms (a filter holds a robot called faster to the speed of its data, so it
    needs more, shorter steps)."""
    steps = step_budget(task.distance, config.max_step)
    if config.control_period >= REFERENCE_PERIOD * (1 - 1e-9):
        return steps
    return int(round(steps * REFERENCE_PERIOD / config.control_period))


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each of (N, 2) points to the segment a-b. Returns (N,)."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def sample_task(spec: SceneSpec, config: SceneConfig, rng: np.random.Generator) -> Task:
    """Draw a start and goal on opposite sides of the bottle area (or `path_length` apart inside it)
    whose segment touches a bottle, their y in `path_band` of the area's half width."""
    half_x = config.path_length / 2 if config.path_length else config.area[0] / 2 + config.table_margin / 2
    low, high = (config.path_band[0] * config.area[1] / 2, config.path_band[1] * config.area[1] / 2)
    if config.path_band == (-TASK_Y_FRACTION, TASK_Y_FRACTION):  # the paper's draw, bit for bit as it always was
        low, high = -(TASK_Y_FRACTION * config.area[1] / 2), TASK_Y_FRACTION * config.area[1] / 2
    reach = spec.radius + config.ee_radius
    for _ in range(TASK_TRIES):
        start = np.array([-half_x, rng.uniform(low, high)])
        goal = np.array([half_x, rng.uniform(low, high)])
        if np.any(segment_distances(spec.positions, start, goal) < 0.8 * reach):
            return Task(start=start, goal=goal)
    # Cannot happen for a non-empty area of bottles; aim straight through bottle 0 if it does.
    through = spec.positions[0]
    start = np.array([-half_x, through[1]])
    return Task(start=start, goal=np.array([half_x, through[1]]))


END_CLEARANCE = 0.01
"""A path whose ends lie inside the area (`SceneConfig.path_length`) has every object at least this
far, m, beyond the end effector's sphere at its start and its goal."""


def clear_ends(spec: SceneSpec, config: SceneConfig, task: Task, rng: np.random.Generator) -> SceneSpec:
    """The scene with every object that stands on the task's start or goal (within its radius + the
    end effector's + END_CLEARANCE) moved to a free place drawn uniformly in the area."""
    ends = np.stack([task.start, task.goal])
    keep_out = config.ee_radius + END_CLEARANCE
    near = np.linalg.norm(spec.positions[:, None, :] - ends[None], axis=2) < spec.radius[:, None] + keep_out
    positions = spec.positions.copy()
    for i in np.flatnonzero(near.any(axis=1)):
        positions[i] = _free_place(i, positions, spec.radius, ends, keep_out, config, rng)
    return replace(spec, positions=positions)


def _free_place(i: int, positions: np.ndarray, radius: np.ndarray, ends: np.ndarray, keep_out: float, config: SceneConfig, rng: np.random.Generator) -> np.ndarray:
    """(2,) a place in the area for object `i`, clear of every other object (by the placement gap)
    and of both ends; SceneConfigError when the area has none left."""
    others = np.arange(len(radius)) != i
    bound = np.array(config.area) / 2 - radius[i]
    for _ in range(TASK_TRIES // 10):
        candidates = rng.uniform(-bound, bound, size=(256, 2))
        apart = np.linalg.norm(candidates[:, None, :] - positions[others][None], axis=2) >= radius[i] + radius[others] + config.placement_gap
        off = np.linalg.norm(candidates[:, None, :] - ends[None], axis=2) >= radius[i] + keep_out
        fits = np.flatnonzero(apart.all(axis=1) & off.all(axis=1))
        if len(fits):
            return candidates[fits[0]]
    raise SceneConfigError(
        f"no free place for object {i} off the task's start and goal in an area of {config.area[0]} x {config.area[1]} m "
        f"with {len(radius)} objects: lower n_objects or enlarge SceneConfig.area"
    )


def turn_episode(spec: SceneSpec, task: Task, angle: float) -> tuple[SceneSpec, Task]:
    """The scene and task turned by `angle` radians about the table's centre (the origin): the
    objects' positions (N, 2) and yaw (`SceneSpec.heading`), the start and the goal."""
    turned = replace(spec, positions=turn_points(spec.positions, angle), heading=spec.heading + angle)
    return turned, Task(start=turn_points(task.start, angle), goal=turn_points(task.goal, angle))


def make_episode(config: SceneConfig, seed: int) -> tuple[SceneSpec, Task]:
    """The scene and task of episode `seed`: the same seed always gives the same pair. At a heading
    range other than (0, 0) the pair is turned by the episode's heading (`episode_heading`), drawn
    apart from the scene's stream, so the turned episode is the untouched one, turned."""
    rng = np.random.default_rng(seed)
    spec = sample_scene(config, rng)
    task = sample_task(spec, config, rng)
    if config.path_length:
        spec = clear_ends(spec, config, task, rng)
    if config.heading == NO_TURN:
        return spec, task
    return turn_episode(spec, task, episode_heading(config.heading, seed))
