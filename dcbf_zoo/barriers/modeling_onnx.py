"""A barrier run by onnxruntime: the exported graphs of a barrier (`onnx_graphs`), as a kind of its own.

Two ways in:

- `OnnxBarrier`, the kind `dcbf-onnx`: the `encode` / `score` halves of `barriers.inference.Barrier`
  run on an exported folder's graphs (`dcbf export-onnx --barrier NAME`), so anything that asks a barrier (the
  filter, the value map) can ask it; it takes and returns torch tensors like the torch kinds.
- `FusedSession`: the fused `barrier` graph, one call for every (object, candidate) pair asked,
  into buffers allocated once and reused (IO binding), on one thread, sequential (`fused_session`):
  for a caller of its own. `Deployment.backend = "onnxruntime"` runs these graphs through
  `barriers.scoring.StepScorer` (the fused graph for a step's first moves, then `score`).

A folder is trusted only as far as its `export.json` vouches for it (`read_export`): every file it
lists has the checksum it lists (a zeroed or missing one is refused), no file is a link, the three
graphs carry the export's own record (the barrier's name and weights checksum, the export's id, the
graph's role) and the inputs of their role, use the standard ONNX operators alone, and hold all their
data inside themselves (external data is refused outright: an export never writes any). The sessions
are made from the bytes that were checked. `export.json` also carries the card's filter settings and
envelope (checked against the fused graph's metadata), which become the barrier's `record`, so that
`SafetyFilter(load_onnx_barrier(folder))` filters as `SafetyFilter(load_barrier(name))` does.
Anything wrong is one `OnnxFolderError` line naming the file and what was expected.

onnxruntime is an optional extra (`pip install "dcbf_zoo[onnx]"`); without it, asking for it is one
line (`OnnxUnavailable`). It loads when first used, not with this module.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.barriers._registry import register_barrier
from dcbf_zoo.barriers.features import LEGACY, ObjectInputs, check_features
from dcbf_zoo.barriers.frames import check_frame
from dcbf_zoo.barriers.onnx_graphs import barrier_graph, encoding_width
from dcbf_zoo.configs import from_known_fields

ONNX_TYPE = "dcbf-onnx"
INSTALL_HINT = 'pip install "dcbf_zoo[onnx]"'
FILES = {"encode": "encode.onnx", "score": "score.onnx", "barrier": "barrier.onnx"}
"""The graphs of an exported folder (`onnx_graphs.GRAPHS`), by role."""
META = "dcbf."
"""Prefix of the keys the export writes into each graph's metadata_props."""


NATIVE_WEIGHTS = "weights.safetensors"
"""The barrier's tensors as its card holds them (the card's model.safetensors, byte for byte): what the
C++ runtime (`native/`) reads. Listed in export.json with `weights_sha256` as its checksum; an export
made before it was written lists none, and loads as before for the ONNX graphs."""
MANIFEST = "export.json"
"""The list of an exported folder's files with their checksums, and the barrier's record."""
EXPORT_VERSION = 2
"""`export.json`'s `format_version`: 2 carries the card's settings and envelope and an export id."""
DOMAINS = ("", "ai.onnx")
"""Operator domains an exported graph may use: the standard operators, nothing custom."""
MAX_BYTES = 64 << 20
"""Largest file of an exported folder read (the graphs are a few hundred kB)."""
_SHA256 = re.compile(r"sha256:[0-9a-f]{64}")


class OnnxFolderError(ValueError):
    """An exported folder whose files cannot be trusted or read: nothing was loaded."""


class OnnxUnavailable(ImportError):
    """onnxruntime (or onnx, to build graphs) is not installed."""


def onnxruntime():
    """The onnxruntime module, or `OnnxUnavailable` saying how to install it, in one line."""
    try:
        import onnxruntime as ort
    except ImportError:
        raise OnnxUnavailable(f"the onnxruntime backend needs onnxruntime, which is not installed: {INSTALL_HINT}") from None
    return ort


def require_onnx():
    try:
        import onnx
    except ImportError:
        raise OnnxUnavailable(f"writing ONNX graphs needs the onnx package, which is not installed: {INSTALL_HINT}") from None
    return onnx


def session(model: bytes | str | Path, threads: int = 1):
    """An onnxruntime session for one serialized graph (or its file): `threads` intra-op threads, no
    inter-op pool, sequential execution, every graph optimisation. At the filter's sizes a thread
    pool costs more in wake-ups than it gains, and on a busy core it stalls."""
    ort = onnxruntime()
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")  # never spin a core it does not use
    options.log_severity_level = 3
    source = str(model) if isinstance(model, Path) else model
    return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])


class FusedSession:
    """B (M, C) of C object-centric robot positions against M histories, in one onnxruntime call.

    The caller fills the views `inputs(m, c)` returns (history (m, T, 4), geometry (m, 3) when the
    barrier reads it, reference (m, 2) in the canonical frame, robot (m, c, 2)) and calls `run`; the
    buffers grow when a step needs more rows and are reused otherwise, so a step allocates nothing."""

    def __init__(self, model: bytes | str | Path, history: int, geometry: bool, reference: bool, threads: int = 1) -> None:
        self.session = session(model, threads)
        self.history = history
        self._names = ["history"] + (["geometry"] if geometry else []) + (["reference"] if reference else []) + ["robot"]
        self._width = {"history": (history, 4), "geometry": (3,), "reference": (2,)}
        self._rows = self._cells = 0
        self._binding = self.session.io_binding()
        self._bound: tuple[int, int] | None = None

    def _grow(self, m: int, c: int) -> None:
        rows, cells = max(m, 2 * self._rows), max(m * c, 2 * self._cells)
        if rows > self._rows:
            self._rows = rows
            self._buffers = {n: np.zeros((rows, *w), np.float32) for n, w in self._width.items() if n in self._names}
        if cells > self._cells:
            self._cells = cells
            self._robot, self._out = np.zeros(cells * 2, np.float32), np.zeros(cells, np.float32)
        self._bound = None

    def inputs(self, m: int, c: int) -> dict[str, np.ndarray]:
        """Views to fill for a call of m objects and c candidates (contiguous, float32)."""
        if m > self._rows or m * c > self._cells:
            self._grow(m, c)
        views = {n: b[:m] for n, b in self._buffers.items()}
        views["robot"] = self._robot[: m * c * 2].reshape(m, c, 2)
        self._views = views
        return views

    def run(self) -> np.ndarray:
        """B (m, c) of the inputs last filled; a view of the output buffer, valid until the next call."""
        views = self._views
        m, c = views["robot"].shape[:2]
        out = self._out[: m * c].reshape(m, c)
        if self._bound != (m, c):  # binding is by address and shape: only a new shape is bound again
            for name in self._names:
                view = views[name]
                self._binding.bind_input(name, "cpu", 0, np.float32, list(view.shape), view.ctypes.data)
            self._binding.bind_output("b", "cpu", 0, np.float32, [m, c], out.ctypes.data)
            if len(self.session.get_outputs()) > 1:  # the encoding, which this one-call use has no need of
                self._binding.bind_output("encoding", "cpu")
            self._bound = (m, c)
        self.session.run_with_iobinding(self._binding)
        return out


def fused_session(barrier, threads: int = 1) -> FusedSession:
    """The fused graph of any barrier that has one: an `OnnxBarrier`'s exported file, or a torch
    `DenseContactBarrier` written out in memory (`onnx_graphs.barrier_graph`)."""
    config = barrier.config
    if isinstance(barrier, OnnxBarrier):
        model: Any = barrier.graphs["barrier"]  # the bytes its loader checked
    elif hasattr(barrier, "history_encoder"):
        onnxruntime()  # the backend's own message first, before onnx's
        require_onnx()
        model = barrier_graph(barrier, "barrier").SerializeToString()
    else:
        raise ValueError(f"barrier kind {config.type!r} has no ONNX graph; the onnxruntime backend runs dcbf-lstm and dcbf-onnx barriers")
    return FusedSession(model, config.history, config.uses_geometry, getattr(config, "frame", "translate") == "canonical", threads)


@dataclass(frozen=True)
class OnnxBarrierConfig(ObjectInputs):
    """An exported barrier: where its graphs are, and what they read (from their metadata)."""

    folder: str = ""
    """The folder `dcbf export-onnx --barrier NAME` wrote (FILES)."""
    history: int = 10
    object_features: tuple[str, ...] = LEGACY
    frame: str = "translate"
    lstm_hidden: int = 64
    type: str = ONNX_TYPE

    def __post_init__(self) -> None:
        object.__setattr__(self, "object_features", tuple(self.object_features))
        if self.type != ONNX_TYPE:
            raise ValueError(f"OnnxBarrierConfig.type={self.type!r}: expected {ONNX_TYPE!r}")
        if not (isinstance(self.history, int) and self.history >= 1):
            raise ValueError(f"OnnxBarrierConfig.history={self.history!r}: expected an integer >= 1")
        check_features(self.object_features)
        check_frame(self.frame)

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> OnnxBarrierConfig:
        return from_known_fields(cls, values, ValueError)


def read_metadata(path: str | Path) -> dict[str, str]:
    """The `dcbf.` entries of an exported graph's metadata, without the prefix."""
    onnx = require_onnx()
    model = onnx.load(str(path), load_external_data=False)
    return _metadata(model)


def _metadata(model) -> dict[str, str]:
    return {p.key.removeprefix(META): p.value for p in model.metadata_props if p.key.startswith(META)}


# -- what an exported folder is trusted for ----------------------------------------------


@dataclass(frozen=True)
class ExportRecord:
    """What an exported folder's `export.json` says of its barrier: the part of its card a filter reads
    (`SafetyFilter` takes a barrier's `record.filter_defaults` and `record.envelope`)."""

    name: str
    weights_sha256: str
    """The checksum of the weights file the graphs were made from."""
    export_id: str
    """Written into every graph of one export: graphs of two exports do not mix."""
    config: dict[str, Any] = field(default_factory=dict)
    filter_defaults: dict[str, Any] = field(default_factory=dict)
    envelope: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CheckedExport:
    """An exported folder that `read_export` checked: its record, its config, and the bytes of its
    graphs as they were checked (the sessions are made from these, not from the files again)."""

    record: ExportRecord
    config: OnnxBarrierConfig
    graphs: dict[str, bytes]
    metadata: dict[str, str]
    """The fused graph's `dcbf.` metadata."""


def read_export(folder: str | Path) -> CheckedExport:
    """Check an exported folder against its `export.json` (the module docstring's list), or
    `OnnxFolderError` naming the first file that is not as the export wrote it."""
    folder = Path(folder)
    if not folder.is_dir():
        raise OnnxFolderError(f"{folder}: not a folder; expected a folder written by `dcbf export-onnx --barrier NAME`")
    values = _manifest(folder)
    config = _config(folder, values)
    data = _checked_files(folder, values)
    models = {role: _graph(folder / FILES[role], data[FILES[role]], role, values, config) for role in FILES}
    record = ExportRecord(**{k: values[k] for k in ("name", "weights_sha256", "export_id", "config", "filter_defaults", "envelope")})
    return CheckedExport(record, config, {role: data[FILES[role]] for role in FILES}, _metadata(models["barrier"]))


_MANIFEST_KEYS = {"name": str, "weights_sha256": str, "export_id": str, "files": dict, "config": dict, "filter_defaults": dict, "envelope": dict}


def _manifest(folder: Path) -> dict[str, Any]:
    path = folder / MANIFEST
    try:
        values = json.loads(_read_plain(path))
    except (ValueError, UnicodeDecodeError):
        raise OnnxFolderError(f"{path}: not valid JSON; expected the file list `dcbf export-onnx --barrier NAME` writes") from None
    if not isinstance(values, dict):
        raise OnnxFolderError(f"{path}: a JSON {type(values).__name__}; expected the object `dcbf export-onnx --barrier NAME` writes")
    version = values.get("format_version")
    if version != EXPORT_VERSION:
        raise OnnxFolderError(
            f"{path}: format_version {version!r}; expected {EXPORT_VERSION} (an older export carries no checked settings): export the barrier again"
        )
    for key, kind in _MANIFEST_KEYS.items():
        if not isinstance(values.get(key), kind):
            raise OnnxFolderError(f"{path}: {key} is {values.get(key)!r}; expected a {kind.__name__}, as the export writes it")
    return values


def _config(folder: Path, values: dict[str, Any]) -> OnnxBarrierConfig:
    config = values["config"]
    try:
        return OnnxBarrierConfig(
            folder=str(folder),
            history=config.get("history", 10),
            object_features=tuple(config.get("object_features", LEGACY)),
            frame=config.get("frame", "translate"),
            lstm_hidden=config.get("lstm_hidden", 64),
        )
    except (TypeError, ValueError) as error:
        raise OnnxFolderError(f"{folder / MANIFEST}: config {_first_line(error)}") from None


def _read_plain(path: Path) -> bytes:
    """The bytes of a plain file (not a link), read once, so that the bytes checked are the bytes used."""
    try:
        info = os.lstat(path)
    except FileNotFoundError:
        raise OnnxFolderError(f"{path}: missing; expected the file `dcbf export-onnx --barrier NAME` writes there") from None
    if stat.S_ISLNK(info.st_mode):
        raise OnnxFolderError(f"{path}: a symbolic link; expected a plain file inside the exported folder")
    if not stat.S_ISREG(info.st_mode) or info.st_size > MAX_BYTES:
        raise OnnxFolderError(f"{path}: not a plain file of at most {MAX_BYTES >> 20} MiB; expected the file `dcbf export-onnx --barrier NAME` writes")
    try:
        with os.fdopen(os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)), "rb") as handle:
            return handle.read(MAX_BYTES + 1)[:MAX_BYTES]
    except OSError as error:  # replaced by a link since, or unreadable
        raise OnnxFolderError(f"{path}: cannot be read ({error.strerror}); expected a plain file inside the exported folder") from None


def _checked_files(folder: Path, values: dict[str, Any]) -> dict[str, bytes]:
    """Every file export.json lists, read once and checked against its checksum, by name; every graph
    must be listed, under its role."""
    path, files = folder / MANIFEST, values["files"]
    for role, name in FILES.items():
        entry = files.get(name)
        if not isinstance(entry, dict) or entry.get("graph") != role:
            raise OnnxFolderError(f"{path}: lists {name} as {entry!r}; expected the {role} graph and its checksum")
    read = {}
    for name, entry in sorted(files.items()):
        if name in ("", ".", "..", MANIFEST) or "/" in name or "\\" in name or not isinstance(entry, dict):
            raise OnnxFolderError(f"{path}: lists {name!r}: {entry!r}; expected names of files inside the folder, each with its checksum")
        listed = entry.get("sha256")
        if not (isinstance(listed, str) and _SHA256.fullmatch(listed)) or set(listed[7:]) == {"0"}:
            raise OnnxFolderError(f"{path}: the checksum of {name} is {listed!r}; expected 'sha256:' and the file's 64 hex digits")
        data = _read_plain(folder / name)
        digest = "sha256:" + hashlib.sha256(data).hexdigest()
        if digest != listed:
            raise OnnxFolderError(f"{folder / name}: checksum {digest}, {MANIFEST} lists {listed}; expected the file the export wrote (export again)")
        read[name] = data
    weights = files.get(NATIVE_WEIGHTS)
    if weights is not None and weights.get("sha256") != values["weights_sha256"]:
        raise OnnxFolderError(
            f"{path}: lists {NATIVE_WEIGHTS} with checksum {weights.get('sha256')!r}; expected weights_sha256 {values['weights_sha256']!r}, "
            "the weights the graphs were made from (export again)"
        )
    return read


def _graph(path: Path, data: bytes, role: str, values: dict[str, Any], config: OnnxBarrierConfig):
    """The parsed graph of `role`, checked to be the export's own (`read_export`)."""
    onnx = require_onnx()
    try:
        model = onnx.load_from_string(data)
    except Exception as error:  # protobuf's DecodeError, or whatever else bad bytes raise in it
        raise OnnxFolderError(f"{path}: not a readable ONNX graph ({_first_line(error)}); expected the {role} graph the export wrote") from None
    if not model.HasField("graph") or not len(model.graph.node):
        raise OnnxFolderError(f"{path}: not a readable ONNX graph (no nodes); expected the {role} graph the export wrote")
    _check_record(path, _metadata(model), role, values)
    _check_operators(path, model)
    _check_data_inside(path, model)
    _check_interface(path, model, role, config)
    try:
        onnx.checker.check_model(model)
    except Exception as error:  # onnx's ValidationError, and what its C++ checker raises
        raise OnnxFolderError(f"{path}: not a valid ONNX graph ({_first_line(error)}); expected the {role} graph the export wrote") from None
    return model


def _check_record(path: Path, meta: dict[str, str], role: str, values: dict[str, Any]) -> None:
    """The graph carries the export's record: one barrier, one export, this role, the same settings."""
    want = {"name": values["name"], "weights_sha256": values["weights_sha256"], "export_id": values["export_id"], "graph": role}
    for key, value in want.items():
        if meta.get(key) != value:
            raise OnnxFolderError(
                f"{path}: its {META}{key} is {meta.get(key)!r}, {MANIFEST} has {value!r}; expected the {role} graph of this export of {values['name']}"
            )
    for key in ("config", "filter_defaults", "envelope"):
        try:
            same = json.loads(meta.get(key, "null")) == values[key]
        except ValueError:
            same = False
        if not same:
            raise OnnxFolderError(f"{path}: its {META}{key} differs from {MANIFEST}'s {key}; expected the settings of one barrier in both")


def _subgraphs(graph):
    """The graph and every graph inside its nodes' attributes (If, Loop, Scan bodies)."""
    yield graph
    for node in graph.node:
        for attribute in node.attribute:
            inner = [attribute.g] if attribute.HasField("g") else []
            for g in [*inner, *attribute.graphs]:
                yield from _subgraphs(g)


def _check_operators(path: Path, model) -> None:
    imported = sorted({o.domain for o in model.opset_import} - set(DOMAINS))
    if imported or len(model.functions):
        what = f"imports the operator domain {imported[0]!r}" if imported else f"defines its own function {model.functions[0].name!r}"
        raise OnnxFolderError(f"{path}: {what}; expected the standard ONNX operators (domain '') alone, as the export writes")
    for graph in _subgraphs(model.graph):
        for node in graph.node:
            if node.domain not in DOMAINS:
                raise OnnxFolderError(
                    f"{path}: node {node.name or node.op_type!r} is of domain {node.domain!r}; expected the standard ONNX operators (domain '') alone"
                )


def _tensors(graph):
    for g in _subgraphs(graph):
        yield from g.initializer
        for sparse in g.sparse_initializer:
            yield from (sparse.values, sparse.indices)
        for node in g.node:
            for attribute in node.attribute:
                if attribute.HasField("t"):
                    yield attribute.t
                yield from attribute.tensors
                for sparse in [*([attribute.sparse_tensor] if attribute.HasField("sparse_tensor") else []), *attribute.sparse_tensors]:
                    yield from (sparse.values, sparse.indices)


def _check_data_inside(path: Path, model) -> None:
    """No tensor names a file: an export keeps every weight inside its graph, and a file named could be
    any on the machine (`../../etc/passwd`)."""
    onnx = require_onnx()
    for tensor in _tensors(model.graph):
        if tensor.data_location == onnx.TensorProto.EXTERNAL or len(tensor.external_data):
            where = {e.key: e.value for e in tensor.external_data}.get("location", "?")
            raise OnnxFolderError(f"{path}: tensor {tensor.name!r} keeps its values in external data ({where!r}); expected every value inside the graph")


def graph_interface(role: str, config) -> tuple[list[str], list[str]]:
    """The (inputs, outputs) of a graph of `role` for a barrier of `config` (`onnx_graphs`)."""
    feeds = ["history"] + (["geometry"] if config.uses_geometry else []) + (["reference"] if config.canonical else [])
    return {"encode": (feeds, ["encoding"]), "score": (["encoding", "robot"], ["b"]), "barrier": ([*feeds, "robot"], ["b", "encoding"])}[role]


def _check_interface(path: Path, model, role: str, config: OnnxBarrierConfig) -> None:
    onnx = require_onnx()
    constants = {t.name for t in model.graph.initializer}
    inputs = [v for v in model.graph.input if v.name not in constants]
    want_in, want_out = graph_interface(role, config)
    got_in, got_out = [v.name for v in inputs], [v.name for v in model.graph.output]
    if (got_in, got_out) != (want_in, want_out):
        raise OnnxFolderError(f"{path}: takes {got_in} and gives {got_out}; expected the {role} graph of this barrier, {want_in} to {want_out}")
    odd = [v.name for v in [*inputs, *model.graph.output] if v.type.tensor_type.elem_type != onnx.TensorProto.FLOAT]
    if odd:
        raise OnnxFolderError(f"{path}: {odd} are not float32 tensors; expected float32 in and out")


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return (text[0] if text else type(error).__name__)[:300]


def _session(path: Path, data: bytes, threads: int = 1):
    """`session` of checked bytes; what onnxruntime refuses is one line naming the file."""
    try:
        return session(data, threads)
    except OnnxUnavailable:
        raise
    except Exception as error:  # onnxruntime's own types (Fail, InvalidGraph, ...)
        raise OnnxFolderError(f"{path}: onnxruntime cannot run it ({_first_line(error)}); expected the graph the export wrote") from None


@register_barrier(ONNX_TYPE, config=OnnxBarrierConfig)
class OnnxBarrier:
    """A barrier answered by its exported graphs (`load_onnx_barrier`); the `Barrier` interface. Its
    `record` is the export's (`ExportRecord`): the card's filter settings and envelope."""

    def __init__(self, config: OnnxBarrierConfig, checked: CheckedExport | None = None) -> None:
        self.config = config
        self.folder = Path(config.folder)
        checked = checked if checked is not None else read_export(self.folder)
        if replace(checked.config, folder=config.folder) != config:
            raise OnnxFolderError(f"{self.folder / MANIFEST}: config {checked.config.to_dict()}; expected the one given, {config.to_dict()}")
        self.record = checked.record
        self.graphs = checked.graphs
        """The bytes of each graph, as `read_export` checked them."""
        self.metadata = checked.metadata
        self._encode = _session(self.folder / FILES["encode"], self.graphs["encode"])
        self._score = _session(self.folder / FILES["score"], self.graphs["score"])

    def encode(self, history, geometry=None, reference=None):
        import torch

        feeds = {"history": np.ascontiguousarray(history, np.float32)}
        if self.config.uses_geometry:
            if geometry is None:
                raise ValueError(f"this barrier's features {self.config.object_features} use each object's geometry: pass it (M, 3)")
            feeds["geometry"] = np.ascontiguousarray(geometry, np.float32)
        if self.config.canonical:
            if reference is None:
                raise ValueError("this barrier reads objects in the canonical frame: pass the robot's position now as `reference` (M, 2)")
            feeds["reference"] = np.ascontiguousarray(reference, np.float32)
        encoding = self._encode.run(None, feeds)[0]
        assert encoding.shape[-1] == encoding_width(self.config)
        return torch.from_numpy(encoding)

    def score(self, encoding, robot):
        import torch

        robot = np.ascontiguousarray(robot, np.float32)
        single = robot.ndim == 2
        b = self._score.run(None, {"encoding": np.ascontiguousarray(encoding, np.float32), "robot": robot[:, None] if single else robot})[0]
        return torch.from_numpy(b[:, 0] if single else b)

    def __call__(self, robot, history, geometry=None, reference=None):
        return self.score(self.encode(history, geometry, reference), robot)


def load_onnx_barrier(folder: str | Path) -> OnnxBarrier:
    """The barrier a `dcbf export-onnx --barrier NAME` folder holds, once checked against its `export.json`
    (`read_export`), configured and set (`record`) as the export says."""
    checked = read_export(folder)
    return OnnxBarrier(checked.config, checked)
