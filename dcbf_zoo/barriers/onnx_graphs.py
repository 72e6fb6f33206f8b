"""The paper's barrier (`modeling_dcbf`) written out as ONNX graphs, for runtimes other than torch.

Three graphs, the same arithmetic as `DenseContactBarrier`, the object frame included:

- `encode`: history (M, T, 4) object-centric, [geometry (M, 3)], [reference (M, 2)] -> encoding
  (M, E), E = lstm_hidden (+ 6, the frame map, in the canonical frame), exactly `encode`'s layout;
- `score`: encoding (M, E), robot (M, C, 2) object-centric -> b (M, C), exactly `score`;
- `barrier`: the two fused, history [, geometry] [, reference], robot (M, C, 2) -> b (M, C), and the
  encoding (M, E) as a second output: a filter step's first call, which scores its first moves and
  keeps the encoding for any more it scores with `score` (a runtime that wants B alone ignores it).

`geometry` is an input only for a barrier whose features read it, `reference` (the robot now, in
each object's frame) only for a barrier in the canonical frame (`frames`). M (objects) and C
(candidates) are free dimensions; T is the barrier's history length.

The graphs are built node by node rather than traced, so that they need no exporter beyond the
`onnx` package and so that their shape is chosen: every (object, candidate) pair is a row of one
2-D matrix through the MLPs (Gemm nodes, the bias added in the matmul's pass), the fusion MLP's
first layer is split so that the history's share is computed once per object (as `score` does),
the input normalisations are folded into the first weights, and the LSTM is one ONNX `LSTM` node,
or unrolled over its T steps into matmuls (`lstm="unrolled"`; at the filter's sizes neither is
faster on onnxruntime). B differs from torch's by float order only (~1e-6). onnx loads when called.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dcbf_zoo.barriers.frames import FRAME_WIDTH, LATERAL_SCALE

OPSET = 17
"""ONNX opset of the graphs: old enough for every maintained runtime (onnxruntime, TensorRT, OpenVINO)."""
GRAPHS = ("encode", "score", "barrier")
LSTM_FORMS = ("op", "unrolled")
_HISTORY_COLUMNS = {"x": 0, "y": 1, "z": 2, "tilt": 3}
_TORCH_TO_ONNX_GATES = (0, 3, 1, 2)
"""torch's LSTM gates are (input, forget, cell, output); ONNX's are (input, output, forget, cell)."""


class _Builder:
    """Nodes, constants and names of one graph under construction."""

    def __init__(self) -> None:
        self.nodes: list[Any] = []
        self.initializers: list[Any] = []
        self._count = 0

    def name(self, stem: str) -> str:
        self._count += 1
        return f"{stem}_{self._count}"

    def const(self, value: Any, stem: str = "c", dtype=np.float32) -> str:
        from onnx import numpy_helper

        name = self.name(stem)
        self.initializers.append(numpy_helper.from_array(np.asarray(value, dtype=dtype), name))
        return name

    def op(self, kind: str, *inputs: str, out: str | None = None, **attributes: Any) -> str:
        from onnx import helper

        output = out or self.name(kind.lower())
        self.nodes.append(helper.make_node(kind, list(inputs), [output], **attributes))
        return output

    def ops(self, kind: str, inputs: list[str], outputs: int, **attributes: Any) -> list[str]:
        from onnx import helper

        names = [self.name(kind.lower()) for _ in range(outputs)]
        self.nodes.append(helper.make_node(kind, inputs, names, **attributes))
        return names

    def columns(self, x: str, start: int, stop: int, axis: int = -1) -> str:
        """x[..., start:stop] along `axis`."""
        return self.op("Slice", x, self.const([start], "s", np.int64), self.const([stop], "e", np.int64), self.const([axis], "a", np.int64))

    def silu(self, x: str) -> str:
        return self.op("Mul", x, self.op("Sigmoid", x))

    def linear(self, x: str, weight: np.ndarray, bias: np.ndarray | None, stem: str) -> str:
        """x @ weight.T + bias, over any leading dimensions (one matmul for every row)."""
        y = self.op("MatMul", x, self.const(np.ascontiguousarray(weight.T), f"{stem}_w"))
        return y if bias is None else self.op("Add", y, self.const(bias, f"{stem}_b"))

    def gemm(self, x: str, weight: np.ndarray, bias: np.ndarray, stem: str) -> str:
        """x (rows, in) @ weight.T + bias in one node: the bias is added inside the matmul's own pass."""
        return self.op("Gemm", x, self.const(weight, f"{stem}_w"), self.const(bias, f"{stem}_b"), transB=1)


def _numpy(tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float32)


def _features(g: _Builder, config, history: str, geometry: str | None) -> str:
    """(M, T, F) the features `config.object_features` names (`features.object_features`)."""
    names = tuple(config.object_features)
    if names == ("x", "y", "z", "tilt"):
        return history
    column = {name: g.columns(history, k, k + 1) for name, k in _HISTORY_COLUMNS.items()}
    if geometry is not None:
        shape = g.op("Shape", column["tilt"])  # (M, T, 1): each object's value at every step
        per_step = lambda k: g.op("Expand", g.op("Unsqueeze", g.columns(geometry, k, k + 1), g.const([1], "ax", np.int64)), shape)  # noqa: E731
        radius, height, push = per_step(0), per_step(1), per_step(2)
        column.update(
            dz=g.op("Sub", column["z"], g.op("Div", height, g.const(2.0))), radius=radius, height=height, push=g.op("Div", push, height)
        )
    return g.op("Concat", *[column[name] for name in names], axis=-1)


def _canonical(g: _Builder, values: str, reference: str) -> tuple[str, str]:
    """`frames.canonical_planar` on the first two feature columns: the features with the planar
    position as (along, |across|, across * sign), and the (M, 2, 3) frame map."""
    norm = g.op("Max", g.op("ReduceL2", reference, axes=[1], keepdims=1), g.const(1e-12))
    unit = g.op("Div", reference, norm)
    cos, sin = g.columns(unit, 0, 1), g.columns(unit, 1, 2)
    rows = g.op("Concat", cos, g.op("Neg", sin), sin, cos, axis=1)
    rotation = g.op("Reshape", rows, g.const([-1, 2, 2], "shape", np.int64))  # columns: along, across
    turned = g.op("MatMul", g.columns(values, 0, 2), rotation)
    along, across = g.columns(turned, 0, 1), g.columns(turned, 1, 2)
    lateral = g.op("ReduceMean", across, axes=[1], keepdims=1)  # (M, 1, 1)
    scale = g.op("Sqrt", g.op("Add", g.op("Mul", lateral, lateral), g.const(LATERAL_SCALE**2)))
    sign = g.op("Div", lateral, scale)
    planar = g.op("Concat", along, g.op("Abs", across), g.op("Mul", across, sign), axis=-1)
    frame = g.op("Concat", rotation, g.op("Mul", g.columns(rotation, 1, 2), sign), axis=-1)
    rest = g.columns(values, 2, 1 << 30)  # every feature after (x, y)
    return g.op("Concat", planar, rest, axis=-1), frame


def _lstm_weights(barrier) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The barrier's one-layer LSTM as W_ih (4H, F), W_hh (4H, H), b_ih (4H,), b_hh (4H,), gates in
    torch's order, the input normalisation folded into W_ih and b_ih (`_folded`)."""
    lstm = barrier.history_encoder
    w_ih, b_ih = _folded(_numpy(lstm.weight_ih_l0), _numpy(lstm.bias_ih_l0), _numpy(barrier.object_mean), _numpy(barrier.object_std))
    return w_ih, _numpy(lstm.weight_hh_l0), b_ih, _numpy(lstm.bias_hh_l0)


def _lstm_op(g: _Builder, barrier, x: str) -> str:
    """The last hidden state (M, H) of the ONNX LSTM node over x (M, T, F)."""
    w_ih, w_hh, b_ih, b_hh = _lstm_weights(barrier)
    hidden = barrier.config.lstm_hidden
    order = lambda a: np.concatenate([a[k * hidden : (k + 1) * hidden] for k in _TORCH_TO_ONNX_GATES])  # noqa: E731
    w, r = g.const(order(w_ih)[None], "lstm_w"), g.const(order(w_hh)[None], "lstm_r")
    b = g.const(np.concatenate([order(b_ih), order(b_hh)])[None], "lstm_b")
    sequence = g.op("Transpose", x, perm=[1, 0, 2])  # (T, M, F): ONNX's default layout
    _, last, _ = g.ops("LSTM", [sequence, w, r, b], 3, hidden_size=hidden)
    return g.op("Squeeze", last, g.const([0], "ax", np.int64))


def _lstm_unrolled(g: _Builder, barrier, x: str) -> str:
    """The same last hidden state, unrolled: one matmul of every step's input at once, then per step
    h W_hh^T, the gates (sigmoid of input, forget, output in one node; tanh of the cell's) and the state."""
    w_ih, w_hh, b_ih, b_hh = _lstm_weights(barrier)
    hidden, steps = barrier.config.lstm_hidden, barrier.config.history
    order = lambda a: np.concatenate([a[k * hidden : (k + 1) * hidden] for k in (0, 1, 3, 2)])  # noqa: E731 - i, f, o, g
    inputs = g.linear(x, order(w_ih), order(b_ih) + order(b_hh), "lstm_ih")  # (M, T, 4H)
    r = g.const(np.ascontiguousarray(order(w_hh).T), "lstm_hh")
    h = c = None
    for t in range(steps):
        gates = g.op("Squeeze", g.columns(inputs, t, t + 1, axis=1), g.const([1], "ax", np.int64))
        if h is not None:
            gates = g.op("Add", gates, g.op("MatMul", h, r))
        sig = g.op("Sigmoid", g.columns(gates, 0, 3 * hidden))
        i, f, o = g.columns(sig, 0, hidden), g.columns(sig, hidden, 2 * hidden), g.columns(sig, 2 * hidden, 3 * hidden)
        cell = g.op("Tanh", g.columns(gates, 3 * hidden, 4 * hidden))
        c = g.op("Mul", i, cell) if c is None else g.op("Add", g.op("Mul", f, c), g.op("Mul", i, cell))
        h = g.op("Mul", o, g.op("Tanh", c))
    return h


def _folded(weight: np.ndarray, bias: np.ndarray, mean: np.ndarray, std: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A linear layer applied to (x - mean) / std, as one applied to x: W / std, b - W (mean / std).
    Two fewer passes over the inputs, at a float error of ~1e-7 in B."""
    w = weight.astype(np.float64) / std.astype(np.float64)
    return w.astype(np.float32), (bias.astype(np.float64) - w @ mean.astype(np.float64)).astype(np.float32)


def _encode(g: _Builder, barrier, history: str, geometry: str | None, reference: str | None, lstm: str) -> tuple[str, str | None]:
    """(M, H) the history's encoding, and the (M, 2, 3) frame (None in the translate frame)."""
    config = barrier.config
    values, frame = _features(g, config, history, geometry), None
    if config.canonical:
        values, frame = _canonical(g, values, reference)
    return (_lstm_op if lstm == "op" else _lstm_unrolled)(g, barrier, values), frame


def _score(g: _Builder, barrier, encoding: str, frame: str | None, robot: str, out: str) -> str:
    """(M, C) B of robot positions (M, C, 2) against (M, H) encodings (`DenseContactBarrier.score`).

    Every (object, candidate) pair is a row of one 2-D matrix through the MLPs (Gemm, the bias in the
    matmul's pass); only the history's share of the fusion layer is added per object, by broadcast."""
    position = robot
    if frame is not None:  # `frames.planar_in_frame`
        turned = g.op("MatMul", robot, frame)
        position = g.op("Concat", g.columns(turned, 0, 1), g.op("Abs", g.columns(turned, 1, 2)), g.columns(turned, 2, 3), axis=-1)
    linears = [m for m in barrier.robot_encoder if hasattr(m, "weight")]
    width_in = linears[0].weight.shape[1]
    r = g.op("Reshape", position, g.const([-1, width_in], "shape", np.int64))  # (M C, F)
    for k, layer in enumerate(linears):
        weight, bias = _numpy(layer.weight), _numpy(layer.bias)
        if k == 0:
            weight, bias = _folded(weight, bias, _numpy(barrier.robot_mean), _numpy(barrier.robot_std))
        r = g.silu(g.gemm(r, weight, bias, f"robot{k}"))
    head = [m for m in barrier.head if hasattr(m, "weight")]
    width = barrier.config.lstm_hidden
    first = _numpy(head[0].weight)
    from_history = g.op("Unsqueeze", g.linear(encoding, first[:, :width], None, "head0_history"), g.const([1], "ax", np.int64))
    pairs = g.columns(g.op("Shape", robot), 0, 2)  # [M, C]
    hidden = g.op("Reshape", g.gemm(r, first[:, width:], _numpy(head[0].bias), "head0_robot"), g.op("Concat", pairs, g.const([-1], "d", np.int64), axis=0))
    hidden = g.op("Reshape", g.op("Add", hidden, from_history), g.const([-1, first.shape[0]], "shape", np.int64))
    for k, layer in enumerate(head[1:], start=1):
        hidden = g.gemm(g.silu(hidden), _numpy(layer.weight), _numpy(layer.bias), f"head{k}")
    return g.op("Reshape", hidden, pairs, out=out)


def _inputs(config) -> list[tuple[str, list]]:
    """The encoding half's inputs: name and shape."""
    found = [("history", ["objects", config.history, 4])]
    if config.uses_geometry:
        found.append(("geometry", ["objects", 3]))
    if config.canonical:
        found.append(("reference", ["objects", 2]))
    return found


def encoding_width(config) -> int:
    """E, the columns of an encoding: the LSTM's hidden state, and the frame map in the canonical frame."""
    return config.lstm_hidden + (FRAME_WIDTH if config.canonical else 0)


def barrier_graph(barrier, graph: str = "barrier", lstm: str = "op", metadata: dict[str, str] | None = None):
    """One of `GRAPHS` of a `DenseContactBarrier` (one LSTM layer) as an ONNX ModelProto, with
    `metadata` (string to string) in its metadata_props. The weights are copied in as constants."""
    import onnx
    from onnx import TensorProto, helper

    config = barrier.config
    if graph not in GRAPHS:
        raise ValueError(f"graph={graph!r}: expected one of {GRAPHS}")
    if lstm not in LSTM_FORMS:
        raise ValueError(f"lstm={lstm!r}: expected one of {LSTM_FORMS}")
    if config.lstm_layers != 1:
        raise ValueError(f"the barrier's LSTM has {config.lstm_layers} layers; the ONNX graphs are written for one")
    g = _Builder()
    value = lambda name, shape: helper.make_tensor_value_info(name, TensorProto.FLOAT, shape)  # noqa: E731
    encoded = _inputs(config)
    names = dict(encoded)
    robot = ("robot", ["objects", "candidates", 2])
    width = encoding_width(config)
    if graph == "score":
        inputs = [("encoding", ["objects", width]), robot]
        encoding, frame = "encoding", None
        if config.canonical:
            frame = g.op("Reshape", g.columns("encoding", width - FRAME_WIDTH, width), g.const([-1, 2, 3], "shape", np.int64))
            encoding = g.columns("encoding", 0, width - FRAME_WIDTH)
        _score(g, barrier, encoding, frame, "robot", out="b")
        outputs = [value("b", ["objects", "candidates"])]
    else:
        h, frame = _encode(g, barrier, "history", "geometry" if "geometry" in names else None, "reference" if "reference" in names else None, lstm)
        flat = [h] if frame is None else [h, g.op("Reshape", frame, g.const([-1, FRAME_WIDTH], "shape", np.int64))]
        g.op("Concat", *flat, axis=-1, out="encoding") if len(flat) > 1 else g.op("Identity", h, out="encoding")
        outputs = [value("encoding", ["objects", width])]
        inputs = encoded
        if graph == "barrier":  # B first; the encoding too, for more moves scored later in the same step
            inputs = [*encoded, robot]
            _score(g, barrier, h, frame, "robot", out="b")
            outputs.insert(0, value("b", ["objects", "candidates"]))
    body = helper.make_graph(g.nodes, f"dcbf_{graph}", [value(n, s) for n, s in inputs], outputs, g.initializers)
    model = helper.make_model(body, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="dcbf_zoo")
    model.ir_version = 8  # what opset 17 needs; older runtimes refuse newer IR versions
    helper.set_model_props(model, dict(metadata or {}))
    onnx.checker.check_model(model)
    return model
