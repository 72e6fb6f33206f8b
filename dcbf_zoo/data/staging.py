"""Episode records staged as npz while a resumable run is under way (collection, refinement).

Numbers only, so a staged file loads without pickles. Not fsync'd: staging guards against a
killed process; a rerun redoes what a power cut lost.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from dcbf_zoo.files import atomic_write_bytes
from dcbf_zoo.rollout.episode import EpisodeRecord
from dcbf_zoo.sim.scene import SPEC_FIELDS, SceneSpec
from dcbf_zoo.sim.tasks import Task

_RECORD_KEYS = ("seed", "robot", "actions", "objects", "states", "start", "goal", *(f"spec_{n}" for n in SPEC_FIELDS))


def stage_record(path: Path, record: EpisodeRecord, **extra: np.ndarray) -> None:
    """Write an episode (and any extra arrays) as one npz file, atomically."""
    buffer = io.BytesIO()
    np.savez(
        buffer,
        seed=np.int64(record.seed),
        robot=record.robot,
        actions=record.actions,
        objects=record.objects,
        states=record.states,
        start=record.task.start,
        goal=record.task.goal,
        **{f"spec_{name}": getattr(record.spec, name) for name in SPEC_FIELDS},
        **extra,
    )
    atomic_write_bytes(path, buffer.getvalue(), durable=False)


def load_staged(path: Path) -> tuple[EpisodeRecord, dict[str, np.ndarray]]:
    """A staged episode and its extra arrays."""
    with np.load(path, allow_pickle=False) as data:
        record = EpisodeRecord(
            seed=int(data["seed"]),
            spec=SceneSpec(**{name: data[f"spec_{name}"] for name in SPEC_FIELDS}),
            task=Task(start=data["start"], goal=data["goal"]),
            robot=data["robot"],
            actions=data["actions"],
            objects=data["objects"],
            states=data["states"],
        )
        return record, {k: data[k] for k in data.files if k not in _RECORD_KEYS}
