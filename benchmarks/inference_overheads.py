"""What each cut of per-step overhead saves: the barrier's inference at one rejected 40-bottle step, variant by variant.

    python benchmarks/inference_overheads.py [--barrier recommended] [--repeats 300]

The state is `filter_latency.rejected_state` (N = 40, the objects the filter evaluates there, K = 64
candidates and the nominal move). Every variant computes the same B; they alternate call by call,
on one thread, so the machine's load falls on all alike. Medians and p99, and each cut's saving
against the variant before it:

- torch, module calls (the barrier as it was: nn.LSTM and nn.Sequential forwards) against the
  functions those modules call (`modeling_dcbf._run`, `_lstm_last`; the same numbers, bit for bit),
  and those functions traced and frozen (`barriers.torch_graphs`: the same numbers, bit for bit),
  called as the halves are and as a filter step calls them (the fused graph, then the score graph);
- the filter's torch step with the caller on two torch threads (set to one and back every step)
  against the caller already on one (no switch);
- onnxruntime: the encode and score graphs called as the torch halves are (three calls: encode,
  nominal, candidates) with new arrays each call; the fused graph in one call with new arrays (the
  call a step's first batch makes); the fused graph into buffers bound once and reused (IO binding:
  it saves nothing measurable, so the backend does not bind); the last on
  onnxruntime's default session options (a thread per core, its spinning pool), and with the LSTM
  unrolled into matmuls instead of one LSTM node, for comparison;
- the filter's whole step on each backend with each of its cuts: every candidate scored at once
  after u (`FilterConfig.scoring = "all"`, the step as it was) against nearest-first (the default),
  torch's step graphs (`traced`), and still objects' encodings kept (`keep_still`), at N = 40
  (selective evaluation) and at N = 160 with every object evaluated (the still bottles around the
  robot, `filter_latency.scaled_window`);
- the calls a step cannot avoid, each in a loop by itself, the best case for each (`floors`): the
  floor under the step's latency, whatever the Python around it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script from the repository root
from filter_latency import Cell, alternate, rejected_state, scaled_window  # noqa: E402

import dcbf_zoo  # noqa: E402
from dcbf_zoo.barriers.modeling_onnx import FusedSession, onnxruntime, session  # noqa: E402
from dcbf_zoo.barriers.onnx_graphs import barrier_graph  # noqa: E402
from dcbf_zoo.barriers.torch_graphs import step_graphs  # noqa: E402
from dcbf_zoo.runtime import SafetyFilter  # noqa: E402
from dcbf_zoo.runtime.candidates import candidate_actions  # noqa: E402


def inputs(barrier, window, robot, u_nom, sizes, push, which):
    """The evaluated objects' inputs, object-centric, float32, as the filter builds them."""
    hist = np.ascontiguousarray(window[:, which].transpose(1, 0, 2), dtype=np.float32)
    origin = hist[:, 0, :2].copy()
    hist[:, :, :2] -= origin[:, None, :]
    actions = np.concatenate([u_nom[None], candidate_actions(u_nom, 16, 4, 0.01)])
    feeds = {"history": hist}
    if barrier.config.uses_geometry:
        feeds["geometry"] = np.concatenate([sizes[which], np.full((len(which), 1), push)], axis=1).astype(np.float32)
    if barrier.config.canonical:
        feeds["reference"] = (robot - origin).astype(np.float32)
    feeds["robot"] = (robot[None, None] + actions[None] - origin[:, None]).astype(np.float32)
    return feeds


def module_path(barrier, t):
    """encode, score(nominal), score(candidates) through the modules' own calls (the code before issue 26)."""
    from torch.nn import functional as F

    values, frame = barrier.features(t["history"], t.get("geometry"), t.get("reference"))
    _, (h, _) = barrier.history_encoder((values - barrier.object_mean) / barrier.object_std)
    encoding = h[-1]

    def score(robot):
        r = barrier.robot_encoder((barrier.robot_inputs(robot, frame) - barrier.robot_mean) / barrier.robot_std)
        first = barrier.head[0]
        hidden = F.linear(r, first.weight[:, encoding.shape[-1] :], first.bias) + F.linear(encoding, first.weight[:, : encoding.shape[-1]]).unsqueeze(1)
        return barrier.head[1:](hidden).squeeze(-1)

    return score(t["robot"][:, :1]), score(t["robot"][:, 1:])


def function_path(barrier, t):
    encoding = barrier.encode(t["history"], t.get("geometry"), t.get("reference"))
    return barrier.score(encoding, t["robot"][:, :1]), barrier.score(encoding, t["robot"][:, 1:])


def graph_inputs(t) -> list:
    return [t[k] for k in ("history", "geometry", "reference") if k in t]


def graph_path(graphs, t):
    """The same three questions through the frozen step graphs (`barriers.torch_graphs`)."""
    encoding = graphs.encode(*graph_inputs(t))
    return graphs.score(encoding, t["robot"][:, :1]), graphs.score(encoding, t["robot"][:, 1:])


def fused_graph_path(graphs, t):
    """The fused graph for the nominal (encoding kept), the score graph for the candidates: a filter step's calls."""
    b, encoding = graphs.fused(*graph_inputs(t), t["robot"][:, :1])
    return b, graphs.score(encoding, t["robot"][:, 1:])


def timed(variants: dict, repeats: int) -> dict[str, np.ndarray]:
    times = {k: [] for k in variants}
    for _ in range(repeats):
        for name, call in variants.items():
            started = time.perf_counter()
            call()
            times[name].append(time.perf_counter() - started)
    return {k: 1e3 * np.array(v) for k, v in times.items()}


def report(title: str, times: dict[str, np.ndarray], against: dict[str, str] | None = None) -> None:
    """A table of the variants; each row's saving against the row above, or the row `against` names."""
    print(f"\n{title}\n\n| variant | median (ms) | p99 (ms) | saves (median) |\n|---|---|---|---|")
    names = list(times)
    for k, name in enumerate(names):
        base = (against or {}).get(name, names[k - 1] if k else None)
        t = np.median(times[name])
        saving = "" if base is None else f"{np.median(times[base]) - t:+.3f} ms ({100 * (1 - t / np.median(times[base])):.0f}%) against '{base}'"
        print(f"| {name} | {t:.3f} | {np.percentile(times[name], 99):.3f} | {saving} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="recommended")
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    barrier = dcbf_zoo.load_barrier(args.barrier)
    world, window, robot, u_nom, sizes, push = rejected_state(barrier)
    probe = SafetyFilter(barrier)
    cell = Cell(probe, window, sizes, push, robot, u_nom)
    cell.once()
    which = probe._evaluated(robot)
    feeds = inputs(barrier, window, robot, u_nom, sizes, push, which)
    m, c = feeds["robot"].shape[:2]
    print(f"barrier {barrier.record.name}; {m} objects evaluated of 40, {c} moves (nominal + {c - 1} candidates); one thread; "
          f"{args.repeats} calls per variant, alternating; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    torch.set_num_threads(1)
    t = {k: torch.from_numpy(v) for k, v in feeds.items()}
    graphs = step_graphs(barrier, barrier.config.uses_geometry, barrier.config.canonical)
    assert graphs.reason is None, graphs.reason
    with torch.inference_mode():
        a, b = module_path(barrier, t), function_path(barrier, t)
        assert all(torch.equal(x, y) for x, y in zip(a, b)), "the function path must give the module path's numbers bit for bit"
        for path in (graph_path, fused_graph_path):
            assert all(torch.equal(x, y) for x, y in zip(a, path(graphs, t))), "the step graphs must give the modules' numbers bit for bit"
        first_batch = graph_inputs(t) + [t["robot"][:, :9]]
        report("torch inference (encode + nominal + candidates)", timed({
            "module calls": lambda: module_path(barrier, t),
            "the modules' functions": lambda: function_path(barrier, t),
            "frozen step graphs (encode, score, score)": lambda: graph_path(graphs, t),
            "frozen step graphs (fused, score): the filter's calls": lambda: fused_graph_path(graphs, t),
            "the fused graph on the first batch alone (9 moves)": lambda: graphs.fused(*first_batch),
        }, args.repeats), against={"frozen step graphs (fused, score): the filter's calls": "the modules' functions",
                                   "the fused graph on the first batch alone (9 moves)": "the modules' functions"})

    # the whole torch step, the caller on two threads (switched every step) or already on one
    switched, plain = Cell(SafetyFilter(barrier), window, sizes, push, robot, u_nom), Cell(SafetyFilter(barrier), window, sizes, push, robot, u_nom)
    for _ in range(args.repeats):
        torch.set_num_threads(2)
        switched.once()
        torch.set_num_threads(1)
        plain.once()
    report("the filter's torch step (filter threads = 1)", {"caller on 2 threads: set and restored each step": 1e3 * np.array(switched.times),
                                                           "caller on 1 thread: no switch": 1e3 * np.array(plain.times)})

    onnxruntime()
    models = {g: barrier_graph(barrier, g).SerializeToString() for g in ("encode", "score", "barrier")}
    encode_s, score_s, fused_s = session(models["encode"]), session(models["score"]), session(models["barrier"])
    halves = {k: v for k, v in feeds.items() if k != "robot"}

    def three_calls():
        encoding = encode_s.run(None, {k: v.copy() for k, v in halves.items()})[0]
        score_s.run(None, {"encoding": encoding, "robot": feeds["robot"][:, :1].copy()})
        return score_s.run(None, {"encoding": encoding, "robot": feeds["robot"][:, 1:].copy()})

    def fused_new():
        return fused_s.run(None, {k: v.copy() for k, v in feeds.items()})

    def fused_nine():  # the call a refused step's first batch makes: u and its 8 nearest candidates
        return fused_s.run(None, {**halves, "robot": feeds["robot"][:, :9].copy()})

    bound = FusedSession(models["barrier"], barrier.config.history, barrier.config.uses_geometry, barrier.config.canonical)
    unrolled = FusedSession(barrier_graph(barrier, "barrier", lstm="unrolled").SerializeToString(), barrier.config.history,
                            barrier.config.uses_geometry, barrier.config.canonical)
    ort = onnxruntime()
    loose = FusedSession(models["barrier"], barrier.config.history, barrier.config.uses_geometry, barrier.config.canonical)
    loose.session = ort.InferenceSession(models["barrier"], providers=["CPUExecutionProvider"])  # default options
    loose._binding = loose.session.io_binding()

    def into(fs):
        def call():
            for k, v in fs.inputs(m, c).items():
                v[...] = feeds[k]
            return fs.run()
        return call

    report("onnxruntime inference", timed({
        "encode + score + score graphs, new arrays": three_calls,
        "fused graph, one call, new arrays": fused_new,
        "fused graph, reused bound buffers": into(bound),
        "the same, onnxruntime's default session options": into(loose),
        "the backend's, the LSTM unrolled into matmuls": into(unrolled),
        "the fused graph on the first batch alone (9 moves)": fused_nine,
    }, args.repeats), against={k: "fused graph, reused bound buffers" for k in (
        "the same, onnxruntime's default session options", "the backend's, the LSTM unrolled into matmuls",
        "the fused graph on the first batch alone (9 moves)")})

    # the filter's whole step, each of its cuts on and off: the candidates scored nearest u first (until
    # the choice is settled) or all at once, and still objects' encodings kept (it acts from KEEP_FROM
    # objects evaluated: here on the N = 160 state with every object evaluated)
    for label, n, extra in (("N = 40, selective", 40, {}), ("N = 160, every object", 160, {"radius": 1e3})):
        w, s = scaled_window(window, sizes, robot, n)
        cuts = {"torch": (("all", False, False), ("nearest-first", False, False), ("nearest-first", False, True), ("nearest-first", True, True)),
                "onnxruntime": (("all", False, True), ("nearest-first", False, True), ("nearest-first", True, True))}
        variants = {
            f"{b}, {scoring}{', step graphs' if traced and b == 'torch' else ''}{', still kept' if keep else ''}": Cell(
                SafetyFilter(barrier, backend=b, scoring=scoring, keep_still=keep, traced=traced, **extra), w, s, push, robot, u_nom)
            for b, settings in cuts.items()
            for scoring, keep, traced in settings
        }
        alternate(variants, max(20, args.repeats // (4 if n > 40 else 1)))
        first = {name: next(k for k in variants if k.split(",")[0] == name.split(",")[0]) for name in variants}  # each backend's "all"
        first = {k: (None if v == k else v) for k, v in first.items()}
        report(f"the filter's whole step, {label} (scored / encoded by the last step: "
               + "; ".join(f"{k}: {c.info['n_candidates']} / {c.safety._scorer.encoded}" for k, c in variants.items()) + ")",
               {k: 1e3 * np.array(c.times) for k, c in variants.items()}, against=first)

    floors(barrier, graphs, fused_s, session(models["score"]), t, feeds, halves, window, sizes, push, robot, u_nom, args.repeats)


def floors(barrier, graphs, fused_s, score_s, t, feeds, halves, window, sizes, push, robot, u_nom, repeats: int) -> None:
    """The calls a step cannot do without, each in a loop by itself (nothing between calls: code and
    weights stay in cache, the best case): the refused N = 40 step's one call (10 histories encoded, u
    and its 8 nearest candidates scored), and the score call of the N = 160 step with every object
    evaluated (160 encodings kept, 9 moves each)."""
    w, s = scaled_window(window, sizes, robot, 160)
    probe = Cell(SafetyFilter(barrier, backend="onnxruntime", radius=1e3), w, s, push, robot, u_nom)
    probe.once()
    scorer = probe.safety._scorer
    moves = candidate_actions(u_nom, 16, 4, 0.01)[:9]
    robots = (robot[None, None] + moves[None] - scorer._origin[:, None]).astype(np.float32)
    encoding = np.ascontiguousarray(scorer._encoding)
    nine = {**halves, "robot": feeds["robot"][:, :9].copy()}
    first_batch = graph_inputs(t) + [t["robot"][:, :9].contiguous()]
    calls = {
        "onnxruntime, N = 40: the fused graph, 10 histories, 9 moves": lambda: fused_s.run(None, nine),
        "torch, N = 40: the fused step graph, the same": lambda: graphs.fused(*first_batch),
        f"onnxruntime, N = 160: the score graph, {len(encoding)} encodings x 9 moves": lambda: score_s.run(None, {"encoding": encoding, "robot": robots}),
    }
    print(f"\nthe calls a step cannot avoid, each {4 * repeats} times in a loop by itself (after {repeats} to warm up)\n")
    print("| call | median (ms) | p99 (ms) |\n|---|---|---|")
    with torch.inference_mode():
        for name, call in calls.items():
            for _ in range(repeats):
                call()
            times = []
            for _ in range(4 * repeats):
                started = time.perf_counter()
                call()
                times.append(time.perf_counter() - started)
            ms = 1e3 * np.array(times)
            print(f"| {name} | {np.median(ms):.3f} | {np.percentile(ms, 99):.3f} |")
    pairs, macs = len(encoding) * 9, pair_macs(barrier)
    print(f"\nN = 160: {pairs} (object, move) pairs x {macs / 1000:.1f} k multiply-adds = {2 * pairs * macs / 1e6:.0f} MFLOP "
          f"in the score graph's matmuls alone")


def pair_macs(barrier) -> int:
    """Multiply-adds per (object, move) pair of the score half: the robot encoder, the fusion layer's
    robot share (its history share is computed once per object), and the rest of the head."""
    robot = [m for m in barrier.robot_encoder if hasattr(m, "weight")]
    head = [m for m in barrier.head if hasattr(m, "weight")]
    share = head[0].weight.shape[0] * robot[-1].weight.shape[0]
    return sum(m.weight.numel() for m in robot) + share + sum(m.weight.numel() for m in head[1:])


if __name__ == "__main__":
    main()
