"""What the filter knows of its objects, pushed each step (DESIGN §2 "Filter"; issue 24).

`ObservedObjects` owns the filter's memory of the objects: their time-stamped histories, resampled
at the barrier's period P (`runtime.history`); which were seen, held or lost (`runtime.tracks`); the
noise measured on those at rest (`runtime.estimate`), sampled on observations one P apart; the
period measured from the stamps; the sizes last read. From it a step asks which objects the barrier
must look at (`evaluated`: of those within the robot's reach, `runtime.reach`, the ones near it or
moving, then the unknown ones near it) and the window it reads for them (`read`: as observed, or,
under measured noise, along a fitted line for those at rest). It decides nothing: the choice is
`SafetyFilter`'s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dcbf_zoo.runtime.estimate import NoiseMeter, line_fit, moving
from dcbf_zoo.runtime.history import MATCH, ObjectHistory
from dcbf_zoo.runtime.inputs import geometry_of
from dcbf_zoo.runtime.reach import Reach
from dcbf_zoo.runtime.settings import FilterConfig
from dcbf_zoo.runtime.tracks import ObjectTracks, backfill


NOISE_OBJECTS = 100
"""The noise meter samples at most this many objects: on a larger table every k-th (k the least that
brings them under, fixed while N is). The noise is the sensor's, the same on every object, so 100
objects over the meter's span of T steps give thousands of samples, plenty for its lower quartile;
sampling all 400 of a long counter would make the meter's partition the step's largest cost after
the barrier. At 100 objects or fewer every object is sampled, as before."""


def noise_rows(n: int) -> slice:
    """The rows of N objects the noise meter samples (`NOISE_OBJECTS`): all, or every k-th."""
    stride = -(-n // NOISE_OBJECTS)
    return slice(None) if stride <= 1 else slice(0, None, stride)


class ObservedObjects:
    """The objects' states as the filter has seen them, at the barrier's period `period` (s) over
    windows of `length` states, under the settings of `config` (radius, tolerances, hold)."""

    def __init__(self, config: FilterConfig, length: int, period: float, reach: Reach | None = None) -> None:
        self.config, self.period, self.reach = config, period, reach
        self._objects = ObjectHistory(length, period)
        self.tracks = ObjectTracks(config.hold_missing)
        self.noise = NoiseMeter(length)
        self.reset()

    def reset(self) -> None:
        """Forget every object (an episode's start)."""
        self._objects.reset()
        self.tracks.reset()
        self.noise.reset()
        self._noise_at: float | None = None  # the time of the last observation the noise meter sampled
        self.history: np.ndarray | None = None
        """(T, N, 4) the barrier's window, oldest first."""
        self._steps = 0
        self.measured = self.period
        """The period last measured from the stamps, s (the barrier's until one is)."""
        self.geometry: np.ndarray | None = None
        """(N, 3) radius, height and push height, for a barrier that reads geometry."""
        self._geometry_key: tuple | None = None  # (sizes, push height, geometry) last read
        self.lost = np.zeros(0, dtype=np.intp)
        """Unknown objects near the robot, judged by `tracks.approach` (set by `evaluated`)."""
        self.beyond = np.zeros(0, dtype=np.intp)
        """Objects beyond the robot's reach, not asked about (set by `evaluated`)."""
        self._resting: np.ndarray | None = None  # (N,) read along a fitted line, under measured noise

    @property
    def last_time(self) -> float | None:
        """The stamp of the last states pushed; None at an episode's start or after a break."""
        return self._objects.last_time

    def drop(self) -> None:
        """A step whose states could not be read: every history starts over at the next push."""
        self._objects.reset()  # the next push starts the tracks and the noise over too

    # -- the period and the histories ------------------------------------------------------

    def stamp(self, time: float | None) -> float:
        """This step's time: given, or counted in steps of the configured (else the barrier's) period."""
        if time is not None:
            return float(time)
        return self._steps * (self.config.control_period or self.period)

    def _period(self, now: float, previous: float | None) -> float:
        """The period this step is called at: configured, measured from the stamps (the last one
        measured when called again at the same moment; the barrier's at an episode's first step
        or when the clock went back), or the barrier's."""
        if self.config.control_period is not None:
            return self.config.control_period
        if previous is None or now < previous - MATCH:
            self.measured = self.period
        elif now - previous > MATCH:  # also when objects appeared or vanished: the clock still tells
            self.measured = now - previous
        return self.measured

    def push(self, now: float, objects: np.ndarray, robot: np.ndarray | None = None) -> tuple[bool, float]:
        """Add this step's states (NaN rows: not seen), the robot at `robot` (None: not known);
        whether the history started over, and the period measured."""
        previous = self._objects.last_time
        if previous is None:  # the histories start over, and so does what the filter knows of each object
            self.tracks.reset()
        restarted = self._objects.push(now, self.tracks.update(now, objects))
        if restarted:
            self.noise.reset()
            self._noise_at = None
        # the noise is sampled on observations one barrier period apart: a loop called faster (a 1 kHz
        # controller, a camera's frames held between updates) would otherwise see mostly repeats
        again = not restarted and abs(now - previous) <= MATCH
        if self._noise_at is None or (again and self._noise_at == previous) or now - self._noise_at >= self.period - MATCH:
            self.noise.update(objects[noise_rows(len(objects))], robot, self.config.radius, again=again and self._noise_at == previous)
            self._noise_at = now
        self.history = backfill(self._objects.window())
        self._steps += 1
        return restarted, self._period(now, previous)

    # -- the sizes -------------------------------------------------------------------------

    def known_geometry(self, sizes: Any, push_height: Any) -> np.ndarray | None:
        """The (N, 3) geometry of the last step that read it, when these are the same sizes array
        values and push height (a loop passes the same ones every step); else None."""
        key = self._geometry_key
        if key is None or type(sizes) is not np.ndarray or push_height != key[1] or sizes.shape != key[0].shape:
            return None
        return key[2] if np.array_equal(sizes, key[0]) else None

    def take_geometry(self, known: np.ndarray | None, sizes: Any, push_height: Any, n: int) -> None:
        """This step's geometry: `known` (the last step's), else read from `sizes` (checked already)
        and kept for the next step when they come as an array."""
        if known is None:
            known = geometry_of(sizes, push_height, n)
            if known is not None and type(sizes) is np.ndarray:
                self._geometry_key = (sizes.copy(), push_height, known)
        self.geometry = known

    # -- what the step asks of them ----------------------------------------------------------

    def blind(self, time: float | None, previous: float | None, restarted: bool, n: int) -> tuple[str, str] | None:
        """(kind, why) this step cannot allow any move though its input was read; or None. A time
        that did not advance from the last step's (within `MATCH`) leaves no time for a move: each
        call would move the robot a whole period again, and calls at one instant add up (50 of them
        moved it 0.47 m). Objects given (N > 0) of which none has ever been seen leave nothing to
        judge a move by: a perception system that reports nothing is not an empty table (an empty
        table is N = 0)."""
        if time is not None and previous is not None and not restarted and abs(float(time) - previous) <= MATCH:
            return "clock", f"time={float(time)!r} s did not advance from the last step's {previous!r} s; expected a later time (no move: no time passed)"
        if n and self.tracks.unseen.all():
            return "unseen", f"none of the {n} objects has been seen since the episode began (every row NaN); expected states of the objects seen, or N = 0 for an empty table (no move: nothing to judge one by)"
        return None

    def evaluated(self, robot: np.ndarray) -> np.ndarray:
        """Indices of the objects the barrier must look at this step: the known ones (seen, or held)
        near the robot, or moving within its reach (`runtime.reach`; anywhere without a reach), then
        the unknown ones near it (judged by `tracks.approach` alone). An object beyond reach and the
        card's radius is not asked about, however it moves, and is not unknown for it either: it is
        `beyond` (its motion is not even tested, so a long table costs the objects within reach).
        The card's radius (0.3 m in every zoo card) lies inside the reach of every object of their
        envelopes; a larger one, a caller's choice, has every object within it asked about."""
        h, cfg = self.history, self.config
        distance = np.hypot(h[-1, :, 0] - robot[0], h[-1, :, 1] - robot[1])
        near = distance <= cfg.radius
        inside = self._within_reach(distance) | near
        self.beyond = np.flatnonzero(~inside & np.isfinite(distance))
        motion = self._motion(h, inside, near)
        asked = near | motion  # motion is tested within reach only
        if self.tracks.complete:
            self.lost = np.zeros(0, dtype=np.intp)
            return np.flatnonzero(asked)
        self.lost = np.flatnonzero(near & self.tracks.unknown)
        return np.concatenate([np.flatnonzero(asked & self.tracks.known), self.lost])

    def _within_reach(self, distance: np.ndarray) -> np.ndarray:
        """(N,) whether each object, its centre `distance` (N,) from the robot, lies within reach
        (every object when the filter was given no reach)."""
        if self.reach is None:
            return np.ones(len(distance), bool)
        return self.reach.within(distance, None if self.geometry is None else self.geometry[:, 0])

    def _motion(self, h: np.ndarray, inside: np.ndarray, near: np.ndarray) -> np.ndarray:
        """(N,) whether each object within reach (`inside`) moved within its window (T, N, 4): above
        the measured noise once there is noise to act on, else above the exact-state tolerances.
        Keeps why (`why`) and which to read along a fitted line (`read`); beyond reach, False."""
        part = None if inside.all() else np.flatnonzero(inside)
        moved, tilted, resting = _motion_tests(h if part is None else h[:, part], self.noise.level, self.config)
        if part is not None:
            moved, tilted, resting = (_scatter(v, part, len(inside)) for v in (moved, tilted, resting))
        self._resting = resting
        self._reasons = (near, moved, tilted)  # why each was looked at, for `why` (references, no work)
        return moved if tilted is None else moved | tilted

    def out_of_reach(self) -> tuple[np.ndarray, np.ndarray]:
        """The objects beyond reach at the last `evaluated` (K,), and which of them (K,) bool moved
        within their window by the test an object within reach is asked about by (for `explain`:
        what the reach rule set aside; only computed when asked)."""
        beyond = self.beyond
        if not len(beyond):
            return beyond, np.zeros(0, bool)
        moved, tilted, _ = _motion_tests(self.history[:, beyond], self.noise.level, self.config)
        return beyond, moved if tilted is None else moved | tilted

    def why(self, which: np.ndarray) -> list[str]:
        """Why each object of `which` was evaluated this step, as `evaluated` decided: near, moved,
        tilted (exact states), moving (above the measured noise), unknown (missing too long, near)."""
        near, moved, tilted = self._reasons
        lost = set(self.lost.tolist())
        names = []
        for k in which.tolist():
            if k in lost:
                names.append("unknown")
                continue
            flags = [("near", near[k]), ("moved" if tilted is not None else "moving", moved[k]), ("tilted", tilted is not None and tilted[k])]
            names.append("+".join(n for n, hit in flags if hit) or "other")
        return names

    def read(self, which: np.ndarray) -> np.ndarray:
        """(T, M, 4) the window the barrier reads for the objects `which`: as observed, or, under
        measured noise, along a fitted line for those at rest."""
        window = self.history[:, which]
        resting = None if self._resting is None else self._resting[which]
        if resting is not None and resting.any():
            window[:, resting] = line_fit(window[:, resting])  # `window` is a copy (fancy indexing)
        return window

    def lost_positions(self) -> np.ndarray:
        """(L, 2) where the unknown objects near the robot were last seen."""
        return self.tracks.last[self.lost, :2]

    def perceived(self) -> dict[str, Any]:
        """What the step saw of its objects: the noise measured on them and who was missing."""
        tracks, level = self.tracks, self.noise.level
        seen = {"n_missing": 0, "n_unknown": 0, "n_unseen": 0}
        if not tracks.complete:
            unseen = tracks.unseen
            seen = {
                "n_missing": int(np.count_nonzero(~tracks.seen & ~unseen)),
                "n_unknown": int(np.count_nonzero(tracks.unknown)),
                "n_unseen": int(np.count_nonzero(unseen)),
            }
        return {"noise_pos_estimate": level.position, "noise_tilt_estimate_deg": math.degrees(level.tilt), **seen}


def _motion_tests(window: np.ndarray, level, cfg: FilterConfig) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(moved, tilted, resting), each (M,) or None, of the objects of `window` (T, M, 4): under
    measured noise `level`, moving above it (`estimate.moving`; tilted None) and, when the card
    smooths them, the rest to be read along a fitted line; on exact states, moved farther than the
    motion tolerance and tilted more than the tilt tolerance from the window's oldest state."""
    if level.seen:  # motion above the measured noise, not above the exact-state tolerances
        motion = moving(window, level, cfg.motion_tolerance, cfg.tilt_tolerance_deg)
        return motion, None, (~motion if cfg.smooth_resting else None)
    change = window - window[0]  # every state against the window's oldest
    moved = np.hypot(change[:, :, 0], change[:, :, 1]).max(axis=0) > cfg.motion_tolerance
    tilted = np.abs(change[:, :, 3]).max(axis=0) > math.radians(cfg.tilt_tolerance_deg)
    return moved, tilted, None


def _scatter(values: np.ndarray | None, where: np.ndarray, n: int) -> np.ndarray | None:
    """(n,) bool: `values` (M,) at the indices `where` (M,), False elsewhere (None stays None)."""
    if values is None:
        return None
    out = np.zeros(n, bool)
    out[where] = values
    return out
