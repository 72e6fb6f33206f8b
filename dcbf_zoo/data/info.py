"""`dcbf dataset info`: versions, counts and the safe/unsafe balance of each version."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dcbf_zoo.data.dataset import DatasetVersion, open_dataset
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG


def effective_counts(version: DatasetVersion) -> dict[str, int]:
    """Counts of a version with its label overrides applied (the last override of a sample wins)."""
    counts = version.counts()
    ov = version.overrides()
    if len(ov["label"]) == 0:
        return counts
    keys = np.stack([ov["part"], ov["step"], ov["object"]], axis=1)
    # keep the last override of each sample: unique over the reversed list
    _, first_in_reversed = np.unique(keys[::-1], axis=0, return_index=True)
    last = len(keys) - 1 - first_in_reversed
    threshold = math.radians(SAFETY_THRESHOLD_DEG)
    flips = 0
    for p in np.unique(ov["part"][last]):
        mine = last[ov["part"][last] == p]
        tilt = version.parts[int(p)].read("steps/objects")[ov["step"][mine] + 1, ov["object"][mine], 3]
        truth = (tilt >= threshold).astype(np.int8)
        flips += int(np.sum(ov["label"][mine].astype(int) - truth))
    counts = dict(counts)
    counts["unsafe"] += flips
    counts["safe"] -= flips
    return counts


def format_info(path: str | Path) -> str:
    newest = open_dataset(path)
    lines = [
        f"dataset {newest.name} at {Path(path)}",
        "",
        "| version | kind | producer | objects | episodes | steps | transitions | safe | unsafe | unsafe share | checksum |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for vid in newest.versions:
        version = open_dataset(path, vid, verify=False)  # its parts were verified with the newest
        entry = version.parts[-1].entry
        c = effective_counts(version)
        share = c["unsafe"] / max(c["transitions"], 1)
        lines.append(
            f"| {vid} | {entry['kind']} | {entry['producer'].get('name')} | {entry['n_objects']} | {c['episodes']} | "
            f"{c['steps']} | {c['transitions']} | {c['safe']} | {c['unsafe']} | {share:.1%} | {version.checksum[:19]}… |"
        )
    lines.append("")
    lines.append("Counts are cumulative per version; labels include the version's overrides.")
    return "\n".join(lines)
