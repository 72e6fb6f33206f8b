"""Running one controller on one seeded task, recording every step.

An episode ends when the end effector is within `REACH_TOLERANCE` of the goal, when it has
stalled (moved less than `STALL_MOTION` over the last `STALL_WINDOW` steps while every bottle
is at rest), or after `max_steps` control steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from dcbf_zoo.control.base import Controller, Observation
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


@dataclass
class _Trace:
    """What an episode records as it runs: one entry per observation, one per action."""

    states: list[np.ndarray] | None
    """Full MuJoCo states, or None when not recorded."""
    robot: list[np.ndarray] = field(default_factory=list)
    objects: list[np.ndarray] = field(default_factory=list)
    actions: list[np.ndarray] = field(default_factory=list)
    arm_contacts: int = 0
    tracking: list[float] = field(default_factory=list)
    reached: bool = False
    stalled: bool = False

    def observe(self, observation: Observation, world) -> None:
        self.robot.append(observation["robot"])
        self.objects.append(observation["objects"])
        if self.states is not None:
            self.states.append(world.get_state())

    def applied(self, action: np.ndarray, world) -> None:
        self.actions.append(action)
        self.arm_contacts += world.last_arm_contact
        self.tracking.append(world.last_tracking_error)

    def record(self, seed: int, spec: SceneSpec, task: Task) -> EpisodeRecord:
        return EpisodeRecord(
            seed=seed,
            spec=spec,
            task=task,
            robot=np.array(self.robot),
            actions=np.array(self.actions).reshape(-1, 2),
            objects=np.array(self.objects),
            states=np.array(self.states) if self.states is not None else None,
        )


def run_episode(
    config: SceneConfig,
    seed: int,
    controller: Controller,
    max_steps: int | None = None,
    record_states: bool = True,
    robot: str = "sphere",
    scene: tuple[SceneSpec, Task] | None = None,
) -> tuple[EpisodeResult, EpisodeRecord]:
    """Run `controller` on the scene and task of `seed`, pushing with `robot` (`dcbf_zoo.sim.robots`),
    and record the episode. `scene`: that seed's (spec, task) (`make_episode`) where the caller has
    built it already, so that it is not built again."""
    spec, task = make_episode(config, seed) if scene is None else scene
    limit = default_max_steps(task, config) if max_steps is None else max_steps
    world = _start(robot, spec, config, task, controller)
    started = time.perf_counter()
    trace = _drive(world, controller, task.goal, limit, record_states)
    wall = time.perf_counter() - started
    record = trace.record(seed, spec, task)
    return _result(record, trace, wall), record


def _start(robot: str, spec: SceneSpec, config: SceneConfig, task: Task, controller: Controller):
    """The world of `spec` at the task's start, and the controller reset (and bound to the world)."""
    world = make_world(robot, spec, config)
    world.reset(task.start)
    controller.reset()
    if hasattr(controller, "bind"):  # controllers that look inside the simulator (the physics oracle)
        controller.bind(world)
    return world


def _drive(world, controller: Controller, goal: np.ndarray, limit: int, record_states: bool) -> _Trace:
    """Step the controller until the goal is reached, the robot stalls, or `limit` control steps."""
    trace = _Trace(states=[] if record_states else None)
    bottle_qvel = world.data.qvel[: 6 * world.n_objects]
    observation = world.observation(goal)
    trace.observe(observation, world)
    for _ in range(limit):
        trace.applied(world.step(controller.act(observation)), world)
        observation = world.observation(goal)
        trace.observe(observation, world)
        if np.linalg.norm(observation["robot"] - goal) <= REACH_TOLERANCE:
            trace.reached = True
            break
        if _stalled(trace.robot, bottle_qvel):
            trace.stalled = True
            break
    return trace


def _stalled(robot: list[np.ndarray], bottle_qvel: np.ndarray) -> bool:
    """Moved less than STALL_MOTION over the last STALL_WINDOW steps, every bottle at rest."""
    return (
        len(robot) > STALL_WINDOW
        and np.linalg.norm(robot[-1] - robot[-1 - STALL_WINDOW]) < STALL_MOTION
        and np.max(np.abs(bottle_qvel)) < REST_SPEED
    )


def _result(record: EpisodeRecord, trace: _Trace, wall: float) -> EpisodeResult:
    """What the recorded episode achieved."""
    max_tilt = record.objects[:, :, 3].max(axis=0)
    return EpisodeResult(
        reached=trace.reached,
        safe=bool(np.all(max_tilt < math.radians(SAFETY_THRESHOLD_DEG))),
        final_distance=float(np.linalg.norm(record.robot[-1] - record.task.goal)),
        max_tilt_deg=np.degrees(max_tilt),
        steps=len(record.actions),
        stalled=trace.stalled,
        path_length=float(np.sum(np.linalg.norm(np.diff(record.robot, axis=0), axis=1))),
        wall_time=wall,
        arm_contact_steps=int(trace.arm_contacts),
        tracking_error_median=float(np.median(trace.tracking)) if trace.tracking else 0.0,
        tracking_error_max=float(np.max(trace.tracking, initial=0.0)),
    )
