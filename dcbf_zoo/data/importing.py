"""`dcbf dataset import`: a steps table from outside our simulator becomes a dataset, or a delta.

Other MuJoCo scenes, other simulators and real robots with motion capture record what a barrier
needs (robot positions, actions, object states and sizes) but no state of our scene. Such steps
are imported as parts that are not *restorable* (`dcbf_zoo.data.format`): labels come from tilt
as in every part (unsafe iff the object's tilt one step later is at least 15 deg), or from the
table's own `labels` column, kept as overrides of that part; hold labels, refinement and replays
need re-simulation from saved states and refuse such parts, saying why.

The whole table is checked before anything is written (`steps.read_steps`: the first bad row
is named with its column). A part holds one object count, so a table whose episodes have
several becomes one part per count, in the order they first appear; each part commits as every
part does (`store.transaction`), and an import run again writes nothing. Refused before anything
is written: an output folder inside another dataset's folder, a new dataset's name that is not a
plain name (`format.DATASET_NAME`), and an `append` under another licence than the dataset's (a
dataset has one licence, its card's).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.data.format import MANIFEST, DatasetError, check_dataset_name
from dcbf_zoo.data.steps import StepsTable, parse_steps, read_steps
from dcbf_zoo.data.store import DEFAULT_INFO, PartArrays, transaction

HOLD_LABELS_NOTE = (
    "hold labels not computed: they re-simulate from each step's saved state, which imported steps lack; "
    "labels are by tilt one step ahead (or the table's own labels column)"
)


def import_steps(
    src: str | Path,
    out: str | Path,
    *,
    license: str,
    source: str,
    name: str | None = None,
    append: bool = False,
    command: str | None = None,
    table: StepsTable | None = None,
) -> list[dict[str, Any]]:
    """Import the steps table at `src` into dataset `out`: its base (a new dataset) or, with
    `append`, new deltas of an existing one. `license` and `source` (where the steps came from)
    are recorded in each part and the card. Returns the manifest entries written (an entry with
    `already_committed` where this very import was committed before). `table`: `src` already read."""
    if not (isinstance(license, str) and license.strip()):
        raise DatasetError("license: expected the licence of the imported steps, e.g. cc-by-4.0")
    if not (isinstance(source, str) and source.strip()):
        raise DatasetError("source: expected a few words on where the steps came from (simulator, robot, lab, paper)")
    root = Path(out)
    _refuse_inside_another_dataset(root)
    exists = (root / MANIFEST).exists()
    if not exists:
        _check_new_name(name, root)
    if append and not exists:
        raise DatasetError(f"{root}: --append adds deltas to an existing dataset, and there is none here; drop --append to make one")
    if not append and exists:
        raise DatasetError(f"{root}: a dataset is already here; pass --append to add the steps as deltas, or choose another --out")
    table = table if table is not None else read_steps(src)  # every row checked before the lock is taken
    # the overrides' part index is set where each part lands, at its commit
    parts = parse_steps(table, first_part=0)
    return [_commit_one(root, name, exists, part, src, license.strip(), source.strip(), table.control_period, command) for part in parts]


def _refuse_inside_another_dataset(root: Path) -> None:
    """A dataset folder holds its own parts only: a new one inside it (under `parts/`, say) would
    be files its manifest does not name, or take the place of one of its parts."""
    for folder in root.resolve().parents:
        if (folder / MANIFEST).is_file():
            raise DatasetError(f"{root} lies inside the dataset {folder} (its {MANIFEST} is there); choose an output folder outside it")


def _check_new_name(name: str | None, root: Path) -> None:
    """The name of a dataset this import begins: `name`, or the folder's, if a plain dataset name."""
    try:
        check_dataset_name(name if name is not None else root.name)
    except DatasetError as error:
        hint = "" if name is not None else f" (the folder's name {root.name!r} is used when no name is given: pass one)"
        raise DatasetError(f"{error}{hint}") from None


def _refuse_another_licence(root: Path, manifest: dict[str, Any], license: str) -> None:
    """A dataset has one licence (its card's `license`); steps under another would be published under it."""
    theirs = manifest.get("info", {}).get("license", DEFAULT_INFO["license"])
    if license != theirs:
        raise DatasetError(
            f"{root}: the steps' licence {license} differs from the dataset's licence {theirs}; a dataset has one licence: "
            f"import them into a dataset of their own, or pass --license {theirs} if their terms allow it"
        )


def _commit_one(
    root: Path, name: str | None, existed: bool, part: PartArrays, src, license: str, source: str, period: float, command: str | None
) -> dict[str, Any]:
    """Commit one part of the table (its own run: the same steps imported again write nothing).
    `existed`: whether the dataset was there before this import."""
    with transaction(root, f"import-{content_hash(part)}", name=name) as tx:
        if existed:
            _refuse_another_dataset(root, tx.manifest, name, license)
        if tx.committed:
            return tx.committed
        part.arrays["overrides/part"][:] = tx.part_index  # the table's labels override this part's own samples
        provenance = {"source": source, "license": license, "file": Path(src).name}
        return tx.commit(
            part,
            kind="base" if tx.begins_dataset else "import",
            producer={"type": "import", "name": f"imported: {source}", "source": provenance},
            config=None,
            command=command,
            info={"license": license} if tx.begins_dataset else None,
            imported={"control_period": period, "source": provenance},
        )


def _refuse_another_dataset(root: Path, manifest: dict[str, Any], name: str | None, license: str) -> None:
    """Steps appended to a dataset join it under its name and its licence."""
    if name and name != manifest["name"]:
        raise DatasetError(f"{root}: the dataset is named {manifest['name']!r}, not {name!r}; drop --name to append to it")
    _refuse_another_licence(root, manifest, license)


def content_hash(part: PartArrays) -> str:
    """A hash of a part's arrays: the same steps imported again are the same run (wherever in
    the manifest its part lands: the overrides' part index is left out)."""
    digest = hashlib.sha256()
    for key in sorted(set(part.arrays) - {"overrides/part"}):
        value = np.ascontiguousarray(part.arrays[key])
        digest.update(f"{key}:{value.dtype}:{value.shape}\n".encode())
        digest.update(value.tobytes())
    return digest.hexdigest()[:16]
