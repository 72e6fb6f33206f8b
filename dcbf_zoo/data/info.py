"""`dcbf dataset info`: versions, counts and the safe/unsafe balance of each version."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dcbf_zoo.data.dataset import open_dataset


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
        c = version.labelled_counts()
        share = c["unsafe"] / max(c["transitions"], 1)
        # objects per scene over the version: a labels-only delta adds no scene of its own
        objects = "/".join(str(n) for n in sorted({p.entry["n_objects"] for p in version.parts if p.entry["counts"]["episodes"]}))
        lines.append(
            f"| {vid} | {entry['kind']} | {producer_label(entry, parts)} | {objects or 0} | {c['episodes']} | "
            f"{c['steps']} | {c['transitions']} | {c['safe']} | {c['unsafe']} | {share:.1%} | {version.checksum[:19]}… |"
        )
    truth = newest.counts()
    lines.append("")
    lines.append("Counts are cumulative per version; safe and unsafe are the labels training reads, the version's overrides")
    lines.append(f"applied. The dataset card and `open_dataset(...).counts()` count ground truth before overrides ({newest.version}:")
    lines.append(f"{truth['safe']} safe / {truth['unsafe']} unsafe; `.labelled_counts()` gives the table's). A barrier is named with")
    lines.append("the checksum of the weights (or checkpoint) that made the delta.")
    return "\n".join(lines)
