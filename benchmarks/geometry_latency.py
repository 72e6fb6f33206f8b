"""Filter latency with geometry features against the paper's: N = 40 objects, K = 64 candidates, one thread.

    python benchmarks/geometry_latency.py [--repeats 300] [--objects 40] [--geometric mixed-initial]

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

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import GEOMETRY, LEGACY
from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier
from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.sim import ClutterWorld
from dcbf_zoo.sim.scene import scene_geometry
from dcbf_zoo.sim.tasks import make_episode
from dcbf_zoo.zoo import load_barrier

TARGET = 1.2


def barrier(features: tuple[str, ...]) -> DenseContactBarrier:
    torch.manual_seed(0)
    return DenseContactBarrier(BarrierConfig(object_features=features)).eval()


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
    times = {"a": [], "b": []}
    for _ in range(repeats):
        times["a"].append(timed_step(a, *state))
        times["b"].append(timed_step(b, *state))
    return statistics.median(times["a"]) * 1e3, statistics.median(times["b"]) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--geometric", default=None, help="a published geometry barrier to time as well")
    args = parser.parse_args()
    torch.set_num_threads(1)
    import warnings

    warnings.simplefilter("ignore")  # the random barriers have no envelope; the published paper one is outside it here
    state = scene_state(args.objects)
    settings = dict(radius=10.0, margin=1e9, threads=1, control_period=0.04)
    print(f"N = {args.objects} objects (mixed family), K = 64 candidates, every object evaluated, nominal always rejected; medians of {args.repeats}\n")
    print("| barriers | paper's features (ms) | geometry features (ms) | ratio | target |")
    print("|---|---|---|---|---|")
    legacy, geometric = compare(SafetyFilter(barrier(LEGACY), **settings), SafetyFilter(barrier(GEOMETRY), **settings), state, args.repeats)
    print(f"| same widths, random weights | {legacy:.3f} | {geometric:.3f} | {geometric / legacy:.2f}x | <= {TARGET}x |")
    if args.geometric:
        paper = SafetyFilter(load_barrier("bottles4-hold10-refined-s0.01"), **settings)
        legacy, geometric = compare(paper, SafetyFilter(load_barrier(args.geometric), **settings), state, args.repeats)
        print(f"| bottles4-hold10-refined-s0.01 vs {args.geometric} | {legacy:.3f} | {geometric:.3f} | {geometric / legacy:.2f}x | <= {TARGET}x |")


if __name__ == "__main__":
    main()
