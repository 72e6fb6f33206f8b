"""Dataset speed and size: collection, reading windows, bytes per step, memory at paper scale.

Prints, each measured in this run:
  1. collection control steps per second with one worker (episodes run, staged, assembled and
     committed), against a bare MuJoCo loop that does exactly the same physics (settling the
     bottles at reset, then per substep the pusher's waypoint and `mj_step`), as a ratio
     (target >= 0.8);
  2. the speed-up of collecting the same episodes with 2 workers instead of 1 (target >= 1.7);
  3. samples per second cut from a Zarr version into torch batches, T = 10, one thread; each
     sample carries two windows, x_t and its successor x_{t+1} (target >= 500,000 samples/s);
  4. bytes on disk per stored step;
  5. peak memory (RSS) of a fresh process that opens a synthetic paper-scale version
     (1,200 episodes x 2,000 steps x 4 objects = 9.6 million transitions) and iterates one
     epoch of batches over it (target < 4 GB).

    python benchmarks/data_throughput.py [--episodes 48] [--repeats 3] [--skip-paper-scale]
    python benchmarks/data_throughput.py --episodes 2 --repeats 1 --paper-episodes 4 --paper-steps 50   # a smoke run
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import mujoco
import numpy as np

from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.sim import ClutterWorld, SceneConfig


def bare_replay_seconds(root: Path) -> tuple[float, int]:
    """Seconds to replay every stored episode's physics with nothing but mj_step; and the control steps."""
    part = open_dataset(root).part("base")
    robot, actions = part.read("steps/robot"), part.read("steps/action")
    total, steps = 0.0, 0
    for e in range(part.n_episodes):
        rows = part.episode_rows(e)
        world = ClutterWorld(part.scene_spec(e), part.scene_config)
        n = world.config.substeps
        waypoints = [
            (float(robot[t, 0]) + (k / n) * float(actions[t, 0]), float(robot[t, 1]) + (k / n) * float(actions[t, 1]))
            for t in range(rows.start, rows.stop - 1)
            for k in range(1, n + 1)
        ]
        model, data, mocap = world.model, world.data, world.data.mocap_pos[0]
        started = time.perf_counter()
        world.reset(robot[rows.start])  # settling the bottles is physics the collection also does
        for wx, wy in waypoints:
            mocap[0] = wx
            mocap[1] = wy
            mujoco.mj_step(model, data)
        total += time.perf_counter() - started
        steps += rows.stop - rows.start - 1
        assert np.array_equal(world.get_state(), part.sim_state(rows.stop - 1)), "bare replay diverged"
    return total, steps


def time_collect(root: Path, request: CollectRequest, workers: int) -> float:
    shutil.rmtree(root, ignore_errors=True)
    started = time.perf_counter()
    collect(root, request, workers=workers, progress=False)
    return time.perf_counter() - started


def bytes_on_disk(root: Path) -> int:
    return sum(p.stat().st_size for p in (root / "parts").rglob("*") if p.is_file())


def windows_per_second(root: Path) -> tuple[float, int]:
    import torch

    torch.set_num_threads(1)
    transitions = build_transitions(open_dataset(root), TransitionConfig(history=10, free_space_keep=1.0))
    started = time.perf_counter()
    count = 0
    for batch in transitions.batches(4096, shuffle=True, seed=0):
        count += len(batch["label"])
    return count / (time.perf_counter() - started), count


PAPER_SCALE = textwrap.dedent(
    """
    import resource, sys, time
    import numpy as np
    from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
    t0 = time.perf_counter()
    ts = build_transitions(open_dataset(sys.argv[1]), TransitionConfig(history=10, free_space_keep=1.0))
    built = time.perf_counter() - t0
    n = 0
    for batch in ts.batches(4096, shuffle=True, seed=0):
        n += len(batch["label"])
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(n, rss, built, time.perf_counter() - t0)
    """
)


def write_synthetic(root: Path, episodes: int = 1200, steps: int = 2000, objects: int = 4) -> None:
    """A paper-scale part of random walks (the reader's work does not depend on the values)."""
    from dcbf_zoo.data.store import PartArrays, commit_part, empty_overrides, writer_lock

    rng = np.random.default_rng(0)
    total = episodes * steps
    obj = np.zeros((total, objects, 4))
    obj[:, :, :2] = rng.uniform(-0.5, 0.5, (1, objects, 2)) + np.cumsum(rng.normal(0, 1e-3, (total, objects, 2)), axis=0) * 0.01
    obj[:, :, 2] = 0.1
    obj[:, :, 3] = np.abs(rng.normal(0, 0.1, (total, objects)))
    arrays = {
        "steps/robot": rng.uniform(-0.6, 0.6, (total, 2)),
        "steps/action": np.zeros((total, 2)),
        "steps/objects": obj,
        "steps/sim_state": np.zeros((total, 1)),
        "episodes/ends": np.arange(1, episodes + 1, dtype=np.int64) * steps,
        "episodes/seed": np.arange(episodes, dtype=np.int64),
        "episodes/n_objects": np.full(episodes, objects, np.int64),
        "episodes/start": np.zeros((episodes, 2)),
        "episodes/goal": np.zeros((episodes, 2)),
        "episodes/positions": np.zeros((episodes, objects, 2)),
        "episodes/origin_part": np.full(episodes, -1, np.int64),
        "episodes/origin_step": np.full(episodes, -1, np.int64),
        "episodes/context": np.zeros(episodes, np.int64),  # dataset format 2: no history-only rows here
        **{f"episodes/{k}": np.ones((episodes, objects)) for k in ("mass", "friction", "static_friction", "dynamic_friction", "radius", "height")},
        **empty_overrides(),
    }
    with writer_lock(root):
        commit_part(root, PartArrays(arrays), kind="base", producer={"type": "synthetic", "name": "random-walk"}, config=SceneConfig())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=48)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-paper-scale", action="store_true")
    parser.add_argument("--paper-episodes", type=int, default=1200, help="episodes of the synthetic paper-scale version")
    parser.add_argument("--paper-steps", type=int, default=2000, help="steps per synthetic episode")
    args = parser.parse_args()
    scene = SceneConfig(n_objects=4, area=(0.5, 0.5)).to_dict()
    request = CollectRequest(scene=scene, policy="backstep", episodes=args.episodes, seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # Alternate the contenders and keep each one's best of REPEATS: the machine is shared and noisy.
        ones, twos, bares = [], [], []
        for _ in range(args.repeats):
            ones.append(time_collect(tmp / "one", request, workers=1))
            bare, steps = bare_replay_seconds(tmp / "one")
            bares.append(bare)
            twos.append(time_collect(tmp / "two", request, workers=2))
        one, two, bare = min(ones), min(twos), min(bares)
        collect_rate, bare_rate = steps / one, steps / bare
        print(f"1. collection, 1 worker: {collect_rate:,.0f} steps/s; bare simulator: {bare_rate:,.0f} steps/s; ratio {collect_rate / bare_rate:.3f}")
        print(f"2. 1 -> 2 workers: {one:.2f} s -> {two:.2f} s, speed-up {one / two:.2f}")
        rate, count = windows_per_second(tmp / "one")
        print(f"3. {rate:,.0f} samples/s ({2 * rate:,.0f} windows/s) into torch batches of 4096, T = 10, one thread ({count} samples)")
        stored = open_dataset(tmp / "one").counts()["steps"]
        print(f"4. {bytes_on_disk(tmp / 'one') / stored:,.0f} bytes on disk per step (4 bottles, full MuJoCo state included)")
        if not args.skip_paper_scale:
            write_synthetic(tmp / "paper", episodes=args.paper_episodes, steps=args.paper_steps)
            out = subprocess.run([sys.executable, "-c", PAPER_SCALE, str(tmp / "paper")], capture_output=True, text=True, check=True)
            n, rss, built, total = out.stdout.split()
            print(
                f"5. paper scale: {int(n):,} transitions, peak RSS {int(rss) / 2**30:.2f} GiB "
                f"(cutting {float(built):.1f} s, cutting + one epoch {float(total):.1f} s)"
            )


if __name__ == "__main__":
    main()
