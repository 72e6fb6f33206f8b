"""The filter's candidate actions (paper Sec. V-A): the grid scored when u_nom is rejected, and the choice among them."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np


def clip_to(u: np.ndarray, max_step: float) -> np.ndarray:
    """Scale (..., 2) actions down to length max_step where longer."""
    if u.shape == (2,):  # one action, in Python floats: the same IEEE operations, a fifth of the time
        x, y = float(u[0]), float(u[1])
        scale = min(1.0, max_step / max(math.sqrt(x * x + y * y), 1e-12))
        return np.array([x * scale, y * scale])
    norm = np.linalg.norm(u, axis=-1, keepdims=True)
    return u * np.minimum(1.0, max_step / np.maximum(norm, 1e-12))


def candidate_actions(u_nom: np.ndarray, directions: int, lengths: int, max_step: float) -> np.ndarray:
    """(C, 2) candidates: u_nom, the zero action, then a grid of `directions` headings (the first
    along u_nom) times `lengths` step lengths up to max_step. C = 2 + directions * lengths."""
    x, y = float(u_nom[0]), float(u_nom[1])
    heading = math.atan2(y, x) if x or y else 0.0
    turns, steps = _grid(directions, lengths, max_step)
    out = np.empty((2 + directions * lengths, 2))
    out[0], out[1] = (x, y), 0.0
    grid = out[2:].reshape(directions, lengths, 2)  # heading-major, as the grid is read
    angles = heading + turns
    np.multiply(np.cos(angles)[:, None], steps, out=grid[:, :, 0])
    np.multiply(np.sin(angles)[:, None], steps, out=grid[:, :, 1])
    return out


@lru_cache(maxsize=16)
def _grid(directions: int, lengths: int, max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """The grid's turns from u_nom's heading (directions,) and its step lengths (lengths,), read-only."""
    turns = np.arange(directions) * (2 * np.pi / directions)
    steps = max_step * np.arange(1, lengths + 1) / lengths
    turns.flags.writeable = steps.flags.writeable = False
    return turns, steps


TIES = ("grid", "barrier")
"""How two safe candidates equally near u_nom are told apart: by their order in the grid (the rule
the zoo's first cards were published with) or by their B, the larger first, so that a turned or
mirrored scene gets the turned or mirrored choice (a mirror reverses the grid's order)."""
FALLBACKS = ("safest", "no-retreat")
"""The move when no candidate meets the margin: the safest of all (the paper's), or the safest of
those that leave the robot no farther from where u_nom would take it than standing still,
|u - u_nom| <= |u_nom| (the zero move is always one). That disc lies inside every disc about a goal
on u_nom's line at or beyond r + u_nom, so such a move never takes the robot farther from its goal
than stopping would: the filter may stop a robot, it never makes it run."""
NEAR = 1e-9
"""m: candidates whose distances to u_nom differ by less than this are equally near (the grid's
mirror pairs differ by float error only)."""


def choose(
    candidates: np.ndarray,
    b: np.ndarray,
    u_nom: np.ndarray,
    margin: float = 0.0,
    ties: str = "grid",
    fallback: str = "safest",
    distance: np.ndarray | None = None,
    permitted: np.ndarray | None = None,
) -> tuple[int, bool]:
    """Index of the safe candidate (b >= margin) nearest u_nom, or of the best fallback; and
    whether it fell back. candidates (C, 2), b (C,) global barrier values; `ties` and
    `fallback` name the rules (`TIES`, `FALLBACKS`); `distance` (C,) to u_nom, when known;
    `permitted` (C,) the moves a fallback may take (None: all; it must hold the zero move). A safe
    candidate needs no such mask: every move a rule forbids already scores below the margin."""
    if distance is None:
        distance = np.linalg.norm(candidates - u_nom, axis=1)
    safe = b >= margin
    if np.any(safe):
        if ties == "grid":
            return int(np.argmin(np.where(safe, distance, np.inf))), False
        nearest = safe & (distance <= np.min(distance[safe]) + NEAR)
        return _best(b, distance, nearest), False
    everything = np.ones(len(b), bool) if permitted is None else permitted
    if fallback == "safest":
        if ties == "grid":
            return int(np.argmax(np.where(everything, b, -np.inf))), True
        return _best(b, distance, everything), True
    allowed = everything & (distance <= np.linalg.norm(u_nom) + NEAR)
    return _best(b, distance, allowed), True


def _best(b: np.ndarray, distance: np.ndarray, among: np.ndarray) -> int:
    """The candidate of largest B among `among`; of equal B, the nearest u_nom; then the first."""
    top = np.max(b[among])
    best = among & (b >= top)
    return int(np.argmin(np.where(best, distance, np.inf)))
