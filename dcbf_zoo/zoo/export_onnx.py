"""`dcbf export-onnx --barrier NAME --out DIR`: a published barrier as ONNX graphs, checked against torch first.

The folder gets the three graphs of `barriers.onnx_graphs` (encode, score, and the two fused), each
carrying the card's name, the weights' checksum, the config (features, frame), the envelope and the
filter defaults in its metadata (keys `dcbf.*`); `RUNTIME.md`, the filter's step around the graphs for a
runtime outside dcbf_zoo, with the barrier's own numbers (`runtime_guide`); and `export.json`, the list
of every file with its checksum, the barrier's record (name, weights' checksum, config, the card's
filter settings and envelope), an id of this export (also in every graph's metadata) and the check's
result, which a card can point to. `modeling_onnx.read_export` checks a folder against it when loading,
and gives the barrier the card's settings and envelope, so a filter on the folder filters as on the card.

The folder is written whole or not at all: every file is staged in a hidden folder beside `--out`,
synced, and swapped with `--out` in one rename (`write_folder`), so an export killed at any moment
leaves the old folder or the new, never graphs of two barriers. `--out` must be absent, empty, or a
folder an export wrote (its files alone): anything else in it would be replaced, and is refused.

Nothing is written until the graphs answer as torch does: on the stored golden inputs (a checkout's
`tests/golden/`) and on thousands of recorded dataset windows, every graph's B (the fused one, and
encode then score) is compared with the torch barrier's on one thread. The largest |ΔB| is reported;
above the tolerance (1e-5, well below any margin or near-tie the filter acts on) the export refuses.

With `--record` (`record_export`), a checked export is also added to the barrier's card
(`BarrierRecord.exports`: files, checksums and sizes, the check, versions, date; one entry per
folder, replaced when the same folder is exported again). The card is rewritten with its weights'
metadata as one pair (`publish.write_published`), tensors unchanged, so the weights file's checksum
moves on: the entry keeps the checksum the graphs were made from, which their metadata carries.
Only a card one may change is recorded in (`recordable_folder`): one in the user's own zoo, in a
`--cards-dir`, or a barrier folder given by path. The shipped zoo looked up by name is refused,
before anything is exported: an installed wheel's cards are package data, and a checkout's
`cards/` are what the wheel ships, which a user's export folder is not; copying the barrier into
one's own zoo (which comes first) is the way, and a maintainer who means to ship graphs beside a
shipped card names its folder by path.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import shlex
import shutil
import sys
import time
import uuid
from dataclasses import dataclass, field, replace
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo._version import __version__
from dcbf_zoo.barriers.inference import torch_threads
from dcbf_zoo.barriers.modeling_onnx import EXPORT_VERSION, FILES, MANIFEST, META, NATIVE_WEIGHTS, onnxruntime, read_metadata, require_onnx, session
from dcbf_zoo.barriers.onnx_graphs import GRAPHS, OPSET, barrier_graph
from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.files import crash_point, file_sha256, fsync_path
from dcbf_zoo.places import CARDS, DATASETS, SHIPPED, checkout_root, find, is_path, shipped_dir
from dcbf_zoo.runtime.reach import Reach
from dcbf_zoo.runtime.settings import FilterConfig
from dcbf_zoo.zoo.load import load_barrier, resolve, user_cards_dir
from dcbf_zoo.zoo.publish import write_published
from dcbf_zoo.zoo.record import CARD, WEIGHTS
from dcbf_zoo.zoo.runtime_guide import GUIDE, runtime_guide

TOLERANCE = 1e-5
"""Largest |ΔB| between a graph and torch the export accepts."""
GOLDEN = Path("tests") / "golden" / "bottles4-initial.safetensors"
"""Stored inputs (a checkout's): 256 recorded windows and 16 positions around each robot."""
DATASETS_CHECKED = ("mixed-6-sample", "bottles-4")
"""Where recorded windows come from by default: the first of these the dataset search path holds."""
PUSH_HEIGHT = 0.12
"""The zoo scenes' push height (m): the golden inputs' bottles are the paper's, 5 cm by 20 cm."""
FORMAT = "onnx"
"""An exported folder's format, as a card's `exports` entry names it."""
VERSIONS = ("onnx", "onnxruntime", "torch")
"""The packages (distribution names) whose versions an export records, beside dcbf_zoo's."""


class ExportCheckError(ValueError):
    """The graphs do not answer as the torch barrier does: nothing was written."""


class ExportFolderError(ValueError):
    """A `--out` the export may not replace (it holds files no export wrote): nothing was written."""


class ExportRecordError(ValueError):
    """An export that cannot be added to the barrier's card: the card was not changed."""


@dataclass
class ExportReport:
    name: str
    files: list[Path]
    max_abs_delta: dict[str, float]
    """Largest |ΔB| per input source (over every graph)."""
    samples: dict[str, int] = field(default_factory=dict)
    """B values compared per source."""
    folder: Path | None = None
    """Where the files were written (`--out`, as given)."""
    weights_sha256: str = ""
    """The checksum of the weights file the graphs were made from (each graph's `dcbf.weights_sha256`)."""
    tolerance: float = TOLERANCE
    exported: str = ""
    """UTC time of the export, as `export.json` has it."""
    versions: dict[str, str] = field(default_factory=dict)
    """onnx, onnxruntime, torch and dcbf_zoo of the export (`export_versions`)."""

    @property
    def largest(self) -> float:
        return max(self.max_abs_delta.values())


def export_versions() -> dict[str, str]:
    """{"onnx": ..., "onnxruntime": ..., "torch": ..., "dcbf_zoo": ...} as installed here."""
    found = {}
    for name in VERSIONS:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "missing"
    return {**found, "dcbf_zoo": __version__}


def _first_dataset() -> Path | None:
    for name in DATASETS_CHECKED:
        found = find(DATASETS, name)
        if found is not None:
            return found
    return None


def check_inputs(config, dataset: str | Path | None = None, samples: int = 4096, seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """Named input sets (history (B, T, 4), geometry (B, 3), reference (B, 2), robot (B, K, 2), float32).

    `golden`: the stored windows with their 16 positions and the robot itself (geometry the paper's
    bottles, the reference the robot); `<dataset>`: `samples` recorded windows, each with its robot,
    its geometry and its reference, and 16 positions up to 1 cm around the robot."""
    found: dict[str, dict[str, np.ndarray]] = {}
    root = checkout_root()
    if root is not None and (root / GOLDEN).is_file() and config.history == 10:
        from safetensors.numpy import load_file

        stored = load_file(str(root / GOLDEN))
        n = len(stored["robot"])
        found["golden"] = {
            "history": stored["history"],
            "geometry": np.tile(np.array([0.05, 0.2, PUSH_HEIGHT], np.float32), (n, 1)),
            "reference": stored["robot"],
            "robot": np.concatenate([stored["robot"][:, None], stored["candidates"]], axis=1),
        }
    path = Path(dataset) if dataset is not None else _first_dataset()
    if path is not None:
        transitions = build_transitions(open_dataset(path), TransitionConfig(history=config.history))
        rng = np.random.default_rng(seed)
        which = np.sort(rng.choice(len(transitions), size=min(samples, len(transitions)), replace=False))
        w = transitions.windows(which)
        offsets = rng.uniform(-0.01, 0.01, (len(which), 16, 2)).astype(np.float32)
        found[path.name] = {
            "history": w["history"],
            "geometry": w["geometry"],
            "reference": w["reference"],
            "robot": np.concatenate([w["robot"][:, None], w["robot"][:, None] + offsets], axis=1),
        }
    if not found:
        raise ExportCheckError(f"no inputs to check the graphs on: no {GOLDEN} in a checkout and none of the datasets {DATASETS_CHECKED} found; pass --dataset")
    return found


def torch_values(barrier, inputs: dict[str, np.ndarray]) -> np.ndarray:
    """B (B, K) of the torch barrier, on one thread."""
    import torch

    t = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in inputs.items()}
    with torch_threads(1), torch.inference_mode():
        encoding = barrier.encode(t["history"], t["geometry"] if barrier.config.uses_geometry else None, t["reference"] if barrier.config.canonical else None)
        return barrier.score(encoding, t["robot"]).numpy()


def graph_values(models: dict[str, bytes], config, inputs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """B (B, K) of the fused graph and of encode then score, run by onnxruntime on one thread."""
    feeds = {"history": inputs["history"]}
    if config.uses_geometry:
        feeds["geometry"] = inputs["geometry"]
    if config.canonical:
        feeds["reference"] = inputs["reference"]
    fused = session(models["barrier"]).run(None, {**feeds, "robot": inputs["robot"]})[0]
    encoding = session(models["encode"]).run(None, feeds)[0]
    halves = session(models["score"]).run(None, {"encoding": encoding, "robot": inputs["robot"]})[0]
    return {"barrier": fused, "encode+score": halves}


def check_graphs(barrier, models: dict[str, bytes], inputs: dict[str, dict[str, np.ndarray]], tolerance: float = TOLERANCE) -> ExportReport:
    """Compare every graph with torch on every input set; `ExportCheckError` above `tolerance`."""
    deltas, counts = {}, {}
    for source, values in inputs.items():
        want = torch_values(barrier, values)
        got = graph_values(models, barrier.config, values)
        deltas[source] = max(float(np.max(np.abs(b.astype(np.float64) - want))) for b in got.values())
        counts[source] = int(want.size)
    report = ExportReport(getattr(getattr(barrier, "record", None), "name", "barrier"), [], deltas, counts)
    if not report.largest <= tolerance:  # NaN fails too
        worst = max(deltas, key=lambda k: deltas[k] if deltas[k] == deltas[k] else np.inf)
        raise ExportCheckError(
            f"the ONNX graphs differ from torch by |ΔB| = {report.largest:.3g} on the {worst} inputs, above the tolerance {tolerance:g}; nothing written"
        )
    return report


def graph_metadata(record, weights_sha256: str, role: str, export_id: str = "") -> dict[str, str]:
    """What a deployer needs to know of a graph without dcbf_zoo: which barrier, which export, which inputs."""
    config = record.config
    values = {
        "name": record.name,
        "weights_sha256": weights_sha256,
        "export_id": export_id,
        "graph": role,
        "config": json.dumps(config, sort_keys=True),
        "object_features": json.dumps(list(config.get("object_features", ["x", "y", "z", "tilt"]))),
        "frame": config.get("frame", "translate"),
        "history": str(config.get("history", 10)),
        "envelope": json.dumps(record.envelope, sort_keys=True),
        "filter_defaults": json.dumps(record.filter_defaults, sort_keys=True),
        "code_version": __version__,
        "inputs": (
            "history (objects, T, 4) x, y, z, tilt with x, y minus the object's oldest planar position; "
            "geometry (objects, 3) radius, height, push height, m (when the features read it); "
            "reference (objects, 2) the robot now, object-centric (canonical frame); "
            "robot (objects, candidates, 2) robot positions judged, object-centric; encoding (objects, E) from encode"
        ),
        "output": "b (objects, candidates): B >= 0 safe; B_global is the min over objects",
    }
    return {META + k: v for k, v in values.items()}


def export_onnx(
    reference: str | Path,
    out: str | Path,
    cards_dir: str | Path | None = None,
    dataset: str | Path | None = None,
    samples: int = 4096,
    tolerance: float = TOLERANCE,
    lstm: str = "op",
) -> ExportReport:
    """Write the barrier `reference` (a zoo name or folder) as ONNX graphs into `out`, once checked;
    the folder replaced whole (`write_folder`)."""
    onnxruntime()
    onnx = require_onnx()
    out = Path(out)
    check_destination(out)  # before any work: a refused folder is left as it was
    folder = resolve(reference, cards_dir)
    barrier = load_barrier(reference, cards_dir)
    record = barrier.record
    digest = file_sha256(folder / WEIGHTS)
    export_id = uuid.uuid4().hex
    models = {role: barrier_graph(barrier, role, lstm, graph_metadata(record, digest, role, export_id)) for role in GRAPHS}
    report = check_graphs(barrier, {r: m.SerializeToString() for r, m in models.items()}, check_inputs(barrier.config, dataset, samples), tolerance)
    report = replace(report, name=record.name, folder=out, weights_sha256=digest, tolerance=tolerance, versions=export_versions())
    contents = {}
    for role, model in models.items():
        onnx.helper.set_model_props(model, {**{p.key: p.value for p in model.metadata_props}, META + "check_max_abs_delta_b": f"{report.largest:.3g}"})
        contents[FILES[role]] = model.SerializeToString()
    contents[GUIDE] = runtime_guide(barrier).encode()  # the step around the graphs, for a runtime outside dcbf_zoo
    contents[NATIVE_WEIGHTS] = native_weights(folder / WEIGHTS, digest)  # the tensors, for a runtime without ONNX (native/)
    report.exported = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    listed = {name: {"graph": role, "sha256": sha256_of(contents[name])} for role, name in FILES.items()}
    listed[GUIDE] = {"sha256": sha256_of(contents[GUIDE])}
    listed[NATIVE_WEIGHTS] = {"sha256": digest, "weights": True}
    manifest = {
        "format_version": EXPORT_VERSION,
        "name": record.name,
        "weights_sha256": digest,
        "export_id": export_id,
        "config": record.config,
        "filter_defaults": record.filter_defaults,
        "envelope": record.envelope,
        "opset": OPSET,
        "lstm": lstm,
        "files": listed,
        "check": {"max_abs_delta_b": report.max_abs_delta, "values_compared": report.samples, "tolerance": tolerance},
        "exported": report.exported,
        "code_version": __version__,
        "guide": GUIDE,
        "reach": reach_entry(record),
    }
    contents[MANIFEST] = (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode()
    write_folder(out, contents)
    report.files = [out / name for name in contents]
    return report


def reach_entry(record) -> dict[str, float]:
    """The reach rule's numbers for the card's settings (`runtime.reach.Reach`), m: what a runtime
    outside dcbf_zoo (native/) needs to tell the objects it may leave unasked."""
    defaults = FilterConfig.from_card(record.filter_defaults)
    radius = (record.envelope or {}).get("radius")
    reach = Reach.of(defaults.max_step, None if radius is None else radius[1])
    return {"distance": reach.distance, "ee_radius": reach.ee_radius, "object_radius": reach.object_radius}


def native_weights(path: Path, digest: str) -> bytes:
    """The card's weights file as it was checked (`digest`), copied into the export as
    `NATIVE_WEIGHTS`: the tensors and the config in a format a C++ runtime reads without ONNX (a
    safetensors file: an 8-byte header length, a JSON header, raw little-endian float32)."""
    data = path.read_bytes()
    if sha256_of(data) != digest:
        raise ExportCheckError(f"{path}: changed while it was exported (checksum {sha256_of(data)}, {digest} before); export again")
    return data


def sha256_of(data: bytes) -> str:
    """"sha256:<hex>" of bytes, as `files.file_sha256` gives a file's."""
    return "sha256:" + hashlib.sha256(data).hexdigest()


# -- the folder, replaced whole ---------------------------------------------------------

WRITTEN = (*FILES.values(), GUIDE, NATIVE_WEIGHTS, MANIFEST)
"""The files an export writes: all that a folder it replaces may hold."""
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _staging_names(out: Path) -> list[Path]:
    """Hidden folders beside `out` that an export of `out` staged (`write_folder`)."""
    prefix = f".{out.name}."
    return sorted(p for p in out.parent.iterdir() if p.name.startswith(prefix) and p.name.endswith(".staging")) if out.parent.is_dir() else []


def check_destination(out: Path) -> None:
    """`ExportFolderError` unless `out` may be replaced: absent, empty, or holding an export's files alone."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise ExportFolderError(f"--out {out}: {'a link' if out.is_symlink() else 'not a folder'}; expected a folder, or a name for a new one")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in WRITTEN and not p.name.endswith(".tmp"))
        if foreign:
            raise ExportFolderError(
                f"--out {out} holds {foreign[:5]}, which no export wrote; expected an empty folder or one `dcbf export-onnx` wrote (it is replaced whole)"
            )


def write_folder(out: Path, contents: dict[str, bytes]) -> None:
    """`out` holding exactly `contents` ({file name: bytes}), or, if killed, as it was: every file is
    written and synced into a hidden folder beside it, which is then swapped with `out` in one
    rename (`_swap`), and the old folder removed. A staged folder a killed export left is removed first."""
    out = Path(os.path.abspath(out))  # "." has no name to stage beside
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in _staging_names(out):
        shutil.rmtree(stale, ignore_errors=True)
    stage = out.parent / f".{out.name}.{uuid.uuid4().hex}.staging"
    stage.mkdir()
    try:
        for name, data in contents.items():
            with open(stage / name, "wb") as handle:
                handle.write(data)
                handle.flush()
                os.fsync(handle.fileno())
            crash_point("onnx-graph-staged")
        fsync_path(stage)
        crash_point("onnx-export-staged")
        _swap(stage, out)  # the stage now holds the old folder, or nothing
        fsync_path(out.parent)
        crash_point("onnx-export-swapped")
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _swap(new: Path, out: Path) -> None:
    """Put the folder `new` at `out` and whatever was at `out` at `new`, in one step where the system
    can (Linux's `renameat2(RENAME_EXCHANGE)`); elsewhere in three renames, between the first two of
    which `out` is briefly absent (the old folder is then beside it, staged)."""
    if not out.exists():
        os.rename(new, out)
    elif not _exchange(new, out):
        aside = out.parent / f".{out.name}.{uuid.uuid4().hex}.staging"
        os.rename(out, aside)
        os.rename(new, out)
        os.rename(aside, new)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically; False where the system or the file system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if renameat2 is None:
        return False
    renameat2.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


# -- recording an export in the card ----------------------------------------------------


def recordable_folder(reference: str | Path, cards_dir: str | Path | None = None) -> Path:
    """The barrier folder whose card `record_export` may rewrite, or `ExportRecordError` saying how
    to make one: the shipped zoo named by a zoo name is refused (see the module docstring), so are
    an installed wheel's cards however named, and a folder this process cannot write."""
    folder = resolve(reference, cards_dir)
    shipped = not is_path(reference) and folder.resolve().parent == shipped_dir(CARDS).resolve()
    installed = folder.resolve().is_relative_to(SHIPPED.resolve())
    writable = all(os.access(p, os.W_OK) for p in (folder, folder / CARD, folder / WEIGHTS) if p.exists())
    if shipped or installed or not writable:
        why = "is in the zoo shipped with dcbf_zoo" if shipped or installed else "cannot be written here"
        mine = user_cards_dir()
        copy = f"mkdir -p {shlex.quote(str(mine))} && cp -r {shlex.quote(str(folder))} {shlex.quote(str(mine))}/"
        raise ExportRecordError(
            f"cannot record the export in the card of {str(reference)!r}: {folder} {why}; "
            f"copy it into your own zoo first (it comes before the shipped one), `{copy}`, then export it again"
        )
    return folder


def export_entry(report: ExportReport, card_folder: Path) -> dict[str, Any]:
    """The card's `exports` entry of a checked export: its folder relative to the card's when inside
    it (graphs that travel with the card), else as given; each file's checksum and size."""
    out = Path(report.folder)
    inside = out.resolve().is_relative_to(card_folder.resolve())
    return {
        "format": FORMAT,
        "folder": out.resolve().relative_to(card_folder.resolve()).as_posix() if inside else str(out),
        "opset": OPSET,
        "weights_sha256": report.weights_sha256,
        "files": {p.name: {"sha256": file_sha256(p), "bytes": p.stat().st_size} for p in report.files},
        "check": {"max_abs_delta_b": report.largest, "values_compared": sum(report.samples.values()), "tolerance": report.tolerance},
        "versions": dict(report.versions),
        "exported": report.exported,
    }


def record_export(reference: str | Path, report: ExportReport, cards_dir: str | Path | None = None) -> Path:
    """Add a checked export to the card of `reference` (a zoo name or folder), replacing the entry of
    the same folder; the card and the weights' metadata are rewritten as one pair, atomically
    (`publish.write_published`). Returns the barrier's folder. `ExportRecordError`, the card
    unchanged, when the card may not be changed (`recordable_folder`) or its weights are not
    those the graphs were made from (export again)."""
    folder = recordable_folder(reference, cards_dir)
    if not report.weights_sha256 or not report.folder:
        raise ExportRecordError(f"the export of {report.name!r} names no weights or folder; expected the report `export_onnx` returned")
    digest = file_sha256(folder / WEIGHTS)
    if digest != report.weights_sha256:
        raise ExportRecordError(
            f"cannot record the export in {folder / CARD}: the graphs were made from weights {report.weights_sha256}, "
            f"the card's are now {digest}; export it again"
        )
    barrier = load_barrier(folder)  # by path: the folder just checked, whatever the search path says now
    entry = export_entry(report, folder)
    exports = list(barrier.record.exports)
    same = [i for i, e in enumerate(exports) if Path(e["folder"]) == Path(entry["folder"])]
    if same:
        exports[same[0]] = entry  # in its place: the card's order is the order of first export
        exports = [e for i, e in enumerate(exports) if i not in same[1:]]
    else:
        exports.append(entry)
    return write_published(barrier, replace(barrier.record, exports=exports), folder)


def exported_metadata(path: str | Path) -> dict[str, Any]:
    """An exported graph's `dcbf.*` metadata, JSON values decoded."""
    meta = read_metadata(path)
    for key in ("config", "object_features", "envelope", "filter_defaults"):
        if key in meta:
            meta[key] = json.loads(meta[key])
    return meta
