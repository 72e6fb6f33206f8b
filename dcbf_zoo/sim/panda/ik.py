"""Differential inverse kinematics with mink: a planar tip waypoint -> the robot's joint targets.

Each control step solves one quadratic program (mink's `solve_ik`, the DAQP solver) over the
joint velocities of the robot alone (the kinematic model, no bottles): a frame task puts the tool
tip at the commanded (x, y) at the push height with the tool vertical (its roll and pitch are
held; the spin about its own axis is free), a light posture task keeps the arm near `HOME`, which
fixes the redundancy (the rail and seven joints for five task directions), and the joint position
and velocity limits bound the step. The joint targets it returns are integrated over one control
period, so they never leave the joints' ranges.
"""

from __future__ import annotations

import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.panda.model import ROBOT_JOINTS, TOOL_TIP, PandaModelError, kinematic_model

HOME = np.array([-0.724, -0.664, 0.939, 1.241, -1.121, 2.274, 0.023, -1.325])
"""Rail and joints 1-7 of the posture the arm is held near, its tip at x = 0 below the rail. It
was chosen, once, as the start (of 60 random ones) from which the IK reached every corner of the
bottle area and the table's margins with the widest distance to every joint limit (0.62 rad)."""
VELOCITY_LIMITS = (1.0, 2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61)
"""Rail (m/s) and joints 1-7 (rad/s): the Panda's datasheet joint speeds."""
POSTURE_COST = 1e-3
"""Weight of the posture task against the tip task (1 per metre); the rail is not held."""
TILT_COST = 1.0
"""Weight of keeping the tool vertical (per radian of roll and of pitch)."""
DAMPING = 1e-3
SOLVER = "daqp"
SETTLE_ITERATIONS = 60
"""Solves that take `HOME` to a reset's start exactly."""


class TipIK:
    """mink's differential IK on the robot's kinematic model; q vectors are (8,): rail, joints 1-7."""

    def __init__(self, config: SceneConfig, tallest: float) -> None:
        try:
            import mink  # heavy third party: loaded when a Panda scene is made, not at import
        except ImportError as missing:
            raise PandaModelError(f"the Panda's IK needs mink, which is not installed ({missing}): pip install mink (a dependency of dcbf_zoo)") from missing

        self._mink = mink
        self.config = config
        self.model = kinematic_model(config, tallest)
        self.configuration = mink.Configuration(self.model)
        self._qadr = np.array([self.model.joint(name).qposadr[0] for name in ROBOT_JOINTS])
        self._q = self.model.qpos0.copy()
        self.tip = mink.FrameTask(TOOL_TIP, "site", position_cost=1.0, orientation_cost=[TILT_COST, TILT_COST, 0.0], lm_damping=1e-3)
        cost = np.full(self.model.nv, POSTURE_COST)
        cost[self.model.joint(ROBOT_JOINTS[0]).dofadr[0]] = 0.0
        self.posture = mink.PostureTask(self.model, cost=cost)
        posture = self.model.qpos0.copy()
        posture[self._qadr] = HOME
        self.posture.set_target(posture)
        self.limits = [
            mink.ConfigurationLimit(self.model),
            mink.VelocityLimit(self.model, dict(zip(ROBOT_JOINTS, VELOCITY_LIMITS))),
        ]
        # The tip's orientation: the rod, the tip frame's z axis, pointing down (a half turn about x).
        self._down = mink.SO3.from_x_radians(np.pi)

    def tip_xy(self, q: np.ndarray) -> np.ndarray:
        """(2,) tool-tip position of joint vector `q` (8,)."""
        self._load(q)
        return self.configuration.get_transform_frame_to_world(TOOL_TIP, "site").translation()[:2].copy()

    def _load(self, q: np.ndarray) -> None:
        self._q[self._qadr] = q
        self.configuration.update(self._q)

    def solve(self, q: np.ndarray, target_xy: np.ndarray, dt: float, iterations: int = 1) -> np.ndarray:
        """Joint targets (8,) one control period `dt` from `q` (8,), towards the tip at `target_xy` (2,)."""
        mink = self._mink
        self._load(q)
        goal = np.array([target_xy[0], target_xy[1], self.config.ee_height])
        self.tip.set_target(mink.SE3.from_rotation_and_translation(self._down, goal))
        for _ in range(iterations):
            velocity = mink.solve_ik(self.configuration, [self.tip, self.posture], dt, SOLVER, damping=DAMPING, limits=self.limits)
            self.configuration.integrate_inplace(velocity, dt)
        return self.configuration.q[self._qadr].copy()

    def start(self, start_xy: np.ndarray) -> np.ndarray:
        """Joint vector (8,) with the tip at `start_xy`: `HOME` carried along the rail, then solved."""
        q = HOME.copy()
        q[0] += float(start_xy[0])
        return self.solve(q, start_xy, self.config.control_period, iterations=SETTLE_ITERATIONS)
