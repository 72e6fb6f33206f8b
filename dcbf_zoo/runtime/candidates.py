"""The filter's candidate actions (paper Sec. V-A): the grid scored when u_nom is rejected, and the choice among them."""

from __future__ import annotations

import math

import numpy as np


def clip_to(u: np.ndarray, max_step: float) -> np.ndarray:
    """Scale (..., 2) actions down to length max_step where longer."""
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    return u * np.minimum(1.0, max_step / np.maximum(norm, 1e-12))


def candidate_actions(u_nom: np.ndarray, directions: int, lengths: int, max_step: float) -> np.ndarray:
    """(C, 2) candidates: u_nom, the zero action, then a grid of `directions` headings (the first
    along u_nom) times `lengths` step lengths up to max_step. C = 2 + directions * lengths."""
    heading = math.atan2(u_nom[1], u_nom[0]) if np.any(u_nom) else 0.0
    angles = heading + np.arange(directions) * (2 * np.pi / directions)
    steps = max_step * np.arange(1, lengths + 1) / lengths
    grid = (steps[None, :, None] * np.stack([np.cos(angles), np.sin(angles)], axis=1)[:, None, :]).reshape(-1, 2)
    return np.vstack([u_nom[None], np.zeros((1, 2)), grid])


def choose(candidates: np.ndarray, b: np.ndarray, u_nom: np.ndarray, margin: float = 0.0) -> tuple[int, bool]:
    """Index of the safe candidate (b >= margin) nearest u_nom, or of the safest one; and whether it fell back.

    candidates (C, 2), b (C,) global barrier values."""
    safe = b >= margin
    if np.any(safe):
        distance = np.where(safe, np.linalg.norm(candidates - u_nom, axis=1), np.inf)
        return int(np.argmin(distance)), False
    return int(np.argmax(b)), True
