"""Putting a filter between a controller and the world: a controller and a Gymnasium wrapper."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from dcbf_zoo.runtime.filter import SafetyFilter


class FilteredController:
    """A nominal controller whose every action passes through a filter (same `act` interface)."""

    def __init__(self, nominal, safety, name: str | None = None) -> None:
        self.nominal = nominal
        self.safety = safety
        self.name = name or f"{nominal.name}+filter"
        self.last_info: dict[str, Any] = {}

    def reset(self) -> None:
        self.nominal.reset()
        self.safety.reset()

    def bind(self, world) -> None:
        """Hand the simulator to a filter that needs it (the physics oracle); others ignore it."""
        if hasattr(self.safety, "bind"):
            self.safety.bind(world)

    def act(self, observation) -> np.ndarray:
        u_nom = self.nominal.act(observation)
        sizes, push_height = observation.get("object_sizes"), observation.get("push_height")
        u, self.last_info = self.safety.step(observation["robot"], observation["objects"], u_nom, sizes=sizes, push_height=push_height)
        return u


class SafetyFilterWrapper(gym.Wrapper):
    """Filters the actions of an env whose observations hold `robot` (2,) and `objects` (N, 4).

    Where the env gives them, the observation's `object_sizes` (N, 2) and the info's `time` (s)
    and `push_height` (m) reach the filter too (the envelope checks, the control period, and a
    barrier that reads the objects' geometry). The filter's info is added to each step's info
    under "filter".
    """

    def __init__(self, env: gym.Env, barrier, **filter_settings: Any) -> None:
        super().__init__(env)
        keys = getattr(env.observation_space, "spaces", {})
        if not {"robot", "objects"} <= set(keys):
            raise ValueError(f"SafetyFilterWrapper needs observation keys 'robot' and 'objects'; this env has {sorted(keys)}")
        self.safety = SafetyFilter(barrier, **filter_settings)
        self._observation = None

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self.safety.reset()
        self._observation, self._time, self._push = observation, info.get("time"), info.get("push_height")
        return observation, info

    def step(self, action):
        if self._observation is None:
            raise RuntimeError("call reset() before step()")
        seen = self._observation
        u, filter_info = self.safety.step(
            seen["robot"], seen["objects"], action, time=self._time, sizes=seen.get("object_sizes"), push_height=self._push
        )
        observation, reward, terminated, truncated, info = self.env.step(u)
        self._observation, self._time, self._push = observation, info.get("time"), info.get("push_height")
        info = dict(info)
        info["filter"] = filter_info
        info["nominal_action"] = np.asarray(action, dtype=np.float64)
        return observation, reward, terminated, truncated, info
