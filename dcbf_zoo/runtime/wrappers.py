"""Putting a filter between a controller and the world: a controller and a Gymnasium wrapper.

Both hand the filter the world's one `Observation` (`dcbf_zoo.sim.world`) through `filter_step`,
as `MujocoSafetyFilter` does: the robot, the objects' states, their sizes and the push height.
Whether the barrier reads the geometry is the filter's own question (its barrier's config says).
Both take a `perception` (`runtime.perception.Perception`) through which the filter, and only the
filter, sees the objects: the nominal controller and the agent get the world as it is.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.runtime.perception import Perception
from dcbf_zoo.sim.world import Observation


def filter_step(safety, observation: Mapping[str, Any], u_nom: np.ndarray, time: float | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """u_safe and the filter's info for `u_nom` given an `Observation`, the one place an observation
    reaches a filter (`safety`: a SafetyFilter or anything with its `step`). A user's env may give no
    `object_sizes` or `push_height`: a barrier that reads them then gets the zero action, told why."""
    return safety.step(
        observation["robot"],
        observation["objects"],
        u_nom,
        time=time,
        sizes=observation.get("object_sizes"),
        push_height=observation.get("push_height"),
    )


def env_observation(observation: Mapping[str, Any], info: Mapping[str, Any]) -> Observation:
    """The `Observation` behind a Gymnasium step: the package's envs keep the push height in the
    info (their observation space has no place for it)."""
    return {**observation, "push_height": info.get("push_height")}


class FilteredController:
    """A nominal controller whose every action passes through a filter (same `act` interface)."""

    def __init__(self, nominal, safety, name: str | None = None, perception: Perception | None = None) -> None:
        self.nominal = nominal
        self.safety = safety
        self.name = name or f"{nominal.name}+filter"
        self.perception = perception
        self.last_info: dict[str, Any] = {}

    def reset(self) -> None:
        self.nominal.reset()
        self.safety.reset()
        if self.perception is not None:
            self.perception.reset()

    def bind(self, world) -> None:
        """Hand the simulator to a filter that needs it (the physics oracle); others ignore it."""
        if hasattr(self.safety, "bind"):
            self.safety.bind(world)

    def act(self, observation: Observation) -> np.ndarray:
        u_nom = self.nominal.act(observation)
        seen = observation if self.perception is None else self.perception.observe(observation)
        u, self.last_info = filter_step(self.safety, seen, u_nom)
        return u


class SafetyFilterWrapper(gym.Wrapper):
    """Filters the actions of an env whose observations hold `robot` (2,) and `objects` (N, 4).

    Where the env gives them, the observation's `object_sizes` (N, 2) and the info's `time` (s)
    and `push_height` (m) reach the filter too (the envelope checks, the control period, and a
    barrier that reads the objects' geometry). The filter's info is added to each step's info
    under "filter". With a `perception` the filter sees the objects through it; the observations
    returned are the env's own.
    """

    def __init__(self, env: gym.Env, barrier, perception: Perception | None = None, **filter_settings: Any) -> None:
        super().__init__(env)
        self.perception = perception
        keys = getattr(env.observation_space, "spaces", {})
        if not {"robot", "objects"} <= set(keys):
            raise ValueError(f"SafetyFilterWrapper needs observation keys 'robot' and 'objects'; this env has {sorted(keys)}")
        self.safety = SafetyFilter(barrier, **filter_settings)
        self._seen: Observation | None = None

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self.safety.reset()
        if self.perception is not None:
            self.perception.reset()
        self._seen, self._time = self._perceive(env_observation(observation, info)), info.get("time")
        return observation, info

    def _perceive(self, observation: Observation) -> Observation:
        return observation if self.perception is None else self.perception.observe(observation)

    def step(self, action):
        if self._seen is None:
            raise RuntimeError("call reset() before step()")
        u, filter_info = filter_step(self.safety, self._seen, action, time=self._time)
        observation, reward, terminated, truncated, info = self.env.step(u)
        self._seen, self._time = self._perceive(env_observation(observation, info)), info.get("time")
        info = dict(info)
        info["filter"] = filter_info
        info["nominal_action"] = np.asarray(action, dtype=np.float64)
        return observation, reward, terminated, truncated, info
