"""A barrier run by onnxruntime: the exported graphs of a barrier (`onnx_graphs`), as a kind of its own.

Two ways in:

- `OnnxBarrier`, the kind `dcbf-onnx`: the `encode` / `score` halves of `barriers.inference.Barrier`
  run on an exported folder's graphs (`dcbf export onnx`), so anything that asks a barrier (the
  filter, the value map) can ask it; it takes and returns torch tensors like the torch kinds.
- `FusedSession`: the fused `barrier` graph, one call for every (object, candidate) pair asked,
  into buffers allocated once and reused (IO binding), on one thread, sequential (`fused_session`):
  for a caller of its own. `FilterConfig.backend = "onnxruntime"` runs these graphs through
  `barriers.scoring.StepScorer` (the fused graph for a step's first moves, then `score`).

onnxruntime is an optional extra (`pip install "dcbf_zoo[onnx]"`); without it, asking for it is one
line (`OnnxUnavailable`). It loads when first used, not with this module.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.barriers._registry import register_barrier
from dcbf_zoo.barriers.features import LEGACY, check_features, uses_geometry
from dcbf_zoo.barriers.frames import check_frame
from dcbf_zoo.barriers.onnx_graphs import barrier_graph, encoding_width
from dcbf_zoo.configs import from_known_fields

ONNX_TYPE = "dcbf-onnx"
INSTALL_HINT = 'pip install "dcbf_zoo[onnx]"'
FILES = {"encode": "encode.onnx", "score": "score.onnx", "barrier": "barrier.onnx"}
"""The graphs of an exported folder (`onnx_graphs.GRAPHS`), by role."""
META = "dcbf."
"""Prefix of the keys the export writes into each graph's metadata_props."""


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
        model: Any = barrier.folder / FILES["barrier"]
    elif hasattr(barrier, "history_encoder"):
        onnxruntime()  # the backend's own message first, before onnx's
        require_onnx()
        model = barrier_graph(barrier, "barrier").SerializeToString()
    else:
        raise ValueError(f"barrier kind {config.type!r} has no ONNX graph; the onnxruntime backend runs dcbf-lstm and dcbf-onnx barriers")
    return FusedSession(model, config.history, config.uses_geometry, getattr(config, "frame", "translate") == "canonical", threads)


@dataclass(frozen=True)
class OnnxBarrierConfig:
    """An exported barrier: where its graphs are, and what they read (from their metadata)."""

    folder: str = ""
    """The folder `dcbf export onnx` wrote (FILES)."""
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

    @property
    def uses_geometry(self) -> bool:
        return uses_geometry(self.object_features)

    @property
    def canonical(self) -> bool:
        return self.frame == "canonical"

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> OnnxBarrierConfig:
        return from_known_fields(cls, values, ValueError)


def read_metadata(path: str | Path) -> dict[str, str]:
    """The `dcbf.` entries of an exported graph's metadata, without the prefix."""
    onnx = require_onnx()
    model = onnx.load(str(path), load_external_data=False)
    return {p.key.removeprefix(META): p.value for p in model.metadata_props if p.key.startswith(META)}


@register_barrier(ONNX_TYPE, config=OnnxBarrierConfig)
class OnnxBarrier:
    """A barrier answered by its exported graphs (`load_onnx_barrier`); the `Barrier` interface."""

    def __init__(self, config: OnnxBarrierConfig) -> None:
        self.config = config
        self.folder = Path(config.folder)
        missing = [f for f in FILES.values() if not (self.folder / f).is_file()]
        if missing:
            raise ValueError(f"{self.folder}: missing {missing}; expected the graphs `dcbf export onnx` writes ({sorted(FILES.values())})")
        self._encode = session(self.folder / FILES["encode"])
        self._score = session(self.folder / FILES["score"])
        self.record = None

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
    """The barrier a `dcbf export onnx` folder holds, configured from its graphs' metadata."""
    folder = Path(folder)
    path = folder / FILES["barrier"]
    if not path.is_file():
        raise ValueError(f"{folder}: no {FILES['barrier']}; expected a folder written by `dcbf export onnx`")
    meta = read_metadata(path)
    try:
        config = json.loads(meta["config"])
    except (KeyError, ValueError):
        raise ValueError(f"{path}: no dcbf.config in its metadata; expected a graph written by `dcbf export onnx`") from None
    barrier = OnnxBarrier(
        OnnxBarrierConfig(
            folder=str(folder),
            history=int(config.get("history", 10)),
            object_features=tuple(config.get("object_features", LEGACY)),
            frame=config.get("frame", "translate"),
            lstm_hidden=int(config.get("lstm_hidden", 64)),
        )
    )
    barrier.metadata = meta
    return barrier
