"""The learned filter's step against an earlier version of it, alternated step by step in one process.

    git show aa0b42b:dcbf_zoo/runtime/filter.py > /tmp/filter_before.py   # before the operating envelope
    python benchmarks/filter_step_overhead.py /tmp/filter_before.py
    python benchmarks/filter_step_overhead.py dcbf_zoo/runtime/filter.py --seeds 1 --steps 5 --repeats 1   # a smoke run

The earlier `runtime/filter.py` is self-contained, so it loads beside the current one; both
filter the same recorded 40-bottle steps (Do Nothing's, four seeded benchmark tasks), in turn,
and the medians and their ratio are printed. The target for the envelope work: within 10%.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time

import numpy as np

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.sim import ClutterWorld, make_episode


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("earlier", help="an earlier dcbf_zoo/runtime/filter.py")
    parser.add_argument("--seeds", type=int, default=4, help="seeded benchmark tasks recorded (10000 on)")
    parser.add_argument("--steps", type=int, default=150, help="Do Nothing steps recorded per task")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    earlier = load_earlier(args.earlier)
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    episodes = recorded_steps(barrier, seeds=tuple(range(10000, 10000 + args.seeds)), steps=args.steps)
    times: dict[str, list[float]] = {"earlier": [], "current": []}
    for _ in range(args.repeats):
        for recorded in episodes:
            filters = {"earlier": earlier.SafetyFilter(barrier), "current": SafetyFilter(barrier)}
            for k, args in enumerate(recorded):
                for name in ("earlier", "current") if k % 2 else ("current", "earlier"):
                    started = time.perf_counter()
                    filters[name].step(*args)
                    times[name].append(time.perf_counter() - started)
    before, after = (statistics.median(times[n]) for n in ("earlier", "current"))
    print(f"N = 40, {len(times['current'])} steps each, one torch thread")
    print("| filter | median (ms) | p95 (ms) |")
    print("|---|---|---|")
    for name in ("earlier", "current"):
        print(f"| {name} | {statistics.median(times[name]) * 1e3:.3f} | {np.percentile(times[name], 95) * 1e3:.3f} |")
    print(f"ratio of medians, current / earlier: {after / before:.3f}")


if __name__ == "__main__":
    main()
