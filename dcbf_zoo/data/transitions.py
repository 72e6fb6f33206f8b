"""Object-centric transitions cut from a dataset version (DESIGN §2; paper Sec. IV-C, V-B).

A sample (t, i) of an episode is the pair x_t = (r_i^{t+1}, O_i^t): the robot's next position
and object i's history of the last `history` steps up to t, with every planar position
expressed relative to object i's position at the oldest step of the window. Its label is
unsafe iff the object's tilt at t + 1 is at least 15 deg (ground truth), unless a delta
overrides it. Its successor is x_{t+1}, cut the same way, when t + 1 is itself a transition.

Storage is step-major and objects are few, so each object's states are laid out once as a
*track*: rows of (x, y, z, tilt), one row per step, episode after episode. A window is then
`history` consecutive track rows, clipped at the episode's first row (the object rested
before the episode began; the clipped rows are masked). Everything here is vectorised over
samples.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from typing import Iterator

import numpy as np

from dcbf_zoo.data.dataset import DatasetVersion
from dcbf_zoo.data.store import transition_rows
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG

FREE_DISTANCE = 0.1
"""m: a sample is in free space when the robot's next position is at least this far from the
object's centre and the object was still over its window (`TransitionSet.windows`' `free`)."""
STILL_MOTION = 0.002
"""m: an object is still when no state of its window lies farther than this from its oldest ..."""
STILL_TILT_DEG = 1.0
"""... and its tilt stays under this, degrees (the filter's own tolerances for "moved" and "tilted")."""


def free_space(robot_next: np.ndarray, history: np.ndarray) -> np.ndarray:
    """(B,) bool: the robot's next position (B, 2) is FREE_DISTANCE or more from the object's
    newest centre and the object's history (B, T, 4), object-centric, is still."""
    far = np.hypot(*(robot_next - history[:, -1, :2]).T) >= FREE_DISTANCE
    still = np.max(np.hypot(history[..., 0], history[..., 1]), axis=1) <= STILL_MOTION
    upright = np.max(history[..., 3], axis=1) < np.radians(STILL_TILT_DEG)
    return far & still & upright


@dataclass(frozen=True)
class TransitionConfig:
    """How samples are cut from a dataset version."""

    history: int = 10
    """T: object states per window, the newest at the sample's step."""
    free_space_keep: float = 0.1
    """Fraction of free-space samples kept (robot far from the object and the object still)."""
    free_space_radius: float = 0.25
    """The robot is far from an object when its next position is farther than this, m."""
    still_motion: float = 1e-3
    """An object is still when no step of its window moved it by more than this, m ..."""
    still_tilt_deg: float = 1.0
    """... and its tilt stayed under this, degrees."""
    seed: int = 0
    """Seed of the free-space subsampling."""

    def __post_init__(self) -> None:
        if not (isinstance(self.history, int) and 1 <= self.history <= 1000):
            raise ValueError(f"TransitionConfig.history={self.history!r}: expected an integer in [1, 1000]")
        if not (0.0 <= self.free_space_keep <= 1.0):
            raise ValueError(f"TransitionConfig.free_space_keep={self.free_space_keep!r}: expected a fraction in [0, 1]")
        for name in ("free_space_radius", "still_motion", "still_tilt_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TransitionConfig.{name}={value!r}: expected a positive number")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class SampleIndex:
    """Per-sample integer arrays, all of length B."""

    track_row: np.ndarray
    """Row of the sample's step t in the track array."""
    start_row: np.ndarray
    """Track row of the episode's first step (windows are clipped there)."""
    robot_row: np.ndarray
    """Row of step t in the robot array (the sample uses the robot at t + 1)."""
    label: np.ndarray
    """int8: 1 unsafe, 0 safe."""
    has_next: np.ndarray
    """bool: the successor x_{t+1} is a transition of the same episode."""
    part: np.ndarray
    step: np.ndarray
    object: np.ndarray

    def __len__(self) -> int:
        return len(self.track_row)

    def take(self, keep: np.ndarray) -> "SampleIndex":
        return SampleIndex(**{name: value[keep] for name, value in vars(self).items()})

    @staticmethod
    def concat(parts: list["SampleIndex"]) -> "SampleIndex":
        names = vars(parts[0]).keys()
        return SampleIndex(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in names})


def window_rows(track_row: np.ndarray, start_row: np.ndarray, history: int) -> tuple[np.ndarray, np.ndarray]:
    """Track rows of each sample's window, oldest first, clipped at the episode start.

    (B,), (B,) -> rows (B, T) and mask (B, T), False where a row was clipped.
    """
    offsets = np.arange(1 - history, 1)
    raw = track_row[:, None] + offsets
    return np.maximum(raw, start_row[:, None]), raw >= start_row[:, None]


def cut_windows(
    tracks: np.ndarray, robot: np.ndarray, track_row: np.ndarray, start_row: np.ndarray, robot_row: np.ndarray, history: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Object-centric windows.

    tracks (R, 4), robot (S, 2) -> robot_next (B, 2), history (B, T, 4), mask (B, T), reference
    (B, 2): the robot at t + 1, the object states over the window and the robot at t (where it
    is when the move is judged: the canonical frame's reference, `barriers.frames`), planar
    positions relative to the object's position at the window's oldest step.
    """
    rows, mask = window_rows(track_row, start_row, history)
    hist = tracks[rows]
    origin = hist[:, 0, :2].copy()
    hist[:, :, :2] -= origin[:, None, :]
    return robot[robot_row + 1] - origin, hist, mask, robot[robot_row] - origin


def _moving_cumsum(tracks: np.ndarray, motion: float, tilt: float) -> np.ndarray:
    """Cumulative count of rows where the object moved more than `motion` since the previous row or is tilted."""
    step = np.zeros(len(tracks), bool)
    step[1:] = np.hypot(*(tracks[1:, :2] - tracks[:-1, :2]).T) > motion
    moving = step | (tracks[:, 3] > tilt)
    return np.cumsum(moving)


class TransitionSet:
    """Every sample of a dataset version, held in memory as tracks plus index arrays."""

    def __init__(
        self,
        tracks: np.ndarray,
        robot: np.ndarray,
        index: SampleIndex,
        config: TransitionConfig,
        stats: dict,
        sizes: np.ndarray | None = None,
        push: np.ndarray | None = None,
    ) -> None:
        """tracks (R, 4) and sizes (R, 2) radius, height per track row; robot (S, 2) and push (S,)
        the push height per robot row (NaN where not recorded)."""
        self.tracks = tracks
        self.robot = robot
        self.index = index
        self.config = config
        self.stats = stats
        self.sizes = sizes if sizes is not None else np.full((len(tracks), 2), np.nan, np.float32)
        self.push = push if push is not None else np.full(len(robot), np.nan, np.float32)

    def __len__(self) -> int:
        return len(self.index)

    def windows(self, which: np.ndarray, delay: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Samples `which` (indices into this set) and their successors, as float32 / int arrays.

        robot (B, 2), history (B, T, 4), mask (B, T), geometry (B, 3) radius, height and the push
        height at the robot's next position, reference (B, 2) the robot at t, next_robot,
        next_history, next_mask, next_geometry, next_reference, label (B,) int8, has_next (B,) bool,
        free (B,) bool (`free_space`, of the exact states: perception noise is added after).
        `delay` (B,) whole steps: each sample's object history as seen that many steps late (the
        robot and the label stay those of the step itself).
        """
        ix = self.index
        t, s, r = ix.track_row[which], ix.start_row[which], ix.robot_row[which]
        h = self.config.history
        robot, hist, mask, reference = cut_windows(self.tracks, self.robot, t, s, r, h)
        # The successor of the last transition would read past the episode; clamp, it is masked by has_next.
        has_next = ix.has_next[which]
        t1 = np.where(has_next, t + 1, t)
        r1 = np.where(has_next, r + 1, r)
        next_robot, next_hist, next_mask, next_reference = cut_windows(self.tracks, self.robot, t1, s, r1, h)
        if delay is not None:  # what a late perception shows: the object histories `delay` steps old, the robot now
            late = cut_windows(self.tracks, self.robot, np.maximum(t - delay, s), s, r, h)
            late_next = cut_windows(self.tracks, self.robot, np.maximum(t1 - delay, s), s, r1, h)
            robot, hist, mask, reference = late
            next_robot, next_hist, next_mask, next_reference = late_next
        return {
            "robot": robot,
            "history": hist,
            "mask": mask,
            "geometry": self._geometry(t, r),
            "reference": reference,
            "next_robot": next_robot,
            "next_history": next_hist,
            "next_mask": next_mask,
            "next_geometry": self._geometry(t1, r1),
            "next_reference": next_reference,
            "label": ix.label[which],
            "has_next": has_next,
            "free": free_space(robot, hist),
        }

    def _geometry(self, track_row: np.ndarray, robot_row: np.ndarray) -> np.ndarray:
        """(B, 3) float32: the object's radius and height and the push height at the robot's next step."""
        return np.concatenate([self.sizes[track_row], self.push[robot_row + 1, None]], axis=1)

    def batches(self, batch_size: int, shuffle: bool = True, seed: int = 0, as_torch: bool = True) -> Iterator[dict]:
        """One epoch of batches (the last may be smaller)."""
        order = np.random.default_rng(seed).permutation(len(self)) if shuffle else np.arange(len(self))
        for start in range(0, len(order), batch_size):
            batch = self.windows(order[start : start + batch_size])
            if as_torch:
                import torch

                batch = {k: torch.from_numpy(v) for k, v in batch.items()}
            yield batch

    @property
    def balance(self) -> dict[str, int]:
        unsafe = int(self.index.label.sum())
        return {"transitions": len(self), "unsafe": unsafe, "safe": len(self) - unsafe}


def label_grid(objects: np.ndarray, part_index: int, overrides: dict[str, np.ndarray]) -> np.ndarray:
    """Labels of every (step, object) of a part: unsafe iff the tilt one step later is at least
    15 deg, then the version's overrides of this part. objects (S, N, 4) -> (S, N) int8 (the last
    step of each episode has no label of its own and is never a transition)."""
    grid = np.zeros(objects.shape[:2], np.int8)
    grid[:-1] = objects[1:, :, 3] >= math.radians(SAFETY_THRESHOLD_DEG)
    mine = overrides["part"] == part_index
    grid[overrides["step"][mine], overrides["object"][mine]] = overrides["label"][mine]
    return grid


def _part_samples(
    part_index: int,
    objects: np.ndarray,
    robot: np.ndarray,
    ends: np.ndarray,
    context: np.ndarray,
    track_base: int,
    robot_base: int,
    overrides: dict[str, np.ndarray],
    config: TransitionConfig,
) -> tuple[SampleIndex, np.ndarray]:
    """Samples of one part (before free-space subsampling) and their free-space flags."""
    n_steps, n_obj = objects.shape[:2]
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    episode = np.searchsorted(ends, np.arange(n_steps), side="right")
    last = ends[episode] - 1
    # The last step of an episode has no next robot position or label; context rows only give history.
    steps = transition_rows(ends, context)

    labels = label_grid(objects, part_index, overrides)

    obj_ids = np.repeat(np.arange(n_obj), len(steps))
    step_ids = np.tile(steps, n_obj)
    track_row = track_base + obj_ids * n_steps + step_ids
    start_row = track_base + obj_ids * n_steps + starts[episode[step_ids]]
    index = SampleIndex(
        track_row=track_row.astype(np.int64),
        start_row=start_row.astype(np.int64),
        robot_row=(robot_base + step_ids).astype(np.int64),
        label=labels[step_ids, obj_ids],
        has_next=(step_ids + 1) != last[step_ids],
        part=np.full(len(step_ids), part_index, np.int16),
        step=step_ids.astype(np.int64),
        object=obj_ids.astype(np.int16),
    )
    # free space: robot far at t + 1 and the object still over the whole window
    far = np.hypot(*(robot[step_ids + 1] - objects[step_ids, obj_ids, :2]).T) > config.free_space_radius
    return index, far


def build_transitions(version: DatasetVersion, config: TransitionConfig | None = None) -> TransitionSet:
    """Cut every sample of `version`, apply label overrides, subsample free space."""
    config = config or TransitionConfig()
    overrides = version.overrides()
    tracks_list, robot_list, indices, sizes_list, push_list = [], [], [], [], []
    track_base = robot_base = 0
    kept_free = total_free = 0
    for part in version.parts:
        if part.n_steps == 0:  # a labels-only delta: its overrides act on earlier parts
            continue
        objects = part.read("steps/objects")
        robot = part.read("steps/robot")
        ends = part.ends
        context = part.read("episodes/context")
        index, far = _part_samples(part.index, objects, robot, ends, context, track_base, robot_base, overrides, config)
        tracks = objects.transpose(1, 0, 2).reshape(-1, 4)  # object-major: one track per object
        moving = _moving_cumsum(tracks, config.still_motion, math.radians(config.still_tilt_deg))
        window_start = np.maximum(index.track_row - (config.history - 1), index.start_row) - track_base
        local = index.track_row - track_base
        # moves counted over the window's rows after its first (motion is measured from the row before)
        moved = moving[local] - moving[window_start] + (tracks[window_start, 3] > math.radians(config.still_tilt_deg))
        free = far & (moved == 0) & (index.label == 0)
        rng = np.random.default_rng([config.seed, part.index])
        keep = ~free | (rng.random(len(free)) < config.free_space_keep)
        total_free += int(free.sum())
        kept_free += int((free & keep).sum())
        indices.append(index.take(keep))
        tracks_list.append(tracks.astype(np.float32))
        robot_list.append(robot.astype(np.float32))
        sizes_list.append(_track_sizes(part, len(robot)))
        push_list.append(part.read("steps/push_height").astype(np.float32))
        track_base += len(tracks)
        robot_base += len(robot)
    stats = {"free_space": total_free, "free_space_kept": kept_free, "config": config.to_dict(), "version": version.version}
    return TransitionSet(
        np.concatenate(tracks_list), np.concatenate(robot_list), SampleIndex.concat(indices), config, stats,
        sizes=np.concatenate(sizes_list), push=np.concatenate(push_list),
    )


def _track_sizes(part, n_steps: int) -> np.ndarray:
    """(R, 2) float32 radius and height of each track row (object-major, as the tracks)."""
    episode = np.searchsorted(part.ends, np.arange(n_steps), side="right")
    sizes = np.stack([part.read("episodes/radius"), part.read("episodes/height")], axis=-1)[episode]  # (S, N, 2)
    return sizes.transpose(1, 0, 2).reshape(-1, 2).astype(np.float32)


def concat_transitions(sets: list[TransitionSet]) -> TransitionSet:
    """Several versions' samples as one set (one config): tracks and robot rows stacked, each
    set's index shifted to its rows. The index's `part` stays the part within its own version."""
    if len({json.dumps(t.config.to_dict(), sort_keys=True) for t in sets}) != 1:
        raise ValueError("transition sets cut with different configs cannot be trained on together")
    indices, track_base, robot_base = [], 0, 0
    for t in sets:
        ix = t.index
        indices.append(replace(ix, track_row=ix.track_row + track_base, start_row=ix.start_row + track_base, robot_row=ix.robot_row + robot_base))
        track_base += len(t.tracks)
        robot_base += len(t.robot)
    stats = {
        "free_space": sum(t.stats["free_space"] for t in sets),
        "free_space_kept": sum(t.stats["free_space_kept"] for t in sets),
        "config": sets[0].config.to_dict(),
        "version": [t.stats["version"] for t in sets],
    }
    return TransitionSet(
        np.concatenate([t.tracks for t in sets]), np.concatenate([t.robot for t in sets]), SampleIndex.concat(indices), sets[0].config, stats,
        sizes=np.concatenate([t.sizes for t in sets]), push=np.concatenate([t.push for t in sets]),
    )
