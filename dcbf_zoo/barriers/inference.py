"""Asking a barrier for B: the one interface every barrier kind implements, and the inference the
filter, refinement and the value map share (paper Sec. V-A; DESIGN §5c).

A barrier is asked in two halves: `encode` a batch of object histories once, then `score` many
robot positions against each encoding (the history's encoding does not depend on the candidate
action). Positions are object-centric: each history is put in the frame of its oldest planar
position, and robot positions in that object's frame; a barrier whose config names the
`canonical` frame (`barriers.frames`) also turns that frame to the robot's position now, which it
is given with the histories (`reference`). B >= 0 means safe; B_global is the min over objects.

Inference runs on a given number of torch threads, set for the call and restored after
(`torch_threads`). torch itself loads when a barrier is first asked, not with this module.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, Protocol

import numpy as np


class BarrierSpec(Protocol):
    """What the runtime reads of a barrier's config (every kind's config is a frozen dataclass)."""

    type: str
    """The kind's registered name (`register_barrier`)."""
    history: int
    """T, object states per history window (oldest first)."""

    @property
    def uses_geometry(self) -> bool:
        """Whether `encode` needs each object's radius, height and the push height."""
        ...


class Barrier(Protocol):
    """A barrier the filter can ask: its config, and the two halves of B(r, O).

    Trainable kinds are also `torch.nn.Module`s whose `forward(robot (B, 2), history (B, T, 4),
    geometry (B, 3) or None) -> (B,)` is `score(encode(history, geometry), robot)`, and may have
    `fit_normalisation(history, robot, geometry)` to set input statistics from training data."""

    config: BarrierSpec

    def encode(self, history: Any, geometry: Any = None, reference: Any = None) -> Any:
        """(M, T, 4) object-centric histories, float32 (and (M, 3) radius, height, push height,
        for a kind that reads them; (M, 2) the robot now, object-centric, for a kind in the
        canonical frame) -> encodings, one per history (a tensor of M rows)."""
        ...

    def score(self, encoding: Any, robot: Any) -> Any:
        """B of robot positions against encodings: robot (M, 2) -> (M,), or (M, C, 2) -> (M, C)."""
        ...


@contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """Run the block on `threads` torch threads, then restore the caller's count.

    The count is process-wide in torch, so torch work on another Python thread during the block
    runs on this count too."""
    import torch

    before = torch.get_num_threads()
    if before == threads:  # the common case, nested calls included: nothing to set or restore
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def reads_reference(barrier: Barrier) -> bool:
    """Whether the barrier's frame turns to the robot's position now (`barriers.frames`)."""
    return getattr(barrier.config, "frame", "translate") != "translate"


def object_frames(window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, M, 4) histories, oldest first, in the world's frame -> (M, T, 4) float32, each in the frame
    of its oldest planar position, and those origins (M, 2) float64. The frame is subtracted in
    float64 and only then rounded, so that a world far from its origin (a float32 9 km out is off by
    half a millimetre) gets the decisions it gets at the origin."""
    world = np.array(window.transpose(1, 0, 2), dtype=np.float64)
    origin = world[:, 0, :2].copy()
    world[:, :, :2] -= origin[:, None, :]
    return world.astype(np.float32), origin


def encode_window(
    barrier: Barrier, window: np.ndarray, threads: int = 1, geometry: np.ndarray | None = None, robot: np.ndarray | None = None
):
    """Encodings (M, E) of M objects' histories `window` (T, M, 4), oldest first, each in the frame
    of its oldest planar position; and those origins (M, 2). `geometry` (M, 3) radius, height and
    push height, for a barrier that reads them; `robot` (2,) where the robot is now (or (M, 2),
    one per history), for a barrier in the canonical frame. Runs on `threads` torch threads."""
    import torch

    hist, origin = object_frames(window)
    inputs = [torch.from_numpy(hist)]
    if geometry is not None:
        inputs.append(torch.from_numpy(np.asarray(geometry, np.float32)))
    if reads_reference(barrier):
        if robot is None:
            raise ValueError("this barrier's frame turns to the robot: pass where the robot is now (robot=(2,))")
        reference = (np.asarray(robot, np.float64) - origin).astype(np.float32)
        inputs.extend([None] * (2 - len(inputs)) + [torch.from_numpy(np.ascontiguousarray(reference.reshape(len(hist), 2)))])
    with torch_threads(threads), torch.inference_mode():
        return barrier.encode(*inputs), origin


def score_actions(barrier: Barrier, encoding, origin: np.ndarray, robot: np.ndarray, actions: np.ndarray, threads: int = 1) -> np.ndarray:
    """B of every (object, action) pair, the robot at r + action in each object's frame: (M, C).
    Runs on `threads` torch threads."""
    import torch

    robots = (robot[None, None, :] + actions[None, :, :] - origin[:, None, :]).astype(np.float32)
    with torch_threads(threads), torch.inference_mode():
        return barrier.score(encoding, torch.from_numpy(robots)).numpy().astype(np.float64)


def global_barrier(
    barrier: Barrier, window: np.ndarray, robot: np.ndarray, actions: np.ndarray, threads: int = 1, geometry: np.ndarray | None = None
) -> np.ndarray:
    """B_global(r + u) = min over the window's objects, for each of (C, 2) actions: (C,)."""
    if window.shape[1] == 0:
        return np.full(len(actions), np.inf)
    with torch_threads(threads):
        encoding, origin = encode_window(barrier, window, threads, geometry, robot)
        return score_actions(barrier, encoding, origin, robot, actions, threads).min(axis=0)


def transition_values(barrier: Barrier, transitions, batch: int = 8192) -> np.ndarray:
    """B of every sample of a TransitionSet (anything with `len` and `windows(indices)` giving
    robot (B, 2), history (B, T, 4), geometry (B, 3) and reference (B, 2)): (B,), in batches, on one torch thread
    (the same numbers in every worker and every rerun, so the same samples are selected)."""
    import torch

    out = np.empty(len(transitions), np.float64)
    with torch.inference_mode(), torch_threads(1):
        for start in range(0, len(transitions), batch):
            which = np.arange(start, min(start + batch, len(transitions)))
            w = transitions.windows(which)
            geometry = torch.from_numpy(w["geometry"]) if barrier.config.uses_geometry else None
            extra = (torch.from_numpy(w["reference"]),) if reads_reference(barrier) else ()
            out[which] = barrier(torch.from_numpy(w["robot"]), torch.from_numpy(w["history"]), geometry, *extra).numpy()
    return out
