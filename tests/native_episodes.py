"""The episodes the native equality tests compare on: Do Nothing in the package's world, through
a filter that keeps both backends' answers, seen exactly or through a camera model."""

from __future__ import annotations

import numpy as np

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.rollout import run_episode
from dcbf_zoo.runtime import FilteredController, Perception, PerceptionConfig
from dcbf_zoo.sim import SceneConfig


def drive(make, case: tuple, steps: int = 70):
    """`make(barrier)` for the case's published barrier, run through a `steps`-step episode (seed 2)
    of its scene (SceneConfig's settings), the objects seen through its camera (PerceptionConfig's
    settings, seed 1) if it has one; returned."""
    name, scene, seeing = case
    safety = make(dcbf_zoo.load_barrier(name))
    perception = None if seeing is None else Perception(PerceptionConfig(**seeing), seed=1)
    controller = FilteredController(DoNothing(), safety, perception=perception)
    run_episode(SceneConfig(**scene), seed=2, controller=controller, max_steps=steps, record_states=False)
    return safety


class Twin:
    """Steps a Python filter and a native one on the same inputs, returns the Python filter's move,
    and keeps both steps' answers as `record` writes them."""

    def __init__(self, python, native) -> None:
        self.python, self.native = python, native
        self.steps = []

    def reset(self) -> None:
        self.python.reset()
        self.native.reset()

    def step(self, robot, objects, u_nom, **extras):
        u, info = self.python.step(robot, objects, u_nom, **extras)
        u_native, info_native = self.native.step(robot, objects, u_nom, **extras)
        self.steps.append(self.record(np.array(robot, float), np.array(u_nom, float), u, info, u_native, info_native))
        return u, info

    def record(self, robot, u_nom, u, info, u_native, info_native) -> tuple:
        return robot, u_nom, u, info, u_native, info_native
