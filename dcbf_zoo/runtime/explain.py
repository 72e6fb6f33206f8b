"""What a filter step knew: the explanation `SafetyFilter.step(..., explain=True)` adds to its info.

The filter decides from a few arrays it throws away at the end of the step: the candidates it
scored, their B_global, each evaluated object's B. With `explain=True` the step keeps them in
its info (keys below); without it the step does none of this work. `Explaining` wraps a filter
so that every step explains itself and is remembered, for tools that tell an episode's story
(`dcbf explain`, the videos' candidate fan, the Rerun recording).

Keys added to info (C candidates scored, M objects evaluated):

    candidates     (C, 2)  the moves scored, in the caller's units (C = 1: the nominal, kept)
    candidate_b    (C,)    B_global of each (inf where no object was evaluated)
    chosen         int     index of the returned move in `candidates`
    margin         float   the filter's margin: a move is safe when its B_global >= margin
    evaluated      (M,)    indices of the objects the barrier looked at
    evaluated_why  M str   why each was: "near", "moved", "tilted" (or "moving": above the measured noise), several joined by "+", or "unknown" (missing too long, near)
    object_b       (M,)    each evaluated object's B of the chosen move (its min is b_global)
    out_of_reach   (K,)    indices of the objects beyond the robot's reach (`runtime.reach`): not asked about
    out_of_reach_moving (K',) those of them that moved within their window: what the reach rule set aside

A step whose input could not be trusted (`info["untrusted"]` says why) adds none of these.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

EXPLAIN_KEYS = ("candidates", "candidate_b", "chosen", "margin", "evaluated", "evaluated_why", "object_b", "out_of_reach", "out_of_reach_moving")
"""What `explain=True` adds to a step's info."""


def evaluation_reasons(history: np.ndarray, robot: np.ndarray, which: np.ndarray, radius: float, motion: float, tilt_deg: float) -> list[str]:
    """Why each object of `which` (M,) was evaluated, from the history window (T, N, 4) it was judged
    on: near (centre within `radius` of the robot (2,)), moved (farther than `motion` within the
    window), tilted (tilt changed by more than `tilt_deg`). An index none of these name (a rule
    the filter added later) is "other". Returns M strings."""
    h = history[:, which]
    near = np.hypot(h[-1, :, 0] - robot[0], h[-1, :, 1] - robot[1]) <= radius
    moved = np.max(np.hypot(h[:, :, 0] - h[0, :, 0], h[:, :, 1] - h[0, :, 1]), axis=0, initial=0.0) > motion
    tilted = np.max(np.abs(h[:, :, 3] - h[0, :, 3]), axis=0, initial=0.0) > math.radians(tilt_deg)
    names = ("near", "moved", "tilted")
    return ["+".join(n for n, hit in zip(names, flags) if hit) or "other" for flags in zip(near, moved, tilted)]


def explanation(
    config,
    history: np.ndarray | None,
    robot: np.ndarray,
    which: np.ndarray,
    candidates: np.ndarray,
    scores: np.ndarray,
    chosen: int,
    why: list[str] | None = None,
) -> dict[str, Any]:
    """The explain keys of a step, under FilterConfig `config`, that judged the objects `which` (M,)
    on the history window (T, N, 4), scored `candidates` (C, 2) (scores (M, C): each object's B of
    each candidate) and returned candidate `chosen`; `why`, the filter's own reasons (else they are
    recomputed from the exact-state tolerances)."""
    cfg = config
    return {
        "candidates": np.array(candidates, dtype=np.float64),
        "candidate_b": scores.min(axis=0) if len(which) else np.full(len(candidates), np.inf),
        "chosen": int(chosen),
        "margin": float(cfg.margin),
        "evaluated": np.asarray(which, dtype=np.int64),
        "evaluated_why": why if why is not None else [] if history is None else evaluation_reasons(history, robot, which, cfg.radius, cfg.motion_tolerance, cfg.tilt_tolerance_deg),
        "object_b": np.array(scores[:, chosen], dtype=np.float64),
    }


def nothing_evaluated(config, u: np.ndarray) -> dict[str, Any]:
    """The explain keys of a step that evaluated no object: the nominal `u` (2,), kept, with B = inf."""
    return explanation(config, None, np.zeros(2), np.zeros(0, dtype=np.int64), u[None], np.zeros((0, 1)), 0)


def out_of_reach_keys(beyond: np.ndarray, moving: np.ndarray) -> dict[str, Any]:
    """The explain keys of the objects a step did not ask about for being beyond reach: `beyond` (K,)
    their indices, `moving` (K,) bool which of them moved within their window."""
    beyond = np.asarray(beyond, dtype=np.int64)
    return {"out_of_reach": beyond, "out_of_reach_moving": beyond[np.asarray(moving, dtype=bool)]}


class Explaining:
    """A filter whose every step explains itself (`step(..., explain=True)`) and is remembered:
    `nominal` and `infos` hold, per step since the last `reset`, the move it was asked about and
    its info. Wraps anything with SafetyFilter's `step` and `reset`; other attributes pass through."""

    def __init__(self, safety) -> None:
        self.safety = safety
        self.nominal: list[np.ndarray] = []
        self.infos: list[dict[str, Any]] = []

    def reset(self) -> None:
        self.safety.reset()
        self.nominal, self.infos = [], []

    def step(self, robot_xy, objects, u_nom, **kwargs) -> tuple[np.ndarray, dict[str, Any]]:
        u, info = self.safety.step(robot_xy, objects, u_nom, explain=True, **kwargs)
        self.nominal.append(_readable_move(u_nom))
        self.infos.append(info)
        return u, info

    def __getattr__(self, name: str):
        return getattr(self.safety, name)


def _readable_move(u: Any) -> np.ndarray:
    """(2,) the move a step was asked about, or NaN where it was not a readable move (the filter
    said so in its info; the record keeps the step's place)."""
    try:
        move = np.asarray(u, dtype=np.float64)
    except (TypeError, ValueError):
        return np.full(2, np.nan)
    return move.copy() if move.shape == (2,) else np.full(2, np.nan)
