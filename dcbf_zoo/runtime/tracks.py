"""Objects the filter cannot see this step: carried forward for a while, then unknown (issue 24).

A perception system reports an object it cannot see as a row of NaN (N stays, so each row keeps
its object, as a tracker keeps an identity). The filter's rule, per object:

- *seen*: its state is this step's observation;
- *held*: missing, but seen within `hold` seconds: carried forward at its last seen state, and
  judged by the barrier as any object is (its history goes on, and does not start over). (Also
  forbidding moves toward a held object within reach of the robot was tried: it saved one
  occluded bottle in a test scene and cost three more tips over the robustness suite's 220
  occluded tasks, `benchmarks/rates.py robustness --settings dropout`, so it is not the rule);
- *unknown*: missing for longer. Its last state says where it was, not where it is, and a
  frozen history would tell the barrier it is at rest, which nothing backs. So the barrier does
  not judge it; instead, while its last seen position is within the filter's radius of the robot,
  no move may bring the robot nearer to that position (`approach`): the robot may pass it, or move
  away from it, or stop. Most often an object near the robot is hidden by the robot itself, and
  the robot is not allowed to push into what it has just lost sight of;
- *not yet seen*: it does not exist for the filter. When it first appears its history is padded
  with its first state, as every history is at an episode's start (`backfill`).

On complete observations every object is seen and none of this changes a decision.
"""

from __future__ import annotations

import numpy as np

MATCH = 1e-6
"""Seconds within which two stamps are one moment (as `history.MATCH`)."""


class ObjectTracks:
    """Which objects have been seen, when, and the states the filter carries for them."""

    def __init__(self, hold: float) -> None:
        self.hold = hold
        self.reset()

    def reset(self) -> None:
        """Forget every object (an episode's start, or histories that start over)."""
        self._last: np.ndarray | None = None  # (N, 4) each object's last seen state (NaN: never seen)
        self._seen_at = np.zeros(0)  # (N,) stamp of each object's last sighting (-inf: never)
        self._time: float | None = None
        self.seen = np.zeros(0, dtype=bool)
        """(N,) in this step's observation."""
        self.unknown = np.zeros(0, dtype=bool)
        """(N,) seen before, missing for longer than `hold`."""
        self._complete = True

    @property
    def complete(self) -> bool:
        """Every object seen this step (the exact-state case: nothing to carry)."""
        return self._complete

    @property
    def known(self) -> np.ndarray:
        """(N,) the objects the barrier judges: seen now, or held."""
        return np.isfinite(self._seen_at) & ~self.unknown

    @property
    def last(self) -> np.ndarray:
        """(N, 4) each object's last seen state (NaN: never seen)."""
        return self._last if self._last is not None else np.zeros((0, 4))

    @property
    def unseen(self) -> np.ndarray:
        """(N,) never seen since the tracks started."""
        return ~np.isfinite(self._seen_at)

    def update(self, time: float, objects: np.ndarray) -> np.ndarray:
        """This step's observation (N, 4), all-NaN rows not seen -> the states (N, 4) the filter
        keeps: seen rows as observed, missing ones at their last seen state, NaN for objects never
        seen. Starts over, as the histories do, when N changes or the clock goes back."""
        n = len(objects)
        if self._last is None or len(self._last) != n or (self._time is not None and time < self._time):
            self._last, self._seen_at = np.full((n, 4), np.nan), np.full(n, -np.inf)
            self.seen, self.unknown = np.ones(n, bool), np.zeros(n, bool)
        self._time = time
        if not np.isnan(objects[:, 0]).any():  # every object seen (a row is all NaN or none of it)
            if not self._complete:
                self.seen, self.unknown = np.ones(n, bool), np.zeros(n, bool)
            self._complete = True
            self._last[...] = objects
            self._seen_at[...] = time
            return objects
        self.seen = ~np.all(np.isnan(objects), axis=1)
        self._last[self.seen] = objects[self.seen]
        self._seen_at[self.seen] = time
        self.unknown = ~self.seen & np.isfinite(self._seen_at) & (time - self._seen_at > self.hold + MATCH)
        self._complete = bool(np.all(self.seen))
        return objects if self.complete else self._last.copy()


def backfill(window: np.ndarray) -> np.ndarray:
    """(T, N, 4) window, NaN before an object was first seen -> the same with those states set to
    its first seen one (an object that appears is taken to have stood there before, as a history
    is padded at an episode's start). Objects never seen stay NaN; a window without NaN is
    returned as it is."""
    missing = np.isnan(window[..., 0])
    if not missing.any():
        return window
    out = window.copy()
    first = np.argmax(~missing, axis=0)  # (N,) first seen step in the window (0 when never: left NaN)
    for j in np.flatnonzero(missing.any(axis=0) & ~missing.all(axis=0)):
        out[: first[j], j] = window[first[j], j]
    return out


def approach(robot: np.ndarray, moves: np.ndarray, lost: np.ndarray, margin: float) -> np.ndarray:
    """The term each unknown object near the robot adds to B_global: (K, C) for K last seen planar
    positions `lost` (K, 2), the robot at `robot` (2,), and C `moves` (C, 2) (as the filter judges
    them). margin + (distance to the position after the move - distance now), m: the zero move and
    every move that does not bring the robot nearer meet the margin, every move toward it fails it.
    It is the geometry of the rule, not a learned B; it binds only where a move approaches."""
    distance = lambda u: np.linalg.norm(robot + u[None] - lost[:, None], axis=-1)  # noqa: E731 - (C, 2) -> (K, C)
    # "now" is the zero move through the same arithmetic, so that standing still meets the margin exactly
    return margin + (distance(moves) - distance(np.zeros((1, 2))))
