"""The paper's baselines (Sec. VI): Do Nothing, Back-stepping and Artificial Potential Fields."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from dcbf_zoo.configs import at_least, check_fields, positive
from dcbf_zoo.control.base import Controller, Observation, step_towards
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.heading import turn_points


class DoNothing:
    """Straight to the goal at full step length: the nominal controller of every filter."""

    name = "do_nothing"

    def __init__(self, max_step: float = 0.01) -> None:
        self.max_step = max_step

    def reset(self) -> None:
        pass

    def act(self, observation: Observation) -> np.ndarray:
        return step_towards(observation["robot"], observation["goal"], self.max_step)


class BackStepping:
    """Straight to the goal, but back to the previous waypoint while any bottle's tilt nears the threshold.

    It is the paper's data-collection policy. A bottle already lying on the table (tilt above
    `lying_deg`) is past saving and no longer triggers a step back, or the robot would retreat
    to its start for the rest of the episode.
    """

    name = "backstep"

    def __init__(self, max_step: float = 0.01, trigger_deg: float = 14.0, lying_deg: float = 80.0) -> None:
        self.max_step = max_step
        self.trigger = math.radians(trigger_deg)
        self.lying = math.radians(lying_deg)
        self._waypoints: list[np.ndarray] = []

    def reset(self) -> None:
        self._waypoints = []

    def act(self, observation: Observation) -> np.ndarray:
        robot = observation["robot"]
        tilt = observation["objects"][:, 3]
        if np.any((tilt >= self.trigger) & (tilt < self.lying)):
            if self._waypoints:
                return step_towards(robot, self._waypoints.pop(), self.max_step)
            return np.zeros(2)
        self._waypoints.append(np.array(robot, dtype=np.float64))
        return step_towards(robot, observation["goal"], self.max_step)


@dataclass(frozen=True)
class APFConfig:
    """Artificial potential field settings, with the paper's tuning (Sec. VI) as defaults."""

    attractive_gain: float = positive(5.0)
    """K_P: the attractive potential is 0.5 K_P |r - goal| (conic, so its pull is the same everywhere)."""
    repulsive_gain: float = positive(50.0)
    """eta: the repulsive potential is 0.5 eta (1/d - 1/d_0)^2 for the closest bottle, d <= d_0."""
    area: float = positive(1.2)
    """Side of the square (centred on the table, turned with it) the potential is defined on; moves leaving it are refused."""
    oscillation_length: int = at_least(1, 3)
    """A move back to any of the last `oscillation_length` positions is an oscillation: APF stops there."""
    clearance: float = positive(0.02)
    """d_0 is contact distance (bottle radius + end-effector radius) plus this clearance, m."""
    directions: int = at_least(3, 8)
    """Candidate moves per step, evenly spaced headings at full step length."""

    def __post_init__(self) -> None:
        check_fields(self)


class ArtificialPotentialField:
    """Discrete descent on an attractive + repulsive potential, as the paper's APF baseline.

    Each step scores `directions` moves of full length (and the move straight onto the goal
    when it is within one step) by the potential at their end point and takes the lowest.
    Only the closest bottle repels, and only within d_0 of its centre, so the robot may pass
    close to bottles but steers off contact. When a move would return to one of the last
    `oscillation_length` positions the robot is in a local minimum: it stops for the rest of
    the episode (it "freezes", as the paper reports for APF in dense scenes).
    """

    name = "apf"

    def __init__(self, object_radius: float, ee_radius: float, max_step: float = 0.01, config: APFConfig | None = None) -> None:
        self.config = config or APFConfig()
        self.max_step = max_step
        self.influence = object_radius + ee_radius + self.config.clearance
        angles = np.arange(self.config.directions) * (2 * np.pi / self.config.directions)
        self._moves = max_step * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self._recent: deque[np.ndarray] = deque(maxlen=self.config.oscillation_length)
        self.frozen = False
        self.table_heading = 0.0  # radians the table is turned by (`bind`)

    def reset(self) -> None:
        self._recent.clear()
        self.frozen = False

    def bind(self, world) -> None:
        """Read the table's heading from the world of the episode (a task turned about the table's
        centre turns the table, so the square must turn with it to refuse the same moves)."""
        self.table_heading = float(getattr(world.spec, "heading", 0.0))

    def _on_table(self, points: np.ndarray) -> np.ndarray:
        """(M,) whether each of (M, 2) points lies in the square, seen in the table's own frame."""
        local = points if not self.table_heading else turn_points(points, -self.table_heading)
        return np.all(np.abs(local) <= self.config.area / 2, axis=1)

    def potential(self, points: np.ndarray, goal: np.ndarray, centres: np.ndarray) -> np.ndarray:
        """Potential at (M, 2) points for a goal and (N, 2) bottle centres. Returns (M,)."""
        cfg = self.config
        value = 0.5 * cfg.attractive_gain * np.linalg.norm(points - goal, axis=1)
        if len(centres):
            nearest = np.min(np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2), axis=1)
            d = np.maximum(nearest, 1e-6)
            value = value + np.where(d <= self.influence, 0.5 * cfg.repulsive_gain * (1 / d - 1 / self.influence) ** 2, 0.0)
        return value

    def act(self, observation: Observation) -> np.ndarray:
        if self.frozen:
            return np.zeros(2)
        robot = np.asarray(observation["robot"], dtype=np.float64)
        goal = np.asarray(observation["goal"], dtype=np.float64)
        moves = self._moves
        if np.linalg.norm(goal - robot) <= self.max_step:
            moves = np.vstack([moves, goal - robot])
        ends = robot + moves
        inside = self._on_table(ends)
        scores = np.where(inside, self.potential(ends, goal, observation["objects"][:, :2]), np.inf)
        best = int(np.argmin(scores))
        target = ends[best]
        if any(np.linalg.norm(target - p) < 0.1 * self.max_step for p in self._recent):
            self.frozen = True
            return np.zeros(2)
        self._recent.append(robot)
        return moves[best]


CONTROLLERS = ("do_nothing", "backstep", "apf")


def make_controller(name: str, config: SceneConfig) -> Controller:
    """A baseline by name ("do_nothing", "backstep" or "apf") for scenes of `config`."""
    if name == "do_nothing":
        return DoNothing(config.max_step)
    if name == "backstep":
        return BackStepping(config.max_step)
    if name == "apf":
        return ArtificialPotentialField(config.bottle_radius, config.ee_radius, config.max_step)
    raise ValueError(f"unknown controller {name!r}: expected one of {CONTROLLERS}")
