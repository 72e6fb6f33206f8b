"""`dcbf/Clutter-v0`: reach a goal across a table of bottles without tipping any beyond 15 deg.

Observation (dict, float64): ``robot`` (2,) end-effector x, y; ``goal`` (2,); ``objects``
(N, 4) x, y, z, tilt (rad) per bottle; ``object_sizes`` (N, 2) radius and height (m). Info
carries ``time``, the simulated seconds since the episode began, and ``push_height``, the end
effector's height above the table (m). Action: a planar waypoint displacement in
Box(-0.01, 0.01, (2,)); one longer than 1 cm (a diagonal corner of the box) is scaled down to
1 cm, keeping its direction. Reward: progress towards the goal in metres, minus 1 on the step
a bottle first tips past the threshold. The episode terminates when the goal is reached and
is truncated after `max_steps`; a violation does not end it, so that its full cost is seen.

Rendering: `render_mode="rgb_array"` makes `render()` return an (height, width, 3) uint8 picture
(MuJoCo's offscreen renderer, `dcbf_zoo.sim.render`: the whole table from the front, bottles red
once tipped past 15 deg, the goal green), so Gymnasium's `RecordVideo` works; on a headless
machine it renders through EGL. `render_mode="human"` opens MuJoCo's passive viewer and updates
it every step; it needs a display.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dcbf_zoo.display import headless
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.render import WorldRenderer
from dcbf_zoo.sim.robots import make_world
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG, default_max_steps
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, Task, make_episode
from dcbf_zoo.sim.world import ClutterWorld

SEED_LIMIT = 2**31 - 1
WORLD_BOUND = 100.0
"""Positions are bounded by +-100 m in the observation space: far beyond any table, but finite."""
OBSERVATION_KEYS = ("robot", "goal", "objects", "object_sizes")
"""The env's observation: these keys of the world's `Observation` (`dcbf_zoo.sim.world`)."""


class ClutterEnv(gym.Env):
    """The package's clutter scene as a Gymnasium environment."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 25}
    robot = "sphere"
    """What pushes (`dcbf_zoo.sim.robots`): a subclass names another robot."""

    def __init__(
        self,
        n_objects: int | None = None,
        config: SceneConfig | None = None,
        max_steps: int | None = None,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
    ) -> None:
        """`n_objects` alone sets the bottles of the default scene (4 when neither is given); with a
        `config`, it must agree with `config.n_objects` or be left out. `width` and `height` size
        the rgb_array pictures."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode={render_mode!r}: expected None or one of {self.metadata['render_modes']}")
        if render_mode == "human" and headless():
            raise ValueError("render_mode='human' needs a display ($DISPLAY is not set); use render_mode='rgb_array' here")
        self.render_mode = render_mode
        self._picture_size = (int(width), int(height))
        self._renderer = None
        self._viewer = None
        if config is not None and n_objects is not None and n_objects != config.n_objects:
            raise ValueError(
                f"ClutterEnv(n_objects={n_objects}, config=SceneConfig(n_objects={config.n_objects}, ...)): "
                "two different bottle counts; give one of them"
            )
        self.config = config if config is not None else SceneConfig(**({} if n_objects is None else {"n_objects": n_objects}))
        self.max_steps = max_steps
        n = self.config.n_objects
        far = WORLD_BOUND
        low = np.tile([-far, -far, -far, 0.0], (n, 1))
        high = np.tile([far, far, far, np.pi], (n, 1))
        self.observation_space = spaces.Dict(
            {
                "robot": spaces.Box(-far, far, (2,), np.float64),
                "goal": spaces.Box(-far, far, (2,), np.float64),
                "objects": spaces.Box(low, high, (n, 4), np.float64),
                "object_sizes": spaces.Box(0.0, far, (n, 2), np.float64),
            }
        )
        step = self.config.max_step
        self.action_space = spaces.Box(-step, step, (2,), np.float64)
        self._threshold = math.radians(SAFETY_THRESHOLD_DEG)
        self.world: ClutterWorld | None = None
        self.task: Task | None = None
        self.episode_seed: int | None = None
        # frames are one control step apart
        self.metadata = {**type(self).metadata, "render_fps": round(1.0 / self.config.control_period)}

    def _observe(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Observation and info for the current state, both read from the world's one `Observation`
        (its push height goes in the info: the observation space has no place for it); updates the
        running max tilt and safety."""
        goal = self.task.goal
        seen = self.world.observation(goal)
        robot, tilt = seen["robot"], seen["objects"][:, 3]
        np.maximum(self._max_tilt, tilt, out=self._max_tilt)
        self._safe = self._safe and bool(tilt.max(initial=0.0) < self._threshold)
        distance = math.hypot(float(robot[0] - goal[0]), float(robot[1] - goal[1]))
        info = {
            "tilt_deg": np.degrees(tilt),
            "max_tilt_deg": np.degrees(self._max_tilt),
            "safe": self._safe,
            "reached": distance <= REACH_TOLERANCE,
            "distance": distance,
            "episode_seed": self.episode_seed,
            "time": float(self.world.data.time),
            "push_height": seen["push_height"],
        }
        return {key: seen[key] for key in OBSERVATION_KEYS}, info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Draw a new scene and task; with `seed`, episode `seed` of `make_episode`, the same every time."""
        super().reset(seed=seed)
        self.episode_seed = int(seed) if seed is not None else int(self.np_random.integers(SEED_LIMIT))
        spec, self.task = make_episode(self.config, self.episode_seed)
        self._close_pictures()  # they belong to the previous episode's MuJoCo model
        self.world = make_world(self.robot, spec, self.config)
        self.world.reset(self.task.start)
        self._steps = 0
        self._limit = self.max_steps or default_max_steps(self.task, self.config)
        self._max_tilt = np.zeros(spec.n_objects)
        self._safe = True
        observation, info = self._observe()
        self._distance = info["distance"]
        if self.render_mode == "human":
            self.render()
        return observation, info

    def step(self, action: np.ndarray):
        """Move the end effector; raises `ActionError` (state untouched) on a NaN or infinite action."""
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        was_safe = self._safe
        applied = self.world.step(action)
        self._steps += 1
        before = self._distance
        observation, info = self._observe()
        self._distance = info["distance"]
        info["applied_action"] = applied
        reward = before - info["distance"] - (1.0 if was_safe and not info["safe"] else 0.0)
        truncated = self._steps >= self._limit and not info["reached"]
        if self.render_mode == "human":
            self.render()
        return observation, reward, info["reached"], truncated, info

    def render(self) -> np.ndarray | None:
        """The current state: an (height, width, 3) uint8 picture in rgb_array mode; the viewer
        updated in human mode; None without a render mode."""
        if self.render_mode is None:
            gym.logger.warn("ClutterEnv.render() called without a render_mode; make the env with render_mode='rgb_array'")
            return None
        if self.world is None:
            raise RuntimeError("call reset() before render()")
        if self.render_mode == "human":
            if self._viewer is None:
                import mujoco.viewer

                self._viewer = mujoco.viewer.launch_passive(self.world.model, self.world.data)
            self._viewer.sync()
            return None
        if self._renderer is None:
            width, height = self._picture_size
            self._renderer = WorldRenderer(self.world, width, height, task=self.task)
        return self._renderer.render()

    def _close_pictures(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def close(self) -> None:
        self._close_pictures()
        super().close()
