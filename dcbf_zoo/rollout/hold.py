"""Hold rollouts: what happens when the robot stands still after a move.

A bottle pushed past its tipping point keeps falling after the push stops, so "is this state
safe?" is asked of the simulator by restoring it and letting the robot stand still for `hold`
control steps. The hold labels of a dataset (`dcbf relabel`), the labels of refinement steps
and the physics oracle's check all ask it this way.
"""

from __future__ import annotations

import math

import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG
from dcbf_zoo.sim.world import ClutterWorld


def hold_peaks(world: ClutterWorld, states: np.ndarray, hold: int) -> np.ndarray:
    """Peak tilt of every object while the robot stands still for `hold` steps from each state.

    states (K, S) full MuJoCo states of `world`'s scene -> (K, N) radians, the state's own tilt
    included. The world is left in the last state's hold.
    """
    zero = np.zeros(2)
    peaks = np.empty((len(states), world.n_objects))
    for k, state in enumerate(states):
        world.set_state(state)
        peak = world.tilts()
        for _ in range(hold):
            world.step(zero)
            peak = np.maximum(peak, world.tilts())
        peaks[k] = peak
    return peaks


def hold_labels(spec: SceneSpec, scene_config: SceneConfig, states: np.ndarray, hold: int) -> np.ndarray:
    """Hold labels (K, N) int8 of the samples whose moves ended in `states` (K, S) of scene `spec`:
    1 where the object's tilt reaches the safety threshold during the hold."""
    peaks = hold_peaks(ClutterWorld(spec, scene_config), states, hold)
    return (peaks >= math.radians(SAFETY_THRESHOLD_DEG)).astype(np.int8)
