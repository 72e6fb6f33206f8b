"""What training batches are shown beyond the simulator's exact states (DESIGN §5c).

Perception: a deployed filter reads its objects through a camera or motion capture, so part of
each training batch is seen that way: Gaussian noise on every stored position and tilt of an
object's history, and the history a few steps late. The labels stay the true physics (the
tilt that really followed), the robot's position stays exact (it knows where its own end
effector is), and a noisy history is put back in its object-centric frame from its own noisy
oldest position, as the runtime would see it.

Turns: the physics of a push on a flat table does not depend on its direction or on a mirror
image, so turning and mirroring a sample's planar coordinates together (history, robot, and the
robot now) gives another sample of the same physics, exactly. A barrier in the canonical frame
reads the same numbers either way (`barriers.frames`); one in the paper's frame learns from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from dcbf_zoo.sim.sensing import PROBABILITY, SensorNoise, misread, noise_ranges

PLANAR = ("robot", "reference", "next_robot", "next_reference")
"""Batch entries that are planar positions (B, 2) in the object's frame."""


@dataclass(frozen=True)
class Perturbation(SensorNoise):
    """How training batches are perturbed; at its defaults, not at all. A perturbed sample is seen
    through a sensor (`SensorNoise`) up to these settings: its position and tilt stds drawn
    uniformly up to `noise_pos` and `noise_tilt_deg` (per sample; the noise independent per step
    and coordinate), its history late by a whole number of steps drawn up to `delay_steps`."""

    fraction: float = 0.5
    """Share of the samples perturbed; the others stay exact, so the barrier keeps its exact-state answers."""
    turn: bool = False
    """Turn every sample's planar coordinates by a random angle and mirror half of them."""

    RANGES: ClassVar[dict[str, tuple[float, float, str]]] = {**noise_ranges(0.1, 30.0, 50), "fraction": PROBABILITY}
    """What training shows: sensors up to 10 cm, 30 degrees and 50 steps late."""

    @property
    def active(self) -> bool:
        return self.turn or (self.fraction > 0 and (self.noisy or self.delay_steps > 0))

    def delays(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray | None, np.ndarray]:
        """(n,) steps of delay per sample (None when there is none) and (n,) which samples are perturbed."""
        chosen = rng.random(n) < self.fraction
        if self.delay_steps == 0:
            return None, chosen
        return np.where(chosen, rng.integers(0, self.delay_steps + 1, n), 0), chosen

    def apply(self, batch: dict[str, np.ndarray], chosen: np.ndarray, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """The batch (numpy arrays as `TransitionSet.windows` gives them) with the chosen samples'
        histories seen through noise, and every sample turned when `turn`; a new dict."""
        out = dict(batch)
        if self.noisy:
            scale_pos = np.where(chosen, rng.uniform(0, self.noise_pos, len(chosen)), 0.0)
            scale_tilt = np.where(chosen, rng.uniform(0, math.radians(self.noise_tilt_deg), len(chosen)), 0.0)
            for prefix in ("", "next_"):
                noisy, shift = noisy_history(out[prefix + "history"], scale_pos, scale_tilt, rng)
                out[prefix + "history"] = noisy
                out[prefix + "robot"] = (out[prefix + "robot"] - shift).astype(np.float32)
                out[prefix + "reference"] = (out[prefix + "reference"] - shift).astype(np.float32)
        if self.turn:
            out = turned(out, rng.uniform(0, 2 * math.pi, len(chosen)), rng.random(len(chosen)) < 0.5)
        return out


def noisy_history(history: np.ndarray, scale_pos: np.ndarray, scale_tilt: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """history (B, T, 4) object-centric x, y, z, tilt, with noise of std scale_pos (B,) on x, y, z
    and scale_tilt (B,) on the tilt -> the noisy history re-centred on its own noisy oldest
    position, and (B, 2) that origin's shift (subtract it from the sample's robot positions)."""
    position = rng.standard_normal(history.shape[:2] + (3,)) * scale_pos[:, None, None]
    tilt = rng.standard_normal(history.shape[:2]) * scale_tilt[:, None]
    out = misread(history.astype(np.float64), position, tilt)  # astype copies: the batch stays as given
    shift = out[:, 0, :2].copy()
    out[..., :2] -= shift[:, None, :]
    return out.astype(np.float32), shift


def turned(batch: dict[str, np.ndarray], angle: np.ndarray, mirror: np.ndarray) -> dict[str, np.ndarray]:
    """Every planar coordinate of each sample mirrored across x (where `mirror`, (B,) bool) and
    then turned by `angle` (B,) radians: the same physics seen from another heading."""
    c, s = np.cos(angle), np.sin(angle)
    flip = np.where(mirror, -1.0, 1.0)
    rotation = np.stack([np.stack([c, -s * flip], -1), np.stack([s, c * flip], -1)], -2)  # (B, 2, 2) = R(angle) diag(1, flip)
    out = dict(batch)
    for key in PLANAR:
        out[key] = np.einsum("bij,bj->bi", rotation, batch[key]).astype(np.float32)
    for key in ("history", "next_history"):
        h = batch[key].copy()
        h[..., :2] = np.einsum("bij,btj->bti", rotation, batch[key][..., :2])
        out[key] = h
    return out
