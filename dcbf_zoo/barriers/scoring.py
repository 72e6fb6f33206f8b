"""One control step's questions to a barrier: each evaluated object encoded once, the moves scored in batches.

A filter step asks B of every evaluated object for several moves: the nominal one, then, when it is
refused, candidates in order of their distance to it. `StepScorer` answers for either backend
(`torch`, on the barrier's frozen TorchScript step graphs, `torch_graphs`, or on its modules; or
`onnxruntime` on its `encode`, `score` and fused ONNX graphs, `onnx_graphs`):

- `begin(window, geometry, robot, ids)` puts each object's history in its own frame and encodes it,
  once for all the step's moves;
- `score(moves)` gives B (M, C) of moves (C, 2), the robot at robot + move in each object's frame:
  the arithmetic of `inference.encode_window` and `score_actions`, so either backend's numbers are
  theirs to float error (torch's graphs: to the bit). On either backend the step's first `score` runs
  the fused graph (the histories encoded and the first moves scored in one call, the encoding kept),
  later ones the score graph: a call costs tens of microseconds whatever its size, so a step makes as
  few as it can.

An object at rest keeps its encoding from step to step. Its history, in its own frame, has every
planar position zero, so what the history encoder reads of it (its height and tilt, its geometry;
in the canonical frame a zero turned is still zero, and its mirror sign is zero) does not change
while it stays still; only its frame, which turns with the robot, is computed again (in numpy, six
numbers). "At rest" and "unchanged" are to within `STILL` of a metre and of a radian: a simulator's
resting bottle jitters by 1e-9 to 1e-6 (MuJoCo's contact solver), far below anything the barrier
was trained to tell apart (its data's objects are 2 mm in motion before they count as moving); the
error this costs in B is measured in `tests/barriers/test_scoring.py`. The encoder runs on the
objects that moved, appeared, or changed; `begin` keys the kept encodings by the caller's object
`ids` (stable within an episode; `forget` at a new one).
This holds for the kinds whose encoding is laid out as the paper's barrier's (the history encoder's
state, then the canonical frame's map): `dcbf-lstm` and its export, `dcbf-onnx`. Any other kind is
encoded whole every step.
"""

from __future__ import annotations

import numpy as np

from dcbf_zoo.barriers.frames import FRAME_WIDTH
from dcbf_zoo.barriers.inference import Barrier, object_frames, reads_reference
from dcbf_zoo.barriers.modeling_onnx import OnnxBarrier, onnxruntime, require_onnx, session
from dcbf_zoo.barriers.onnx_graphs import barrier_graph
from dcbf_zoo.barriers.torch_graphs import step_graphs

SCORING_BACKENDS = ("torch", "onnxruntime")
KEEP_FROM = 32
"""Objects evaluated in a step from which still objects' encodings are kept: below it, one call of the
encoder costs about the same for one object as for all of them (its cost is the call's, not the
arithmetic's), and finding the still ones costs more than it saves (`benchmarks/latency.py inference`)."""
STILL = 1e-6
"""m and rad: an object whose planar positions all lie within this of its oldest one is at rest, and
its kept encoding stands while its height and tilt stay within this of those it was encoded with."""


def encoding_layout(barrier: Barrier) -> int | None:
    """H, the columns of an encoding that are the history encoder's state (the rest, in the
    canonical frame, its map), for a kind whose still objects' encodings can be kept; else None."""
    torch_kind = hasattr(barrier, "history_encoder") and getattr(barrier.config, "type", None) == "dcbf-lstm"
    if (torch_kind or isinstance(barrier, OnnxBarrier)) and getattr(barrier.config, "lstm_layers", 1) == 1:
        return int(barrier.config.lstm_hidden)
    return None


def still_frames(reference: np.ndarray) -> np.ndarray:
    """(M, FRAME_WIDTH) float32 the canonical frames (`frames.canonical_planar`, flattened) of objects at
    rest, whose mirror sign is zero, given the robot now in each object's frame (M, 2) float32."""
    norm = np.maximum(np.sqrt(np.sum(reference * reference, axis=1, dtype=np.float32)), np.float32(1e-12))
    unit = reference / norm[:, None]
    cos, sin = unit[:, 0], unit[:, 1]
    frames = np.zeros((len(reference), FRAME_WIDTH), np.float32)  # (along, across, across * 0) per row
    frames[:, 0], frames[:, 1], frames[:, 3], frames[:, 4] = cos, -sin, sin, cos
    return frames


class StepScorer:
    """B of a step's moves against the objects it evaluates, the histories encoded once a step."""

    def __init__(self, barrier: Barrier, backend: str = "torch", threads: int = 1, keep_still: bool = True, traced: bool = True) -> None:
        if backend not in SCORING_BACKENDS:
            raise ValueError(f"backend={backend!r}: expected one of {SCORING_BACKENDS}")
        self.barrier = barrier
        self.backend = backend
        self._reference = reads_reference(barrier)
        self._hidden = encoding_layout(barrier) if keep_still else None
        self._threads = threads
        self._sessions = onnx_sessions(barrier, threads) if backend == "onnxruntime" else None
        self._trace = backend == "torch" and traced  # torch: run the frozen step graphs (`torch_graphs`)
        self._geometry = bool(getattr(barrier.config, "uses_geometry", False))
        self._traced = False  # whether this step runs the graphs
        self.encoded = 0  # objects the last `begin` ran the encoder on (the rest were kept)
        self._pending = None  # onnxruntime: histories the first `score` encodes in the same call
        self.forget()

    def __getstate__(self) -> dict:
        """A scorer pickles (a filter sent to another process) without its TorchScript graphs or
        onnxruntime sessions, which do not pickle: they are made again where it is unpickled."""
        return {**self.__dict__, "_graphs": None, "_sessions": None}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._graphs = self._step_graphs()
        if self.backend == "onnxruntime":
            self._sessions = onnx_sessions(self.barrier, self._threads)

    def _step_graphs(self):
        if not self._trace:
            return None
        graphs = step_graphs(self.barrier, self._geometry, self._reference)
        return graphs if graphs.reason is None else None

    def forget(self) -> None:
        """Drop every kept encoding (a new episode: the ids may name other objects), and look the step
        graphs up again: traced here, before any step, the first time (a tenth of a second, once per
        barrier) and again only if the barrier's weights changed since."""
        self._graphs = self._step_graphs()
        self._kept_h = np.zeros((0, self._hidden or 0), np.float32)  # (N, H) by id
        self._kept_key = np.zeros((0, 0, 2), np.float32)  # (N, T, 2) height and tilt of the still window
        self._kept_geometry = np.zeros((0, 3), np.float32)
        self._kept = np.zeros(0, bool)

    def begin(self, window: np.ndarray, geometry: np.ndarray | None, robot: np.ndarray, ids: np.ndarray | None = None) -> None:
        """Encode the histories `window` (T, M, 4), oldest first, of objects `ids` (M,) (None: keep
        nothing), with their geometry (M, 3) when the barrier reads it, the robot now at `robot` (2,)."""
        hist, origin = object_frames(window)  # (M, T, 4), rounded after the frame is subtracted
        self._origin, self._robot = origin, robot
        reference = (robot - origin).astype(np.float32) if self._reference else None
        geometry = None if geometry is None else np.asarray(geometry, np.float32)
        self._pending = None
        self._traced = self._graphs is not None and (geometry is not None or not self._geometry)  # else the modules say what is missing
        if self._hidden is None or ids is None or len(hist) < KEEP_FROM:
            self.encoded = len(hist)
            if (self._sessions is not None and self._sessions[2] is not None) or self._traced:
                self._pending = (hist, geometry, reference)  # encoded by the first `score`, in the same call
            else:
                self._encoding = self._encode(hist, geometry, reference)
            return
        hit, still = self._lookup(hist, geometry, ids)
        miss = ~hit
        self.encoded = int(np.count_nonzero(miss))
        if not hit.any():
            encoding = self._numpy(self._encode(hist, geometry, reference))
        else:
            width = self._hidden + (FRAME_WIDTH if self._reference else 0)
            encoding = np.empty((len(hist), width), np.float32)
            encoding[hit, : self._hidden] = self._kept_h[ids[hit]]
            if self._reference:
                encoding[hit, self._hidden :] = still_frames(reference[hit])
            if self.encoded:
                pick = lambda a: None if a is None else a[miss]  # noqa: E731
                encoding[miss] = self._numpy(self._encode(hist[miss], pick(geometry), pick(reference)))
        keep = miss & still
        if keep.any():
            self._store(ids[keep], encoding[keep, : self._hidden], hist[keep, :, 2:], None if geometry is None else geometry[keep])
        self._encoding = encoding

    def score(self, moves: np.ndarray) -> np.ndarray:
        """B (M, C) float64 of every (object, move) pair, for (C, 2) moves from the robot of `begin`."""
        robots = (self._robot[None, None, :] + moves[None, :, :] - self._origin[:, None, :]).astype(np.float32)
        if self._sessions is not None:
            if self._pending is not None:  # the fused graph: B of these moves, and the encoding for any later ones
                feeds = self._feeds(*self._pending)
                feeds["robot"] = robots
                self._pending = None
                b, self._encoding = self._sessions[2].run(None, feeds)
                return b.astype(np.float64)
            return self._sessions[1].run(None, {"encoding": self._encoding, "robot": robots})[0].astype(np.float64)
        import torch

        with torch.inference_mode():
            if self._pending is not None:  # torch's fused graph, as onnxruntime's
                inputs = self._tensors(*self._pending)
                self._pending = None
                b, self._encoding = self._graphs.fused(*inputs, torch.from_numpy(robots))
                return b.numpy().astype(np.float64)
            encoding = torch.from_numpy(self._encoding) if isinstance(self._encoding, np.ndarray) else self._encoding
            score = self._graphs.score if self._traced else self.barrier.score
            return score(encoding, torch.from_numpy(robots)).numpy().astype(np.float64)

    # -- kept encodings ------------------------------------------------------------------

    def _lookup(self, hist: np.ndarray, geometry: np.ndarray | None, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M,) whether each object's encoding is kept and still valid, and whether it is at rest."""
        still = np.all(np.abs(hist[:, :, :2]) <= STILL, axis=(1, 2))
        if not len(self._kept) or self._kept_key.shape[1] != hist.shape[1]:
            return np.zeros(len(hist), bool), still
        known = ids < len(self._kept)
        hit = still & known
        if hit.any():
            at = np.where(known, ids, 0)
            hit &= self._kept[at] & np.all(np.abs(self._kept_key[at] - hist[:, :, 2:]) <= STILL, axis=(1, 2))
            if geometry is not None:
                hit &= np.all(self._kept_geometry[at] == geometry, axis=1)
        return hit, still

    def _store(self, ids: np.ndarray, h: np.ndarray, key: np.ndarray, geometry: np.ndarray | None) -> None:
        need = int(ids.max()) + 1
        if need > len(self._kept) or self._kept_key.shape[1] != key.shape[1]:
            size = max(need, 2 * len(self._kept))
            grow = lambda a, shape: np.concatenate([a, np.zeros((size - len(a), *shape), np.float32)])  # noqa: E731
            if self._kept_key.shape[1] != key.shape[1]:
                self.forget()
                self._kept_key = np.zeros((0, key.shape[1], 2), np.float32)
            self._kept_h = grow(self._kept_h, (self._hidden,))
            self._kept_key = grow(self._kept_key, key.shape[1:])
            self._kept_geometry = grow(self._kept_geometry, (3,))
            self._kept = np.concatenate([self._kept, np.zeros(size - len(self._kept), bool)])
        self._kept_h[ids], self._kept_key[ids], self._kept[ids] = h, key, True
        if geometry is not None:
            self._kept_geometry[ids] = geometry

    # -- the backends --------------------------------------------------------------------

    def _encode(self, hist: np.ndarray, geometry: np.ndarray | None, reference: np.ndarray | None):
        if self._sessions is not None:
            return self._sessions[0].run(None, self._feeds(hist, geometry, reference))[0]
        import torch

        with torch.inference_mode():
            if self._traced:
                return self._graphs.encode(*self._tensors(hist, geometry, reference))
            inputs = [torch.from_numpy(hist), None if geometry is None else torch.from_numpy(np.ascontiguousarray(geometry))]
            if reference is not None:
                inputs.append(torch.from_numpy(np.ascontiguousarray(reference)))
            return self.barrier.encode(*inputs) if reference is not None or geometry is not None else self.barrier.encode(inputs[0])

    def _tensors(self, hist: np.ndarray, geometry: np.ndarray | None, reference: np.ndarray | None) -> list:
        """The step graphs' inputs (`torch_graphs`): the history, then geometry and reference where read."""
        import torch

        return [torch.from_numpy(np.ascontiguousarray(a)) for a in (hist, geometry if self._geometry else None, reference) if a is not None]

    @staticmethod
    def _feeds(hist: np.ndarray, geometry: np.ndarray | None, reference: np.ndarray | None) -> dict[str, np.ndarray]:
        feeds = {"history": hist}
        if geometry is not None:
            feeds["geometry"] = np.ascontiguousarray(geometry)
        if reference is not None:
            feeds["reference"] = np.ascontiguousarray(reference)
        return feeds

    @staticmethod
    def _numpy(encoding) -> np.ndarray:
        return encoding if isinstance(encoding, np.ndarray) else encoding.numpy()


def onnx_sessions(barrier: Barrier, threads: int = 1):
    """The (encode, score, fused) onnxruntime sessions of any barrier that has graphs: an
    `OnnxBarrier`'s exported files, or a torch `DenseContactBarrier` written out in memory
    (`onnx_graphs`). The fused one is None for an export whose graph does not give the encoding too
    (written before it did): its steps take one call more."""
    if isinstance(barrier, OnnxBarrier):
        encode, score, fused = (session(barrier.graphs[g], threads) for g in ("encode", "score", "barrier"))  # the bytes its loader checked
        return encode, score, fused if len(fused.get_outputs()) > 1 else None
    if not hasattr(barrier, "history_encoder"):
        raise ValueError(f"barrier kind {barrier.config.type!r} has no ONNX graph; the onnxruntime backend runs dcbf-lstm and dcbf-onnx barriers")
    onnxruntime()  # the backend's own message first, before onnx's
    require_onnx()
    return tuple(session(barrier_graph(barrier, g).SerializeToString(), threads) for g in ("encode", "score", "barrier"))
