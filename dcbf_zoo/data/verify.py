"""What every reader checks before it trusts a dataset's bytes (and `validate` reports in full).

Lineage: the manifest's parts are `base`, `r001`, `r002`, ... in that order, each the child of
the one before and stored at `parts/<id>.zarr` inside the dataset folder; overrides are keyed
by part index, so a reordered manifest would silently move labels. Content: each part's files
hash to the checksum the manifest recorded when the part was committed; a deleted chunk
(which Zarr would read back as zeros), a changed byte or a wrong checksum all disagree.

Hashing a part reads all its bytes, most of them MuJoCo states a training run never reads, so
a part that verified once is remembered in a small cache keyed by its files' paths, sizes and
modification times (`$DCBF_ZOO_CACHE`, default `~/.cache/dcbf_zoo`): a part whose files are
unchanged is not hashed again. A cache that cannot be read or written is ignored.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any

from dcbf_zoo.data.format import BASE_ID, PARTS_DIR, DatasetError
from dcbf_zoo.files import atomic_write_text

REQUIRED_ENTRY_KEYS = ("id", "kind", "parent", "producer", "path", "n_objects", "counts", "checksum")
CACHE_FILE = "verified-parts.json"


def part_id_for(index: int) -> str:
    """The id the part at `index` of a manifest must have: base, r001, r002, ..."""
    return BASE_ID if index == 0 else f"r{index:03d}"


def part_path_for(part_id: str) -> str:
    return f"{PARTS_DIR}/{part_id}.zarr"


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


def _signature(store: Path) -> str:
    """A hash of every file's relative path, size and modification time under `store`."""
    digest = hashlib.sha256()
    for path in sorted(p for p in store.rglob("*") if p.is_file()):
        stat = path.stat()
        digest.update(f"{path.relative_to(store).as_posix()}\0{stat.st_size}\0{stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def _cache_path() -> Path:
    return Path(os.environ.get("DCBF_ZOO_CACHE", "~/.cache/dcbf_zoo")).expanduser() / CACHE_FILE


def _read_cache() -> dict[str, Any]:
    try:
        return json.loads(_cache_path().read_text())
    except (OSError, ValueError):
        return {}


def _remember(store: Path, signature: str, checksum: str) -> None:
    cache = _read_cache()
    cache[str(store)] = {"signature": signature, "checksum": checksum}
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


def content_problem(root: Path, entry: dict[str, Any]) -> str | None:
    """Why part `entry`'s files are not the ones the manifest committed, or None when they are."""
    store = (Path(root) / entry["path"]).resolve()
    if not store.is_dir():
        return f"part {entry['id']}: store {Path(root) / entry['path']} is missing"
    signature = _signature(store)
    known = _read_cache().get(str(store), {})
    if known.get("signature") == signature and known.get("checksum") == entry["checksum"]:
        return None
    checksum = tree_checksum(store)
    if checksum == entry["checksum"]:
        _remember(store, signature, checksum)
        return None
    return (
        f"part {entry['id']} ({Path(root) / entry['path']}): content checksum {checksum} disagrees with the manifest's "
        f"{entry['checksum']}: its files changed after it was committed{absent_hint(store)}"
    )


def absent_hint(store: Path) -> str:
    """" (chunk files not on disk: ...)" naming the suspects of a failed checksum, or ""."""
    suspects = absent_chunks(store)
    if not suspects:
        return ""
    more = f" and {len(suspects) - 4} more" if len(suspects) > 4 else ""
    return f" (chunk files not on disk: {', '.join(suspects[:4])}{more}; Zarr leaves out chunks that hold only the fill value, a deleted one is missing too)"


def verify_lineage(root: Path, parts: list[dict[str, Any]]) -> None:
    """Raise DatasetError naming the first way a version's parts are out of order or out of place."""
    _raise_first(root, lineage_problems(parts, where=str(Path(root) / "manifest.json")))


def verify_content(root: Path, parts: list[dict[str, Any]]) -> None:
    """Raise DatasetError naming the first part whose files are not the ones committed."""
    _raise_first(root, [p for p in (content_problem(root, entry) for entry in parts) if p])


def _raise_first(root: Path, problems: list[str]) -> None:
    if problems:
        more = f" (and {len(problems) - 1} more; run `dcbf dataset validate {root}`)" if len(problems) > 1 else ""
        raise DatasetError(problems[0] + more)
