"""Step latency of the learned safety filter against object count, and against the physics oracle.

The timed state is real: Do Nothing runs through a seeded 40-bottle scene behind the learned
filter until the filter rejects the nominal action. From that moment's history window:
N = 4 and 10 keep the bottles nearest the end effector; N = 160 and 640 add still bottles on
a grid around the table at the same density (40 per square metre). The filter is primed with
the window and its next step timed REPEATS times (median, 95th percentile), on the filter's
one torch thread (`FilterConfig.threads`), twice: with selective evaluation (the card's radius
and motion tolerance) and with every object evaluated (the composition's own cost). A power
law latency ~ N^k is fitted to each column of medians.

The oracle is timed on the same 40-bottle state: as it runs (trying candidates nearest to the
nominal first, stopping at the first safe one) and over the full candidate set (the same work
as the learned filter's rejected path).

`--busy-core` times instead the N = 40 step with torch's default thread count against the
filter's one thread, first on idle cores, then with a busy-loop process started beside it
(what a controller, a simulator or a second worker does to the machine); the two settings
alternate step by step, so drifts in the machine's load fall on both alike.

    python benchmarks/filter_latency.py [--barrier bottles4-hold10-refined-s0.01] [--repeats 200] [--busy-core]
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager, nullcontext

import numpy as np
import torch

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.runtime.oracle import PhysicsOracleFilter
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode

COUNTS = (4, 10, 40, 160, 640)
DENSITY = 40.0  # bottles per square metre


def rejected_state(barrier, seeds: int = 50):
    """A 40-bottle world at a step where the learned filter rejects Do Nothing's action, its
    history window (T, 40, 4), the robot position and the nominal action."""
    config = SceneConfig(n_objects=40)
    history_length = barrier.config.history
    for seed in range(seeds):
        spec, task = make_episode(config, seed)
        world = ClutterWorld(spec, config)
        world.reset(task.start)
        safety, nominal = SafetyFilter(barrier), DoNothing()
        window = []
        for _ in range(400):
            observation = {"robot": world.robot_xy, "goal": task.goal, "objects": world.object_states()}
            window = (window + [observation["objects"]])[-history_length:]
            u_nom = nominal.act(observation)
            u, info = safety.step(observation["robot"], observation["objects"], u_nom)
            if not info["nominal_kept"] and len(window) == history_length:
                return world, np.array(window), observation["robot"], u_nom
            world.step(u)
    raise RuntimeError("the filter never rejected the nominal action")


def scaled_window(window: np.ndarray, robot: np.ndarray, n: int) -> np.ndarray:
    """The window with N objects: the N nearest the robot, or the 40 plus still bottles around the table."""
    if n <= window.shape[1]:
        nearest = np.argsort(np.linalg.norm(window[-1, :, :2] - robot, axis=1))[:n]
        return window[:, np.sort(nearest)]
    spacing = 1.0 / math.sqrt(DENSITY)
    side = math.ceil(math.sqrt(n)) + 12
    ij = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)
    grid = (ij - (side - 1) / 2) * spacing
    outside = grid[np.max(np.abs(grid), axis=1) > 0.8][: n - window.shape[1]]
    extra = np.zeros((window.shape[0], len(outside), 4))
    extra[:, :, :2] = outside
    extra[:, :, 2] = 0.1
    return np.concatenate([window, extra], axis=1)


def time_step(safety: SafetyFilter, window: np.ndarray, robot: np.ndarray, u_nom: np.ndarray, repeats: int):
    times, info = [], None
    for _ in range(repeats):
        safety.reset()
        for t in range(len(window) - 1):
            safety.step(robot, window[t], np.zeros(2))
        started = time.perf_counter()
        _, info = safety.step(robot, window[-1], u_nom)
        times.append(time.perf_counter() - started)
    return times, info


def percentile(values, q):
    return float(np.percentile(np.array(values), q))


@contextmanager
def busy_core():
    """A process spinning on one core for the duration of the block."""
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    time.sleep(0.5)  # let it start spinning before anything is timed
    try:
        yield
    finally:
        spinner.kill()
        spinner.wait()


def thread_comparison(barrier, window: np.ndarray, robot: np.ndarray, u_nom: np.ndarray, repeats: int, default_threads: int) -> None:
    """Median and p95 step latency at N = 40, torch's default threads against one, idle and with a core busy."""
    settings = {f"{default_threads} (torch's default)": default_threads, "1 (the filter's default)": 1}
    print(f"N = {window.shape[1]}, {repeats} timed steps per cell, nominal action rejected, the two settings alternating")
    print("| cores | torch threads | median (ms) | p95 (ms) |")
    print("|---|---|---|---|")
    for load, context in (("idle", nullcontext), ("one busy", busy_core)):
        times = {label: [] for label in settings}
        filters = {label: SafetyFilter(barrier, threads=n) for label, n in settings.items()}
        with context():
            for _ in range(repeats):
                for label, safety in filters.items():
                    step_times, info = time_step(safety, window, robot, u_nom, 1)
                    assert not info["nominal_kept"], "the nominal action was kept; this would not time the rejected path"
                    times[label] += step_times
        for label, values in times.items():
            print(f"| {load} | {label} | {1e3 * statistics.median(values):.3f} | {1e3 * percentile(values, 95):.3f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="bottles4-hold10-refined-s0.01")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--busy-core", action="store_true", help="time N = 40 with torch's default threads against one, idle and with a core busy")
    args = parser.parse_args()
    default_threads = torch.get_num_threads()  # before anything sets it
    barrier = dcbf_zoo.load_barrier(args.barrier)
    world, window, robot, u_nom = rejected_state(barrier)
    if args.busy_core:
        print(f"barrier {args.barrier}; torch's default here is {default_threads} threads")
        thread_comparison(barrier, window, robot, u_nom, args.repeats, default_threads)
        return
    print(f"barrier {args.barrier}, one torch thread, {args.repeats} timed steps per cell, nominal action rejected")
    print("| N | selective: median (ms) | p95 (ms) | objects evaluated | candidates | all objects: median (ms) | p95 (ms) |")
    print("|---|---|---|---|---|---|---|")
    selective, everything = [], []
    learned_40 = None
    for n in COUNTS:
        w = scaled_window(window, robot, n)
        times, info = time_step(SafetyFilter(barrier), w, robot, u_nom, args.repeats)
        all_times, all_info = time_step(SafetyFilter(barrier, radius=1e3), w, robot, u_nom, args.repeats)
        assert not info["nominal_kept"], f"N={n}: the nominal action was kept; this row would not time the rejected path"
        selective.append(statistics.median(times))
        everything.append(statistics.median(all_times))
        if n == 40:
            learned_40 = selective[-1]
        print(
            f"| {n} | {1e3 * selective[-1]:.3f} | {1e3 * percentile(times, 95):.3f} | {info['n_objects_evaluated']} | "
            f"{info['n_candidates']} | {1e3 * everything[-1]:.3f} ({all_info['n_objects_evaluated']} evaluated) | "
            f"{1e3 * percentile(all_times, 95):.3f} |"
        )
    fit = lambda ys: np.polyfit(np.log(COUNTS), np.log(ys), 1)[0]
    print(f"\npower-law exponent of the median latency: selective N^{fit(selective):.3f}, every object evaluated N^{fit(everything):.3f}")

    oracle = PhysicsOracleFilter(world)
    as_run = []
    for _ in range(3):
        started = time.perf_counter()
        _, oracle_info = oracle.step(world.robot_xy, world.object_states(), u_nom)
        as_run.append(time.perf_counter() - started)
    from dcbf_zoo.runtime.candidates import candidate_actions

    cfg = oracle.config
    candidates = candidate_actions(u_nom, cfg.candidates // cfg.lengths, cfg.lengths, cfg.max_step)
    started = time.perf_counter()
    for c in candidates:
        oracle.peak_tilt(c)
    full = time.perf_counter() - started
    run = statistics.median(as_run)
    print(
        f"N = 40, same state: learned {1e3 * learned_40:.3f} ms; oracle as it runs {1e3 * run:.1f} ms "
        f"({oracle_info['n_candidates']} rollouts until the first safe one; physics kept the nominal: {oracle_info['nominal_kept']}) "
        f"= {run / learned_40:.0f}x; oracle over all {len(candidates)} candidates {1e3 * full:.0f} ms = {full / learned_40:.0f}x"
    )


if __name__ == "__main__":
    main()
