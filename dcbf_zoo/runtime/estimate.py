"""How much to trust the object states a filter is given: the noise on them, measured, and what
the filter does about it (DESIGN §5c "Exact states"; issue 24).

**The measurement.** A camera's noise is white and the same on every object; motion is smooth and
belongs to a few (the ones being pushed). So each step's noise samples are the second differences
of the objects' observed states over their last three observations, (s_t - 2 s_t-1 + s_t-2) / √6,
which is N(0, σ²) for an object at rest or moving at a steady speed (the first difference / √2 at
an episode's second step, before there are three). The filter gives the meter observations one
barrier period apart (every call at the barrier's own period; every P of calls when called faster,
so that a camera's frame held over several control steps is not read as a still, noiseless one). Only objects beyond the filter's radius from
the robot give samples (the robot may be pushing the others), and only those seen in all three
observations. Samples of x, y and z are pooled over objects and over the last `span` steps that
gave any, and σ is read from their lower quartile (|N(0, 1)|'s is 0.3186): an object that
accelerates only raises the upper samples, so the estimate holds while three in four samples come
from objects at rest. It is acted on once it rests on `MIN_SAMPLES` samples of `MIN_OBJECTS`
objects or more: one object's jitter may be its own (a bottle still rocking after a push), the
same jitter on several is the sensor's. On exact states (the simulator's own) the estimate stays
below 1e-7 m on the zoo's scenes (measured on 1 to 40 bottles pushed through), far below
`POSITION_FLOOR`, so nothing below changes what the filter does.

The tilt is an angle from the vertical and cannot go below zero: an upright object's tilt noise
shows folded, with a spread about 0.57 of its std (`FOLD`, the folded lower quartile). The filter
keeps both: `tilt_spread`, the spread its tests see on an upright object, and `tilt`, the std of
the noise itself (the spread unfolded, on the assumption that most objects at rest stand
upright; a scene of leaning objects reads high by up to 1 / FOLD).

**What the filter does with it** (only once the noise is measured above the floors; below them
every rule is the exact-state one):

- *Selective evaluation does not fire on noise.* An object far from the robot counts as moved (or
  tilted) when some state of its window lies farther from the oldest than `JUMP` noise stds of
  that difference (√2 σ per coordinate), or the configured tolerance, whichever is larger. At
  `JUMP` = 4.3 a resting object passes it about once in a thousand steps, where with 2 mm of noise
  the 2 mm tolerance passed nearly every object every step (issue 24's 30 of 30).
- *The barrier does not read jitter as motion.* An object that is not moving by that test is read
  along the straight line fitted to its window, per coordinate, least squares in time
  (`line_fit`): the jitter averages out and a slow drift the test did not flag stays in the
  line, so smoothing never hides a trend. An object that is moving is read as observed: a fitted
  line lags, and the onset of a push is what the barrier must see at once. Why smoothing at all,
  when a barrier may be trained on noisy histories: a barrier trained on exact states, as every
  card before issue 24, reads a few mm of jitter next to the robot as a push under way, and the
  line is the state a tracker would report for an object at rest.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

QUARTILE = 0.31864
"""Lower quartile of |N(0, 1)|: σ = (lower quartile of the |samples|) / QUARTILE."""
FOLD = 0.57
"""Lower quartile of the second differences of |N(0, σ²)| over that of N(0, σ²) (0.573 by sampling;
0.53 for first differences): how much smaller an upright object's tilt noise looks than it is."""
POSITION_FLOOR = 3e-4
"""m: noise below this is not acted on. At 0.3 mm a resting object passes the exact-state 2 mm
motion test with a probability of about 1e-5 per comparison: the exact rules already cope."""
TILT_FLOOR = math.radians(0.15)
"""rad: the same for the tilt, against the 1 degree tilt tolerance."""
MIN_SAMPLES = 12
"""Position samples needed before the estimate is acted on or warned about (4 objects over one step)."""
MIN_OBJECTS = 3
"""Objects the samples must come from before the estimate is acted on or warned about."""
JUMP = 4.3
"""Noise stds a state of the window must differ from the oldest by to count as motion under noise."""


@dataclass(frozen=True)
class NoiseLevel:
    """The noise measured on the objects' states."""

    position: float = 0.0
    """Std of the noise on each of x, y, z, m."""
    tilt_spread: float = 0.0
    """Spread of an upright object's observed tilt under the noise, rad (the folded noise)."""
    samples: int = 0
    """Position samples the estimate rests on."""
    objects: int = 0
    """Objects they come from."""

    @property
    def tilt(self) -> float:
        """Std of the tilt noise itself, rad (`tilt_spread` unfolded)."""
        return self.tilt_spread / FOLD

    @property
    def seen(self) -> bool:
        """Whether there is noise to act on: enough samples, and above a floor."""
        enough = self.samples >= MIN_SAMPLES and self.objects >= MIN_OBJECTS
        return enough and (self.position > POSITION_FLOOR or self.tilt > TILT_FLOOR)


class NoiseMeter:
    """The noise level from the objects' observed states, over the last `span` steps that gave samples
    (a step that gave none, every object near the robot, leaves the level as it was)."""

    def __init__(self, span: int) -> None:
        self.span = span
        self.reset()

    def reset(self) -> None:
        self._recent: deque[np.ndarray] = deque(maxlen=3)  # the last observations (N, 4), NaN rows unseen
        self._ring: np.ndarray | None = None  # (span, N, 4) per step normalised differences, a ring
        self._count = 0  # samples held in the ring
        self._next = 0  # where the next goes
        self._sampled = False  # whether the last observation added samples
        self.level = NoiseLevel()

    def update(self, objects: np.ndarray, robot: np.ndarray | None, radius: float, again: bool = False) -> NoiseLevel:
        """Add one observation (N, 4) (NaN rows: not seen), the robot at `robot` (2,) (None: not
        known, no samples this step); objects within `radius` of it give none. `again` when the
        observation replaces the last one (a call at the same moment). Returns the level so far."""
        if again and self._recent:
            self._recent.pop()
            if self._sampled and self._count:
                self._count -= 1
                self._next = (self._next - 1) % self.span
                self.level = estimate(self._held()) if self._count else NoiseLevel()
        self._recent.append(objects)
        self._sampled = False
        if len(self._recent) < 2 or robot is None:
            return self.level
        recent = self._recent
        samples = differences(recent)
        samples[np.hypot(objects[:, 0] - robot[0], objects[:, 1] - robot[1]) <= radius] = np.nan
        if np.isfinite(samples[:, 0]).any():
            if self._ring is None or self._ring.shape[1:] != samples.shape:
                self._ring, self._count, self._next = np.empty((self.span, *samples.shape)), 0, 0
            self._ring[self._next] = samples
            self._next = (self._next + 1) % self.span
            self._count = min(self._count + 1, self.span)
            self._sampled = True
            self.level = estimate(self._held())
        return self.level

    def _held(self) -> np.ndarray:
        """(S, N, 4) the samples of the last `span` steps that gave any, in no particular order (the
        estimate is an order statistic of them all)."""
        if self._count == self.span:
            return self._ring
        start = (self._next - self._count) % self.span
        if start + self._count <= self.span:
            return self._ring[start : start + self._count]
        return np.concatenate([self._ring[start:], self._ring[: self._next]])


def differences(states) -> np.ndarray:
    """(2 or 3, N, 4) consecutive observations, oldest first (an array, or a sequence of (N, 4)) ->
    (N, 4) noise samples: the second difference / √6 (the first / √2 for two), each N(0, σ²) for a
    still or steadily moving object under white noise of std σ; NaN where the object was not seen
    in one of them."""
    if len(states) == 2:
        return (states[1] - states[0]) / math.sqrt(2)
    return (states[2] - 2 * states[1] + states[0]) / math.sqrt(6)


def estimate(samples: np.ndarray) -> NoiseLevel:
    """(S, N, 4) noise samples (NaN: none) -> the level: lower quartile of |x, y, z| and of |tilt| / QUARTILE."""
    sampled = np.isfinite(samples[..., 0])  # (S, N): a sample has all four coordinates or none
    count = int(np.count_nonzero(sampled))
    if not count:
        return NoiseLevel()
    rows = np.abs(samples).reshape(-1, 4)  # the rows of no sample are NaN, which a partition puts last
    return NoiseLevel(
        position=lower_quartile(rows[:, :3].ravel(), 3 * count) / QUARTILE,
        tilt_spread=lower_quartile(rows[:, 3], count) / QUARTILE,
        samples=3 * count,
        objects=int(np.count_nonzero(sampled.any(axis=0))),
    )


def lower_quartile(values: np.ndarray, count: int | None = None) -> float:
    """The lower quartile of the `count` finite ones of (K,) values, the others NaN (default: all K
    finite, K >= 1): the order statistic nearest it, by a partition, which puts NaN last."""
    k = ((len(values) if count is None else count) - 1) // 4
    return float(np.partition(values, k)[k])


def moving(window: np.ndarray, level: NoiseLevel, motion_tolerance: float, tilt_tolerance_deg: float) -> np.ndarray:
    """(N,) bool: whether each object of the window (T, N, 4) moved or tilted by more than the noise
    `level` explains (or the tolerances, whichever is larger), judged as the exact-state test is:
    some state against the window's oldest."""
    oldest = window[0]
    step = JUMP * math.sqrt(2)  # two noisy states differ by noise of std √2 σ
    moved = np.max(np.hypot(window[:, :, 0] - oldest[:, 0], window[:, :, 1] - oldest[:, 1]), axis=0) > max(motion_tolerance, step * level.position)
    # an upright object's tilt noise is folded (its spread), a leaning one's is the noise's full std
    upright = np.mean(window[:, :, 3], axis=0) < 2 * level.tilt
    spread = np.where(upright, level.tilt_spread, level.tilt)
    tilted = np.max(np.abs(window[:, :, 3] - oldest[:, 3]), axis=0) > np.maximum(math.radians(tilt_tolerance_deg), step * spread)
    return moved | tilted


def line_fit(window: np.ndarray) -> np.ndarray:
    """(T, M, 4) histories -> the same, each coordinate of each object replaced by its least-squares
    straight line in time (T steps one period apart): white noise averages out, a steady drift stays."""
    if len(window) < 3:
        return window
    t = np.arange(len(window), dtype=np.float64) - (len(window) - 1) / 2
    mean = window.mean(axis=0, dtype=np.float64)
    slope = np.einsum("t,tmk->mk", t, window - mean) / np.dot(t, t)
    fitted = mean + t[:, None, None] * slope
    fitted[..., 3] = np.maximum(fitted[..., 3], 0.0)  # a tilt is never below zero
    return fitted.astype(window.dtype)
