"""The Panda against the sphere pusher on the same tasks: the issue-13 targets, side by side.

    python benchmarks/panda_vs_sphere.py [--out runs/panda_vs_sphere] [--episodes 30] [--oracle-episodes 10]
                                         [--objects 4 10 20 40] [--workers 2]

1. Benchmark rows (`dcbf benchmark --robot sphere|panda` on the benchmark's tasks, seeds 10000+):
   Do Nothing, the recommended barrier and the physics oracle at each bottle count, each robot's
   results, tables and pictures in <out>/<robot>/ (resumable: rerun with the same --out). The
   table puts the two robots' safe-and-reach rates side by side, with the Panda's arm contacts (%
   of control steps in which a part of the arm other than the tool touched a bottle) and its median
   tracking error (commanded to achieved tip, mm).
2. The filter's model of the robot: how far the achieved tip lands from f(r, u) = r + u after each
   step, the Panda behind the barrier on the first tasks of each count.
3. Simulation speed: Do Nothing's control steps per second from the same task starts at the
   largest count, the two robots timed alternately `--repeats` times (medians compared).
4. Contact give: how deep each pusher sits in a bottle it pushes at full speed (a bottle that
   slides, friction 0.3) and how far the Panda's tip yields behind its command meanwhile. The
   barrier learned from the mocap sphere, which sinks deep; the Panda's servos keep half their
   compliance (`CONTACT_FEEDFORWARD`) so that its tip gives way too.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation import benchmark as bench
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, published_barrier, scene_filter, scene_for
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.robots import make_world
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import make_episode

BARRIER = "bottles4-hold10-refined-s0.01"
METHODS = ("do_nothing", f"ours:{BARRIER}", bench.ORACLE)
ROBOTS = ("sphere", "panda")


def benchmark_rows(args, out: Path) -> dict[str, list[dict]]:
    cells = {}
    for robot in ROBOTS:
        config = bench.BenchmarkConfig(
            methods=METHODS, counts=tuple(args.objects), episodes=args.episodes, oracle_episodes=args.oracle_episodes, robot=robot
        )
        folder = out / robot
        rows = bench.run_benchmark(config, folder, workers=args.workers, progress=not args.quiet)
        cells[robot] = bench.summarise(rows, METHODS, config.counts)
        (folder / "results.md").write_text(bench.markdown_table(cells[robot]) + "\n")
        bench.write_csv(cells[robot], folder / "results.csv")
        bench.plot_rates(cells[robot], METHODS, folder)
        pair, n = ("do_nothing", METHODS[1]), max(config.counts)
        bench.plot_traces(pair, n, bench.telling_seed(rows, pair, n, config.seed), config.initial, folder, robot=robot)
    return cells


def side_by_side(cells: dict[str, list[dict]]) -> str:
    lines = [
        "| method | bottles | episodes | sphere safe & reach | Panda safe & reach | Panda − sphere (points) | Panda arm contacts (% of steps) | Panda median tracking error (mm) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    sphere = {(c["method"], c["objects"]): c for c in cells["sphere"]}
    for c in cells["panda"]:
        s = sphere.get((c["method"], c["objects"]))
        if s is None:
            continue
        lines.append(
            f"| {bench.label(c['method'])} | {c['objects']} | {c['episodes']} | {100 * s['safe_and_reach']:.0f}% | {100 * c['safe_and_reach']:.0f}% | "
            f"{100 * (c['safe_and_reach'] - s['safe_and_reach']):+.0f} | {100 * c['arm_contact_rate']:.2f} | {1e3 * c['tracking_error_median']:.2f} |"
        )
    return "\n".join(lines)


def model_errors(counts: list[int], episodes: int) -> list[tuple[int, float, float, float]]:
    """(count, median, 95th percentile, max) of |r_{t+1} - (r_t + u_t)| in m, the Panda behind the barrier."""
    found = []
    for n in counts:
        config = scene_for(n)
        gaps = []
        for k in range(episodes):
            controller = filtered_nominal(scene_filter(published_barrier(BARRIER), config), config)
            _, record = run_episode(config, 10_000 + k, controller, record_states=False, robot="panda")
            gaps.append(np.linalg.norm(record.robot[1:] - (record.robot[:-1] + record.actions), axis=1))
        gap = np.concatenate(gaps)
        found.append((n, float(np.median(gap)), float(np.percentile(gap, 95)), float(gap.max())))
    return found


def steps_per_second(n: int, steps: int, repeats: int, seeds: int = 3) -> dict[str, float]:
    config = scene_for(n)
    times: dict[str, list[float]] = {robot: [] for robot in ROBOTS}
    for _ in range(repeats):
        for robot in ROBOTS:
            done, elapsed = 0, 0.0
            for seed in range(10_000, 10_000 + seeds):
                spec, task = make_episode(config, seed)
                world = make_world(robot, spec, config)
                world.reset(task.start)
                nominal = DoNothing(config.max_step)
                started = time.perf_counter()
                for _ in range(steps):
                    world.step(nominal.act({"robot": world.robot_xy, "goal": task.goal, "objects": None}))
                elapsed += time.perf_counter() - started
                done += steps
            times[robot].append(done / elapsed)
    return {robot: statistics.median(v) for robot, v in times.items()}


def contact_give(robot: str) -> tuple[float, float]:
    """Penetration of the pusher into a sliding bottle and its tip's lag behind the command (m),
    averaged over the last 10 of 25 full steps."""
    config = SceneConfig(n_objects=1)
    world = make_world(robot, SceneSpec.uniform(np.array([[0.0, 0.0]]), config, friction=0.3), config)
    world.reset(np.array([-0.1, 0.0]))
    reach = config.bottle_radius + config.ee_radius
    sink, lag = [], []
    for k in range(25):
        world.step(np.array([config.max_step, 0.0]))
        bottle = world.object_states()[0]
        if k >= 15:
            sink.append(reach - float(np.hypot(*(bottle[:2] - world.robot_xy))))
            lag.append(world.last_tracking_error)
    return float(np.mean(sink)), float(np.mean(lag))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/panda_vs_sphere")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--oracle-episodes", type=int, default=10)
    parser.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model-episodes", type=int, default=5, help="tasks per count for the model-error figures")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--steps", type=int, default=60, help="control steps per timed run")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")  # envelope notes (a robot the barrier did not see) are the point here
    out = Path(args.out)

    cells = benchmark_rows(args, out)
    print(f"\n1. Benchmark tasks (seeds 10000+), {args.episodes} per count ({args.oracle_episodes} for the oracle); results in {out}/<robot>/\n")
    print(side_by_side(cells))
    sr = {r: {c["objects"]: c["safe_and_reach"] for c in cells[r] if c["method"] == METHODS[1]} for r in ROBOTS}
    gaps = [100 * (sr["panda"][n] - sr["sphere"][n]) for n in args.objects]
    print(f"\nrecommended barrier, Panda − sphere safe-and-reach: {', '.join(f'{g:+.0f}' for g in gaps)} points at {args.objects} bottles "
          f"(target: within 5)")
    panda = [c for c in cells["panda"] if c["method"] == METHODS[1]]
    contacts = ", ".join(f"{100 * c['arm_contact_rate']:.2f}%" for c in panda)
    tracking = ", ".join(f"{1e3 * c['tracking_error_median']:.2f}" for c in panda)
    print(f"arm contacts, Panda behind the barrier: {contacts} of steps (target <= 1%)")
    print(f"median tracking error, Panda behind the barrier: {tracking} mm (target <= 3 mm)")

    print("\n2. The filter's f(r, u) = r + u against the Panda's achieved tip (behind the barrier)\n")
    print("| bottles | median (mm) | 95th percentile (mm) | max (mm) |")
    print("|---|---|---|---|")
    for n, med, p95, top in model_errors(args.objects, args.model_episodes):
        print(f"| {n} | {1e3 * med:.2f} | {1e3 * p95:.2f} | {1e3 * top:.2f} |")

    n = max(args.objects)
    rate = steps_per_second(n, args.steps, args.repeats)
    print(f"\n3. Do Nothing at {n} bottles: sphere {rate['sphere']:.0f}, Panda {rate['panda']:.0f} control steps/s; "
          f"ratio Panda / sphere {rate['panda'] / rate['sphere']:.2f} (target >= 0.5)")

    give = {robot: contact_give(robot) for robot in ROBOTS}
    print(f"\n4. Pushing a sliding bottle at full speed: the sphere sinks {1e3 * give['sphere'][0]:.1f} mm into it; the Panda's tip sinks "
          f"{1e3 * give['panda'][0]:.1f} mm and lags its command by {1e3 * give['panda'][1]:.1f} mm")


if __name__ == "__main__":
    main()
