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
    """Time-stamped object states, read back as a (T, N, 4) window at the trained period.

    Stamps and states are kept in arrays that grow by doubling and forget from the front, so a step
    called much faster than P (a 1 kHz loop keeps 400 states for a 40 ms barrier of T = 10) adds one
    row and reads T interpolated rows, and copies nothing else."""

    def __init__(self, length: int, period: float) -> None:
        self.length = length
        self.period = period
        self.reset()

    def reset(self) -> None:
        self._time_store = np.zeros(0)
        self._state_store = np.zeros((0, 0, 4))
        self._start = self._stop = 0  # the rows held: [start, stop)
        self._window: np.ndarray | None = None  # kept step by step while the stamps are P apart

    @property
    def _times(self) -> np.ndarray:
        return self._time_store[self._start : self._stop]

    @property
    def _states(self) -> np.ndarray:
        return self._state_store[self._start : self._stop]

    @property
    def last_time(self) -> float | None:
        return float(self._time_store[self._stop - 1]) if self._stop > self._start else None

    def push(self, time: float, objects: np.ndarray) -> bool:
        """Add the states (N, 4) observed at `time`; True when the history had to start over (the
        first step, objects that appeared or vanished, or a clock that went back: a new episode).
        States at the time of the newest ones replace them."""
        held = self._stop > self._start
        last = self._time_store[self._stop - 1] if held else None
        same_shape = held and self._state_store.shape[1:] == objects.shape
        if same_shape and abs(time - last) <= MATCH:
            self._state_store[self._stop - 1] = objects  # called again at the same moment
            self._window = None
            return False
        restarted = not same_shape or time < last
        if restarted:
            self.reset()
            self._state_store = np.zeros((max(2 * self.length, 16), *objects.shape))
            self._time_store = np.zeros(len(self._state_store))
        aligned = not restarted and self._window is not None and abs(time - last - self.period) <= MATCH
        self._append(float(time), objects)
        self._forget(time)
        newest = np.array(objects[None], dtype=np.float64)  # float64: a float32 at 9 km is off by half a millimetre
        if restarted:  # padded as a training window at an episode's start
            self._window = np.repeat(newest, self.length, axis=0)
        elif aligned:  # one training period on: the window moves by one state, as in training
            self._window = np.concatenate([self._window[1:], newest])
        else:
            self._window = None
        return restarted

    def _append(self, time: float, objects: np.ndarray) -> None:
        if self._stop == len(self._time_store):  # full: move the held rows to the front, or double
            held = self._stop - self._start
            if held * 2 > len(self._time_store):
                times, states = np.zeros(2 * len(self._time_store)), np.zeros((2 * len(self._state_store), *self._state_store.shape[1:]))
            else:
                times, states = self._time_store, self._state_store
            times[:held], states[:held] = self._time_store[self._start : self._stop], self._state_store[self._start : self._stop]
            self._time_store, self._state_store, self._start, self._stop = times, states, 0, held
        self._time_store[self._stop] = time
        self._state_store[self._stop] = objects
        self._stop += 1

    def _forget(self, now: float) -> None:
        """Drop states older than the one just before the window's oldest target (it brackets it)."""
        oldest = now - (self.length - 1) * self.period - MATCH
        times = self._times
        # the last stamp at or before `oldest` stays (it brackets the oldest target); every one before it goes
        keep = int(np.searchsorted(times, oldest, side="right")) - 1
        if keep > 0:
            self._start += min(keep, len(times) - 1)

    def window(self) -> np.ndarray:
        """(T, N, 4) float64, oldest first, at the trained period back from the newest stamp (in the
        world's frame: the barrier's frame is subtracted before anything is rounded to float32, so
        decisions do not depend on where the world's origin lies)."""
        if self._window is not None:
            return self._window
        times, states = self._times, self._states
        targets = times[-1] - self.period * np.arange(self.length - 1, -1, -1)
        self._window = self._at(times, states, targets)  # the next stamp one period on moves it by one state
        return self._window

    @staticmethod
    def _at(times: np.ndarray, states: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """(T, N, 4) the states at each target time: a stamp's own within MATCH, the first before
        the first stamp, the newest after the last, else the two stamps' linear interpolation."""
        after = np.searchsorted(times, targets - MATCH, side="left")
        last = len(times) - 1
        a = np.minimum(after, last)
        b = np.maximum(after - 1, 0)
        exact_after = (after > last) | (after == 0) | (np.abs(times[a] - targets) <= MATCH)
        exact_before = ~exact_after & (np.abs(times[b] - targets) <= MATCH)
        pick = np.where(exact_before, b, a)
        out = states[pick]
        between = ~(exact_after | exact_before)
        if between.any():
            j = np.flatnonzero(between)
            w = ((targets[j] - times[b[j]]) / (times[a[j]] - times[b[j]]))[:, None, None]
            out[j] = (1 - w) * states[b[j]] + w * states[a[j]]
        return out
