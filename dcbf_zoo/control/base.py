"""The controller interface shared by the baselines, the learned filter and the oracle: a controller
maps the world's one `Observation` (`dcbf_zoo.sim.world`, built by `ClutterWorld.observation`) to an action."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from dcbf_zoo.sim.world import Observation

__all__ = ["Controller", "Observation", "step_towards"]


class Controller(Protocol):
    name: str

    def reset(self) -> None:
        """Forget everything about the previous episode."""

    def act(self, observation: Observation) -> np.ndarray:
        """(2,) planar waypoint displacement for this control step."""


def step_towards(robot: np.ndarray, target: np.ndarray, max_step: float) -> np.ndarray:
    """The displacement from `robot` towards `target`, at most `max_step` long. (2,) -> (2,)."""
    delta = np.asarray(target, dtype=np.float64) - robot
    norm = float(np.hypot(delta[0], delta[1]))
    return delta * (max_step / norm) if norm > max_step else delta
