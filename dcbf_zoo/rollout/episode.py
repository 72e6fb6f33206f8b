"""Running one controller on one seeded task, recording every step.

An episode ends when the end effector is within `REACH_TOLERANCE` of the goal, when it has
stalled (moved less than `STALL_MOTION` over the last `STALL_WINDOW` steps while every bottle
is at rest), or after `max_steps` control steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from dcbf_zoo.control.base import Controller
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.robots import make_world
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, SAFETY_THRESHOLD_DEG, Task, default_max_steps, make_episode

STALL_WINDOW = 30
STALL_MOTION = 0.001
REST_SPEED = 0.01


@dataclass(frozen=True)
class EpisodeResult:
    """What an episode achieved."""

    reached: bool
    """Ended within REACH_TOLERANCE (2 cm) of the goal."""
    safe: bool
    """Every bottle's tilt stayed under 15 deg at every control step."""
    final_distance: float
    """End-effector distance to the goal at the end, m."""
    max_tilt_deg: np.ndarray
    """(N,) each bottle's largest tilt over the episode, degrees."""
    steps: int
    """Control steps taken."""
    stalled: bool
    """Ended early because the robot stopped moving far from the goal."""
    path_length: float
    """Distance the end effector travelled, m."""
    wall_time: float
    """Seconds of wall-clock time the episode took."""
    arm_contact_steps: int = 0
    """Control steps in which a part of the robot other than its pusher touched an object (an arm's links)."""
    tracking_error_median: float = 0.0
    """Median over the steps of the distance between the commanded and the achieved end effector, m."""
    tracking_error_max: float = 0.0
    """Largest such distance, m."""


@dataclass
class EpisodeRecord:
    """Every step of one episode. T = number of control steps; index t is before action t."""

    seed: int
    spec: SceneSpec
    task: Task
    robot: np.ndarray
    """(T + 1, 2) end-effector positions."""
    actions: np.ndarray
    """(T, 2) actions as applied (after clipping)."""
    objects: np.ndarray
    """(T + 1, N, 4) object states x, y, z, tilt (rad)."""
    states: np.ndarray | None
    """(T + 1, S) full MuJoCo integration states, or None when not recorded."""


def run_episode(
    config: SceneConfig,
    seed: int,
    controller: Controller,
    max_steps: int | None = None,
    record_states: bool = True,
    robot: str = "sphere",
) -> tuple[EpisodeResult, EpisodeRecord]:
    """Run `controller` on the scene and task of `seed`, pushing with `robot` (`dcbf_zoo.sim.robots`),
    and record the episode."""
    spec, task = make_episode(config, seed)
    world = make_world(robot, spec, config)
    world.reset(task.start)
    controller.reset()
    if hasattr(controller, "bind"):  # controllers that look inside the simulator (the physics oracle)
        controller.bind(world)
    limit = default_max_steps(task, config) if max_steps is None else max_steps
    threshold = math.radians(SAFETY_THRESHOLD_DEG)

    robots, actions, objects, states = [world.robot_xy], [], [world.object_states()], []
    if record_states:
        states.append(world.get_state())
    started = time.perf_counter()
    reached = stalled = False
    arm_contacts, tracking = 0, []
    bottle_qvel = world.data.qvel[: 6 * spec.n_objects]
    sizes = np.stack([spec.radius, spec.height], axis=1)
    for _ in range(limit):
        observation = {"robot": robots[-1], "goal": task.goal.copy(), "objects": objects[-1], "object_sizes": sizes, "push_height": config.ee_height}
        actions.append(world.step(controller.act(observation)))
        arm_contacts += world.last_arm_contact
        tracking.append(world.last_tracking_error)
        robots.append(world.robot_xy)
        objects.append(world.object_states())
        if record_states:
            states.append(world.get_state())
        if np.linalg.norm(robots[-1] - task.goal) <= REACH_TOLERANCE:
            reached = True
            break
        if (
            len(robots) > STALL_WINDOW
            and np.linalg.norm(robots[-1] - robots[-1 - STALL_WINDOW]) < STALL_MOTION
            and np.max(np.abs(bottle_qvel)) < REST_SPEED
        ):
            stalled = True
            break
    wall = time.perf_counter() - started

    robot = np.array(robots)
    obj = np.array(objects)
    max_tilt = obj[:, :, 3].max(axis=0)
    result = EpisodeResult(
        reached=reached,
        safe=bool(np.all(max_tilt < threshold)),
        final_distance=float(np.linalg.norm(robot[-1] - task.goal)),
        max_tilt_deg=np.degrees(max_tilt),
        steps=len(actions),
        stalled=stalled,
        path_length=float(np.sum(np.linalg.norm(np.diff(robot, axis=0), axis=1))),
        wall_time=wall,
        arm_contact_steps=int(arm_contacts),
        tracking_error_median=float(np.median(tracking)) if tracking else 0.0,
        tracking_error_max=float(np.max(tracking, initial=0.0)),
    )
    record = EpisodeRecord(
        seed=seed,
        spec=spec,
        task=task,
        robot=robot,
        actions=np.array(actions).reshape(-1, 2),
        objects=obj,
        states=np.array(states) if record_states else None,
    )
    return result, record
