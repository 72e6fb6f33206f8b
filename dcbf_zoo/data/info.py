"""`dcbf dataset info`: versions, counts and the safe/unsafe balance of each version."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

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


def barrier_lineage(entry: dict[str, Any], parts: dict[str, dict[str, Any]]) -> str:
    """The barrier that made a refinement delta, by name. A refinement loop's rounds are made by
    checkpoints it fine-tuned itself (recorded by file name, e.g. `finetuned.ckpt`): round k's
    barrier is round k-1's fine-tuned on the version round k-1 made, so the name is found by
    walking back the deltas' sources to the published barrier the loop started from."""
    producer = entry["producer"]
    tuned_on: list[str] = []
    while str(producer.get("name", "")).endswith(".ckpt"):
        source = parts.get(producer.get("source_version"))
        if source is None or source["producer"].get("type") != "barrier":
            return f"checkpoint {producer['name']}" + (f" fine-tuned on {', '.join(reversed(tuned_on))}" if tuned_on else "")
        tuned_on.append(producer["source_version"])
        producer = source["producer"]
    start = producer.get("name") or "an unnamed barrier"
    return f"{start} fine-tuned on {', '.join(reversed(tuned_on))}" if tuned_on else start


def producer_label(entry: dict[str, Any], parts: dict[str, dict[str, Any]]) -> str:
    """What made a part, in words: a policy, a relabelling rule, or a barrier by name and checksum."""
    producer = entry.get("producer") or {}
    kind = producer.get("type")
    if kind == "policy":
        return f"{producer.get('name')} policy, seed {producer.get('seed')}"
    if kind == "relabel":
        settings = producer.get("settings", {})
        rule = f"{settings['hold']}-step {producer.get('rule', 'hold')}" if "hold" in settings else str(producer.get("rule"))
        return f"relabelled by the {rule} rule"
    if kind == "barrier":
        checksum = str(producer.get("checksum", "no checksum"))
        return f"{barrier_lineage(entry, parts)} ({checksum[:19]}…)"
    return str(producer.get("name") or kind or "not recorded")


def format_info(path: str | Path) -> str:
    newest = open_dataset(path)
    parts = {p["id"]: p for p in newest.manifest["parts"]}
    lines = [
        f"dataset {newest.name} at {newest.root}",
        "",
        "| version | kind | made by | objects | episodes | steps | transitions | safe | unsafe | unsafe share | checksum |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for vid in newest.versions:
        version = open_dataset(path, vid, verify=False)  # its parts were verified with the newest
        entry = version.parts[-1].entry
        c = effective_counts(version)
        share = c["unsafe"] / max(c["transitions"], 1)
        # objects per scene over the version: a labels-only delta adds no scene of its own
        objects = "/".join(str(n) for n in sorted({p.entry["n_objects"] for p in version.parts if p.entry["counts"]["episodes"]}))
        lines.append(
            f"| {vid} | {entry['kind']} | {producer_label(entry, parts)} | {objects or 0} | {c['episodes']} | "
            f"{c['steps']} | {c['transitions']} | {c['safe']} | {c['unsafe']} | {share:.1%} | {version.checksum[:19]}… |"
        )
    lines.append("")
    lines.append("Counts are cumulative per version; labels include the version's overrides. A barrier is named with the")
    lines.append("checksum of the weights (or checkpoint) that made the delta.")
    return "\n".join(lines)
