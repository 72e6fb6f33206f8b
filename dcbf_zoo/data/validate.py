"""`dcbf dataset validate`: every check a contributed dataset must pass, one line per problem.

Each problem names where it is (the card, the manifest, or a part and its array or field)
and what was expected. The checks: card fields and their agreement with the manifest;
manifest structure and lineage; per part: the store exists and is its own files (no symbolic
link), its content checksum, format version and attributes, every schema array's presence,
dtype and shape, readability (a corrupted chunk fails to decompress), finiteness, monotonic
episode ends that cover every step, tilt in [0, pi], per-episode object counts, the values
every reader also refuses (`verify.value_problems`: sizes, masses, frictions and push heights,
origins in earlier parts, label overrides pointing at real earlier samples), and the
manifest's counts.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.data.card import card_fields, read_card_fields
from dcbf_zoo.data.format import (
    FORMAT_NAME,
    MANIFEST,
    PARTS_DIR,
    REQUIRED_CARD_FIELDS,
    REQUIRED_PART_ATTRS,
    READABLE_VERSIONS,
    UNRECORDED,
    schema_for,
    DatasetError,
    ManifestError,
)
from dcbf_zoo.data.store import PartArrays, count_part, read_manifest
from dcbf_zoo.sim.config import SceneConfig, SceneConfigError
from dcbf_zoo.data.verify import absent_hint, lineage_problems, link_problems, tree_checksum, value_problems

FLOAT32_MAX = float(np.finfo(np.float32).max)
"""Training cuts windows into float32: a finite float64 beyond this becomes inf there."""
BOUND_M = 1e4
"""Positions, actions and sizes beyond this many metres are no table's."""
METRIC_ARRAYS = ("steps/robot", "steps/action", "steps/objects", "steps/push_height", "episodes/start", "episodes/goal", "episodes/positions", "episodes/radius", "episodes/height")


def validate_dataset(path: str | Path) -> list[str]:
    """All problems found in dataset `path`; an empty list means it is valid."""
    root = Path(path)
    try:
        manifest = read_manifest(root)
    except ManifestError as error:
        return list(error.problems)
    except DatasetError as error:
        return [str(error)]
    problems = _check_manifest(manifest)
    if problems:
        return problems
    sizes: list[tuple[int, int]] = []
    for index, entry in enumerate(manifest["parts"]):
        problems += _check_part(root, index, entry, sizes)
    problems += _check_card(root, manifest)
    return problems


def orphans(path: str | Path) -> list[str]:
    """Part stores on disk that the manifest does not name (left by a writer killed mid-commit)."""
    root = Path(path)
    named = {entry["path"] for entry in read_manifest(root)["parts"]}
    return sorted(f"{PARTS_DIR}/{p.name}" for p in (root / PARTS_DIR).glob("*.zarr") if f"{PARTS_DIR}/{p.name}" not in named)


def _check_manifest(manifest: dict[str, Any]) -> list[str]:
    parts = manifest.get("parts")
    if not isinstance(parts, list) or not parts:
        return [f"{MANIFEST}: 'parts' must be a non-empty list"]
    problems = lineage_problems(parts, where=MANIFEST)
    ids = [entry.get("id") for entry in parts]
    problems += [f"{MANIFEST}: part id {pid!r} appears twice" for pid in sorted({i for i in ids if ids.count(i) > 1}, key=str)]
    return problems


def _check_part(root: Path, index: int, entry: dict[str, Any], sizes: list[tuple[int, int]]) -> list[str]:
    """Every problem of part `index`; appends its (steps, objects) to `sizes` ((0, 0) when its
    arrays cannot be read), which later parts' overrides and origins are checked against."""
    where = f"part {entry['id']}"
    group, problems = _open_store(root, entry, where)
    if group is None:
        sizes.append((0, 0))
        return problems
    attrs = dict(group.attrs)
    schema, attr_problems = _check_attrs(where, attrs, entry)
    problems += attr_problems
    if schema is None:
        sizes.append((0, 0))
        return problems
    arrays, shape_problems = _read_arrays(group, where, schema)
    problems += shape_problems
    if shape_problems:
        sizes.append((0, 0))
        return problems
    symbols = _symbols(arrays, attrs)
    shape_problems = _shape_problems(where, arrays, schema, symbols)
    sizes.append((symbols["S"], symbols["N"]))
    if shape_problems:
        return problems + shape_problems
    problems += _check_origin(where, attrs, symbols)
    problems += _check_values(where, arrays, symbols, index, sizes, unrecorded=UNRECORDED if attrs.get("restorable") is False else ())
    problems += library_problems(where, attrs.get("scene_config") or {}, arrays.get("episodes/model"))
    counts = count_part(PartArrays(arrays))
    if counts != entry["counts"]:
        differ = {k: (entry["counts"].get(k), v) for k, v in counts.items() if entry["counts"].get(k) != v}
        problems.append(f"{where}: manifest counts disagree with the arrays (field: manifest, arrays) {differ}")
    return problems


def _open_store(root: Path, entry: dict[str, Any], where: str) -> tuple[Any, list[str]]:
    """The part's Zarr group (None when it is missing, a link or unreadable) and the problems
    of its files: links, absence, a content checksum the manifest did not commit."""
    import zarr

    path = root / entry["path"]
    links = link_problems(root, entry)
    if links or not path.exists():
        return None, links or [f"{where}: store {entry['path']} is missing"]
    problems = []
    checksum = tree_checksum(path)
    if checksum != entry["checksum"]:
        problems.append(f"{where}: content checksum {checksum} disagrees with the manifest's {entry['checksum']}{absent_hint(path)}")
    try:
        return zarr.open_group(store=str(path), mode="r", zarr_format=3), problems
    except Exception as error:
        return None, problems + [f"{where}: {entry['path']} is not a readable Zarr v3 group ({error})"]


def _check_attrs(where: str, attrs: dict[str, Any], entry: dict[str, Any]) -> tuple[dict | None, list[str]]:
    """The schema of the part's format version (None when this code cannot read it) and the
    problems of its attributes: missing ones, format, and agreement with the manifest."""
    problems = [f"{where}: attribute {key!r} is missing" for key in REQUIRED_PART_ATTRS if key not in attrs]
    if attrs.get("format") != FORMAT_NAME:
        problems.append(f"{where}: attribute format is {attrs.get('format')!r}, expected {FORMAT_NAME!r}")
    version = attrs.get("format_version")
    if version not in READABLE_VERSIONS:
        problems.append(f"{where}: attribute format_version is {version!r}, expected one of {list(READABLE_VERSIONS)}")
        return None, problems
    for key, expected in (("part_id", entry["id"]), ("parent", entry["parent"])):
        if key in attrs and attrs[key] != expected:
            problems.append(f"{where}: attribute {key} is {attrs[key]!r}, the manifest says {expected!r}")
    return schema_for(version), problems


def _symbols(arrays: dict[str, np.ndarray], attrs: dict[str, Any]) -> dict[str, Any]:
    """The sizes the schema's shapes name: S steps, E episodes, N objects, K state size, M overrides."""
    ends = arrays["episodes/ends"]
    return {
        "S": int(ends[-1]) if len(ends) else len(arrays["steps/robot"]),
        "E": len(arrays["episodes/ends"]),
        "N": attrs.get("n_objects"),
        "K": attrs.get("state_size", arrays["steps/sim_state"].shape[1]),
        "M": len(arrays["overrides/label"]),
    }


def _shape_problems(where: str, arrays: dict[str, np.ndarray], schema: dict, symbols: dict[str, Any]) -> list[str]:
    problems = []
    for name, (_, shape) in schema.items():
        expected = tuple(symbols[s] if isinstance(s, str) else s for s in shape)
        if arrays[name].shape != expected:
            rows = f"{arrays[name].shape[0]} rows" if arrays[name].ndim else "a scalar"
            problems.append(f"{where}, array {name}: shape {arrays[name].shape} ({rows}), expected {expected}")
    return problems


def _read_arrays(group, where: str, schema: dict) -> tuple[dict[str, np.ndarray], list[str]]:
    arrays, problems = {}, []
    for name, (dtype, shape) in schema.items():
        try:
            array = group[name]
        except KeyError:
            problems.append(f"{where}, array {name}: missing")
            continue
        if str(array.dtype) != dtype:
            problems.append(f"{where}, array {name}: dtype {array.dtype}, expected {dtype}")
            continue
        if array.ndim != len(shape):
            problems.append(f"{where}, array {name}: {array.ndim} dimensions, expected {len(shape)}")
            continue
        try:
            arrays[name] = array[...]
        except Exception as error:  # a flipped byte fails zstd's checksum or decompression
            problems.append(f"{where}, array {name}: cannot be read ({type(error).__name__}: {error})")
    return arrays, problems


def _check_origin(where: str, attrs: dict[str, Any], symbols: dict) -> list[str]:
    """A part is simulated (restorable, with its scene) or imported (no states, a source and licence)."""
    problems = []
    period = attrs.get("control_period")
    if period is not None and not (isinstance(period, (int, float)) and math.isfinite(period) and 0 < period <= 10):
        problems.append(f"{where}: attribute control_period is {period!r}, expected seconds in (0, 10]")
    if attrs.get("restorable", True):
        if "scene_config" in attrs and not attrs["scene_config"]:
            problems.append(f"{where}: attribute scene_config is empty, expected the scene its states restore (or restorable: false)")
        return problems
    if symbols["K"] != 0:
        problems.append(f"{where}: attribute state_size is {symbols['K']}, expected 0 in a part that is not restorable")
    source = attrs.get("source")
    if not isinstance(source, dict) or not source.get("source") or not source.get("license"):
        problems.append(f"{where}: attribute source is {source!r}, expected the provenance ('source') and licence ('license') of the imported steps")
    if period is None:
        problems.append(f"{where}: attribute control_period is missing, expected the imported steps' period in seconds")
    return problems


def _check_values(
    where: str, arrays: dict[str, np.ndarray], symbols: dict, index: int, sizes: list[tuple[int, int]], unrecorded: tuple[str, ...] = ()
) -> list[str]:
    """`unrecorded`: arrays whose NaN means "not recorded" (an imported part's unseen properties)."""
    problems = []
    for name, value in arrays.items():
        if value.dtype.kind != "f":
            continue
        if name in unrecorded:
            value = value[~np.isnan(value)]
        if not np.all(np.isfinite(value)):
            bad = int(np.sum(~np.isfinite(value)))
            problems.append(f"{where}, array {name}: {bad} non-finite values, expected all finite")
            continue
        limit = BOUND_M if name in METRIC_ARRAYS else FLOAT32_MAX
        huge = np.abs(value) > limit
        if np.any(huge):
            problems.append(
                f"{where}, array {name}: {int(huge.sum())} values beyond {limit:g} in magnitude (largest {float(np.abs(value).max()):g}), "
                + ("expected metres on a table" if name in METRIC_ARRAYS else "expected values that fit float32")
            )
    ends = arrays["episodes/ends"]
    if len(ends) == 0:
        if index == 0:
            problems.append(f"{where}, array episodes/ends: empty, expected at least one episode in the base")
    else:
        if np.any(np.diff(ends) <= 0) or ends[0] <= 0:
            problems.append(f"{where}, array episodes/ends: not strictly increasing from > 0")
        if ends[-1] != symbols["S"]:
            problems.append(f"{where}, array episodes/ends: last end {int(ends[-1])}, expected {symbols['S']} (rows of steps/*)")
    if "episodes/context" in arrays and len(ends):
        lengths = np.diff(np.concatenate([[0], ends]))
        context = arrays["episodes/context"]
        if np.any((context < 0) | (context >= lengths)):
            problems.append(f"{where}, array episodes/context: expected 0 <= context < the episode's length in every episode")
    tilt = arrays["steps/objects"][:, :, 3]
    if tilt.size and (np.nanmin(tilt) < 0 or np.nanmax(tilt) > math.pi):
        problems.append(
            f"{where}, array steps/objects: tilt (field 3) in [{np.nanmin(tilt):.3f}, {np.nanmax(tilt):.3f}] rad, "
            "expected within [0, pi]"
        )
    if np.any(arrays["episodes/n_objects"] != symbols["N"]):
        problems.append(f"{where}, array episodes/n_objects: expected every episode to have {symbols['N']} objects")
    return problems + value_problems(where, arrays, index, sizes, unrecorded)


def _check_card(root: Path, manifest: dict[str, Any]) -> list[str]:
    try:
        fields = read_card_fields(root)
    except DatasetError as error:
        return [str(error)]
    problems = [f"README.md: front matter lacks field {key!r}" for key in REQUIRED_CARD_FIELDS if key not in fields]
    if problems:
        return problems
    ids = [p["id"] for p in manifest["parts"]]
    if fields["version"] not in ids:
        return [f"README.md: version {fields['version']!r} is not in the manifest (versions {ids})"]
    expected = card_fields(manifest, fields["version"])
    for key in ("name", "counts", "object_counts", "format_version", "license", "lineage"):
        if fields[key] != expected[key]:
            problems.append(f"README.md: field {key} is {json.dumps(fields[key])}, the manifest says {json.dumps(expected[key])}")
    return problems


def library_problems(where: str, scene: dict[str, Any], model: np.ndarray | None) -> list[str]:
    """A part whose objects are library models (`scene_config.objects_from`): each `episodes/model`
    names one of its `object_names`, and the library is here to rebuild its scenes from (refining,
    replaying); a missing library is a problem that says so, since no episode can be re-simulated."""
    names = scene.get("object_names") or ()
    problems = []
    if model is not None and len(model) and np.any(model >= 0):
        if not scene.get("objects_from"):
            return [f"{where}, array episodes/model: names library models, but its scene_config has no objects_from"]
        if names and int(model.max()) >= len(names):
            problems.append(f"{where}, array episodes/model: index {int(model.max())}, expected below {len(names)} (its scene_config's object_names)")
    if not scene.get("objects_from"):
        return problems
    try:
        SceneConfig.from_dict(scene).library_objects()
    except SceneConfigError as error:
        problems.append(f"{where}: its objects are models of {', '.join(scene['objects_from'])}, which cannot be read here, so its scenes cannot be rebuilt: {error}")
    return problems
