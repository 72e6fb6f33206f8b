"""Import speed: steps per second of `dcbf dataset import` from Parquet, on one core.

    python benchmarks/import_speed.py [--steps 1000000] [--objects 4] [--episode-steps 100] [--repeats 3]

A synthetic steps table (random walks of the robot and objects, sizes per episode, a push height
and control period column) is written once; then, alternated `--repeats` times, the median of:
reading the Parquet file alone (pyarrow, the floor any import pays), checking it (`read_steps`),
and the whole import (check, part arrays, Zarr write, checksums, manifest and card) into a fresh
folder. Arrow's thread pools are set to one thread, as is the rest (numpy, zstd), so the figure
is one core's. Target: at least 200,000 steps/s for the whole import.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dcbf_zoo.data.importing import import_steps
from dcbf_zoo.data.steps import read_steps

TARGET = 200_000


def synthetic_table(steps: int, n: int, episode_steps: int, seed: int = 0) -> pa.Table:
    rng = np.random.default_rng(seed)
    episode = np.arange(steps) // episode_steps
    step = np.arange(steps) % episode_steps
    robot = np.cumsum(rng.uniform(-0.01, 0.01, (steps, 2)), axis=0) * 0.1
    objects = np.empty((steps, n, 4))
    objects[:, :, :3] = rng.uniform(-0.5, 0.5, (steps, n, 3))
    objects[:, :, 3] = rng.uniform(0.0, 0.4, (steps, n))
    sizes = rng.uniform(0.03, 0.06, (steps // episode_steps + 1, n, 2))[episode]  # fixed within an episode
    fixed = lambda values, width: pa.FixedSizeListArray.from_arrays(pa.array(values.ravel()), width)  # noqa: E731
    nested = lambda values, width: pa.ListArray.from_arrays(pa.array(np.arange(0, steps * n + 1, n), pa.int32()), fixed(values, width))  # noqa: E731
    return pa.table(
        {
            "episode_index": pa.array(episode, pa.int64()),
            "step": pa.array(step, pa.int64()),
            "robot": fixed(robot, 2),
            "action": fixed(rng.uniform(-0.007, 0.007, (steps, 2)), 2),
            "objects": nested(objects, 4),
            "object_sizes": nested(sizes, 2),
            "push_height": pa.array(np.full(steps, 0.12)),
            "control_period": pa.array(np.full(steps, 0.04)),
        }
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument("--objects", type=int, default=4)
    parser.add_argument("--episode-steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    pa.set_cpu_count(1)
    pa.set_io_thread_count(1)

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "steps.parquet"
        pq.write_table(synthetic_table(args.steps, args.objects, args.episode_steps), str(src))
        times: dict[str, list[float]] = {"read Parquet": [], "read and check": [], "whole import": []}
        for k in range(args.repeats):
            started = time.perf_counter()
            pq.read_table(str(src))
            times["read Parquet"].append(time.perf_counter() - started)
            started = time.perf_counter()
            read_steps(src)
            times["read and check"].append(time.perf_counter() - started)
            out = Path(tmp) / f"ds{k}"
            started = time.perf_counter()
            import_steps(src, out, license="cc0-1.0", source="benchmarks/import_speed.py synthetic table")
            times["whole import"].append(time.perf_counter() - started)
            shutil.rmtree(out)

    print(f"{args.steps} steps, {args.objects} objects, episodes of {args.episode_steps} steps; median of {args.repeats}, one thread\n")
    print("| stage | seconds | steps/s | x the Parquet read |")
    print("|---|---|---|---|")
    floor = statistics.median(times["read Parquet"])
    for stage, values in times.items():
        seconds = statistics.median(values)
        print(f"| {stage} | {seconds:.3f} | {args.steps / seconds:,.0f} | {seconds / floor:.1f} |")
    rate = args.steps / statistics.median(times["whole import"])
    print(f"\nwhole import: {rate:,.0f} steps/s, {rate / TARGET:.2f}x the target of {TARGET:,} steps/s")


if __name__ == "__main__":
    main()
