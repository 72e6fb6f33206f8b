"""Closed-loop evaluation: Do Nothing behind a filter, on scenes sized for N objects, over seeds.

The benchmark, calibration, the demo and the refinement loop all measure a barrier the same
way (the paper's Sec. VI): the nominal controller goes straight to the goal and the filter
between it and the world decides what is safe. This module is that one way.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from dcbf_zoo.control import DoNothing
from dcbf_zoo.rollout.episode import EpisodeResult, run_episode
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.runtime.perception import Perception, PerceptionConfig
from dcbf_zoo.runtime.wrappers import FilteredController
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.families import scene_for  # noqa: F401  (the closed loop's scenes; re-exported for callers)
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import Task
from dcbf_zoo.zoo.load import load_barrier


def scene_filter(barrier, config: SceneConfig, **settings: Any) -> SafetyFilter:
    """A SafetyFilter told the scene's control period (a benchmark's observations carry no time)."""
    return SafetyFilter(barrier, control_period=config.control_period, **settings)


@lru_cache(maxsize=8)
def published_barrier(name: str, cards_dir: str | None = None):
    """A published barrier, loaded once per process (the filter keeps no state across episodes, so
    one barrier serves them all; the filter runs its inference on one torch thread by itself)."""
    return load_barrier(name, cards_dir)


def filtered_nominal(safety, config: SceneConfig, name: str | None = None, perception=None, seed: int | None = None):
    """Do Nothing (straight to the goal at full step) with every action passed through `safety`,
    a SafetyFilter or anything with its `step` (the physics oracle); with `perception` (an object
    with `reset()` and `observe(observation) -> observation`, `dcbf_zoo.runtime.perception`), the
    filter, and only the filter, sees the objects as perceived. With `seed`, a `Perception`'s
    every episode starts from that seed (`make_perception` makes one so already)."""
    if seed is not None:
        perception = Perception(perception.config, seed, repeat=True)
    return FilteredController(DoNothing(config.max_step), safety, name=name, perception=perception)


def make_perception(spec: str, seed: int = 0) -> Perception:
    """The perception model a spec names ("noise=0.005,tilt=1.5,delay=1,dropout=0.02":
    `PerceptionConfig.parse`, which names a bad key in its ValueError), every episode seeded `seed`:
    the same seed, the same noise, so that methods compare on equal terms."""
    return Perception(PerceptionConfig.parse(spec), seed, repeat=True)


def filtered_episodes(
    barrier, config: SceneConfig, seeds: list[int], scenes: list[tuple[SceneSpec, Task]] | None = None, **filter_settings: Any
) -> list[EpisodeResult]:
    """Do Nothing behind `barrier` (a fresh filter each episode) on the task of each seed; with
    `scenes`, each seed's (spec, task) as the caller built it already (`make_episode`)."""
    results = []
    for seed, scene in zip(seeds, scenes or [None] * len(seeds), strict=True):
        safety = scene_filter(barrier, config, **filter_settings)
        controller = filtered_nominal(safety, config)
        results.append(run_episode(config, seed, controller, record_states=False, scene=scene)[0])
    return results


def rates(results: list[EpisodeResult]) -> dict[str, float]:
    """Safe-and-reach, safe and reach rates and the mean final distance of some episodes."""
    return {
        "safe_and_reach": float(np.mean([r.safe and r.reached for r in results])),
        "safe": float(np.mean([r.safe for r in results])),
        "reach": float(np.mean([r.reached for r in results])),
        "final_distance": float(np.mean([r.final_distance for r in results])),
    }
