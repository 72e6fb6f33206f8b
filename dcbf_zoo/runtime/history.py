"""Object histories kept at the barrier's own control period, whatever period the filter is called at.

The barrier reads a window of T object states spaced one training period P apart (the newest
now). Called every P, the window is simply the last T states, as the training windows were cut.
Called at another period, each step's states arrive with a time stamp and the window is
resampled at now, now - P, ..., now - (T - 1) P: a stamp within `MATCH` of a target gives its
state as it is, a target between two stamps their linear interpolation, and a target before
the first stamp the first state (an object is taken to have rested there before, as training
windows are padded at an episode's start).
"""

from __future__ import annotations

import numpy as np

MATCH = 1e-6
"""Seconds within which a stamp is the target time itself (clocks that add up timesteps drift by far less)."""


class ObjectHistory:
    """Time-stamped object states, read back as a (T, N, 4) window at the trained period."""

    def __init__(self, length: int, period: float) -> None:
        self.length = length
        self.period = period
        self.reset()

    def reset(self) -> None:
        self._times: list[float] = []
        self._states: list[np.ndarray] = []
        self._window: np.ndarray | None = None  # kept step by step while the stamps are P apart

    @property
    def last_time(self) -> float | None:
        return self._times[-1] if self._times else None

    def push(self, time: float, objects: np.ndarray) -> bool:
        """Add the states (N, 4) observed at `time`; True when the history had to start over (the
        first step, objects that appeared or vanished, or a clock that went back: a new episode).
        States at the time of the newest ones replace them."""
        if self._times and self._states[-1].shape == objects.shape and abs(time - self._times[-1]) <= MATCH:
            self._states[-1] = np.array(objects, dtype=np.float64)  # called again at the same moment
            self._window = None
            return False
        restarted = not self._times or self._states[-1].shape != objects.shape or time < self._times[-1]
        if restarted:
            self.reset()
        aligned = not restarted and self._window is not None and abs(time - self._times[-1] - self.period) <= MATCH
        self._times.append(float(time))
        self._states.append(np.array(objects, dtype=np.float64))
        self._forget(time)
        newest = self._states[-1][None].astype(np.float32)
        if restarted:  # padded as a training window at an episode's start
            self._window = np.repeat(newest, self.length, axis=0)
        elif aligned:  # one training period on: the window moves by one state, as in training
            self._window = np.concatenate([self._window[1:], newest])
        else:
            self._window = None
        return restarted

    def _forget(self, now: float) -> None:
        """Drop states older than the one just before the window's oldest target (it brackets it)."""
        oldest = now - (self.length - 1) * self.period - MATCH
        times = self._times
        keep = 0
        while keep + 1 < len(times) and times[keep + 1] <= oldest:
            keep += 1
        if keep:
            del times[:keep], self._states[:keep]

    def window(self) -> np.ndarray:
        """(T, N, 4) float32, oldest first, at the trained period back from the newest stamp."""
        if self._window is not None:
            return self._window
        times = np.array(self._times)
        states = np.stack(self._states)
        targets = times[-1] - self.period * np.arange(self.length - 1, -1, -1)
        out = np.empty((self.length, *states.shape[1:]))
        for j, target in enumerate(targets):
            out[j] = self._at(times, states, target)
        self._window = out.astype(np.float32)  # the next stamp one period on moves it by one state
        return self._window

    @staticmethod
    def _at(times: np.ndarray, states: np.ndarray, target: float) -> np.ndarray:
        after = int(np.searchsorted(times, target - MATCH, side="left"))
        if after >= len(times):
            return states[-1]
        if abs(times[after] - target) <= MATCH or after == 0:
            return states[after]
        before = after - 1
        if abs(times[before] - target) <= MATCH:
            return states[before]
        w = (target - times[before]) / (times[after] - times[before])
        return (1 - w) * states[before] + w * states[after]
