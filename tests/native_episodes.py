"""The episodes the native equality tests compare on: Do Nothing in the package's world, through
a filter that keeps both backends' answers, seen exactly or through a camera model."""

from __future__ import annotations

from dcbf_zoo.control import DoNothing
from dcbf_zoo.rollout import run_episode
from dcbf_zoo.runtime import FilteredController, Perception, PerceptionConfig
from dcbf_zoo.sim import SceneConfig


def drive(safety, scene: dict, seeing: dict | None, steps: int = 70) -> None:
    """A `steps`-step episode (seed 2) of the scene `scene` (SceneConfig's settings) through
    `safety`, the objects seen through `seeing` (PerceptionConfig's settings, seed 1) if given."""
    perception = None if seeing is None else Perception(PerceptionConfig(**seeing), seed=1)
    controller = FilteredController(DoNothing(), safety, perception=perception)
    run_episode(SceneConfig(**scene), seed=2, controller=controller, max_steps=steps, record_states=False)
