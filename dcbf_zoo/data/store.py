"""Writing datasets: parts as Zarr v3 groups, the manifest, checksums, the writer lock.

Zarr promises no atomicity across files, so every part is written under `.tmp/`, hashed,
fsync'd (every file and folder) and renamed into `parts/` only when complete, and `parts/` is
fsync'd before the manifest names it, so that a power cut cannot leave a name over missing
bytes; the manifest (and the card) are then replaced with
`os.replace`. A writer killed at any moment leaves the manifest naming only complete parts, so
readers always see the last complete version. One writer at a time holds `.lock` (an flock,
released by the kernel when the holder dies, so a crash never leaves a stale lock).

Every producer (collection, relabelling, import, a refinement round) writes through
`transaction`: the lock, the recovery of an interrupted commit, the check that the run has not
committed already, its staging and the commit, in one place and under one locking rule.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import mujoco
import numpy as np

from dcbf_zoo._version import __version__, stack_versions
from dcbf_zoo.data.card import write_card
from dcbf_zoo.data.format import (
    BASE_ID,
    EPISODE_PARAMS,
    FORMAT_NAME,
    FORMAT_VERSION,
    READABLE_VERSIONS,
    LOCK_FILE,
    MANIFEST,
    PARTS_DIR,
    SCHEMA,
    STAGING_DIR,
    STATE_SPEC,
    TMP_DIR,
    DatasetError,
    DatasetLockedError,
    FormatVersionError,
    ManifestError,
)
from dcbf_zoo.data.verify import manifest_problems, tree_checksum
from dcbf_zoo.files import atomic_write_text, crash_point, fsync_path
from dcbf_zoo.jobs import Staging, StagingError
from dcbf_zoo.rollout.episode import EpisodeRecord
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG

CHUNK_ROWS = 16384


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


# -- checksums --------------------------------------------------------------------------


def version_checksum(parts: Sequence[dict[str, Any]]) -> str:
    """The checksum of a version: a hash of its parts' ids and checksums, in order."""
    digest = hashlib.sha256()
    for part in parts:
        digest.update(f"{part['id']}:{part['checksum']}\n".encode())
    return "sha256:" + digest.hexdigest()


# -- manifest ---------------------------------------------------------------------------


def read_manifest(root: Path) -> dict[str, Any]:
    """The manifest of dataset `root`; raises DatasetError / FormatVersionError with the file named."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise DatasetError(f"{path}: no manifest; is {root} a dcbf_zoo dataset?")
    try:
        manifest = json.loads(path.read_text())
    except RecursionError:  # json recurses once per level: "[[[[..." 10^5 deep overflows the stack
        raise DatasetError(f"{path}: JSON nested too deeply to be a manifest") from None
    except ValueError as error:  # not JSON, or not UTF-8
        raise DatasetError(f"{path}: not valid JSON ({error})") from None
    if isinstance(manifest, dict) and manifest.get("format") != FORMAT_NAME:
        raise DatasetError(f"{path}: format is {manifest.get('format')!r}, expected {FORMAT_NAME!r}")
    if isinstance(manifest, dict) and manifest.get("format_version") not in READABLE_VERSIONS:
        raise FormatVersionError(str(path), manifest.get("format_version"))
    problems = manifest_problems(manifest, where=str(path))
    if problems:
        raise ManifestError(problems)
    return manifest


def write_manifest(root: Path, manifest: dict[str, Any]) -> None:
    """Replace the manifest atomically."""
    atomic_write_text(Path(root) / MANIFEST, json.dumps(manifest, indent=2, sort_keys=False) + "\n")


DEFAULT_INFO = {"license": "cc-by-4.0", "description": "", "regenerate": ""}


def new_manifest(name: str) -> dict[str, Any]:
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "name": name,
        "info": dict(DEFAULT_INFO),
        "parts": [],
    }


# -- the lock ---------------------------------------------------------------------------


@contextmanager
def writer_lock(root: Path) -> Iterator[None]:
    """Hold the dataset's single-writer lock; raises DatasetLockedError if another process has it."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    handle = open(root / LOCK_FILE, "a+")
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise DatasetLockedError(
                f"{root} is being written by {holder}; wait for it to finish (one writer at a time)"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} since {_now()}")
        handle.flush()
        yield
    finally:
        handle.close()


# -- parts ------------------------------------------------------------------------------


@dataclass
class PartArrays:
    """The arrays of one part (see `dcbf_zoo.data.format`), before they are written."""

    arrays: dict[str, np.ndarray]

    @property
    def n_steps(self) -> int:
        return len(self.arrays["steps/robot"])

    @property
    def n_episodes(self) -> int:
        return len(self.arrays["episodes/ends"])

    @property
    def n_objects(self) -> int:
        return self.arrays["steps/objects"].shape[1]


def empty_overrides() -> dict[str, np.ndarray]:
    return {
        "overrides/part": np.zeros(0, np.int64),
        "overrides/step": np.zeros(0, np.int64),
        "overrides/object": np.zeros(0, np.int64),
        "overrides/label": np.zeros(0, np.int8),
    }


def episodes_to_arrays(
    records: Sequence[EpisodeRecord],
    origins: Sequence[tuple[int, int]] | None = None,
    overrides: dict[str, np.ndarray] | None = None,
    contexts: Sequence[int] | None = None,
) -> PartArrays:
    """Stack episode records (all with the same number of objects) into part arrays."""
    if not records:
        raise DatasetError("a part needs at least one episode")
    n = records[0].spec.n_objects
    for record in records:
        if record.spec.n_objects != n:
            raise DatasetError(f"episode {record.seed} has {record.spec.n_objects} objects; this part holds {n}")
        if record.states is None:
            raise DatasetError(f"episode {record.seed} was run without record_states; datasets need the full states")
    actions = []
    for record in records:
        padded = np.zeros((len(record.robot), 2))
        padded[:-1] = record.actions
        actions.append(padded)
    origins = origins or [(-1, -1)] * len(records)
    arrays: dict[str, np.ndarray] = {
        "steps/robot": np.concatenate([r.robot for r in records]).astype(np.float64),
        "steps/action": np.concatenate(actions),
        "steps/objects": np.concatenate([r.objects for r in records]).astype(np.float64),
        "steps/sim_state": np.concatenate([r.states for r in records]).astype(np.float64),
        "episodes/ends": np.cumsum([len(r.robot) for r in records]).astype(np.int64),
        "episodes/seed": np.array([r.seed for r in records], np.int64),
        "episodes/n_objects": np.full(len(records), n, np.int64),
        "episodes/start": np.stack([r.task.start for r in records]).astype(np.float64),
        "episodes/goal": np.stack([r.task.goal for r in records]).astype(np.float64),
        "episodes/positions": np.stack([r.spec.positions for r in records]).astype(np.float64),
        "episodes/origin_part": np.array([o[0] for o in origins], np.int64),
        "episodes/origin_step": np.array([o[1] for o in origins], np.int64),
        "episodes/context": np.array(contexts if contexts is not None else [0] * len(records), np.int64),
    }
    for name in EPISODE_PARAMS:
        arrays[f"episodes/{name}"] = np.stack([getattr(r.spec, name) for r in records]).astype(np.float64)
    arrays.update(overrides if overrides is not None else empty_overrides())
    return PartArrays(arrays)


def label_overrides(part: Sequence[int], step: Sequence[int], obj: Sequence[int], label: Sequence[int]) -> dict[str, np.ndarray]:
    """Override arrays keyed by (part index in the manifest, step row in that part, object)."""
    arrays = {
        "overrides/part": np.asarray(part, np.int64),
        "overrides/step": np.asarray(step, np.int64),
        "overrides/object": np.asarray(obj, np.int64),
        "overrides/label": np.asarray(label, np.int8),
    }
    if len({len(v) for v in arrays.values()}) != 1:
        raise DatasetError("label overrides: part, step, object and label must have the same length")
    if np.any((arrays["overrides/label"] != 0) & (arrays["overrides/label"] != 1)):
        raise DatasetError("label overrides: labels must be 0 (safe) or 1 (unsafe)")
    return arrays


def labels_only(overrides: dict[str, np.ndarray]) -> PartArrays:
    """A delta that adds no episodes and only overrides labels of earlier samples."""
    arrays: dict[str, np.ndarray] = {}
    for name, (dtype, shape) in SCHEMA.items():
        arrays[name] = np.zeros(tuple(0 if isinstance(d, str) else d for d in shape), dtype)
    arrays.update(overrides)
    return PartArrays(arrays)


def transition_rows(ends: np.ndarray, context: np.ndarray) -> np.ndarray:
    """Rows where a transition starts: every row of an episode but its context rows and its last."""
    ends = np.asarray(ends, np.int64)
    starts = np.concatenate([[0], ends[:-1]]).astype(np.int64)
    rows = [np.arange(s + c, e - 1) for s, c, e in zip(starts, np.asarray(context, np.int64), ends)]
    return np.concatenate(rows) if rows else np.zeros(0, np.int64)


def count_part(part: PartArrays) -> dict[str, int]:
    """Counts recorded in the manifest: episodes, steps, transitions (step, object pairs) and ground-truth unsafe."""
    ends = part.arrays["episodes/ends"]
    n = part.n_objects
    tilt = part.arrays["steps/objects"][:, :, 3]
    labelled = transition_rows(ends, part.arrays.get("episodes/context", np.zeros(len(ends), np.int64))) + 1
    unsafe = int(np.sum(tilt[labelled] >= np.radians(SAFETY_THRESHOLD_DEG)))
    transitions = int(len(labelled) * n)
    return {
        "episodes": part.n_episodes,
        "steps": part.n_steps,
        "transitions": transitions,
        "unsafe": unsafe,
        "safe": transitions - unsafe,
        "overrides": int(len(part.arrays["overrides/label"])),
    }


def _chunks(shape: tuple[int, ...]) -> tuple[int, ...]:
    return (max(1, min(CHUNK_ROWS, shape[0])),) + tuple(max(1, s) for s in shape[1:])


def fsync_tree(root: Path) -> None:
    """fsync every file under `root`, then every folder, deepest first. Zarr writes without fsync,
    and a rename is durable before the bytes it names: after a power cut, a committed part's name
    could stand over files that were never written."""
    for folder, _, files in os.walk(root, topdown=False):
        for name in files:
            fsync_path(Path(folder) / name)
        fsync_path(Path(folder))


def write_part_store(path: Path, part: PartArrays, attrs: dict[str, Any]) -> None:
    """Write a part as a Zarr v3 group at `path` (which must not exist)."""
    import zarr
    from zarr.codecs import ZstdCodec

    group = zarr.open_group(store=str(path), mode="w-", zarr_format=3)
    group.attrs.update(attrs)
    for name, (dtype, _) in SCHEMA.items():
        data = np.ascontiguousarray(part.arrays[name], dtype=dtype)
        group.create_array(
            name, data=data, chunks=_chunks(data.shape), compressors=ZstdCodec(level=3, checksum=True)
        )


def part_attrs(
    part_id: str,
    kind: str,
    parent: str | None,
    producer: dict[str, Any],
    config: SceneConfig | None,
    part: PartArrays,
    state_size: int,
    imported: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A part's attributes. `config` is the scene the steps were simulated in; an imported part
    has none, and `imported` gives its `control_period` and `source` instead."""
    origin = (
        {"restorable": True, "control_period": config.control_period}
        if imported is None
        else {"restorable": False, "control_period": float(imported["control_period"]), "source": imported["source"]}
    )
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "part_id": part_id,
        "kind": kind,
        "parent": parent,
        "producer": producer,
        "scene_config": config.to_dict() if config is not None else {},
        **origin,
        "n_objects": part.n_objects,
        "state_spec": STATE_SPEC if imported is None else None,
        "state_size": state_size,
        "safety_threshold_deg": SAFETY_THRESHOLD_DEG,
        "mujoco_version": mujoco.__version__,
        "versions": stack_versions(),  # MuJoCo, torch and NumPy (older parts record MuJoCo only)
        "dcbf_zoo_version": __version__,
        "created": _now(),
    }


def run_id(kind: str, settings: dict[str, Any]) -> str:
    """The identity of a writing run: a hash of what it was asked to make. A part records the run
    that wrote it (`producer["run"]`), so that the same run asked again writes nothing."""
    text = json.dumps({"kind": kind, "settings": settings}, sort_keys=True)
    return f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"


def committed_run(manifest: dict[str, Any], run: str) -> dict[str, Any] | None:
    """The part a run already committed, or None."""
    return next((entry for entry in manifest["parts"] if entry["producer"].get("run") == run), None)


def staging_folder(root: Path, run: str) -> Path:
    """Where a writing run keeps its finished jobs until it commits: named by the run, so that
    another writer's commit in between never takes its place."""
    return Path(root) / STAGING_DIR / run


def finish_interrupted_commit(root: Path, manifest: dict[str, Any]) -> None:
    """What a writer killed mid-commit left behind: a part it had not yet named in the manifest
    (under `.tmp/`), the staging folders of runs the manifest already names (they hold nothing
    the dataset lacks), and the card, generated from the manifest alone. Staging of runs not yet
    committed is kept for their resume. The caller holds `writer_lock`, so no writer is active."""
    shutil.rmtree(Path(root) / TMP_DIR, ignore_errors=True)
    if not manifest["parts"]:
        return
    write_card(root, manifest)
    for part in manifest["parts"]:
        run = part["producer"].get("run")
        if run:
            shutil.rmtree(staging_folder(root, run), ignore_errors=True)


def next_part_id(manifest: dict[str, Any]) -> str:
    """`base` for an empty dataset, then r001, r002, ..."""
    parts = manifest["parts"]
    return BASE_ID if not parts else f"r{len(parts):03d}"


def commit_part(
    root: Path,
    part: PartArrays,
    *,
    kind: str,
    producer: dict[str, Any],
    config: SceneConfig | None,
    part_id: str | None = None,
    info: dict[str, Any] | None = None,
    imported: dict[str, Any] | None = None,
    name: str | None = None,
    manifest: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write `part` as the dataset's next part and publish it. The caller holds `writer_lock`
    (a producer uses `transaction`, which does).

    `config` is the scene its steps were simulated in (their push height is its end effector's
    unless the part brings its own); an imported part passes None and `imported` instead (its
    `control_period` and `source`, `part_attrs`). `name` names a dataset this part begins
    (default: the folder's name).

    The part is complete on disk and hashed before the manifest names it; a crash before the
    final `os.replace` of the manifest leaves the previous version as it was. `info` updates
    the dataset-level facts the card shows (license, description, how to regenerate it).
    `manifest` is the dataset's as already read under the lock (a `Transaction`'s), updated in
    place; by default it is read from `root`. Returns the manifest entry of the new part.
    """
    root = Path(root)
    if manifest is None:
        manifest = read_manifest(root) if (root / MANIFEST).exists() else new_manifest(name or root.name)
    part_id = _check_next(root, manifest, part_id, kind, config, imported)
    parent = manifest["parts"][-1]["id"] if manifest["parts"] else None
    if "steps/push_height" not in part.arrays:
        part.arrays["steps/push_height"] = np.full(part.n_steps, config.ee_height if config is not None else np.nan)
    state_size = part.arrays["steps/sim_state"].shape[1]
    attrs = part_attrs(part_id, kind, parent, producer, config, part, state_size, imported)
    checksum = _write_part(root, part_id, part, attrs)
    entry = {
        "id": part_id,
        "kind": kind,
        "parent": parent,
        "producer": producer,
        "path": f"{PARTS_DIR}/{part_id}.zarr",
        "n_objects": part.n_objects,
        "counts": count_part(part),
        "checksum": checksum,
        "created": attrs["created"],
        "versions": attrs["versions"],
    }
    _publish(root, manifest, entry, info)
    return entry


def _check_next(
    root: Path, manifest: dict[str, Any], part_id: str | None, kind: str, config: SceneConfig | None, imported: dict[str, Any] | None
) -> str:
    """The id of the part about to be committed (`part_id`, if given, must be the next one), and
    refuse a kind or origin that part cannot have."""
    expected_id = next_part_id(manifest)
    part_id = part_id or expected_id
    if part_id != expected_id:
        raise DatasetError(f"{root}: the next part must be {expected_id!r}, not {part_id!r}")
    if (kind == "base") != (part_id == BASE_ID):
        raise DatasetError(f"{root}: part {part_id!r} cannot be of kind {kind!r}")
    if (config is None) == (imported is None):
        raise DatasetError(f"{root}: a part is either simulated in a scene (config) or imported (imported), not both or neither")
    return part_id


def _write_part(root: Path, part_id: str, part: PartArrays, attrs: dict[str, Any]) -> str:
    """Write the part under `.tmp/`, hash it, make it durable and rename it into `parts/`; its checksum."""
    tmp_root = root / TMP_DIR
    tmp_root.mkdir(parents=True, exist_ok=True)
    tmp = tmp_root / f"{part_id}-{uuid.uuid4().hex}.zarr"
    final = root / PARTS_DIR / f"{part_id}.zarr"
    try:
        write_part_store(tmp, part, attrs)
        checksum = tree_checksum(tmp)
        fsync_tree(tmp)
        crash_point("part-written")
        final.parent.mkdir(parents=True, exist_ok=True)
        if final.exists():  # an orphan from a writer killed between rename and manifest update
            shutil.rmtree(final)
        os.rename(tmp, final)
        fsync_path(final.parent)  # the new name, before the manifest names it
        fsync_path(root)  # and parts/ itself, when this commit made it
        crash_point("part-renamed")
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return checksum


def _publish(root: Path, manifest: dict[str, Any], entry: dict[str, Any], info: dict[str, Any] | None) -> None:
    """Name the written part in the manifest (the commit itself: one `os.replace`), then the card."""
    manifest["parts"].append(entry)
    manifest["format_version"] = FORMAT_VERSION  # older parts stay readable as they are
    manifest.setdefault("info", {}).update(info or {})
    write_manifest(root, manifest)
    crash_point("manifest-written")
    write_card(root, manifest)
    crash_point("card-written")


# -- the write transaction --------------------------------------------------------------


@contextmanager
def transaction(
    root: str | Path,
    run: str,
    *,
    name: str | None = None,
    recognise: Callable[[dict[str, Any]], dict[str, Any] | None] | None = None,
) -> Iterator[Transaction]:
    """One writing run of dataset `root`: every producer (collect, relabel, import, a refinement
    round) writes through one, and says only what it writes::

        with transaction(root, run_id("collect", settings)) as tx:
            if tx.committed:                  # this run committed before: a no-op
                return tx.committed
            staging = tx.staging(settings, "episode_{k:06d}.npz", what="collection")
            ...                               # the work, staged as it finishes
            return tx.commit(part, kind=..., producer={...}, config=scene)

    Entering takes the writer lock, finishes what a writer killed mid-commit left
    (`finish_interrupted_commit`), and looks for the part `run` already committed (by its
    recorded run, or by `recognise(manifest)`: a part from before runs were recorded, or the
    newest part being this run's own output). `tx.commit` writes and publishes the next part
    (`commit_part`), stamped with the run, and then removes the run's staging. A run that
    raises inside the `with` commits nothing: the dataset stays as it was and its staging is
    kept for a resume. `name` names a dataset this run begins (default: the folder's name).

    The locking rule, the same for every producer: the lock is held for the whole transaction,
    from the idempotency check through the work to the commit, so the manifest a run checked is
    the one it extends, and no writer takes a lock of its own. Readers take no lock (a version
    never changes). Waiting on something outside the dataset (connecting to a cluster) comes
    before the `with`, so that it does not block the dataset's other writers.
    """
    root = Path(root)
    with writer_lock(root):
        manifest = read_manifest(root) if (root / MANIFEST).exists() else new_manifest(name or root.name)
        finish_interrupted_commit(root, manifest)
        before = committed_run(manifest, run) or (recognise(manifest) if recognise is not None else None)
        yield Transaction(root, run, manifest, before)


class Transaction:
    """A writing run inside `transaction`, holding the dataset's writer lock."""

    def __init__(self, root: Path, run: str, manifest: dict[str, Any], before: dict[str, Any] | None) -> None:
        self.root, self.run, self.manifest = root, run, manifest
        self.committed = None if before is None else {**before, "already_committed": True}
        """The manifest entry of the part this run committed before (marked `already_committed`:
        what a rerun returns, having written nothing), or None."""
        self._written = False

    @property
    def part_id(self) -> str:
        """The id the committed part will have: `base`, then r001, r002, ..."""
        return next_part_id(self.manifest)

    @property
    def part_index(self) -> int:
        """The index the committed part will have in the manifest (what overrides are keyed by)."""
        return len(self.manifest["parts"])

    @property
    def begins_dataset(self) -> bool:
        """Whether the committed part will be the dataset's base."""
        return not self.manifest["parts"]

    @property
    def staging_folder(self) -> Path:
        return staging_folder(self.root, self.run)

    def staging(self, settings: dict[str, Any], pattern: str, *, what: str) -> Staging:
        """The run's staging folder (not yet opened: `open_staging`), its jobs' files named by
        `pattern`; named by the run, so that another writer's commit never takes its place."""
        return Staging(self.staging_folder, settings, pattern, what=what)

    def commit(self, part: PartArrays, *, producer: dict[str, Any], command: str | None = None, **facts: Any) -> dict[str, Any]:
        """Commit `part` as the dataset's next part (`commit_part`, whose keywords `facts` are:
        kind, config, info, imported), its producer stamped with the run and the `command` that
        asked for it; then drop the run's staging. Its manifest entry."""
        if self.committed is not None or self._written:
            raise DatasetError(f"{self.root}: run {self.run} has committed its part already; a run commits one part")
        producer = {**producer, "run": self.run, **({"command": command} if command else {})}
        entry = commit_part(self.root, part, producer=producer, manifest=self.manifest, **facts)
        self._written = True
        if self.staging_folder.exists():
            shutil.rmtree(self.staging_folder)
        return entry


def open_staging(staging: Staging, resume: bool) -> set[int]:
    """Start a run's staging, or (with `resume`) continue one with the same settings: the indices
    of its finished jobs. A staging that cannot be continued as asked is a DatasetError."""
    try:
        return staging.open(resume)
    except StagingError as error:
        raise DatasetError(str(error)) from None
