"""Step latency of the learned safety filter, torch and onnxruntime side by side, against object count.

The timed state is real: Do Nothing runs through a seeded 40-bottle scene behind the learned
filter until the filter rejects the nominal action (the observation's sizes and push height go to
the filter, so any zoo barrier works, geometry and frame included). From that moment's history
window: N = 4 and 10 keep the bottles nearest the end effector; N = 160 and 640 add still bottles
off the table, on a grid at the same density (40 per square metre), the nearest the robot first
(`scaled_window`). The filter is primed with
the window and its next step timed REPEATS times per cell (median, p99, max), on one thread
(`FilterConfig.threads`), with selective evaluation (the card's radius and motion tolerance) and
with every object evaluated (the composition's own cost). The backends (and the cells of a row)
alternate step by step, so drifts in the machine's load fall on all alike. A power law latency ~
N^k is fitted to each column of medians.

The oracle is timed on the same 40-bottle state: as it runs (trying candidates nearest to the
nominal first, stopping at the first safe one) and over the full candidate set.

`--busy-core` times instead N = 40 (selective) and N = 160 (every object evaluated) on idle cores,
then with a busy-loop process started beside it (what a controller, a simulator or a second worker
does to the machine): torch on one thread, torch on its default thread count, onnxruntime on one.

    python benchmarks/filter_latency.py [--barrier recommended] [--repeats 200] [--busy-core] [--backends torch onnxruntime]

Targets (issue 26), N = 40, K = 64, nominal rejected, one thread: onnxruntime median <= 0.15 ms and
p99 <= 0.3 ms idle, p99 <= 0.6 ms with the other core busy; every object at N = 160 under 1 ms median.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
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

    def once(self) -> None:
        safety = self.safety
        safety.reset()
        for t in range(len(self.window) - 1):
            safety.step(self.robot, self.window[t], np.zeros(2), sizes=self.sizes, push_height=self.push)
        started = time.perf_counter()
        _, self.info = safety.step(self.robot, self.window[-1], self.u_nom, sizes=self.sizes, push_height=self.push)
        self.times.append(time.perf_counter() - started)
        assert not self.info["nominal_kept"] and not self.info["untrusted"], "the nominal action was kept; this would not time the rejected path"

    def stats(self) -> tuple[float, float, float]:
        """median, p99, max (ms)."""
        t = 1e3 * np.array(self.times)
        return float(np.median(t)), float(np.percentile(t, 99)), float(t.max())


def alternate(cells: dict, repeats: int) -> None:
    for _ in range(repeats):
        for cell in cells.values():
            cell.once()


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


def fmt(stats: tuple[float, float, float]) -> str:
    return " | ".join(f"{v:.3f}" for v in stats)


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
    from dcbf_zoo.runtime.candidates import candidate_actions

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="recommended", help="any zoo barrier (name, alias or folder)")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--backends", nargs="+", default=None, help="default: torch and, when installed, onnxruntime")
    parser.add_argument("--busy-core", action="store_true", help="N = 40 and N = 160 per backend, idle and with the other core busy")
    args = parser.parse_args()
    default_threads = torch.get_num_threads()  # before anything sets it
    backends = args.backends or ["torch"] + (["onnxruntime"] if importlib.util.find_spec("onnxruntime") else [])
    barrier = dcbf_zoo.load_barrier(args.barrier)
    state = rejected_state(barrier)
    print(f"barrier {barrier.record.name} ({barrier.config.frame} frame, features {','.join(barrier.config.object_features)}); "
          f"backends {', '.join(backends)}; torch's default here is {default_threads} threads; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    if args.busy_core:
        load_comparison(barrier, state, backends, args.repeats, default_threads)
        return
    at_40 = scaling(barrier, state, backends, args.repeats)
    oracle_line(state[0], state[3], float(np.median(at_40[("selective", "torch")].times)) if "torch" in backends else float("nan"))


if __name__ == "__main__":
    main()
