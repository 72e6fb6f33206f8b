"""`dcbf dataset export-hf`: a version's transitions as a Hugging Face `datasets.Dataset`.

Each row is one sample with its successor, in the object-centric frame: declared features, so
`datasets.load_from_disk` reads exactly what was written. Parquet is an option.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.transitions import TransitionConfig, build_transitions

CHUNK = 65536


def hf_features(history: int):
    from datasets import Array2D, ClassLabel, Features, Sequence, Value

    return Features(
        {
            "part": Value("string"),
            "step": Value("int64"),
            "object": Value("int16"),
            "robot": Sequence(Value("float32"), length=2),
            "history": Array2D((history, 4), "float32"),
            "mask": Sequence(Value("bool"), length=history),
            "next_robot": Sequence(Value("float32"), length=2),
            "next_history": Array2D((history, 4), "float32"),
            "next_mask": Sequence(Value("bool"), length=history),
            "label": ClassLabel(names=["safe", "unsafe"]),
            "has_next": Value("bool"),
        }
    )


def export_hf(path: str | Path, out: str | Path, version: str | None = None, config: TransitionConfig | None = None, parquet: bool = False):
    """Write the transitions of `version` to `out` (save_to_disk, or one Parquet file); returns the Dataset."""
    import datasets

    ds_version = open_dataset(path, version)
    transitions = build_transitions(ds_version, config)
    features = hf_features(transitions.config.history)
    part_ids = np.array([p.id for p in ds_version.parts])
    chunks = []
    for start in range(0, len(transitions), CHUNK):
        which = np.arange(start, min(start + CHUNK, len(transitions)))
        w = transitions.windows(which)
        ix = transitions.index
        columns = {
            "part": part_ids[ix.part[which]].tolist(),
            "step": ix.step[which],
            "object": ix.object[which],
            **{k: w[k] for k in ("robot", "history", "mask", "next_robot", "next_history", "next_mask")},
            "label": w["label"].astype(np.int64),
            "has_next": w["has_next"],
        }
        chunks.append(datasets.Dataset.from_dict(columns, features=features))
    dataset = datasets.concatenate_datasets(chunks) if chunks else datasets.Dataset.from_dict({}, features=features)
    dataset.info.description = f"{ds_version.name} version {ds_version.version} ({ds_version.checksum}); {transitions.config.to_dict()}"
    out = Path(out)
    if parquet:
        out.mkdir(parents=True, exist_ok=True)
        dataset.to_parquet(str(out / "transitions.parquet"))
    else:
        dataset.save_to_disk(str(out))
    return dataset
