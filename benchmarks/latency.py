"""How long the learned filter's step takes: per object count, per backend, per cut, per feature set, per version.

    python benchmarks/latency.py COMMAND [options]      # -h lists the commands; COMMAND -h tells what each measures

Every figure is of one torch thread unless a variant says otherwise, its variants alternating
step by step (`harness`).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import warnings
from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

import dcbf_zoo
from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import GEOMETRY, LEGACY
from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier
from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, scene_for
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.runtime.candidates import candidate_actions
from dcbf_zoo.runtime.envelope import EnvelopeWarning
from dcbf_zoo.runtime.oracle import PhysicsOracleFilter
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode
from dcbf_zoo.sim.scene import scene_geometry
from dcbf_zoo.zoo import load_barrier

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script from the repository root
from harness import Suite, arg, busy_core, default_backends, fmt, one_torch_thread, side_by_side, summary_ms, take_turns, turns, utc_now  # noqa: E402

suite = Suite(__doc__)
ROOT = Path(__file__).resolve().parents[1]


# -- the rejected state: the filter's worst common case ---------------------------------------------

COUNTS = (4, 10, 40, 160, 640)
DENSITY = 40.0  # bottles per square metre
BOTTLE = (0.05, 0.2)  # radius and height of the still bottles added around the table, m


def rejected_state(barrier, seeds: int = 50):
    """A 40-bottle world at a step where the learned filter rejects Do Nothing's action: the world,
    the history window (T, 40, 4), the robot position, the nominal action, and the sizes (40, 2)
    and push height the observation carries."""
    config = SceneConfig(n_objects=40)
    history_length = barrier.config.history
    for seed in range(seeds):
        spec, task = make_episode(config, seed)
        world = ClutterWorld(spec, config)
        world.reset(task.start)
        safety, nominal = SafetyFilter(barrier), DoNothing()
        window = []
        for _ in range(400):
            observation = world.observation(task.goal)
            window = (window + [observation["objects"]])[-history_length:]
            u_nom = nominal.act(observation)
            sizes, push = observation["object_sizes"], observation["push_height"]
            u, info = safety.step(observation["robot"], observation["objects"], u_nom, sizes=sizes, push_height=push)
            if info["untrusted"]:
                raise RuntimeError(f"the filter did not trust the scene's observation: {info['untrusted']}")
            if not info["nominal_kept"] and len(window) == history_length:
                return world, np.array(window), observation["robot"], u_nom, sizes, push
            world.step(u)
    raise RuntimeError("the filter never rejected the nominal action")


def scaled_window(window: np.ndarray, sizes: np.ndarray, robot: np.ndarray, n: int, around: str = "robot") -> tuple[np.ndarray, np.ndarray]:
    """The window and sizes with N objects: the N nearest the robot, or the 40 plus still bottles off
    the table, on a grid at the same density, the nearest the robot first (`around="robot"`), or in
    the grid's order about the table's centre (`"table"`, the layout of the runs before 2026-12-18
    14:30 UTC). About the table, N = 160 puts bottles up to 2.7 m from the robot: the recommended
    barrier's data never had an object so far, and from about 2 m its B for a still bottle is below
    zero, so every step there fell back and scored all 66 candidates. About the robot, the 120 added
    bottles lie 0.6-1.3 m from it, where that barrier's B for a still bottle is 0.19 or more."""
    if n <= window.shape[1]:
        nearest = np.sort(np.argsort(np.linalg.norm(window[-1, :, :2] - robot, axis=1))[:n])
        return window[:, nearest], sizes[nearest]
    if around not in ("robot", "table"):
        raise ValueError(f"around={around!r}: expected 'robot' or 'table'")
    spacing = 1.0 / math.sqrt(DENSITY)
    side = math.ceil(math.sqrt(n)) + 12
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)
    grid = (ij - (side - 1) / 2) * spacing
    if around == "robot":
        grid = grid + robot
        grid = grid[np.argsort(np.linalg.norm(grid - robot, axis=1), kind="stable")]
    outside = grid[np.max(np.abs(grid), axis=1) > 0.8][: n - window.shape[1]]
    extra = np.zeros((window.shape[0], len(outside), 4))
    extra[:, :, :2] = outside
    extra[:, :, 2] = BOTTLE[1] / 2
    return np.concatenate([window, extra], axis=1), np.concatenate([sizes, np.tile(BOTTLE, (len(outside), 1))])


class Cell:
    """One filter timed on one state: prime it with the window's first T - 1 steps, time the last."""

    def __init__(self, safety: SafetyFilter, window, sizes, push, robot, u_nom) -> None:
        self.safety, self.window, self.sizes, self.push, self.robot, self.u_nom = safety, window, sizes, push, robot, u_nom
        self.times: list[float] = []
        self.info: dict = {}

    def once(self) -> float:
        safety = self.safety
        safety.reset()
        for t in range(len(self.window) - 1):
            safety.step(self.robot, self.window[t], np.zeros(2), sizes=self.sizes, push_height=self.push)
        started = time.perf_counter()
        _, self.info = safety.step(self.robot, self.window[-1], self.u_nom, sizes=self.sizes, push_height=self.push)
        self.times.append(time.perf_counter() - started)
        assert not self.info["nominal_kept"] and not self.info["untrusted"], "the nominal action was kept; this would not time the rejected path"
        return self.times[-1]

    def stats(self) -> tuple[float, float, float]:
        """median, p99, max (ms)."""
        return summary_ms(self.times)


def alternate(cells: dict, repeats: int) -> None:
    """Each cell's step timed `repeats` times, the cells taking turns."""
    take_turns({key: cell.once for key, cell in cells.items()}, repeats)


# -- filter ------------------------------------------------------------------------------------------


def load_comparison(barrier, state, backends: list[str], repeats: int, default_threads: int) -> None:
    """N = 40 selective and N = 160 all evaluated, per backend (and torch on its default threads), idle and with a core busy."""
    _, window, robot, u_nom, sizes, push = state
    settings = [(b, 1) for b in backends]
    if default_threads != 1:
        settings.insert(1, ("torch", default_threads))
    shapes = {"N = 40, selective": (40, {}), "N = 160, every object": (160, {"radius": 1e3})}
    print(f"{repeats} timed steps per cell, nominal action rejected, K = 64 candidates; every cell of a load alternating step by step")
    print("| load | state | backend | threads | evaluated | median (ms) | p99 (ms) | max (ms) |")
    print("|---|---|---|---|---|---|---|---|")
    for load, context in (("idle", nullcontext), ("other core busy", busy_core)):
        cells = {}
        for label, (n, extra) in shapes.items():
            w, s = scaled_window(window, sizes, robot, n)
            for backend, threads in settings:
                safety = SafetyFilter(barrier, backend=backend, threads=threads, **extra)
                cells[(label, backend, threads)] = Cell(safety, w, s, push, robot, u_nom)
        with context():
            alternate(cells, repeats)
        for (label, backend, threads), cell in cells.items():
            print(f"| {load} | {label} | {backend} | {threads} | {cell.info['n_objects_evaluated']} | {fmt(cell.stats())} |")


def scaling(barrier, state, backends: list[str], repeats: int) -> dict:
    """The latency table against N, both backends, selective and every object; returns the N = 40 cells."""
    world, window, robot, u_nom, sizes, push = state
    print(f"one thread, {repeats} timed steps per cell, nominal action rejected, K = 64 candidates, the cells of a row alternating")
    head = " | ".join(f"{b} {m}: median | p99 | max (ms)" for m in ("selective", "every object") for b in backends)
    print(f"| N | evaluated | {head} |")
    print("|---|---|" + "---|---|---|" * 2 * len(backends))
    medians: dict = {}
    at_40 = {}
    for n in COUNTS:
        w, s = scaled_window(window, sizes, robot, n)
        cells = {
            (mode, b): Cell(SafetyFilter(barrier, backend=b, **({"radius": 1e3} if mode == "every object" else {})), w, s, push, robot, u_nom)
            for mode in ("selective", "every object")
            for b in backends
        }
        alternate(cells, repeats)
        for key, cell in cells.items():
            medians.setdefault(key, []).append(cell.stats()[0])
        evaluated = f"{cells[('selective', backends[0])].info['n_objects_evaluated']} / {n}"
        print(f"| {n} | {evaluated} | " + " | ".join(fmt(c.stats()) for c in cells.values()) + " |")
        if n == 40:
            at_40 = cells
    fit = lambda ys: np.polyfit(np.log(COUNTS), np.log(ys), 1)[0]  # noqa: E731
    print("\npower-law exponent of the median latency: " + ", ".join(f"{b} {m} N^{fit(v):.3f}" for (m, b), v in medians.items()))
    if len(backends) > 1:
        t, o = (np.median(at_40[("selective", b)].times) for b in backends[:2])
        print(f"N = 40 selective, median {backends[0]} / {backends[1]}: {t / o:.2f}x")
    return at_40


def oracle_line(world, u_nom, learned_40: float) -> None:
    oracle = PhysicsOracleFilter(world)
    as_run = []
    for _ in range(3):
        started = time.perf_counter()
        _, oracle_info = oracle.step(world.robot_xy, world.object_states(), u_nom)
        as_run.append(time.perf_counter() - started)
    cfg = oracle.config
    candidates = candidate_actions(u_nom, cfg.candidates // cfg.lengths, cfg.lengths, cfg.max_step)
    started = time.perf_counter()
    for c in candidates:
        oracle.peak_tilt(c)
    full = time.perf_counter() - started
    run = float(np.median(as_run))
    print(
        f"N = 40, same state: learned (torch) {1e3 * learned_40:.3f} ms; oracle as it runs {1e3 * run:.1f} ms "
        f"({oracle_info['n_candidates']} rollouts until the first safe one; physics kept the nominal: {oracle_info['nominal_kept']}) "
        f"= {run / learned_40:.0f}x; oracle over all {len(candidates)} candidates {1e3 * full:.0f} ms = {full / learned_40:.0f}x"
    )


@suite.command(
    "filter",
    arg("--barrier", default="recommended", help="any zoo barrier (name, alias or folder)"),
    arg("--repeats", type=int, default=200),
    arg("--backends", nargs="+", default=None, help="default: torch and, when installed, onnxruntime"),
    arg("--busy-core", action="store_true", help="N = 40 and N = 160 per backend, idle and with the other core busy"),
)
def filter_latency(args) -> None:
    """Step latency of the learned safety filter, torch and onnxruntime side by side, against object count.

    python benchmarks/latency.py filter [--barrier recommended] [--repeats 200] [--busy-core] [--backends torch onnxruntime]

The timed state is real: Do Nothing runs through a seeded 40-bottle scene behind the learned
filter until the filter rejects the nominal action (the observation's sizes and push height go to
the filter, so any zoo barrier works, geometry and frame included). From that moment's history
window: N = 4 and 10 keep the bottles nearest the end effector; N = 160 and 640 add still bottles
off the table, on a grid at the same density (40 per square metre), the nearest the robot first
(`scaled_window`). The filter is primed with the window and its next step timed REPEATS times per
cell (median, p99, max), on one thread (`FilterConfig.threads`), with selective evaluation (the
card's radius and motion tolerance) and with every object evaluated (the composition's own cost).
The backends (and the cells of a row) alternate step by step, so drifts in the machine's load fall
on all alike. A power law latency ~ N^k is fitted to each column of medians.

The oracle is timed on the same 40-bottle state: as it runs (trying candidates nearest to the
nominal first, stopping at the first safe one) and over the full candidate set.

`--busy-core` times instead N = 40 (selective) and N = 160 (every object evaluated) on idle cores,
then with a busy-loop process started beside it (what a controller, a simulator or a second worker
does to the machine): torch on one thread, torch on its default thread count, onnxruntime on one.

Targets (issue 26), N = 40, K = 64, nominal rejected, one thread: onnxruntime median <= 0.15 ms and
p99 <= 0.3 ms idle, p99 <= 0.6 ms with the other core busy; every object at N = 160 under 1 ms median.
"""
    default_threads = torch.get_num_threads()  # before anything sets it
    backends = args.backends or default_backends()
    barrier = dcbf_zoo.load_barrier(args.barrier)
    state = rejected_state(barrier)
    print(f"barrier {barrier.record.name} ({barrier.config.frame} frame, features {','.join(barrier.config.object_features)}); "
          f"backends {', '.join(backends)}; torch's default here is {default_threads} threads; {utc_now()}")
    if args.busy_core:
        load_comparison(barrier, state, backends, args.repeats, default_threads)
        return
    at_40 = scaling(barrier, state, backends, args.repeats)
    oracle_line(state[0], state[3], float(np.median(at_40[("selective", "torch")].times)) if "torch" in backends else float("nan"))


# -- inference ---------------------------------------------------------------------------------------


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
    """ms of each call, the calls taking turns."""
    return {k: 1e3 * np.array(v) for k, v in side_by_side(variants, repeats).items()}


def report(title: str, times: dict[str, np.ndarray], against: dict[str, str] | None = None) -> None:
    """A table of the variants; each row's saving against the row above, or the row `against` names."""
    print(f"\n{title}\n\n| variant | median (ms) | p99 (ms) | saves (median) |\n|---|---|---|---|")
    names = list(times)
    for k, name in enumerate(names):
        base = (against or {}).get(name, names[k - 1] if k else None)
        t = np.median(times[name])
        saving = "" if base is None else f"{np.median(times[base]) - t:+.3f} ms ({100 * (1 - t / np.median(times[base])):.0f}%) against '{base}'"
        print(f"| {name} | {t:.3f} | {np.percentile(times[name], 99):.3f} | {saving} |")


@suite.command("inference", arg("--barrier", default="recommended"), arg("--repeats", type=int, default=300))
def inference_overheads(args) -> None:
    """What each cut of per-step overhead saves: the barrier's inference at one rejected 40-bottle step, variant by variant.

    python benchmarks/latency.py inference [--barrier recommended] [--repeats 300]

The state is `rejected_state` (N = 40, the objects the filter evaluates there, K = 64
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
  robot, `scaled_window`);
- the calls a step cannot avoid, each in a loop by itself, the best case for each (`floors`): the
  floor under the step's latency, whatever the Python around it.
"""
    from dcbf_zoo.barriers.modeling_onnx import FusedSession, onnxruntime, session
    from dcbf_zoo.barriers.onnx_graphs import barrier_graph
    from dcbf_zoo.barriers.torch_graphs import step_graphs

    barrier = dcbf_zoo.load_barrier(args.barrier)
    world, window, robot, u_nom, sizes, push = rejected_state(barrier)
    probe = SafetyFilter(barrier)
    cell = Cell(probe, window, sizes, push, robot, u_nom)
    cell.once()
    which = probe._evaluated(robot)
    feeds = inputs(barrier, window, robot, u_nom, sizes, push, which)
    m, c = feeds["robot"].shape[:2]
    print(f"barrier {barrier.record.name}; {m} objects evaluated of 40, {c} moves (nominal + {c - 1} candidates); one thread; "
          f"{args.repeats} calls per variant, alternating; {utc_now()}")
    one_torch_thread()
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


# -- geometry and frame: two random barriers of the zoo's widths, one difference apart ---------------

GEOMETRY_TARGET, FRAME_TARGET = 1.2, 1.1
WORST_CASE = dict(radius=10.0, margin=1e9, threads=1, control_period=0.04)
"""Every object evaluated, the nominal always rejected: N encodings and N x K scores a step."""


def random_barrier(features: tuple[str, ...] = GEOMETRY, frame: str | None = None) -> DenseContactBarrier:
    """A barrier of the zoo's widths, its weights drawn from seed 0 and its normalisation at identity."""
    torch.manual_seed(0)
    config = BarrierConfig(object_features=features) if frame is None else BarrierConfig(object_features=features, frame=frame)
    return DenseContactBarrier(config).eval()


def scene_state(n: int, seed: int = 10_000) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """The robot and the last 12 object states of a `mixed` scene after 20 Do Nothing steps, and its geometry."""
    config = scene_for(n, family_name="mixed")
    spec, task = make_episode(config, seed)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    nominal, states = DoNothing(config.max_step), []
    for _ in range(20):
        states.append(world.object_states())
        world.step(nominal.act({"robot": world.robot_xy, "goal": task.goal, "objects": states[-1]}))
    return world.robot_xy, states[-12:], scene_geometry(spec, config)


def timed_step(safety: SafetyFilter, robot, states, geometry) -> float:
    """Prime a fresh history with the states, then time one step."""
    safety.reset()
    for k, objects in enumerate(states[:-1]):
        safety.step(robot, objects, [0.01, 0.0], time=0.04 * k, sizes=geometry[:, :2], push_height=float(geometry[0, 2]))
    started = time.perf_counter()
    safety.step(robot, states[-1], [0.01, 0.0], time=0.04 * (len(states) - 1), sizes=geometry[:, :2], push_height=float(geometry[0, 2]))
    return time.perf_counter() - started


def compare(a: SafetyFilter, b: SafetyFilter, state, repeats: int) -> tuple[float, float]:
    """Median ms of each filter's step on `state`, the two taking turns."""
    times = take_turns({"a": lambda: timed_step(a, *state), "b": lambda: timed_step(b, *state)}, repeats)
    return statistics.median(times["a"]) * 1e3, statistics.median(times["b"]) * 1e3


@suite.command(
    "geometry",
    arg("--repeats", type=int, default=300),
    arg("--objects", type=int, default=40),
    arg("--geometric", default=None, help="a published geometry barrier to time as well"),
)
def geometry_latency(args) -> None:
    """Filter latency with geometry features against the paper's: N = 40 objects, K = 64 candidates, one thread.

    python benchmarks/latency.py geometry [--repeats 300] [--objects 40] [--geometric mixed-initial]

Two barriers of the same widths (the zoo's: LSTM 64, robot MLP 64-64, head 128-64), one reading
the paper's four features, one the seven of `barriers.features.GEOMETRY`, with their weights
drawn from one seed and their normalisation at identity, so that the difference is the features'
cost alone. Every object is evaluated (filter radius 10 m) and the nominal move is always
rejected (margin 1e9), so each step encodes N histories and scores N x K candidates: the
filter's worst case. The two are timed step by step alternately, on one torch thread, from one
state of a seeded 40-object `mixed` scene after 20 steps of Do Nothing; medians and the ratio.
With `--geometric NAME` a published geometry barrier is timed too, against `bottles4-hold10-refined-s0.01`.
Target: the geometry barrier's step at most 1.2x the paper's.
"""
    one_torch_thread()
    warnings.simplefilter("ignore")  # the random barriers have no envelope; the published paper one is outside it here
    state = scene_state(args.objects)
    print(f"N = {args.objects} objects (mixed family), K = 64 candidates, every object evaluated, nominal always rejected; medians of {args.repeats}\n")
    print("| barriers | paper's features (ms) | geometry features (ms) | ratio | target |")
    print("|---|---|---|---|---|")
    legacy, geometric = compare(SafetyFilter(random_barrier(LEGACY), **WORST_CASE), SafetyFilter(random_barrier(GEOMETRY), **WORST_CASE), state, args.repeats)
    print(f"| same widths, random weights | {legacy:.3f} | {geometric:.3f} | {geometric / legacy:.2f}x | <= {GEOMETRY_TARGET}x |")
    if args.geometric:
        paper = SafetyFilter(load_barrier("bottles4-hold10-refined-s0.01"), **WORST_CASE)
        legacy, geometric = compare(paper, SafetyFilter(load_barrier(args.geometric), **WORST_CASE), state, args.repeats)
        print(f"| bottles4-hold10-refined-s0.01 vs {args.geometric} | {legacy:.3f} | {geometric:.3f} | {geometric / legacy:.2f}x | <= {GEOMETRY_TARGET}x |")


@suite.command(
    "frame",
    arg("--repeats", type=int, default=300),
    arg("--objects", type=int, default=40),
    arg("--published", nargs=2, default=None, metavar=("TRANSLATE", "CANONICAL"), help="two zoo barriers to time as well"),
    arg("--busy-core", action="store_true", help="keep another core busy while timing"),
)
def frame_latency(args) -> None:
    """Filter latency in the canonical object frame against the paper's translation: N = 40, K = 64, one thread.

    python benchmarks/latency.py frame [--repeats 300] [--objects 40] [--published mixed-refined mixed-canonical-refined] [--busy-core]

Two barriers of the zoo's widths reading the same geometry features, one in the `translate`
frame and one in the `canonical` frame (`barriers.frames`), weights drawn from one seed, so the
difference is the frame's cost alone: turning each history and every candidate, and the extra
input column. Every object is evaluated and the nominal always rejected (the filter's worst
case: N encodings and N x K scores a step), timed step by step alternately from one state of a
seeded 40-object `mixed` scene (`scene_state`). `--published A B` times two zoo
barriers the same way; `--busy-core` keeps the other core busy with a spinning process.
Target (issue 23): the canonical step at most 1.1x the translate one.
"""
    one_torch_thread()
    warnings.simplefilter("ignore")  # random barriers have no envelope
    with busy_core() if args.busy_core else nullcontext():
        state = scene_state(args.objects)
        load = "the other core busy" if args.busy_core else "no extra load"
        print(f"N = {args.objects} objects (mixed family), K = 64 candidates, every object evaluated, nominal always rejected, {load}; medians of {args.repeats}\n")
        print("| barriers | translate frame (ms) | canonical frame (ms) | ratio | target |")
        print("|---|---|---|---|---|")
        translate, canonical = (SafetyFilter(random_barrier(frame=frame), **WORST_CASE) for frame in ("translate", "canonical"))
        a, b = compare(translate, canonical, state, args.repeats)
        print(f"| same widths, random weights | {a:.3f} | {b:.3f} | {b / a:.2f}x | <= {FRAME_TARGET}x |")
        if args.published:
            first, second = (SafetyFilter(load_barrier(name), **WORST_CASE) for name in args.published)
            a, b = compare(first, second, state, args.repeats)
            print(f"| {args.published[0]} vs {args.published[1]} | {a:.3f} | {b:.3f} | {b / a:.2f}x | <= {FRAME_TARGET}x |")


# -- explain -----------------------------------------------------------------------------------------

N_EXPLAINED = 40
VARIANTS = ("without the parameter", "explain=False", "explain=True")


def explained_state(barrier, seeds: range = range(10000, 10050)):
    """History window (T, 40, 4), robot and nominal move at a step where the filter rejects Do Nothing's
    move, in the benchmark's scene (`scene_for`, not `rejected_state`'s: the filter told its period)."""
    config = scene_for(N_EXPLAINED)
    for seed in seeds:
        spec, task = make_episode(config, seed)
        world = ClutterWorld(spec, config)
        world.reset(task.start)
        safety, nominal, window = SafetyFilter(barrier, control_period=config.control_period), DoNothing(config.max_step), []
        for _ in range(400):
            robot, objects = world.robot_xy, world.object_states()
            window = (window + [objects])[-barrier.config.history :]
            u_nom = nominal.act({"robot": robot, "goal": task.goal, "objects": objects})
            u, info = safety.step(robot, objects, u_nom)
            if not info["nominal_kept"] and len(window) == barrier.config.history:
                return np.array(window), robot, u_nom, config
            world.step(u)
    raise RuntimeError("the filter never rejected the nominal move")


def explained_step(safety: SafetyFilter, window: np.ndarray, robot: np.ndarray, u_nom: np.ndarray, variant: str) -> tuple[float, float, dict]:
    """Wall and CPU seconds (this thread's: what other processes on the core do not stretch) of one step."""
    safety.reset()
    for t in range(len(window) - 1):
        safety.step(robot, window[t], np.zeros(2))
    kwargs = {} if variant == VARIANTS[0] else {"explain": variant == VARIANTS[2]}
    wall, cpu = time.perf_counter(), time.thread_time()
    _, info = safety.step(robot, window[-1], u_nom, **kwargs)
    return time.perf_counter() - wall, time.thread_time() - cpu, info


def step_overhead(barrier, repeats: int, radius: float | None = None) -> None:
    """The three variants timed on the rejected state; with `radius`, every object within it evaluated."""
    window, robot, u_nom, config = explained_state(barrier)
    settings = {"control_period": config.control_period, "threads": 1, **({} if radius is None else {"radius": radius})}
    filters = {v: SafetyFilter(barrier, **settings) for v in VARIANTS}
    wall: dict[str, list[float]] = {v: [] for v in VARIANTS}
    cpu: dict[str, list[float]] = {v: [] for v in VARIANTS}
    infos = {}
    for k in range(repeats):
        for variant in turns(VARIANTS, k):  # each variant first, second and third in turn
            seconds, busy, infos[variant] = explained_step(filters[variant], window, robot, u_nom, variant)
            assert not infos[variant]["nominal_kept"], "the nominal move was kept; this would not time the rejected path"
            wall[variant].append(seconds)
            cpu[variant].append(busy)
    info = infos[VARIANTS[2]]
    assert info["n_candidates"] == 66 and len(info["candidates"]) == 66 and "candidates" not in infos[VARIANTS[1]]
    which = "the card's selective evaluation" if radius is None else f"every object within {radius:g} m evaluated"
    print(f"\nN = {N_EXPLAINED}, {which}: {info['n_objects_evaluated']} evaluated; {info['n_candidates']} candidates scored "
          f"(64 + the nominal + zero), nominal rejected, one torch thread, {repeats} timed steps per variant, alternated")
    print("| step | wall: median (ms) | p95 (ms) | ratio | CPU: median (ms) | p95 (ms) | ratio |")
    print("|---|---|---|---|---|---|---|")
    ratios = {}
    for variant in VARIANTS:
        row = []
        for times in (wall, cpu):
            values, plain = np.array(times[variant]), np.array(times[VARIANTS[0]])
            ratio = float(np.median(values / plain))  # paired: a round another process interrupted spoils one ratio
            row += [f"{1e3 * np.median(values):.3f}", f"{1e3 * np.percentile(values, 95):.3f}", f"{ratio:.3f}x"]
        ratios[variant] = ratio  # the CPU time's
        print(f"| {variant} | " + " | ".join(row) + " |")
    off, on = ratios[VARIANTS[1]], ratios[VARIANTS[2]]
    print(f"CPU time per step, explain=False / plain: {off:.3f}x (target <= 1.02x: {'met' if off <= 1.02 else 'MISSED'}); "
          f"explain=True / plain: {on:.3f}x (target < 2x: {'met' if on < 2 else 'MISSED'})")


def command_time(barrier: str, runs: int, seed: int) -> None:
    """`dcbf explain` on a 40-object task, as a user runs it: wall and CPU time, the recording's size."""
    walls, cpus, sizes = [], [], []
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as folder:
        for k in range(runs):
            out, rrd = Path(folder) / f"story{k}.png", Path(folder) / f"episode{k}.rrd"
            argv = [sys.executable, "-m", "dcbf_zoo.cli", "explain", "--objects", str(N_EXPLAINED), "--seed", str(seed), "--barrier", barrier,
                    "--out", str(out), "--value-map", "40", "--rerun", str(rrd)]
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            started = time.perf_counter()
            done = subprocess.run(argv, capture_output=True, text=True)
            walls.append(time.perf_counter() - started)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
            if done.returncode != 0:
                raise RuntimeError(f"dcbf explain failed: {done.stderr.strip()}")
            rate = re.search(r"(\d+) kB per second of episode", done.stdout)
            sizes.append(int(rate.group(1)) if rate else -1)
            printed = done.stdout
    steps = re.search(r": (\d+) steps \(([\d.]+) s\)", printed)
    print(f"\n`dcbf explain --objects {N_EXPLAINED} --seed {seed} --value-map 40 --rerun ...` (summary, plot, value map, recording; no video), "
          f"{runs} runs, {os.cpu_count()} cores, load average {load:.1f} before them:")
    print(f"episode: {steps.group(1)} steps, {steps.group(2)} s" if steps else "episode: ?")
    print(f"wall time: median {statistics.median(walls):.2f} s (runs {', '.join(f'{w:.2f}' for w in walls)}); "
          f"CPU time: median {statistics.median(cpus):.2f} s (target wall < 10 s: {'met' if statistics.median(walls) < 10 else 'MISSED'})")
    print(f"recording: {statistics.median(sizes)} kB per second of episode")


@suite.command(
    "explain",
    arg("--barrier", default="bottles4-hold10-refined-s0.01"),
    arg("--repeats", type=int, default=300, help="timed steps per variant"),
    arg("--runs", type=int, default=3, help="runs of `dcbf explain` timed (0: none)"),
    arg("--seed", type=int, default=4, help="the 40-object task `dcbf explain` runs"),
)
def explain_overhead(args) -> None:
    """What explaining a filter step costs, and how long `dcbf explain` takes on a 40-object task.

    python benchmarks/latency.py explain [--barrier bottles4-hold10-refined-s0.01] [--repeats 300] [--runs 3]

The timed state is real: Do Nothing runs through a seeded 40-bottle benchmark scene behind the
learned filter until the filter rejects the nominal move (so the step scores its 64-candidate
grid, plus the nominal and the zero move). From that moment's history window the filter is
primed and its next step timed, on one torch thread, three ways alternated step by step in
one process (drifts in the machine's load fall on all three alike): `step(...)` as every
caller writes it, `step(..., explain=False)`, and `step(..., explain=True)`; first with the
card's selective evaluation, then with all 40 objects evaluated (the explanation's cost grows
with the objects it explains). Targets: the second within 1.02x of the first (off, explaining
costs nothing), the third under 2x. Each step's wall time and its thread's CPU time are kept;
the verdicts read the CPU time, which the other processes of a shared machine do not stretch
(with the load average at 4 on two cores the wall-time medians of two identical calls differ
by 3%), as the median over the rounds of each variant's time over the plain step's in the
same round.

Then `dcbf explain` runs as a user runs it, in a fresh process, on a 40-object task: the
summary, the plot of B over time, the value map at one step and a Rerun recording (no video);
its wall time (target: under 10 s on two cores), its CPU time, and the recording's size per
second of episode are printed, with the machine's load average (other work on the cores
stretches wall time, not CPU time).
"""
    one_torch_thread()
    barrier = dcbf_zoo.load_barrier(args.barrier)
    print(f"barrier {args.barrier}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    step_overhead(barrier, args.repeats)
    step_overhead(barrier, args.repeats, radius=10.0)
    if args.runs:
        command_time(args.barrier, args.runs, args.seed)


# -- step-overhead: against an earlier runtime/filter.py, in this process ----------------------------


def load_earlier(path: str):
    spec = importlib.util.spec_from_file_location("earlier_filter", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["earlier_filter"] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def recorded_steps(barrier, seeds=(10000, 10001, 10002, 10003), steps=150) -> list[list[tuple]]:
    config = scene_for(40)
    episodes = []
    for seed in seeds:
        spec, task = make_episode(config, seed)
        world = ClutterWorld(spec, config)
        world.reset(task.start)
        safety, nominal, recorded = SafetyFilter(barrier), DoNothing(), []
        for _ in range(steps):
            observation = {"robot": world.robot_xy, "goal": task.goal, "objects": world.object_states()}
            recorded.append((observation["robot"], observation["objects"], nominal.act(observation)))
            world.step(safety.step(*recorded[-1])[0])
        episodes.append(recorded)
    return episodes


@suite.command(
    "step-overhead",
    arg("earlier", help="an earlier dcbf_zoo/runtime/filter.py"),
    arg("--seeds", type=int, default=4, help="seeded benchmark tasks recorded (10000 on)"),
    arg("--steps", type=int, default=150, help="Do Nothing steps recorded per task"),
    arg("--repeats", type=int, default=5),
)
def filter_step_overhead(args) -> None:
    """The learned filter's step against an earlier version of it, alternated step by step in one process.

    git show aa0b42b:dcbf_zoo/runtime/filter.py > /tmp/filter_before.py   # before the operating envelope
    python benchmarks/latency.py step-overhead /tmp/filter_before.py
    python benchmarks/latency.py step-overhead dcbf_zoo/runtime/filter.py --seeds 1 --steps 5 --repeats 1   # a smoke run

The earlier `runtime/filter.py` is self-contained, so it loads beside the current one; both
filter the same recorded 40-bottle steps (Do Nothing's, four seeded benchmark tasks), in turn,
and the medians and their ratio are printed. The target for the envelope work: within 10%.
"""
    earlier = load_earlier(args.earlier)
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    episodes = recorded_steps(barrier, seeds=tuple(range(10000, 10000 + args.seeds)), steps=args.steps)
    times: dict[str, list[float]] = {"earlier": [], "current": []}
    for _ in range(args.repeats):
        for recorded in episodes:
            filters = {"earlier": earlier.SafetyFilter(barrier), "current": SafetyFilter(barrier)}
            for k, step in enumerate(recorded):
                for name in turns(("current", "earlier"), k):
                    started = time.perf_counter()
                    filters[name].step(*step)
                    times[name].append(time.perf_counter() - started)
    before, after = (statistics.median(times[n]) for n in ("earlier", "current"))
    print(f"N = 40, {len(times['current'])} steps each, one torch thread")
    print("| filter | median (ms) | p95 (ms) |")
    print("|---|---|---|")
    for name in ("earlier", "current"):
        print(f"| {name} | {statistics.median(times[name]) * 1e3:.3f} | {np.percentile(times[name], 95) * 1e3:.3f} |")
    print(f"ratio of medians, current / earlier: {after / before:.3f}")


# -- step-speedup: against an earlier commit, in two processes -----------------------------------------

WORKER = r"""
import json, sys, time
import numpy as np, torch
sys.path.insert(0, sys.argv[1] + "/benchmarks")
torch.set_num_threads(1)
try:
    from latency import rejected_state, scaled_window
except ImportError:  # a tree from before the benchmarks were grouped
    from filter_latency import rejected_state, scaled_window
import dcbf_zoo
from dcbf_zoo.runtime import SafetyFilter
barrier = dcbf_zoo.load_barrier(sys.argv[2])
_, window, robot, u_nom, sizes, push = rejected_state(barrier)
window, sizes = scaled_window(window, sizes, robot, int(sys.argv[4]))
safety = SafetyFilter(barrier, backend=sys.argv[3])
print(json.dumps({"ready": dcbf_zoo.__file__}), flush=True)
for line in sys.stdin:
    safety.reset()
    for t in range(len(window) - 1):
        safety.step(robot, window[t], np.zeros(2), sizes=sizes, push_height=push)
    started = time.perf_counter()
    u, info = safety.step(robot, window[-1], u_nom, sizes=sizes, push_height=push)
    elapsed = time.perf_counter() - started
    assert not info["nominal_kept"] and not info["untrusted"], "the nominal was kept: this would not time the refused step"
    print(json.dumps({"s": elapsed, "u": [float(v) for v in u], "evaluated": info["n_objects_evaluated"]}), flush=True)
"""


def checkout(ref: str, into: Path) -> Path:
    """The tree of git `ref` written out under `into` (what the package, its cards and its benchmarks were then)."""
    archive = into / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), ref], check=True)
    tree = into / "tree"
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree


class Worker:
    """One version's filter in its own process, timing one refused step per request."""

    def __init__(self, tree: Path, barrier: str, backend: str, objects: int) -> None:
        env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
        self.process = subprocess.Popen(
            [sys.executable, "-c", WORKER, str(tree), barrier, backend, str(objects)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=str(tree),
        )
        ready = json.loads(self.process.stdout.readline())
        if not ready["ready"].startswith(str(tree)):
            raise RuntimeError(f"the worker imported {ready['ready']}, not the tree at {tree}")
        self.times: list[float] = []
        self.last: dict = {}

    def step(self) -> float:
        self.process.stdin.write("go\n")
        self.process.stdin.flush()
        self.last = json.loads(self.process.stdout.readline())
        self.times.append(self.last["s"])
        return self.last["s"]

    def stats(self) -> tuple[float, float, float]:
        return summary_ms(self.times)

    def close(self) -> None:
        self.process.stdin.close()
        self.process.wait(timeout=30)


@suite.command(
    "step-speedup",
    arg("--before", default="4b6dd54", help="the git ref to compare against (default: the package as issue 26's work began)"),
    arg("--barrier", default="recommended"),
    arg("--repeats", type=int, default=300),
    arg("--backends", nargs="+", default=["torch", "onnxruntime"]),
    arg("--objects", type=int, default=40),
)
def step_speedup(args) -> None:
    """The filter's step against an earlier version of the package, side by side in one run.

    python benchmarks/latency.py step-speedup [--before 4b6dd54] [--barrier recommended] [--repeats 300] [--backends torch onnxruntime] [--objects 40]

Each version runs in a process of its own (its checkout on PYTHONPATH: the earlier one is written
out of git with `git archive`, nothing is installed), on the same rejected state
(`rejected_state`: the seeded 40-bottle scene, the first step where the learned
filter refuses Do Nothing's move), with the same barrier, on one torch thread. The processes take
turns step by step, the coordinator asking each for one timed step in alternation, so the machine's
load falls on both alike; medians, p99 and the ratio of medians per backend.

Target (issue 26): the torch backend's median at least 2x faster than before at the same state.
"""
    with tempfile.TemporaryDirectory() as scratch:
        before = checkout(args.before, Path(scratch))
        print(f"barrier {args.barrier}; N = {args.objects}, K = 64, nominal refused, one thread; {args.repeats} timed steps per cell, "
              f"every version's processes taking turns step by step; before = {args.before}, after = the working tree; "
              f"{utc_now()}")
        print("| backend | evaluated | before: median / p99 / max (ms) | after: median / p99 / max (ms) | before / after (median) | same move |")
        print("|---|---|---|---|---|---|")
        for backend in args.backends:
            workers = {"before": Worker(before, args.barrier, backend, args.objects), "after": Worker(ROOT, args.barrier, backend, args.objects)}
            take_turns({name: worker.step for name, worker in workers.items()}, args.repeats)
            b, a = workers["before"], workers["after"]
            same = np.allclose(b.last["u"], a.last["u"], atol=1e-9)
            print(f"| {backend} | {a.last['evaluated']} | {fmt(b.stats(), ' / ')} | {fmt(a.stats(), ' / ')} | {b.stats()[0] / a.stats()[0]:.2f}x | {same} |")
            for worker in workers.values():
                worker.close()


# -- kilohertz: the filter inside a 1 kHz closed loop -------------------------------------------------

ZOO_SPEED = 0.01 / 0.04
"""m/s: the zoo's data moved at most 1 cm per 40 ms control step."""
_clock = time.perf_counter  # the step's own `time` argument shadows the module inside `step`


class TimedFilter:
    """A SafetyFilter whose every step is timed and given its time stamp (the loop's clock)."""

    def __init__(self, safety: SafetyFilter, period: float) -> None:
        self.safety, self.period = safety, period
        self.times: list[float] = []
        self.moves: list[np.ndarray] = []
        self.rejected = 0

    def reset(self) -> None:
        self.safety.reset()
        self._step = 0

    def step(self, robot, objects, u_nom, time=None, sizes=None, push_height=None, **extra):
        stamp = self._step * self.period
        self._step += 1
        started = _clock()
        u, info = self.safety.step(robot, objects, u_nom, time=stamp, sizes=sizes, push_height=push_height, **extra)
        self.times.append(_clock() - started)
        self.moves.append(u)
        self.rejected += not info["nominal_kept"]
        return u, info


def kilohertz_scene(n_objects: int, period: float):
    scene = scene_for(n_objects)
    return replace(scene, timestep=period, substeps=1, max_step=ZOO_SPEED * period)


def kilohertz_filter(barrier, backend: str):
    """The filter of a `kilohertz` backend: SafetyFilter on it, or for `native-step` the whole step in C++ (`NativeFilter`)."""
    if backend == "native-step":
        from dcbf_zoo.runtime.native import NativeFilter

        return NativeFilter(barrier)
    return SafetyFilter(barrier, backend=backend)


@suite.command(
    "kilohertz",
    arg("--barrier", default="recommended"),
    arg("--objects", type=int, default=40),
    arg("--seeds", type=int, nargs="+", default=[10000, 10001]),
    arg("--period", type=float, default=0.001, help="control period and MuJoCo timestep, s"),
    arg("--max-steps", type=int, default=None, help="steps per episode (default: the task's budget)"),
    arg("--backends", nargs="+", default=None, help="default: torch and, when installed, onnxruntime"),
)
def kilohertz_loop(args) -> None:
    """The learned filter inside a 1 kHz control loop: closed-loop episodes on the sphere scene at a 1 ms period.

    python benchmarks/latency.py kilohertz [--barrier recommended] [--objects 40] [--seeds 10000 10001] [--backends torch onnxruntime]

(`--backends torch native-step` puts the native library's whole step in the loop, `runtime.native.NativeFilter`.)

The scene is the benchmark's (`scene_for`), simulated at a 1 ms MuJoCo timestep with one step per
control step, and Do Nothing moves at the zoo's speed (1 cm per 40 ms: 0.25 mm a step). The filter
is told nothing of the period: it measures it from the time stamps it is given and adapts (it keeps
its histories at the barrier's own 40 ms and judges each move as 40 ms of travel at the commanded
speed, `SafetyFilter`), so the loop is what a 1 kHz arm controller would run. Every filter step is
timed; the backends run the same seeded tasks one after the other and must take the same moves.

Target (issue 26): the filter's p99 inside the 1 ms period.
"""
    backends = args.backends or default_backends()
    barrier = dcbf_zoo.load_barrier(args.barrier)
    config = kilohertz_scene(args.objects, args.period)
    print(f"barrier {barrier.record.name}; {args.objects} bottles, sphere pusher, control period {1e3 * args.period:g} ms "
          f"(MuJoCo timestep {1e3 * config.timestep:g} ms), Do Nothing at {ZOO_SPEED:g} m/s; {utc_now()}")
    print("| backend | seed | steps | nominal rejected | safe | reached | filter median (ms) | p99 (ms) | max (ms) | steps over the period |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    moves: dict[int, dict[str, np.ndarray]] = {}
    summary: dict[str, list[float]] = {}
    for seed in args.seeds:
        for backend in backends:
            timed = TimedFilter(kilohertz_filter(barrier, backend), args.period)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", EnvelopeWarning)  # the period is outside the card's: adapted, as intended
                result, _ = run_episode(config, seed, filtered_nominal(timed, config), max_steps=args.max_steps, record_states=False)
            t = 1e3 * np.array(timed.times)
            over = int(np.sum(t > 1e3 * args.period))
            summary.setdefault(backend, []).extend(t.tolist())
            moves.setdefault(seed, {})[backend] = np.array(timed.moves)
            print(f"| {backend} | {seed} | {len(t)} | {timed.rejected} | {bool(result.safe)} | {bool(result.reached)} | "
                  f"{np.median(t):.3f} | {np.percentile(t, 99):.3f} | {t.max():.3f} | {over} ({100 * over / len(t):.1f}%) |")
    for backend, values in summary.items():
        t = np.array(values)
        inside = np.percentile(t, 99) <= 1e3 * args.period
        print(f"{backend}, every step: median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f} ms, max {t.max():.3f} ms; "
              f"p99 {'inside' if inside else 'outside'} the {1e3 * args.period:g} ms period")
    if len(backends) > 1:
        for seed, by in moves.items():
            a, b = (by[k] for k in backends[:2])
            same = len(a) == len(b) and bool(np.all(np.abs(a - b) <= 1e-12))
            print(f"seed {seed}: {backends[0]} and {backends[1]} took the same moves: {same}")


# -- long counters: the step's cost at N = 40 and N = 400 (issue 34.4) -------------------------------

COUNTER_COUNTS = (40, 400)
COUNTER_DENSITY = 25.0
"""Objects per square metre of the long counter (the issue's: 150 on 3 m x 2 m)."""
COUNTER_TARGET = 2.0
"""The step at N = 400 within this many times the step at N = 40."""
SLIDING = 0.05
"""Share of the objects sliding on their own, 3 mm a step (moved by others: a hand, a second pusher)."""
COUNTER_STEPS = 60
"""Timed steps per episode: the robot walks 60 cm among the objects."""


def counter_objects(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n objects of the recommended barrier's envelope (radius 3-6 cm, height 12-30 cm) scattered
    5 mm apart over a 3:2 counter of COUNTER_DENSITY, a 12 cm disc about its centre (the robot's
    start) and a 60 cm lane ahead of it kept clear: (n, 4) states, (n, 2) sizes, (n, 2) each one's
    slide a step (zero for all but SLIDING of them)."""
    rng = np.random.default_rng(seed)
    width = math.sqrt(1.5 * n / COUNTER_DENSITY)
    half = np.array([width, width / 1.5]) / 2
    sizes = np.column_stack([rng.uniform(0.03, 0.06, n), rng.uniform(0.12, 0.3, n)])
    placed: list[np.ndarray] = []
    for radius in sizes[:, 0]:
        while True:
            xy = rng.uniform(-half + radius, half - radius)
            clear_of_robot = np.hypot(*xy) > radius + 0.12 and not (0 < xy[0] < 0.7 and abs(xy[1]) < radius + 0.04)
            if clear_of_robot and all(np.hypot(*(xy - q[:2])) > radius + q[2] + 0.005 for q in placed):
                placed.append(np.array([*xy, radius]))
                break
    objects = np.column_stack([np.array(placed)[:, :2], sizes[:, 1] / 2, np.zeros(n)])
    slide = np.zeros((n, 2))
    movers = rng.choice(n, size=max(1, round(SLIDING * n)), replace=False)
    heading = rng.uniform(0, 2 * math.pi, len(movers))
    slide[movers] = 0.003 * np.column_stack([np.cos(heading), np.sin(heading)])
    return objects, sizes, slide


def counter_scenes(counts: tuple[int, ...], seed: int = 0) -> dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The largest count's counter (`counter_objects`), and for each smaller count the objects of it
    nearest the middle of the robot's 60 cm walk: the same neighbourhood of the robot at every count,
    so the barrier is asked the same questions and what differs is the objects far away."""
    objects, sizes, slide = counter_objects(max(counts), seed)
    order = np.argsort(np.hypot(objects[:, 0] - 0.3, objects[:, 1]), kind="stable")
    return {n: tuple(a[np.sort(order[:n])] for a in (objects, sizes, slide)) for n in counts}


class CounterEpisode:
    """A filter stepping the robot across a counter, one timed step a call: Do Nothing's 1 cm along +x
    from the counter's centre, the returned move applied, the sliding objects moved; a new episode
    (untimed reset) every COUNTER_STEPS steps."""

    def __init__(self, barrier, n: int, scene: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        self.safety = SafetyFilter(barrier, threads=1)
        self.objects, self.sizes, self.slide = scene
        self.n, self.times, self.evaluated, self.beyond, self.kept = n, [], [], [], 0
        self._restart()

    def _restart(self) -> None:
        self.safety.reset()
        self.t, self.robot = 0, np.zeros(2)

    def once(self) -> float:
        if self.t == COUNTER_STEPS:
            self._restart()
        objects = self.objects.copy()
        objects[:, :2] += self.t * self.slide
        started = time.perf_counter()
        u, info = self.safety.step(self.robot, objects, [0.01, 0.0], sizes=self.sizes, push_height=0.1)
        seconds = time.perf_counter() - started
        self.robot, self.t = self.robot + u, self.t + 1
        self.times.append(seconds)
        self.evaluated.append(info["n_objects_evaluated"])
        self.beyond.append(info.get("n_out_of_reach", 0))  # 0 from a filter before the reach rule
        self.kept += bool(info["nominal_kept"])
        return seconds

    def forget(self) -> None:
        """Drop what was timed so far (the warm-up: the first step traces the barrier's graphs)."""
        self.times, self.evaluated, self.beyond, self.kept = [], [], [], 0


@suite.command(
    "counter",
    arg("--barrier", default="recommended"),
    arg("--episodes", type=int, default=20, help="episodes of 60 steps per count, the counts taking turns step by step"),
    arg("--no-busy-core", action="store_true", help="time on idle cores only"),
)
def counter_latency(args) -> None:
    """The filter's step on a long counter at N = 40 and N = 400 objects: the cost of a bigger table.

    python benchmarks/latency.py counter [--barrier recommended] [--episodes 20] [--no-busy-core]

Objects of the recommended barrier's envelope stand 25 per square metre on a 3:2 counter of the size
400 need (4.90 m x 3.27 m), 5% of them sliding on their own at 3 mm a step; N = 40 are the 40 of them
nearest the robot's walk (a disc of about 0.7 m: the counter 40 need), so both counts put the same
objects around the robot. The robot starts at the centre, among them, and Do Nothing walks it 60 cm along +x
through the filter (the returned move applied), on one torch thread. The two counts step in turns,
one step each, so a drift in the machine's load falls on both; every step is timed (the first
episode of each is a warm-up, not counted). Then again with the other core busy (a process spinning
beside it), unless --no-busy-core. The selective rule asks the barrier about the objects near the
robot or moving within its reach (`runtime.reach`): at one density, as many at either count, so
what grows with N is the filter's own work over every object (histories, noise meter, distances).
Target (issue 34): the median step at N = 400 within 2x the step at N = 40.
"""
    one_torch_thread()
    warnings.simplefilter("ignore", EnvelopeWarning)
    barrier = load_barrier(args.barrier)
    print(f"barrier {barrier.record.name}; {COUNTER_DENSITY:g} objects per m^2, {SLIDING:.0%} sliding 3 mm a step; "
          f"{args.episodes} episodes of {COUNTER_STEPS} steps per count, alternating step by step; one torch thread; {utc_now()}")
    print("| cores | N | counter (m) | evaluated per step | out of reach per step | nominal kept | median (ms) | p90 (ms) | p99 (ms) | N=400 / N=40 (median) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    loads = (("idle", nullcontext),) if args.no_busy_core else (("idle", nullcontext), ("other core busy", busy_core))
    for load, context in loads:
        episodes = {n: CounterEpisode(barrier, n, scene) for n, scene in counter_scenes(COUNTER_COUNTS).items()}
        take_turns({n: e.once for n, e in episodes.items()}, COUNTER_STEPS)  # warm-up episode
        for e in episodes.values():
            e.forget()
        with context():
            take_turns({n: e.once for n, e in episodes.items()}, args.episodes * COUNTER_STEPS)
        counter_rows(load, episodes)


def counter_rows(load: str, episodes: dict) -> None:
    """One row per count of a `counter` run, and the ratio of the largest count's median to the smallest's."""
    small, large = (episodes[n] for n in (min(episodes), max(episodes)))
    ratio = statistics.median(large.times) / statistics.median(small.times)
    for n, e in episodes.items():
        median, _, _ = summary_ms(e.times)
        extent = np.ptp(e.objects[:, :2], axis=0) + 2 * e.sizes[:, 0].max()
        cell = f"{ratio:.2f}x ({'met' if ratio <= COUNTER_TARGET else 'MISSED'}: <= {COUNTER_TARGET:g}x)" if e is large else ""
        print(f"| {load} | {n} | {extent[0]:.2f} x {extent[1]:.2f} | {np.mean(e.evaluated):.1f} | {np.mean(e.beyond):.0f} | "
              f"{e.kept / len(e.times):.0%} | {median:.3f} | {1e3 * np.percentile(e.times, 90):.3f} | {1e3 * np.percentile(e.times, 99):.3f} | {cell} |")


# -- native: the C++ library beside torch and onnxruntime ---------------------------------------------


def native_cells(barrier, state, shapes: dict) -> dict:
    """One `Cell` per (state, backend): torch and onnxruntime (where installed) on the Python step; the
    native library's barrier in the Python step (`backend="native"`); the whole step in C++ (`NativeFilter`)."""
    from dcbf_zoo.runtime.native import NativeFilter, unavailable_reason

    _, window, robot, u_nom, sizes, push = state
    native = unavailable_reason() is None
    cells = {}
    for label, (n, extra) in shapes.items():
        w, s = scaled_window(window, sizes, robot, n)
        for backend in default_backends() + (["native"] if native else []):
            cells[(label, f"{backend}, Python step")] = Cell(SafetyFilter(barrier, backend=backend, **extra), w, s, push, robot, u_nom)
        if native:
            cells[(label, "native, C++ step")] = Cell(NativeFilter(barrier, **extra), w, s, push, robot, u_nom)
    return cells


@suite.command(
    "native",
    arg("--barrier", default="recommended"),
    arg("--repeats", type=int, default=300, help="timed steps per cell, the cells taking turns step by step"),
    arg("--no-busy-core", action="store_true", help="time on idle cores only"),
)
def native_latency(args) -> None:
    """The filter's step on torch, onnxruntime and the native C++ library side by side (issue 37).

    python benchmarks/latency.py native [--barrier recommended] [--repeats 300] [--no-busy-core]

The 40-bottle state where the filter refuses Do Nothing's move (`rejected_state`; K = 64 candidates)
at N = 40 (the selective rule) and N = 160 with every object evaluated (radius 1000 m), one thread.
Each cell is primed with the window's first T - 1 steps and its last step timed; the cells take
turns step by step, idle and then with the other core busy. Rows: each backend's barrier inside the
Python step, and the whole step in C++ (`runtime.native.NativeFilter`, called through ctypes: the
call's own cost, some microseconds, included). Without a built library (`make setup`) the native
rows are left out, saying why. Targets (issue 37): N = 40 median <= 0.1 ms, p99 <= 0.3 ms idle and
<= 0.6 ms with a core busy; N = 160 median <= 1 ms.
"""
    from dcbf_zoo.runtime.native import unavailable_reason

    one_torch_thread()
    warnings.simplefilter("ignore", EnvelopeWarning)
    barrier = load_barrier(args.barrier)
    state = rejected_state(barrier)
    reason = unavailable_reason()
    print(f"barrier {barrier.record.name}; {args.repeats} timed steps per cell, nominal refused, K = 64; one thread; {utc_now()}")
    if reason is not None:
        print(f"native rows left out: {reason}")
    shapes = {"N = 40, selective": (40, {}), "N = 160, every object": (160, {"radius": 1e3})}
    print("| load | state | backend | evaluated | candidates scored | median (ms) | p99 (ms) | max (ms) |")
    print("|---|---|---|---|---|---|---|---|")
    loads = (("idle", nullcontext),) if args.no_busy_core else (("idle", nullcontext), ("other core busy", busy_core))
    for load, context in loads:
        cells = native_cells(barrier, state, shapes)
        alternate(cells, 3)  # warm-up: traced graphs, sessions, the library's buffers
        for cell in cells.values():
            cell.times = []
        with context():
            alternate(cells, args.repeats)
        for (label, backend), cell in cells.items():
            info = cell.info
            print(f"| {load} | {label} | {backend} | {info['n_objects_evaluated']} | {info['n_candidates']} | {fmt(cell.stats())} |")


if __name__ == "__main__":
    sys.exit(suite.main())
