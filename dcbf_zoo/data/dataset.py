"""Reading datasets: a version is a prefix of the manifest's parts, opened read-only.

`open_dataset(path, version=None)` opens the newest version by default. `path` is a folder, or
a dataset's name (`"bottles-4"`, the sample that ships with the package) looked up as barriers
are (`dcbf_zoo.places`): `$DCBF_ZOO_DATASETS`, the user's own datasets folder, then the shipped
ones; a string is a name unless it holds a path separator or starts with "." or "~". Opening checks the
manifest's and every part's format version and refuses, with `FormatVersionError`, a store
this code does not understand, and verifies the version's lineage and every part's content
checksum (`verify.py`), so that nothing built on it reads bytes the manifest did not commit.
Arrays are read when asked for, not at open time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.data.card import version_counts
from dcbf_zoo.data.format import (
    FORMAT_NAME,
    LIBRARY_DEFAULTS,
    MANIFEST,
    READABLE_VERSIONS,
    DatasetError,
    FormatVersionError,
    VersionNotFoundError,
)
from dcbf_zoo.data.store import read_manifest, version_checksum
from dcbf_zoo.data.verify import verify_content, verify_lineage
from dcbf_zoo.places import DATASETS, describe_search, entries, find, is_path
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.heading import NO_TURN, episode_heading
from dcbf_zoo.sim.scene import SPEC_FIELDS, SceneSpec
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG, Task


Rows = int | slice | np.ndarray
"""Step rows of a part: one row, a slice, or an array of rows."""


@dataclass
class Part:
    """One part of a dataset, opened read-only."""

    index: int
    entry: dict[str, Any]
    group: Any

    @property
    def id(self) -> str:
        return self.entry["id"]

    @property
    def n_objects(self) -> int:
        return int(self.group.attrs["n_objects"])

    @cached_property
    def attrs(self) -> dict[str, Any]:
        return dict(self.group.attrs)

    @property
    def restorable(self) -> bool:
        """Whether each step keeps a MuJoCo state of our scene (false for an imported part)."""
        return bool(self.attrs.get("restorable", True))

    @property
    def source(self) -> dict[str, Any]:
        """Where an imported part's steps came from (empty for a part we simulated)."""
        return dict(self.attrs.get("source") or {})

    def require_states(self, why: str) -> None:
        """Refuse, in one line, work that needs re-simulation on a part without states."""
        if not self.restorable:
            origin = self.source.get("source") or "outside dcbf_zoo"
            raise DatasetError(
                f"part {self.id} was imported from {origin}: its steps carry no simulator state, so {why} "
                "(that needs re-simulation from saved states)"
            )

    @cached_property
    def scene_config(self) -> SceneConfig:
        self.require_states("it has no scene of ours to rebuild")
        return SceneConfig.from_dict(self.attrs["scene_config"])

    @property
    def control_period(self) -> float:
        """Seconds per control step of this part's episodes."""
        if "control_period" in self.attrs:
            return float(self.attrs["control_period"])
        return self.scene_config.control_period

    @property
    def max_step(self) -> float:
        """The longest move per control step the part's episodes could make, m."""
        if self.restorable:
            return self.scene_config.max_step
        actions = self.read("steps/action")
        return float(np.max(np.hypot(actions[:, 0], actions[:, 1]))) if len(actions) else 0.0

    def read(self, name: str) -> np.ndarray:
        """The whole array `name` (e.g. "steps/objects") as numpy."""
        if name == "episodes/context" and self.attrs["format_version"] < 2:
            return np.zeros(len(self.ends), np.int64)
        if name == "steps/push_height" and self.attrs["format_version"] < 3:
            return np.full(self.n_steps, self.scene_config.ee_height if self.n_steps else np.nan)
        try:
            return self.group[name][...]
        except KeyError:
            raise DatasetError(f"part {self.id}: array {name} is missing") from None

    @cached_property
    def ends(self) -> np.ndarray:
        return self.read("episodes/ends")

    @property
    def n_steps(self) -> int:
        return int(self.ends[-1]) if len(self.ends) else 0

    @property
    def n_episodes(self) -> int:
        return len(self.ends)

    def episode_rows(self, episode: int) -> slice:
        """Rows of steps/* that belong to `episode`."""
        start = int(self.ends[episode - 1]) if episode > 0 else 0
        return slice(start, int(self.ends[episode]))

    def episode_of_row(self, row: int) -> int:
        return int(np.searchsorted(self.ends, row, side="right"))

    def scene_spec(self, episode: int) -> SceneSpec:
        """The per-object parameters that rebuild `episode`'s MuJoCo scene, and the heading its
        world was turned by (not stored: drawn again from the episode's seed and the part's scene
        config, as `make_episode` drew it; the table's turn changes contacts' float order, so a
        restored state replays exactly only in the scene turned the same way)."""
        self.require_states("its episodes cannot be rebuilt in our scene")
        heading = self.scene_config.heading
        turned = 0.0 if heading == NO_TURN else episode_heading(heading, self.seed(episode))
        return SceneSpec(**{name: self._episode_param(name, episode) for name in SPEC_FIELDS}, heading=turned)

    def _episode_param(self, name: str, episode: int) -> np.ndarray:
        """One episode's per-object `name`; a part older than format 4 has no library arrays (its
        objects are generated cylinders: `format.LIBRARY_DEFAULTS`)."""
        key = f"episodes/{name}"
        if key in LIBRARY_DEFAULTS and key not in self.group:
            return np.full(int(self._take("episodes/n_objects", episode)), LIBRARY_DEFAULTS[key])
        return self.group[key][episode]

    def task(self, episode: int) -> Task:
        return Task(start=self.group["episodes/start"][episode], goal=self.group["episodes/goal"][episode])

    def context_rows(self, episode: int) -> int:
        """How many of `episode`'s first rows are context: history for its windows (a re-simulated
        episode's stored past), never the start of a transition."""
        return int(self.read("episodes/context")[episode])

    def seed(self, episode: int) -> int:
        """The seed `episode`'s scene and task were built from."""
        return int(self._take("episodes/seed", episode))

    # -- step rows: `rows` is a row, a slice, or an array of rows (read as one contiguous block) --

    def robot(self, rows: Rows) -> np.ndarray:
        """End-effector positions at `rows`: (R, 2), or (2,) for one row."""
        return self._take("steps/robot", rows)

    def actions(self, rows: Rows) -> np.ndarray:
        """The moves made from `rows`: (R, 2) (zero at an episode's last step), or (2,) for one row."""
        return self._take("steps/action", rows)

    def objects(self, rows: Rows) -> np.ndarray:
        """Object states (x, y, tilt, relative height) at `rows`: (R, N, 4), or (N, 4) for one row."""
        return self._take("steps/objects", rows)

    def sim_states(self, rows: Rows) -> np.ndarray:
        """The full MuJoCo integration states saved at `rows`: (R, K), or (K,) for one row."""
        self.require_states("no state can be restored")
        return self._take("steps/sim_state", rows)

    def sim_state(self, row: int) -> np.ndarray:
        """The full MuJoCo integration state saved at step `row`: (K,)."""
        return self.sim_states(row)

    @property
    def state_size(self) -> int:
        """K, the length of a saved MuJoCo state (0 in a part that is not restorable)."""
        return int(self.group["steps/sim_state"].shape[1])

    @property
    def records_origins(self) -> bool:
        """Whether the part's episodes record where they branched from (format 2 on)."""
        return self.attrs.get("format_version", 0) >= 2 and "origin_part" in self.group["episodes"]

    def origin(self, episode: int) -> tuple[int, int]:
        """(part index, step row) of the stored step a re-simulated `episode` branched from;
        (-1, -1) for an episode that is not a branch."""
        return int(self._take("episodes/origin_part", episode)), int(self._take("episodes/origin_step", episode))

    def _take(self, name: str, rows: Rows) -> np.ndarray:
        try:
            array = self.group[name]
        except KeyError:
            raise DatasetError(f"part {self.id}: array {name} is missing") from None
        if isinstance(rows, (slice, int, np.integer)):
            return array[rows]
        rows = np.asarray(rows, np.int64)
        if len(rows) == 0:
            return array[0:0]
        low = int(rows.min())
        return array[low : int(rows.max()) + 1][rows - low]  # one block: a chunk is read whole anyway


def _open_part(root: Path, index: int, entry: dict[str, Any]) -> Part:
    import zarr

    path = root / entry["path"]
    if not path.exists():
        raise DatasetError(f"part {entry['id']}: store {path} is missing")
    try:
        group = zarr.open_group(store=str(path), mode="r", zarr_format=3)
    except Exception as error:  # zarr raises several types for unreadable metadata
        raise DatasetError(f"part {entry['id']}: {path} is not a readable Zarr v3 group ({error})") from None
    attrs = group.attrs
    if attrs.get("format") != FORMAT_NAME:
        raise DatasetError(f"part {entry['id']}: {path} has format {attrs.get('format')!r}, expected {FORMAT_NAME!r}")
    if attrs.get("format_version") not in READABLE_VERSIONS:
        raise FormatVersionError(f"part {entry['id']} ({path})", attrs.get("format_version"))
    for key, expected in (("part_id", entry["id"]), ("parent", entry["parent"])):
        if attrs.get(key) != expected:
            raise DatasetError(f"part {entry['id']}: {path} has attribute {key}={attrs.get(key)!r}; the manifest says {expected!r}")
    return Part(index=index, entry=entry, group=group)


class DatasetVersion:
    """The parts of one version of a dataset, in order."""

    def __init__(self, root: Path, manifest: dict[str, Any], version: str) -> None:
        self.root = Path(root)
        self.manifest = manifest
        self.version = version
        ids = [p["id"] for p in manifest["parts"]]
        entries = manifest["parts"][: ids.index(version) + 1]
        self.parts = [_open_part(self.root, i, entry) for i, entry in enumerate(entries)]

    @property
    def name(self) -> str:
        return self.manifest["name"]

    @property
    def versions(self) -> list[str]:
        """Every version of the dataset, oldest first."""
        return [p["id"] for p in self.manifest["parts"]]

    @property
    def checksum(self) -> str:
        """A hash of the version's parts and their content checksums: same name, same bytes."""
        return version_checksum([p.entry for p in self.parts])

    def part(self, part_id: str) -> Part:
        for part in self.parts:
            if part.id == part_id:
                return part
        raise VersionNotFoundError(f"{self.root}: version {self.version} has no part {part_id!r}")

    def counts(self) -> dict[str, int]:
        """Episodes, steps, transitions and safe / unsafe by ground truth (tilt one step ahead),
        before any label override: the dataset card's counts. `labelled_counts()` gives the
        labels training reads (and `dcbf dataset info` shows)."""
        return version_counts([p.entry for p in self.parts])

    def labelled_counts(self) -> dict[str, int]:
        """`counts()` with this version's label overrides applied (the last override of a sample
        wins): safe / unsafe as training reads them."""
        counts = self.counts()
        ov = self.overrides()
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
            tilt = self.parts[int(p)].read("steps/objects")[ov["step"][mine] + 1, ov["object"][mine], 3]
            flips += int(np.sum(ov["label"][mine].astype(int) - (tilt >= threshold).astype(int)))
        return {**counts, "unsafe": counts["unsafe"] + flips, "safe": counts["safe"] - flips}

    def require_states(self, work: str) -> None:
        """Refuse `work` (e.g. "refinement") in one line when a part of this version has no states."""
        for part in self.parts:
            if part.n_steps > 0:
                part.require_states(f"{work} cannot run on {self.name}@{self.version}")

    def overrides(self) -> dict[str, np.ndarray]:
        """Every label override of this version's parts, in part order (a later one wins)."""
        names = ("part", "step", "object", "label")
        chunks = {n: [p.read(f"overrides/{n}") for p in self.parts] for n in names}
        return {n: np.concatenate(chunks[n]) for n in names}

    def __repr__(self) -> str:
        c = self.counts()
        return f"DatasetVersion({self.name!r}, version={self.version!r}, parts={len(self.parts)}, transitions={c['transitions']})"


def dataset_folder(reference: str | Path) -> Path:
    """The folder a dataset reference names: a path as given, or a name from the search path."""
    if is_path(reference):
        return Path(reference).expanduser()
    if not isinstance(reference, str) or not reference or ".." in reference:
        raise DatasetError(f"dataset reference {reference!r}: expected a folder path or a dataset name without '..'")
    folder = find(DATASETS, reference, marker=MANIFEST)
    if folder is None:
        known = sorted(entries(DATASETS, marker=MANIFEST))
        raise DatasetError(
            f"no dataset named {reference!r}: not one of {known} in {describe_search(DATASETS)}; "
            f"write a folder as a path, e.g. './{reference}'"
        )
    return folder


def open_dataset(path: str | Path, version: str | None = None, verify: bool = True) -> DatasetVersion:
    """Open dataset `path` (a folder, or a name: `dataset_folder`) at `version` (a part id such as
    "base" or "r003"; default: the newest).

    Raises DatasetError naming the file when the version's parts are out of order, outside the
    folder, or their files are not the ones committed. `verify=False` skips the content
    checksums (for a worker process re-opening a version its driver verified)."""
    root = dataset_folder(path)
    manifest = read_manifest(root)
    ids = [p["id"] for p in manifest["parts"]]
    if not ids:
        raise DatasetError(f"{root}: the dataset has no complete version yet")
    if version is None:
        version = ids[-1]
    if version not in ids:
        raise VersionNotFoundError(f"{root}: no version {version!r}; versions are {ids}")
    parts = manifest["parts"][: ids.index(version) + 1]
    verify_lineage(root, parts)  # before any path is opened: every part lies inside the folder
    opened = DatasetVersion(root, manifest, version)  # refuses a format this code cannot read
    if verify:
        verify_content(root, parts)
    return opened
