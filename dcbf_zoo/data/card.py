"""The dataset card: `README.md` with YAML front matter, generated from the manifest alone."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from dcbf_zoo.files import atomic_write_text, read_yaml
from dcbf_zoo.data.format import CARD, FORMAT_VERSION, DatasetError


def version_counts(parts: list[dict[str, Any]]) -> dict[str, int]:
    """Counts of a version as the sum of its parts' (ground truth, before any label override)."""
    keys = ("episodes", "steps", "transitions", "safe", "unsafe", "overrides")
    return {k: int(sum(p["counts"][k] for p in parts)) for k in keys}


def card_fields(manifest: dict[str, Any], version: str | None = None) -> dict[str, Any]:
    """The front matter for `version` (default: the newest)."""
    parts = manifest["parts"]
    ids = [p["id"] for p in parts]
    upto = ids.index(version) + 1 if version is not None else len(parts)
    prefix = parts[:upto]
    base = prefix[0]
    info = manifest.get("info", {})
    return {
        "name": manifest["name"],
        "version": prefix[-1]["id"],
        "license": info.get("license", "cc-by-4.0"),
        "format_version": manifest.get("format_version", FORMAT_VERSION),
        "scene": base["producer"].get("scene_config", {}),
        "object_counts": sorted({int(p["n_objects"]) for p in prefix if p["counts"]["episodes"]}),
        "counts": version_counts(prefix),
        "collection_policy": base["producer"].get("name", "unknown"),
        "lineage": [
            {
                "id": p["id"],
                "kind": p["kind"],
                "parent": p["parent"],
                "producer": producer_name(p["producer"]),
                "checksum": p["checksum"],
                **({"versions": p["versions"]} if p.get("versions") else {}),
            }
            for p in prefix
        ],
        "regenerate": info.get("regenerate", ""),
        "tags": ["robotics", "mujoco", "safety", "control-barrier-function", "clutter"],
        **({"imported": imported} if (imported := imported_parts(prefix)) else {}),
    }


def imported_parts(parts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Provenance of the parts imported from a steps table: their steps cannot be restored."""
    return [
        {"id": p["id"], **p["producer"]["source"], "restorable": False}
        for p in parts
        if p["producer"].get("type") == "import"
    ]


def producer_name(producer: dict[str, Any]) -> str | None:
    """What made a part, in a few words: a policy or barrier name, or the relabelling rule."""
    if producer.get("type") == "relabel":
        return f"hold labels ({producer['settings']['hold']} steps)"
    return producer.get("name")


def _unsafe_cell(counts: dict[str, int]) -> str:
    if counts["transitions"] == 0 and counts.get("overrides", 0):
        return f"{counts['overrides']} labels overridden"
    return f"{counts['unsafe']} ({counts['unsafe'] / max(counts['transitions'], 1):.1%})"


def render_card(manifest: dict[str, Any]) -> str:
    """The card's text: front matter, the parts table, then what the newest version holds, how it
    was made, where imported steps came from, how to regenerate it and how to contribute one."""
    fields = card_fields(manifest)
    info = manifest.get("info", {})
    lines = _header(fields, info) + _parts_table(manifest["parts"]) + _newest(fields)
    lines += _made_with(manifest["parts"]) + _imported(fields.get("imported"))
    if fields["regenerate"]:
        what = info.get("regenerate_label") or "A paper-scale version (the paper's 1,200 episodes; its episodes were longer, 9.6 M pairs in all) comes from:"
        lines += ["", what, "", "```bash", fields["regenerate"], "```"]
    lines += CONTRIBUTING
    return "\n".join(lines) + "\n"


def _header(fields: dict[str, Any], info: dict[str, Any]) -> list[str]:
    return [
        "---",
        yaml.safe_dump(fields, sort_keys=False).rstrip(),
        "---",
        "",
        f"# {fields['name']}",
        "",
        info.get("description") or "Object-centric robot–bottle interaction episodes for Dense Contact Barrier Functions.",
        "",
    ]


def _parts_table(parts: list[dict[str, Any]]) -> list[str]:
    lines = ["| version | kind | producer | episodes | steps | transitions | unsafe |", "|---|---|---|---|---|---|---|"]
    for part in parts:
        c = part["counts"]
        lines.append(
            f"| {part['id']} | {part['kind']} | {producer_name(part['producer'])} | {c['episodes']} | {c['steps']} | "
            f"{c['transitions']} | {_unsafe_cell(c)} |"
        )
    return lines


def _newest(fields: dict[str, Any]) -> list[str]:
    counts = fields["counts"]
    balance = counts["unsafe"] / max(counts["transitions"], 1)
    return [
        "",
        f"Newest version `{fields['version']}`: {counts['transitions']} transitions, "
        f"{counts['unsafe']} unsafe ({balance:.1%}), {counts['safe']} safe by ground truth (a transition is "
        "unsafe when the object's tilt at the next step is at least 15°), before the label overrides of its "
        f"deltas ({counts.get('overrides', 0)}; a `labels` delta relabels by a longer look-ahead, see `dcbf relabel`).",
        "",
        "Read it with `dcbf_zoo.open_dataset(path, version=...)`, or with plain `zarr` (each part under "
        "`parts/` is a Zarr v3 group whose attributes describe it). Check it with `dcbf dataset validate`.",
    ]


def _made_with(parts: list[dict[str, Any]]) -> list[str]:
    made = [(p["id"], p["producer"]["command"]) for p in parts if p["producer"].get("command")]
    if not made:
        return []
    return ["", "Made with:", "", "```bash"] + [f"{command}   # {pid}" for pid, command in made] + ["```"]


def _imported(imported: list[dict[str, Any]] | None) -> list[str]:
    if not imported:
        return []
    lines = ["", "## Imported steps", ""]
    lines += [f"- part `{p['id']}`: {p['source']} (licence {p['license']}, from `{p.get('file', '?')}`)" for p in imported]
    return lines + [
        "",
        "These steps were recorded outside dcbf_zoo's simulator: they carry no MuJoCo state of our scene, so they "
        "cannot be restored or re-simulated. They train barriers as every part does (labels by tilt one step ahead, "
        "or the source's own labels kept as overrides), but hold labels (`dcbf relabel --hold`), refinement rounds "
        "and replays refuse them. Their unseen properties (mass, friction) are not recorded (NaN).",
    ]


CONTRIBUTING = [
    "",
    "## Contributing a dataset",
    "",
    "Collect it with `dcbf collect`, or import steps recorded elsewhere with `dcbf dataset import` "
    "(`datasets/README.md` in the repository says how), run `dcbf dataset validate --dataset PATH` "
    "until it prints `valid`, and send the folder with its card. Every contributed dataset goes through the "
    "same validator.",
]


def write_card(root: Path, manifest: dict[str, Any]) -> None:
    atomic_write_text(Path(root) / CARD, render_card(manifest))


def read_card_fields(root: Path) -> dict[str, Any]:
    """The YAML front matter of a dataset card; raises DatasetError naming what is wrong."""
    path = Path(root) / CARD
    if not path.is_file():
        raise DatasetError(f"{path}: missing dataset card")
    text = path.read_text()
    if not text.startswith("---\n"):
        raise DatasetError(f"{path}: no YAML front matter (the file must start with '---')")
    end = text.find("\n---", 4)
    if end < 0:
        raise DatasetError(f"{path}: YAML front matter is not closed by '---'")
    try:  # from the opening '---' (a YAML document start), so that errors give the file's line numbers
        fields = read_yaml(text[:end], str(path))
    except ValueError as error:  # an alias (a "billion laughs" card), deep nesting, or not YAML
        raise DatasetError(str(error)) from None
    if not isinstance(fields, dict):
        raise DatasetError(f"{path}: front matter is not a mapping")
    return fields
