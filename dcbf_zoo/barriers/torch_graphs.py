"""The paper's barrier's step graphs for the torch backend: encode, score and the two fused, each one
frozen TorchScript call.

A filter step on torch asked the barrier's modules op by op from Python: some sixty small tensor
operations, each paying the Python dispatcher (5-15 us at the filter's sizes, more when the step's
own Python has run in between), where the arithmetic is a few MFLOP. `step_graphs` traces the same
functions once (`DenseContactBarrier.encode` and `score`) and freezes them (the weights become
constants of the graph), so each of a step's calls runs its kernels from C++. The kernels are the
ones the modules call, in the same order: the numbers are the eager ones to the bit, which
`step_graphs` checks on a probe of every input before it hands the graphs out (a graph that differs,
or a barrier that will not trace, keeps the eager modules; `StepGraphs.reason` says why).

The graphs hold the barrier's weights as they were when traced. A filter looks them up when it is
made and at each `reset` (`barriers.scoring.StepScorer.forget`): traced the first time, about a
tenth of a second, before any step, so that a control loop's first step does not pay it; shared by
every filter on the same barrier; traced again only once the barrier's weights have changed (a
filter whose barrier is trained on mid-episode keeps the graphs it began the episode with).
`torch.jit` is deprecated in favour of `torch.compile`, which compiles C++ at first use (tens of
seconds, a compiler on the robot's computer); the pinned torch (`pyproject.toml`) has it, and a torch
without it keeps the eager modules.
"""

from __future__ import annotations

import warnings
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from dcbf_zoo.barriers.inference import torch_threads

PROBE_OBJECTS = 5
PROBE_MOVES = 3
_BUILT: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""barrier -> {(geometry, reference): (the weights' versions, StepGraphs)}: a barrier's graphs are
traced once for all the filters made on it, and again once its weights change."""


@dataclass
class StepGraphs:
    """A barrier's frozen step graphs, or None each with the `reason` the eager modules are used."""

    encode: Any = None
    """(history, [geometry], [reference]) -> encoding (M, E)"""
    score: Any = None
    """(encoding, robot (M, C, 2)) -> b (M, C)"""
    fused: Any = None
    """(history, [geometry], [reference], robot) -> (b, encoding)"""
    reason: str | None = None


def step_graphs(barrier, uses_geometry: bool, uses_reference: bool) -> StepGraphs:
    """A `DenseContactBarrier`'s encode, score and fused step, traced and frozen, checked against the
    eager modules to the bit on a probe; the eager modules (graphs None) where that fails. Built once
    per barrier and inputs, and again after its weights or statistics change (an optimiser's step)."""
    import torch

    if not hasattr(barrier, "history_encoder") or not hasattr(torch, "jit"):
        return StepGraphs(reason="not a dcbf-lstm barrier on a torch with TorchScript")
    versions = tuple((id(t), t._version) for t in (*barrier.parameters(), *barrier.buffers()))
    built = _BUILT.setdefault(barrier, {})
    kept = built.get((uses_geometry, uses_reference))
    if kept is None or kept[0] != versions:
        # on one thread, as the filter's steps run: a process forked from one whose OpenMP pool had run
        # (a benchmark's worker) hangs in its first parallel region, which one thread never enters
        with torch_threads(1):
            graphs = _build(torch, barrier, uses_geometry, uses_reference)
        built[(uses_geometry, uses_reference)] = kept = (versions, graphs)
    return kept[1]


def _build(torch, barrier, uses_geometry: bool, uses_reference: bool) -> StepGraphs:
    class Encode(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.barrier = barrier

        def forward(self, *inputs):
            return self.barrier.encode(*_spread(inputs, uses_geometry))

    class Score(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.barrier = barrier

        def forward(self, encoding, robot):
            return self.barrier.score(encoding, robot)

    class Fused(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.barrier = barrier

        def forward(self, *inputs):
            encoding = self.barrier.encode(*_spread(inputs[:-1], uses_geometry))
            return self.barrier.score(encoding, inputs[-1]), encoding

    rng = np.random.default_rng(0)
    probe = lambda *shape: torch.from_numpy(rng.uniform(-0.1, 0.1, shape).astype(np.float32))  # noqa: E731
    inputs = [probe(PROBE_OBJECTS, barrier.config.history, 4)]
    if uses_geometry:
        inputs.append(probe(PROBE_OBJECTS, 3).abs() + 0.02)
    if uses_reference:
        inputs.append(probe(PROBE_OBJECTS, 2) + 0.15)
    robot = probe(PROBE_OBJECTS, PROBE_MOVES, 2)
    was_training = barrier.training
    barrier.eval()
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch.jit's deprecation notice: the pinned torch has it
            encoding = barrier.encode(*_spread(inputs, uses_geometry))
            graphs = StepGraphs(
                encode=_frozen(torch, Encode(), tuple(inputs)),
                score=_frozen(torch, Score(), (encoding, robot)),
                fused=_frozen(torch, Fused(), (*inputs, robot)),
            )
    except Exception as error:  # a kind that will not trace: its eager modules serve
        return StepGraphs(reason=f"tracing failed ({type(error).__name__}: {error})")
    finally:
        barrier.train(was_training)
    with torch.inference_mode():
        eager_b = barrier.score(barrier.encode(*_spread(inputs, uses_geometry)), robot)
        for _ in range(3):  # TorchScript's executor settles its plan over the first calls: check them all
            b, fused_encoding = graphs.fused(*inputs, robot)
            same = torch.equal(b, eager_b) and torch.equal(fused_encoding, encoding)
            same = same and torch.equal(graphs.encode(*inputs), encoding) and torch.equal(graphs.score(encoding, robot), eager_b)
            if not same:
                return StepGraphs(reason="the traced graphs' numbers differ from the eager modules'")
    return graphs


def _spread(inputs: tuple, uses_geometry: bool) -> tuple:
    """`encode`'s arguments (history, geometry or None, reference) from the inputs a graph takes."""
    if uses_geometry:
        return tuple(inputs)
    return (inputs[0], None, *inputs[1:]) if len(inputs) > 1 else (inputs[0],)


def _frozen(torch, module, example: tuple):
    traced = torch.jit.trace(module.eval(), example, check_trace=False)
    return torch.jit.freeze(traced)
