"""`PhysicsOracleFilter`: the reference filter that asks the simulator instead of a barrier.

For each candidate it saves the full MuJoCo state, simulates the candidate for one control
step followed by `hold_steps` control steps of standing still (a bottle pushed past its
tipping point keeps falling after the push stops), checks that every tilt stayed under 15°,
and restores the state. Candidates are tried nearest-to-u_nom first, so the first safe one is
the answer; only when none is safe are all of them simulated, and the one with the smallest
peak tilt is returned. It takes the learned filter's `step(robot_xy, objects, u_nom)` and
candidate set; its info holds `nominal_kept`, `fallback`, `n_candidates`, `peak_tilt_deg` and
`untrusted` (there is no barrier value, binding object or history to report).

`hold_steps` defaults to 10, the look-ahead of the hold labels (`dcbf relabel --hold 10`): the
oracle then answers exactly the question a hold-labelled barrier learns ("after this move,
could the robot stop safely?"). With 2 it let 15% of the 4-bottle benchmark tasks tip a
bottle (17/20 safe), with 10 none (20/20 at 4, 10, 20 and 40 bottles).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dcbf_zoo.rollout.hold import hold_peaks
from dcbf_zoo.runtime.candidates import candidate_actions, clip_to
from dcbf_zoo.runtime.filter import FilterConfig
from dcbf_zoo.runtime.inputs import read_input
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG
from dcbf_zoo.sim.world import ClutterWorld


class PhysicsOracleFilter:
    def __init__(self, world: ClutterWorld | None = None, config: FilterConfig | None = None, hold_steps: int = 10) -> None:
        self.world = world
        self.config = config or FilterConfig()
        self.hold_steps = hold_steps
        self._threshold = math.radians(SAFETY_THRESHOLD_DEG)

    def reset(self) -> None:
        pass

    def bind(self, world: ClutterWorld) -> None:
        """Use `world` (an episode runner hands over each episode's world)."""
        self.world = world

    def peak_tilt(self, action: np.ndarray) -> float:
        """Largest tilt over the rollout of `action`, radians; the world is left as it was."""
        world = self.world
        saved = world.get_state()
        try:
            world.step(action)
            return float(hold_peaks(world, world.get_state()[None], self.hold_steps).max(initial=0.0))
        finally:
            world.set_state(saved)

    def step(self, robot_xy: np.ndarray, objects: np.ndarray, u_nom: np.ndarray, **_: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Same signature as SafetyFilter.step; the state (sizes and push height too) comes from the
        simulator, not the arguments."""
        u, reason = read_input(u_nom, "u_nom")  # what it cannot read gives the zero action, as the learned filter's
        if reason is not None:
            return np.zeros(2), {"untrusted": reason, "nominal_kept": False, "fallback": False}
        u = clip_to(u, self.config.max_step)
        cfg = self.config
        candidates = candidate_actions(u, cfg.candidates // cfg.lengths, cfg.lengths, cfg.max_step)
        order = np.argsort(np.linalg.norm(candidates - u, axis=1), kind="stable")
        peaks = np.full(len(candidates), np.inf)
        for tried, k in enumerate(order, start=1):
            peaks[k] = self.peak_tilt(candidates[k])
            if peaks[k] < self._threshold:
                return candidates[k], {
                    "nominal_kept": bool(k == 0),
                    "fallback": False,
                    "n_candidates": tried,
                    "peak_tilt_deg": math.degrees(peaks[k]),
                    "untrusted": None,
                }
        best = int(np.argmin(peaks))
        return candidates[best], {
            "nominal_kept": False,
            "fallback": True,
            "n_candidates": len(candidates),
            "peak_tilt_deg": math.degrees(peaks[best]),
            "untrusted": None,
        }
