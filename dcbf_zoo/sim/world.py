"""The simulated clutter world: one MuJoCo model of a table, bottles and a planar end effector.

The end effector is a kinematic (mocap) sphere at a fixed height. An action is a planar
waypoint displacement; `step` clips it to `max_step` (by its length, keeping its direction)
and moves the end effector along it at constant speed over the control period's substeps, so
contacts never see a jump. Everything that determines the future lives in MuJoCo's
integration state, which `get_state` / `set_state` save and restore exactly.
"""

from __future__ import annotations

import math
from typing import NotRequired, TypedDict

import mujoco
import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.others import hand_path
from dcbf_zoo.sim.scene import SceneSpec, scene_mjcf

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class Observation(TypedDict):
    """What a controller and a safety filter see at one control step, built in one place
    (`ClutterWorld.observation`) so that the Gymnasium env, the episode runner and the filter
    wrappers read the same thing. An object is what can be seen of it (DESIGN §5b): its state and
    its geometry, and where the pusher meets it; its mass and friction stay unseen."""

    robot: np.ndarray
    """(2,) end-effector planar position, m."""
    goal: NotRequired[np.ndarray]
    """(2,) the task's goal, m; absent where no task sets one (a user's own model behind `MujocoSafetyFilter`)."""
    objects: np.ndarray
    """(N, 4) per object: x, y, z (m) and tilt (rad)."""
    object_sizes: np.ndarray
    """(N, 2) per object: radius and height, m."""
    push_height: float | None
    """The end effector's height above the table, m (None where unknown: a scene without objects)."""


class ActionError(ValueError):
    """An action that cannot be applied (wrong shape or not finite)."""


def tilt_from_quat(quat: np.ndarray) -> np.ndarray:
    """Angle between each body's z axis and world z, radians. quat: (..., 4) as (w, x, y, z).

    The body z axis in world coordinates has z component 1 - 2(x^2 + y^2); writing the angle
    as 2 atan2(|(x, y)|, |(w, z)|) keeps it exact near zero, where arccos is not.
    """
    q = np.asarray(quat)
    return 2.0 * np.arctan2(np.hypot(q[..., 1], q[..., 2]), np.hypot(q[..., 0], q[..., 3]))


def clip_action(action: np.ndarray, max_step: float) -> np.ndarray:
    """Check a planar action and scale it down to length `max_step` if it is longer. (2,) -> (2,)."""
    u = np.asarray(action, dtype=np.float64)
    if u.shape != (2,):
        raise ActionError(f"action has shape {u.shape}, expected (2,) planar displacement in metres")
    ux, uy = float(u[0]), float(u[1])
    if not (math.isfinite(ux) and math.isfinite(uy)):
        raise ActionError(f"action {[ux, uy]} is not finite; the simulator state was left untouched")
    norm = math.hypot(ux, uy)
    if norm > max_step:
        scale = max_step / norm
        return np.array([ux * scale, uy * scale])
    return np.array([ux, uy])


class ClutterWorld:
    """A MuJoCo clutter scene built from a :class:`SceneSpec`."""

    robot = "sphere"
    """The end effector's name in `dcbf_zoo.sim.robots`."""
    last_arm_contact = False
    """Whether a part of the robot other than its pusher touched an object in the last step (a lone sphere has none)."""
    last_tracking_error = 0.0
    """Distance between the commanded and the achieved end effector after the last step, m (a mocap body has none)."""

    def __init__(self, spec: SceneSpec, config: SceneConfig) -> None:
        self.spec = spec
        self.config = config
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(spec, config))
        self.data = mujoco.MjData(self.model)
        self._initial_qpos = self.model.qpos0.copy()
        n = spec.n_objects
        # Free joints come first and in bottle order: qpos = [x y z qw qx qy qz] * N.
        self._qpos_bottles = self.data.qpos[: 7 * n].reshape(n, 7)
        self._mocap = self.data.mocap_pos
        self._hand = hand_path(config, spec.heading)  # the path of a hand that moves objects too (mocap body 1), or None
        self._state_size = mujoco.mj_stateSize(self.model, STATE_SPEC)

    # -- physics accessors --------------------------------------------------------------

    @property
    def n_objects(self) -> int:
        """Number of bottles."""
        return self.spec.n_objects

    @property
    def robot_xy(self) -> np.ndarray:
        """(2,) end-effector planar position (a copy)."""
        return self._mocap[0, :2].copy()

    def object_states(self) -> np.ndarray:
        """(N, 4) per bottle: x, y, z of its centre and tilt in radians."""
        q = self._qpos_bottles
        out = np.empty((self.n_objects, 4))
        out[:, :3] = q[:, :3]
        out[:, 3] = tilt_from_quat(q[:, 3:7])
        return out

    def tilts(self) -> np.ndarray:
        """(N,) tilt of every bottle, radians."""
        return tilt_from_quat(self._qpos_bottles[:, 3:7])

    def observation(self, goal: np.ndarray) -> Observation:
        """What a controller heading for `goal` (2,) sees now (every array a copy)."""
        return {
            "robot": self.robot_xy,
            "goal": np.array(goal),
            "objects": self.object_states(),
            "object_sizes": np.stack([self.spec.radius, self.spec.height], axis=1),
            "push_height": self.config.ee_height,
        }

    # -- episode control ---------------------------------------------------------------

    def reset(self, robot_xy: np.ndarray) -> None:
        """Stand every bottle upright at its spec position, put the end effector at `robot_xy`,
        and let the bottles settle onto the table for `settle_steps` MuJoCo steps."""
        robot_xy = np.asarray(robot_xy, dtype=np.float64)
        if robot_xy.shape != (2,) or not np.all(np.isfinite(robot_xy)):
            raise ValueError(f"robot_xy={robot_xy!r}: expected a finite (2,) position")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._initial_qpos
        self._mocap[0] = (robot_xy[0], robot_xy[1], self.config.ee_height)
        mujoco.mj_forward(self.model, self.data)
        for _ in range(self.config.settle_steps):
            mujoco.mj_step(self.model, self.data)
        self.data.time = 0.0

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply one planar waypoint displacement (clipped to `max_step`) and return the applied one.

        Raises ActionError, before touching the simulator, when the action is not a finite (2,).
        """
        u = clip_action(action, self.config.max_step)
        if self._hand is not None:
            self._step_with_hand(u)
            return u
        # Plain floats: this loop runs `substeps` times per control step, next to mj_step.
        mocap = self._mocap[0]
        sx, sy = float(mocap[0]), float(mocap[1])
        ux, uy = float(u[0]), float(u[1])
        n = self.config.substeps
        model, data = self.model, self.data
        for k in range(1, n + 1):
            f = k / n
            mocap[0] = sx + f * ux
            mocap[1] = sy + f * uy
            mujoco.mj_step(model, data)
        return u

    def _step_with_hand(self, u: np.ndarray) -> None:
        """`step`'s substeps with the hand moved too: before each MuJoCo step it is put where its path
        has it at the end of that step (a function of the simulated time, so a restored state replays it)."""
        mocap, hand = self._mocap[0], self._mocap[1]
        sx, sy = float(mocap[0]), float(mocap[1])
        ux, uy = float(u[0]), float(u[1])
        n, dt, at = self.config.substeps, self.model.opt.timestep, self._hand.at
        model, data = self.model, self.data
        for k in range(1, n + 1):
            f = k / n
            mocap[0] = sx + f * ux
            mocap[1] = sy + f * uy
            hand[0], hand[1] = at(data.time + dt)
            mujoco.mj_step(model, data)

    @property
    def hand_xy(self) -> np.ndarray | None:
        """(2,) the hand's planar position now (a copy), or None in a scene without one."""
        return None if self._hand is None else self._mocap[1, :2].copy()

    # -- full state ---------------------------------------------------------------------

    @property
    def state_size(self) -> int:
        """Length of the vector returned by `get_state`."""
        return self._state_size

    def get_state(self) -> np.ndarray:
        """The full integration state (time, qpos, qvel, warm start, mocap, ...) as float64."""
        state = np.empty(self._state_size)
        mujoco.mj_getState(self.model, self.data, state, STATE_SPEC)
        return state

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state from `get_state`; stepping on from it reproduces the original run exactly."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (self._state_size,):
            raise ValueError(f"state has shape {state.shape}, expected ({self._state_size},) for this scene")
        mujoco.mj_setState(self.model, self.data, state, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
