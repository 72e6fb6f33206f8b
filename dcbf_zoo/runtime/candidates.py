"""The filter's candidate actions (paper Sec. V-A): the grid scored when u_nom is rejected, the order
they are scored in (nearest u first, in batches), and the choice among them, a function of their scores."""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Callable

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
APPROACH_SLACK = 1e-12
"""m: a move that brings the robot no nearer an unknown object than this (float error, in the
distances of `tracks.approach`) does not approach it."""


def decide(
    candidates: np.ndarray,
    b: np.ndarray,
    scored: np.ndarray,
    distance: np.ndarray,
    b_nominal: float,
    lost: np.ndarray | None,
    margin: float,
    ties: str,
    fallback: str,
) -> tuple[int, bool, bool]:
    """The choice of a step (paper Sec. V-A), from its scores alone: the index of the move in
    `candidates`, whether it is u kept, and whether the step fell back. candidates (C, 2), u first
    (index 0); b (C,) B_global of each move scored; scored (S,) the indices of those moves, in the
    grid's order; distance (C,) to u; b_nominal u's B_global; lost (L, S) the unknown objects' rows
    (`tracks.approach`) for the scored moves, or None. u is kept when b_nominal >= margin; else
    `choose` takes the nearest safe candidate (`ties`), or the best fallback (`fallback`) among
    the moves that approach no unknown object: the lost-object rule holds in fallback too."""
    if b_nominal >= margin:
        return 0, True, False
    permitted = None if lost is None else np.all(lost >= margin - APPROACH_SLACK, axis=0)
    pick, fell_back = choose(candidates[scored], b[scored], candidates[0], margin, ties, fallback, distance[scored], permitted)
    return int(scored[pick]), False, fell_back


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


BATCHES = (9, 16, 32)
"""Moves scored per call when a step is decided, nearest u first: u and the 8 candidates nearest
it, then 16 more, 32, and the rest. A refused move is often settled by a candidate near it (the
latency benchmark's refused 40-bottle step scores 9 moves; a recorded 40-bottle episode's refused
steps, 25 of 66 at the median); only a fallback needs them all. The choice is the one scoring every
candidate gives, since every candidate as near u as the chosen one is scored (`score_nearest_first`).
After a step that fell back, the first batch is followed by the rest in one call: fallbacks come in
runs (a robot held in contact), and two calls cost less than four (p99 at 1 kHz on 40 bottles
1.49-1.51 against 1.58-1.64 ms, the same moves: measured side by side on the same observations)."""


def score_nearest_first(
    score: Callable[[np.ndarray], np.ndarray], candidates: np.ndarray, distance: np.ndarray, plan: tuple[int, ...], margin: float, every: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
    """Score (C, 2) `candidates` (u first) nearest u first, `plan` moves a call and then the rest,
    until the choice is settled: u safe (B_global >= margin), or a safe candidate and every
    candidate as near u as it scored; every one when none is safe. `every`: u alone, then every
    candidate (u among them) in one call. `score` (C', 2) -> (M, C') B; distance (C,) to u.
    (scores (M, C), b (C,) B_global (-inf: not scored), scored (C,) mask, u's B_global), or None
    when the barrier returned a non-finite value."""
    n = len(candidates)
    order = np.argsort(distance, kind="stable")  # u itself (index 0, distance 0) first
    done, b = np.zeros(n, bool), np.full(n, -np.inf)
    batches, start, b_nominal, scores = iter(plan), 0, None, None
    while True:
        stop = min(n, start + next(batches, n))
        batch = order[start:stop]
        part = score(candidates[batch])
        if not np.isfinite(part).all():
            return None
        scores = np.empty((len(part), n)) if scores is None else scores
        least = part.min(axis=0)
        scores[:, batch], done[batch], b[batch], start = part, True, least, stop
        if b_nominal is None:  # the first batch holds u, first
            b_nominal = float(least[0])
            if b_nominal >= margin:
                break
            if every:  # the step as it was before issue 26: every candidate, u among them, in one call
                part = score(candidates)
                if not np.isfinite(part).all():
                    return None
                scores[:], done[:], b[:], start = part, True, part.min(axis=0), n
        if start == n:
            break
        safe = b >= margin  # moves not scored yet are -inf
        if safe.any() and distance[order[start]] > distance[safe].min() + NEAR:
            break
    return scores, b, done, b_nominal
