"""What every reader checks before it trusts a dataset's bytes (and `validate` reports in full).

Lineage: the manifest's parts are `base`, `r001`, `r002`, ... in that order, each the child of
the one before and stored at `parts/<id>.zarr` inside the dataset folder; overrides are keyed
by part index, so a reordered manifest would silently move labels. Content: each part's files
hash to the checksum the manifest recorded when the part was committed; a deleted chunk
(which Zarr would read back as zeros), a changed byte or a wrong checksum all disagree.

Place: a part is its own files, inside the dataset folder: `parts/`, the store and nothing in it
is a symbolic link (dcbf_zoo writes none; a link reads bytes the folder does not hold, and the
checksum's walk does not enter a linked folder that Zarr reads through). Values: what a
checksum cannot vouch for, because whoever changed the bytes can fix the manifest too, and what
would otherwise be read wrong rather than refused (`value_problems`): positive sizes and
masses, non-negative frictions and push heights, origins in earlier parts, overrides of real
earlier samples.

Hashing a part reads all its bytes, most of them MuJoCo states a training run never reads, so
a part that verified once is remembered in a small cache (`$DCBF_ZOO_CACHE`, default
`~/.cache/dcbf_zoo`) keyed, as git's index is, by each file's path, device, inode, size,
modification time and status-change time (ctime). A user can restore a file's mtime
(`touch -r`) but not its ctime, which the kernel sets on every write, and a file put in place
of another has a new inode. A part with a file changed within `RACY_NS` of its verification is
not remembered (its ctime could be that of a later change in the same clock tick). A cache
that cannot be read or written is ignored.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.data.format import BASE_ID, EPISODE_PARAMS, PARTS_DIR, UNRECORDED, DatasetError
from dcbf_zoo.files import atomic_write_text

COUNT_KEYS = ("episodes", "steps", "transitions", "safe", "unsafe", "overrides")
ENTRY_FIELDS: dict[str, tuple[type | tuple[type, ...], str]] = {
    "id": (str, "a part id (base, r001, ...)"),
    "kind": (str, "a part kind (base, labels, ...)"),
    "parent": ((str, type(None)), "the parent's id, or null for the base"),
    "producer": (dict, "an object saying what made the part"),
    "path": (str, "the store's path inside the dataset folder"),
    "n_objects": (int, "a whole number of objects"),
    "counts": (dict, f"an object of whole-number counts ({', '.join(COUNT_KEYS)})"),
    "checksum": (str, "a checksum 'sha256:<hex>'"),
}
"""Each manifest entry's fields: (JSON type, what is expected there)."""
REQUIRED_ENTRY_KEYS = tuple(ENTRY_FIELDS)
CACHE_FILE = "verified-parts.json"
CACHE_RULES = 2
"""What a remembered verification checked; entries remembered under other rules are hashed again."""
RACY_NS = 2_000_000_000
"""A part with a file changed less than this before its verification is not remembered: file
systems stamp ctime from a coarse clock (ext3 and HFS+ by the second), so a change in the same
tick would leave the signature as it was (git's "racily clean" entries)."""
LOWER_BOUNDS: dict[str, tuple[str, str]] = {
    "episodes/radius": (">", "m"),
    "episodes/height": (">", "m"),
    "episodes/mass": (">", "kg"),
    "episodes/friction": (">=", ""),
    "episodes/static_friction": (">=", ""),
    "episodes/dynamic_friction": (">=", ""),
    "steps/push_height": (">=", "m"),
}
"""Arrays whose values are physical sizes, masses and frictions: (comparison with 0, unit)."""
VALUE_ARRAYS = (
    *(f"episodes/{name}" for name in EPISODE_PARAMS),
    "steps/push_height",
    "episodes/origin_part",
    "episodes/origin_step",
    *(f"overrides/{name}" for name in ("part", "step", "object", "label")),
)
"""The arrays `value_problems` reads: all small (per episode, per step or per override)."""


def part_id_for(index: int) -> str:
    """The id the part at `index` of a manifest must have: base, r001, r002, ..."""
    return BASE_ID if index == 0 else f"r{index:03d}"


def part_path_for(part_id: str) -> str:
    return f"{PARTS_DIR}/{part_id}.zarr"


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def manifest_problems(manifest: Any, where: str = "manifest.json") -> list[str]:
    """One line per way `manifest` is not shaped as a manifest: what every reader relies on
    before it indexes into it (a part that is a string, counts that are not numbers)."""
    if not isinstance(manifest, dict):
        return [f"{where}: the JSON is {_short(manifest)}, expected an object with format, name and parts"]
    problems = []
    if "name" not in manifest:
        problems.append(f"{where}: 'name' is missing, expected the dataset's name")
    elif not (isinstance(manifest["name"], str) and manifest["name"]):
        problems.append(f"{where}: 'name' is {_short(manifest['name'])}, expected the dataset's name (a string)")
    if not isinstance(manifest.get("info", {}), dict):
        problems.append(f"{where}: 'info' is {_short(manifest['info'])}, expected an object (license, description, ...)")
    if not isinstance(manifest.get("parts"), list):
        found = _short(manifest["parts"]) if "parts" in manifest else "missing"
        return problems + [f"{where}: 'parts' is {found}, expected a list of parts"]
    for i, entry in enumerate(manifest["parts"]):
        problems += _entry_problems(entry, i, where)
    return problems


def _entry_problems(entry: Any, i: int, where: str) -> list[str]:
    if not isinstance(entry, dict):
        return [f"{where}: part #{i} is {_short(entry)}, expected an object with the fields {', '.join(ENTRY_FIELDS)}"]
    missing = [k for k in ENTRY_FIELDS if k not in entry]
    if missing:
        return [f"{where}: part #{i} lacks field(s) {missing}"]
    problems = [
        f"{where}: part #{i} field {key} is {_short(entry[key])}, expected {what}"
        for key, (kind, what) in ENTRY_FIELDS.items()
        if not isinstance(entry[key], kind) or isinstance(entry[key], bool)  # JSON true is no count
    ]
    counts = entry["counts"]
    if isinstance(counts, dict) and not all(_whole(counts.get(k)) for k in COUNT_KEYS):
        problems.append(f"{where}: part #{i} field counts is {_short(counts)}, expected {ENTRY_FIELDS['counts'][1]}")
    return problems


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def lineage_problems(parts: list[dict[str, Any]], where: str = "manifest.json") -> list[str]:
    """One line per way the manifest's parts are not base, r001, ... in order, parented and in place."""
    problems = []
    for i, entry in enumerate(parts):
        missing = [k for k in REQUIRED_ENTRY_KEYS if k not in entry]
        if missing:
            problems.append(f"{where}: part #{i} lacks field(s) {missing}")
            continue
        pid, expected = entry["id"], part_id_for(i)
        if pid != expected:
            problems.append(f"{where}: part #{i} is {pid!r}, expected {expected!r} (parts must be base, r001, r002, ... in order)")
        parent = parts[i - 1].get("id") if i else None
        if entry["parent"] != parent:
            problems.append(f"{where}: part {pid} has parent {entry['parent']!r}, expected {parent!r}")
        if (i == 0) != (entry["kind"] == "base"):
            problems.append(f"{where}: part {pid} is of kind {entry['kind']!r}; only the first part is of kind 'base'")
        if entry["path"] != part_path_for(pid):
            problems.append(f"{where}: part {pid} is stored at {entry['path']!r}, expected {part_path_for(pid)!r} inside the dataset folder")
    return problems


def tree_checksum(root: Path) -> str:
    """sha256 over every file under `root`: its path relative to `root`, then its bytes, in sorted order."""
    digest = hashlib.sha256()
    root = Path(root)
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        with open(path, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
        digest.update(b"\0")
    return "sha256:" + digest.hexdigest()


def link_problems(root: Path, entry: dict[str, Any]) -> list[str]:
    """Why part `entry` is not its own files in the dataset folder: `parts/`, its store, or a file or
    folder inside it is a symbolic link. Checked before anything of the part is opened."""
    root, pid = Path(root), entry["id"]
    for rel in (PARTS_DIR, entry["path"]):
        if (root / rel).is_symlink():
            return [_link_problem(pid, root / rel, rel)]
    links = []
    for folder, dirs, files in os.walk(root / entry["path"]):  # does not enter a linked folder: names it
        links += [Path(folder) / name for name in sorted(dirs + files) if (Path(folder) / name).is_symlink()]
    if not links:
        return []
    more = f" (and {len(links) - 1} more links)" if len(links) > 1 else ""
    return [_link_problem(pid, links[0], links[0].relative_to(root).as_posix()) + more]


def _link_problem(pid: str, link: Path, rel: str) -> str:
    return (
        f"part {pid}: {rel} is a symbolic link (to {os.readlink(link)}); expected the part's own files "
        "inside the dataset folder, as dcbf_zoo writes them (copy the files in place of the link)"
    )


def _signature(store: Path) -> tuple[str, int]:
    """A hash of every file's relative path, device, inode, size, mtime and ctime under `store`, and
    the newest ctime (ns). mtime can be set back (`touch -r`); ctime and the inode cannot."""
    digest = hashlib.sha256(f"rules {CACHE_RULES}\n".encode())
    newest = 0
    for path in sorted(p for p in store.rglob("*") if p.is_file()):
        stat = path.stat()
        facts = (path.relative_to(store).as_posix(), stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns)
        digest.update("\0".join(str(f) for f in facts).encode() + b"\n")
        newest = max(newest, stat.st_ctime_ns)
    return digest.hexdigest(), newest


def _prefix_key(parts: list[dict[str, Any]]) -> str:
    """The parts up to one, by id and checksum: a part's values are checked against the earlier ones."""
    return hashlib.sha256("".join(f"{p['id']}:{p['checksum']}\n" for p in parts).encode()).hexdigest()


def _cache_path() -> Path:
    return Path(os.environ.get("DCBF_ZOO_CACHE", "~/.cache/dcbf_zoo")).expanduser() / CACHE_FILE


def _read_cache() -> dict[str, Any]:
    try:
        return json.loads(_cache_path().read_text())
    except (OSError, ValueError):
        return {}


def _remember(store: Path, known: dict[str, str]) -> None:
    cache = _read_cache()
    cache[str(store)] = known
    try:
        _cache_path().parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(_cache_path(), json.dumps(cache))
    except OSError:
        pass  # a read-only home: verify again next time


def absent_chunks(store: Path) -> list[str]:
    """Chunk files an array's shape calls for that are not on disk (Zarr also leaves out chunks
    that hold only the fill value, so this names suspects, not proof)."""
    absent = []
    for meta in sorted(store.rglob("zarr.json")):
        try:
            spec = json.loads(meta.read_text())
        except ValueError:
            continue
        if spec.get("node_type") != "array" or not all(spec.get("shape", [0])):
            continue
        grid = [math.ceil(s / c) for s, c in zip(spec["shape"], spec["chunk_grid"]["configuration"]["chunk_shape"])]
        for flat in range(math.prod(grid)):
            index, rest = [], flat
            for n in reversed(grid):
                index.append(rest % n)
                rest //= n
            key = meta.parent / "c" / "/".join(str(i) for i in reversed(index))
            if not key.exists():
                absent.append(key.relative_to(store.parent.parent).as_posix())
    return absent


def content_problem(root: Path, parts: list[dict[str, Any]], index: int) -> str | None:
    """Why part `index` of `parts` is not the files the manifest committed, or holds values no
    reader may trust (`value_problems`); None when it is as committed and sound."""
    entry = parts[index]
    store = (Path(root) / entry["path"]).resolve()
    if not store.is_dir():
        return f"part {entry['id']}: store {Path(root) / entry['path']} is missing"
    started = time.time_ns()
    signature, newest = _signature(store)
    known = {"signature": signature, "checksum": entry["checksum"], "parts": _prefix_key(parts[: index + 1])}
    if _read_cache().get(str(store)) == known:
        return None
    checksum = tree_checksum(store)
    if checksum != entry["checksum"]:
        return (
            f"part {entry['id']} ({Path(root) / entry['path']}): content checksum {checksum} disagrees with the manifest's "
            f"{entry['checksum']}: its files changed after it was committed{absent_hint(store)}"
        )
    problems = stored_value_problems(root, parts, index)
    if problems:
        return problems[0] + (f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else "")
    if newest < started - RACY_NS:
        _remember(store, known)
    return None


def absent_hint(store: Path) -> str:
    """" (chunk files not on disk: ...)" naming the suspects of a failed checksum, or ""."""
    suspects = absent_chunks(store)
    if not suspects:
        return ""
    more = f" and {len(suspects) - 4} more" if len(suspects) > 4 else ""
    return f" (chunk files not on disk: {', '.join(suspects[:4])}{more}; Zarr leaves out chunks that hold only the fill value, a deleted one is missing too)"


def value_problems(
    where: str, arrays: dict[str, np.ndarray], index: int, sizes: list[tuple[int, int]], unrecorded: tuple[str, ...] = ()
) -> list[str]:
    """One line per value of part `index` that no reader may use: sizes, masses, frictions and push
    heights below 0, origins outside earlier parts, overrides of samples that do not exist.
    `arrays`: those of VALUE_ARRAYS the part has; `sizes`: (steps, objects) of parts 0..index;
    `unrecorded`: arrays whose NaN means "not recorded" (`format.UNRECORDED`, in an imported part)."""
    problems = []
    for name, (relation, unit) in LOWER_BOUNDS.items():
        if name in arrays:
            problems += _below(where, name, arrays[name], relation, unit, name in unrecorded)
    if "episodes/origin_part" in arrays:
        problems += _origin_problems(where, arrays["episodes/origin_part"], arrays["episodes/origin_step"], index, sizes)
    return problems + override_problems(where, arrays, index, sizes)


def _below(where: str, name: str, value: np.ndarray, relation: str, unit: str, nan_allowed: bool) -> list[str]:
    bad = ~(value > 0) if relation == ">" else ~(value >= 0)  # NaN is bad too, unless not recorded
    if nan_allowed:
        bad &= ~np.isnan(value)
    if not np.any(bad):
        return []
    first = tuple(int(i) for i in np.argwhere(bad)[0])
    at = f"step {first[0]}" if name.startswith("steps/") else f"episode {first[0]}" + (f", object {first[1]}" if len(first) > 1 else "")
    more = f" (and {int(bad.sum()) - 1} more)" if bad.sum() > 1 else ""
    return [f"{where}, array {name}: {float(value[first]):g} at {at}{more}; expected {relation} 0{' ' + unit if unit else ''}"]


def _origin_problems(where: str, part: np.ndarray, step: np.ndarray, index: int, sizes: list[tuple[int, int]]) -> list[str]:
    """A re-simulated episode starts from a step of an earlier part (training follows it there)."""
    if part.shape != step.shape:
        return [f"{where}, array episodes/origin_step: shape {step.shape}, expected {part.shape} (as episodes/origin_part)"]
    bad = (part != -1) & ((part < 0) | (part >= index))
    if np.any(bad):
        e = int(np.flatnonzero(bad)[0])
        earlier = f" or an earlier part's index 0..{index - 1}" if index else "; the base has no earlier part"
        return [f"{where}, array episodes/origin_part: {int(part[e])} at episode {e}; expected -1 (an episode started at reset){earlier}"]
    restored = np.flatnonzero(part >= 0)
    steps = np.array([s for s, _ in sizes], np.int64)[part[restored]]
    bad = (step[restored] < 0) | (step[restored] >= steps)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        e, source = int(restored[k]), int(part[restored[k]])
        return [f"{where}, array episodes/origin_step: {int(step[e])} at episode {e}; expected a step row of part #{source}, 0..{int(steps[k]) - 1}"]
    return []


def override_problems(where: str, arrays: dict[str, np.ndarray], index: int, sizes: list[tuple[int, int]]) -> list[str]:
    """Label overrides must name a real sample of this or an earlier part (numpy would read
    object -1 as the last object, silently)."""
    part, step, obj, label = (arrays.get(f"overrides/{n}", np.zeros(0, np.int64)) for n in ("part", "step", "object", "label"))
    if len({a.shape for a in (part, step, obj, label)}) != 1:
        return [f"{where}, array overrides/*: shapes {[a.shape for a in (part, step, obj, label)]} (part, step, object, label), expected one length"]
    if len(label) == 0:
        return []
    if np.any((part < 0) | (part > index)):
        return [f"{where}, array overrides/part: values must name this or an earlier part (0..{index})"]
    problems = []
    if np.any((label != 0) & (label != 1)):
        problems.append(f"{where}, array overrides/label: values must be 0 (safe) or 1 (unsafe)")
    steps, objects = (np.array([size[k] for size in sizes[: index + 1]]) for k in (0, 1))
    if np.any((step < 0) | (step >= steps[part])):
        problems.append(f"{where}, array overrides/step: a step row lies outside its part's steps")
    beyond = (obj < 0) | (obj >= objects[part])
    if np.any(beyond):
        k = int(np.flatnonzero(beyond)[0])
        problems.append(
            f"{where}, array overrides/object: {int(beyond.sum())} indices outside their part's objects "
            f"(first: object {int(obj[k])} of part #{int(part[k])}, which has {int(objects[part[k]])}); expected 0 <= object < N"
        )
    return problems


def stored_value_problems(root: Path, parts: list[dict[str, Any]], index: int) -> list[str]:
    """`value_problems` of part `index` as stored (its VALUE_ARRAYS, and the sizes of parts 0..index)."""
    import zarr

    entry = parts[index]
    where = f"part {entry['id']} ({Path(root) / entry['path']})"
    try:
        sizes = [_stored_size(zarr.open_group(store=str(Path(root) / p["path"]), mode="r", zarr_format=3)) for p in parts[: index + 1]]
        group = zarr.open_group(store=str(Path(root) / entry["path"]), mode="r", zarr_format=3)
        arrays = {name: group[name][...] for name in VALUE_ARRAYS if name in group}
    except Exception as error:  # zarr raises several types for a store it cannot read
        return [f"{where}: cannot be read ({type(error).__name__}: {error})"]
    unrecorded = UNRECORDED if group.attrs.get("restorable") is False else ()
    return value_problems(where, arrays, index, sizes, unrecorded)


def _stored_size(group) -> tuple[int, int]:
    ends = group["episodes/ends"][...]
    return (int(ends[-1]) if len(ends) else 0, int(group.attrs["n_objects"]))


def verify_lineage(root: Path, parts: list[dict[str, Any]]) -> None:
    """Raise DatasetError naming the first way a version's parts are out of order or out of place
    (outside the folder, or reached through a link)."""
    problems = lineage_problems(parts, where=str(Path(root) / "manifest.json"))
    _raise_first(root, problems or [p for entry in parts for p in link_problems(root, entry)])


def verify_content(root: Path, parts: list[dict[str, Any]]) -> None:
    """Raise DatasetError naming the first part whose files are not the ones committed, or whose
    values no reader may use."""
    _raise_first(root, [p for p in (content_problem(root, parts, i) for i in range(len(parts))) if p])


def _raise_first(root: Path, problems: list[str]) -> None:
    if problems:
        more = f" (and {len(problems) - 1} more; run `dcbf dataset validate --dataset {root}`)" if len(problems) > 1 else ""
        raise DatasetError(problems[0] + more)
