"""What explaining a filter step costs, and how long `dcbf explain` takes on a 40-object task.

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

    python benchmarks/explain_overhead.py [--barrier bottles4-hold10-refined-s0.01] [--repeats 300] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.sim import ClutterWorld, make_episode

N_OBJECTS = 40
VARIANTS = ("without the parameter", "explain=False", "explain=True")


def rejected_state(barrier, seeds: range = range(10000, 10050)):
    """History window (T, 40, 4), robot and nominal move at a step where the filter rejects Do Nothing's move."""
    config = scene_for(N_OBJECTS)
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


def timed_step(safety: SafetyFilter, window: np.ndarray, robot: np.ndarray, u_nom: np.ndarray, variant: str) -> tuple[float, float, dict]:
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
    window, robot, u_nom, config = rejected_state(barrier)
    settings = {"control_period": config.control_period, "threads": 1, **({} if radius is None else {"radius": radius})}
    filters = {v: SafetyFilter(barrier, **settings) for v in VARIANTS}
    wall: dict[str, list[float]] = {v: [] for v in VARIANTS}
    cpu: dict[str, list[float]] = {v: [] for v in VARIANTS}
    infos = {}
    for k in range(repeats):
        order = VARIANTS[k % 3 :] + VARIANTS[: k % 3]  # each variant first, second and third in turn
        for variant in order:
            seconds, busy, infos[variant] = timed_step(filters[variant], window, robot, u_nom, variant)
            assert not infos[variant]["nominal_kept"], "the nominal move was kept; this would not time the rejected path"
            wall[variant].append(seconds)
            cpu[variant].append(busy)
    info = infos[VARIANTS[2]]
    assert info["n_candidates"] == 66 and len(info["candidates"]) == 66 and "candidates" not in infos[VARIANTS[1]]
    which = "the card's selective evaluation" if radius is None else f"every object within {radius:g} m evaluated"
    print(f"\nN = {N_OBJECTS}, {which}: {info['n_objects_evaluated']} evaluated; {info['n_candidates']} candidates scored "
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
            argv = [sys.executable, "-m", "dcbf_zoo.cli", "explain", "--objects", str(N_OBJECTS), "--seed", str(seed), "--barrier", barrier,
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
    print(f"\n`dcbf explain --objects {N_OBJECTS} --seed {seed} --value-map 40 --rerun ...` (summary, plot, value map, recording; no video), "
          f"{runs} runs, {os.cpu_count()} cores, load average {load:.1f} before them:")
    print(f"episode: {steps.group(1)} steps, {steps.group(2)} s" if steps else "episode: ?")
    print(f"wall time: median {statistics.median(walls):.2f} s (runs {', '.join(f'{w:.2f}' for w in walls)}); "
          f"CPU time: median {statistics.median(cpus):.2f} s (target wall < 10 s: {'met' if statistics.median(walls) < 10 else 'MISSED'})")
    print(f"recording: {statistics.median(sizes)} kB per second of episode")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="bottles4-hold10-refined-s0.01")
    parser.add_argument("--repeats", type=int, default=300, help="timed steps per variant")
    parser.add_argument("--runs", type=int, default=3, help="runs of `dcbf explain` timed (0: none)")
    parser.add_argument("--seed", type=int, default=4, help="the 40-object task `dcbf explain` runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    barrier = dcbf_zoo.load_barrier(args.barrier)
    print(f"barrier {args.barrier}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    step_overhead(barrier, args.repeats)
    step_overhead(barrier, args.repeats, radius=10.0)
    if args.runs:
        command_time(args.barrier, args.runs, args.seed)


if __name__ == "__main__":
    main()
