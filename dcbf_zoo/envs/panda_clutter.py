"""`dcbf/PandaClutter-v0`: `dcbf/Clutter-v0` with a Franka Panda's tool tip as the end effector.

The scene, tasks, action, reward, termination and rendering are `dcbf/Clutter-v0`'s (see
`dcbf_zoo.envs.clutter`); what pushes is the Panda of `dcbf_zoo.sim.panda` hanging from a gantry
over the table, its tool's tip at the push height. An action moves the commanded tip; mink's
differential IK turns it into joint targets the arm's own actuators track. ``robot`` is the
achieved tip.

Added to the observation: ``joint_positions`` and ``joint_velocities`` (8,), the rail (m, m/s)
and joints 1-7 (rad, rad/s). Added to the info: ``arm_contact`` (a part of the arm other than the
tool touched a bottle during the step), ``tracking_error`` (m, commanded to achieved tip after
the step), ``commanded_robot`` (2,), and the episode so far: ``arm_contact_steps`` and
``tracking_error_median`` (m). The tool tip is the site ``tool_tip`` of ``env.unwrapped.world.model``,
the end effector to give `MujocoSafetyFilter`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from dcbf_zoo.envs.clutter import WORLD_BOUND, ClutterEnv
from dcbf_zoo.sim.panda.model import ROBOT_JOINTS, TOOL_TIP

END_EFFECTOR = TOOL_TIP


class PandaClutterEnv(ClutterEnv):
    """The package's clutter scene pushed through by a Franka Panda."""

    robot = "panda"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        """The arguments of `ClutterEnv`."""
        super().__init__(*args, **kwargs)
        k = len(ROBOT_JOINTS)
        self.observation_space = spaces.Dict(
            {
                **self.observation_space.spaces,
                "joint_positions": spaces.Box(-WORLD_BOUND, WORLD_BOUND, (k,), np.float64),
                "joint_velocities": spaces.Box(-WORLD_BOUND, WORLD_BOUND, (k,), np.float64),
            }
        )

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._arm_contact_steps = 0
        self._tracking: list[float] = []
        observation, info = super().reset(seed=seed, options=options)
        return observation, self._add_arm_info(info)

    def step(self, action: np.ndarray):
        observation, reward, terminated, truncated, info = super().step(action)
        self._arm_contact_steps += int(self.world.last_arm_contact)
        self._tracking.append(self.world.last_tracking_error)
        return observation, reward, terminated, truncated, self._add_arm_info(info)

    def _observe(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        observation, info = super()._observe()
        observation["joint_positions"], observation["joint_velocities"] = self.world.joint_state()
        return observation, info

    def _add_arm_info(self, info: dict[str, Any]) -> dict[str, Any]:
        world = self.world
        info["arm_contact"] = bool(world.last_arm_contact)
        info["tracking_error"] = float(world.last_tracking_error)
        info["commanded_robot"] = world.commanded_xy
        info["arm_contact_steps"] = self._arm_contact_steps
        info["tracking_error_median"] = float(np.median(self._tracking)) if self._tracking else 0.0
        return info
