"""How fast the pieces around the filter run: simulation, collection, datasets, import, rendering, Ray.

    python benchmarks/throughput.py COMMAND [options]      # -h lists the commands; COMMAND -h tells what each measures
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import dcbf_zoo  # noqa: F401  (first: it registers dcbf/Clutter-v0 and chooses EGL on a headless machine before mujoco is imported)
import gymnasium as gym
import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from dcbf_zoo.control import make_controller
from dcbf_zoo.control.base import step_towards
from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.collect import CollectRequest, collect, episode_seed
from dcbf_zoo.data.importing import import_steps
from dcbf_zoo.data.staging import load_staged, stage_record
from dcbf_zoo.data.steps import read_steps
from dcbf_zoo.data.store import commit_part, episodes_to_arrays, writer_lock
from dcbf_zoo.evaluation.benchmark import ORACLE, BenchmarkConfig, default_methods, run_benchmark
from dcbf_zoo.jobs import Executor, ray_session
from dcbf_zoo.refinement.round import RefineConfig, load_refining_barrier, refine, select_samples
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim import ClutterWorld, SceneConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script from the repository root
from harness import Suite, arg, side_by_side, take_turns  # noqa: E402

suite = Suite(__doc__)
REPO = Path(__file__).resolve().parents[1]


# -- data ---------------------------------------------------------------------------------------------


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
        "episodes/yaw": np.zeros((episodes, objects)),  # dataset format 4: generated objects, no library models
        "episodes/model": np.full((episodes, objects), -1, np.int64),
        **empty_overrides(),
    }
    with writer_lock(root):
        commit_part(root, PartArrays(arrays), kind="base", producer={"type": "synthetic", "name": "random-walk"}, config=SceneConfig())


@suite.command(
    "data",
    arg("--episodes", type=int, default=48),
    arg("--repeats", type=int, default=3),
    arg("--skip-paper-scale", action="store_true"),
    arg("--paper-episodes", type=int, default=1200, help="episodes of the synthetic paper-scale version"),
    arg("--paper-steps", type=int, default=2000, help="steps per synthetic episode"),
)
def data_throughput(args) -> None:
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

    python benchmarks/throughput.py data [--episodes 48] [--repeats 3] [--skip-paper-scale]
    python benchmarks/throughput.py data --episodes 2 --repeats 1 --paper-episodes 4 --paper-steps 50   # a smoke run
"""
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


# -- import -------------------------------------------------------------------------------------------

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


@suite.command(
    "import",
    arg("--steps", type=int, default=1_000_000),
    arg("--objects", type=int, default=4),
    arg("--episode-steps", type=int, default=100),
    arg("--repeats", type=int, default=3),
)
def import_speed(args) -> None:
    """Import speed: steps per second of `dcbf dataset import` from Parquet, on one core.

    python benchmarks/throughput.py import [--steps 1000000] [--objects 4] [--episode-steps 100] [--repeats 3]

A synthetic steps table (random walks of the robot and objects, sizes per episode, a push height
and control period column) is written once; then, alternated `--repeats` times, the median of:
reading the Parquet file alone (pyarrow, the floor any import pays), checking it (`read_steps`),
and the whole import (check, part arrays, Zarr write, checksums, manifest and card) into a fresh
folder. Arrow's thread pools are set to one thread, as is the rest (numpy, zstd), so the figure
is one core's. Target: at least 200,000 steps/s for the whole import.
"""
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
            import_steps(src, out, license="cc0-1.0", source="benchmarks/throughput.py import: a synthetic table")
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


# -- read-verification ----------------------------------------------------------------------------------


def read(path: str, verify: bool) -> float:
    started = time.perf_counter()
    version = open_dataset(path, verify=verify)
    build_transitions(version, TransitionConfig(history=10))
    return time.perf_counter() - started


@suite.command(
    "read-verification",
    arg("--dataset", default="datasets/bottles-4"),
    arg("--repeats", type=int, default=7),
)
def read_verification(args) -> None:
    """What verifying a dataset on every read costs: opening bottles-4 and cutting its transitions.

    python benchmarks/throughput.py read-verification [--dataset datasets/bottles-4] [--repeats 7]

Three ways, alternated so the machine's noise falls on all alike: without content verification
(`open_dataset(..., verify=False)`, what every reader did before), verified with a warm cache
(the parts verified once before: the usual case), and verified from a cold cache (every part
hashed). Medians and their ratios to the unverified read; the target is at most 1.3x.
"""
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as warm:
        os.environ["DCBF_ZOO_CACHE"] = warm
        read(args.dataset, True)  # fills the warm cache (and the OS page cache)

        def cold() -> float:
            with tempfile.TemporaryDirectory() as folder:
                os.environ["DCBF_ZOO_CACHE"] = folder
                seconds = read(args.dataset, True)
            os.environ["DCBF_ZOO_CACHE"] = warm
            return seconds

        times = take_turns({
            "unverified": lambda: read(args.dataset, False),
            "verified, warm cache": lambda: read(args.dataset, True),
            "verified, cold cache": cold,
        }, args.repeats)
    base = statistics.median(times["unverified"])
    print(f"{args.dataset}: open + build_transitions (T = 10), median of {args.repeats} alternated runs\n")
    print("| read | median (s) | ratio to unverified |")
    print("|---|---|---|")
    for name, values in times.items():
        print(f"| {name} | {statistics.median(values):.3f} | {statistics.median(values) / base:.2f} |")


# -- sim ----------------------------------------------------------------------------------------------


def time_env(env, seed: int, steps: int) -> tuple[float, list[tuple[float, float]], np.ndarray]:
    """Seconds for `steps` env steps; the pusher's waypoint at every MuJoCo substep; final qpos."""
    obs, _ = env.reset(seed=seed)
    moves = []
    started = time.perf_counter()
    for _ in range(steps):
        robot = obs["robot"]
        obs, _, _, _, info = env.step(step_towards(robot, obs["goal"], 0.01))
        moves.append((robot, info["applied_action"]))
    elapsed = time.perf_counter() - started
    n = env.unwrapped.config.substeps
    # The same float arithmetic as ClutterWorld.step, so the bare loop replays identical physics.
    waypoints = [
        (float(r[0]) + (k / n) * float(u[0]), float(r[1]) + (k / n) * float(u[1])) for r, u in moves for k in range(1, n + 1)
    ]
    return elapsed, waypoints, env.unwrapped.world.data.qpos.copy()


def time_bare(model, data, state, waypoints: list[tuple[float, float]]) -> float:
    mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mocap = data.mocap_pos[0]
    started = time.perf_counter()
    for wx, wy in waypoints:
        mocap[0] = wx
        mocap[1] = wy
        mujoco.mj_step(model, data)
    return time.perf_counter() - started


@suite.command(
    "sim",
    arg("--repeats", type=int, default=9),
    arg("--steps", type=int, default=100),
    arg("--seed", type=int, default=0),
)
def sim_throughput(args) -> None:
    """Control steps per second of `dcbf/Clutter-v0` against a bare `mj_step` loop on the same model.

For each bottle count the env (as `gymnasium.make` returns it, wrappers included) runs Do
Nothing for STEPS control steps from the task start. The bare loop restores the same start
state and replays the same physics with nothing else: per MuJoCo substep, one write of the
pusher's waypoint (precomputed) and one `mujoco.mj_step`. The ratio is thus what the env's
Python costs on top of the simulation (action checks, observations, info). The two are timed
alternately, REPEATS times, and their medians compared, so that machine noise hits both alike.

    python benchmarks/throughput.py sim [--repeats 5] [--steps 100]
"""
    print(f"{'bottles':>7} {'env steps/s':>12} {'bare steps/s':>13} {'ratio':>6}")
    for n in (4, 10, 20, 40):
        env = gym.make("dcbf/Clutter-v0", n_objects=n)
        env_times, bare_times = [], []
        for _ in range(args.repeats):
            elapsed, waypoints, final_qpos = time_env(env, args.seed, args.steps)
            env_times.append(elapsed)
            env.reset(seed=args.seed)
            world = env.unwrapped.world
            data = mujoco.MjData(world.model)
            bare_times.append(time_bare(world.model, data, world.get_state(), waypoints))
            if not np.array_equal(data.qpos, final_qpos):
                raise RuntimeError("the bare loop did not replay the env's physics exactly; the ratio would be meaningless")
        env_rate = args.steps / statistics.median(env_times)
        bare_rate = args.steps / statistics.median(bare_times)
        print(f"{n:>7} {env_rate:>12.1f} {bare_rate:>13.1f} {env_rate / bare_rate:>6.3f}")


@suite.command(
    "render",
    arg("--rounds", type=int, default=5),
    arg("--core", type=int, default=0, help="the one core to run on (-1: any)"),
    arg("--objects", type=int, default=40),
    arg("--frames", type=int, default=0, help="states drawn per round (0: the whole episode)"),
    arg("--width", type=int, default=320),
    arg("--height", type=int, default=240),
    arg("--no-video", action="store_true", help="skip contender 5 (it runs the filter's episode too)"),
)
def render_speed(args) -> None:
    """Rendering speed: frames per second of a 40-bottle episode at 320x240, on one core.

The episode is Do Nothing on the demo's task (40 bottles, seed 3), its MuJoCo states recorded;
every contender draws each of its states in turn (set_state, then a picture), and the rounds
alternate between contenders so that drifts in the machine's load fall on all alike; the
median round is reported. Contenders:

  1. a bare `mujoco.Renderer` with the scene's MuJoCo defaults (shadows, 4x multisampling);
  2. the same with shadows and multisampling off (what `WorldRenderer` uses);
  3. `WorldRenderer.render()`: (2) plus the tilt colours, the table, the robot's pin;
  4. one panel of `dcbf render`: (3) plus the labels drawn with Pillow;
  5. `write_video` of Do Nothing beside the filter, H.264 encoding included (frames of both panels / s).

The process pins itself to one core first (`--core`, default 0; -1 leaves it free), so that
Mesa's software rasteriser (llvmpipe, on a machine without a GPU) and ffmpeg share that core,
as in `taskset -c 0`. MuJoCo renders through EGL on a headless machine (`import dcbf_zoo` sets
MUJOCO_GL=egl).

    python benchmarks/throughput.py render [--rounds 5] [--core 0] [--objects 40] [--frames 0]
"""
    if args.core >= 0:
        os.sched_setaffinity(0, {args.core})  # before any GL context: llvmpipe's threads inherit it

    import dcbf_zoo  # noqa: F401  (first: it chooses EGL on a headless machine before mujoco is imported)
    import mujoco
    import numpy as np
    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.evaluation.video import Track, _Panel, task_tracks, write_video
    from dcbf_zoo.rollout.episode import run_episode
    from dcbf_zoo.sim import ClutterWorld, SceneConfig
    from dcbf_zoo.sim.render import WorldRenderer

    config = SceneConfig(n_objects=args.objects)
    _, record = run_episode(config, 3, DoNothing(config.max_step))
    states = record.states if args.frames <= 0 else record.states[: args.frames]
    w, h = args.width, args.height

    def bare(shadows: bool, samples: int):
        world = ClutterWorld(record.spec, config)
        world.model.vis.quality.offsamples = samples
        renderer = mujoco.Renderer(world.model, h, w)
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows

        def draw(state):
            world.set_state(state)
            renderer.update_scene(world.data)
            return renderer.render()

        return draw

    def ours():
        world = ClutterWorld(record.spec, config)
        renderer = WorldRenderer(world, w, h, task=record.task)

        def draw(state):
            world.set_state(state)
            return renderer.render()

        return draw

    def panel():
        drawer = _Panel(Track("Do Nothing", config, record.spec, record.task, states), w, h)
        index = iter(range(10**9))
        return lambda state: drawer.frame(next(index) % len(states))

    contenders = {
        "bare mujoco.Renderer, MuJoCo's defaults (shadows, 4x multisampling)": bare(True, 4),
        "bare mujoco.Renderer, shadows and multisampling off": bare(False, 0),
        "WorldRenderer.render (tilt colours, table, pin)": ours(),
        "one `dcbf render` panel (+ labels)": panel(),
    }
    for draw in contenders.values():
        draw(states[0])  # warm: the first picture compiles shaders

    def every_state(draw):
        def call():
            for state in states:
                draw(state)
        return call

    seconds = side_by_side({name: every_state(draw) for name, draw in contenders.items()}, args.rounds)
    rates = {name: [len(states) / s for s in values] for name, values in seconds.items()}
    pinned = f"core {args.core}" if args.core >= 0 else f"any of {os.cpu_count()} cores"
    print(f"{args.objects} bottles, {w}x{h}, {len(states)} states per round, {args.rounds} rounds, on {pinned}; MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    print("| contender | frames/s (median) | range |")
    print("|---|---|---|")
    for name, values in rates.items():
        print(f"| {name} | {statistics.median(values):.1f} | {min(values):.1f}–{max(values):.1f} |")
    if not args.no_video:
        tracks = task_tracks(config, 3, "bottles4-hold10-refined-s0.01")
        with tempfile.TemporaryDirectory() as tmp:
            started = time.perf_counter()
            written = write_video(tracks, Path(tmp) / "demo.mp4", width=w, height=h)
            seconds = time.perf_counter() - started
        print(f"| write_video, 2 panels + H.264 | {written.frames / seconds:.1f} (frames of both panels) | one run, {written.frames} frames |")
    frame = np.asarray(contenders["WorldRenderer.render (tilt colours, table, pin)"](states[-1]))
    print(f"target: >= 40 frames/s for WorldRenderer; picture {frame.shape}, {frame.dtype}")


# -- ray ----------------------------------------------------------------------------------------------

RAY = Executor("ray")
BOTTLES4 = SceneConfig(n_objects=4, area=(0.5, 0.5))
PAPER_TRAJECTORIES, PAPER_BATCHES = 1200, 47
ROUND = RefineConfig(band=0.05, steps=1, samples=60, branches=8, hold=10)
"""One refinement batch as the zoo's loops run it (recipes/configs/bottles4_hold10_refine_s0.01.yaml)."""
CORES = (2, 16, 128)


def _answer(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def fresh_ray(workers: int) -> float:
    """Shut down this process's Ray instance, if any, and start a new one; the seconds until each
    of its worker processes has answered (Ray's own start-up: no package import counted)."""
    import ray

    if ray.is_initialized():
        ray.shutdown()
    started = time.perf_counter()
    ray_session(RAY, workers)
    answer = ray.remote(_answer).options(num_cpus=1)
    pids = ray.get([answer.remote(0.05) for _ in range(workers)])  # all at once: one per worker
    assert len(set(pids)) == workers, pids
    return time.perf_counter() - started


def timed(run, executor: Executor | None, workers: int) -> dict[str, float]:
    """Seconds of `run(executor)` (after starting a Ray instance, for Ray) and this process's CPU
    seconds meanwhile (the driver's own work)."""
    startup = fresh_ray(workers) if executor is not None else 0.0
    wall, cpu = time.perf_counter(), time.process_time()
    run(executor)
    return {"seconds": time.perf_counter() - wall, "driver_cpu": time.process_time() - cpu, "startup": startup}


def measure_apart(args: argparse.Namespace, key: str, executor: str) -> dict[str, float]:
    """One timed run of workload `key` in a new process, as a command would run it."""
    command = [sys.executable, __file__, "ray", "--measure", key, executor, "--tmp", str(args.tmp), "--workers", str(args.workers),
               "--bench-episodes", str(args.bench_episodes), "--collect-episodes", str(args.collect_episodes), "--resims", str(args.resims)]
    out = subprocess.run(command, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{key} on {executor} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def best_of_turns(args: argparse.Namespace, key: str) -> tuple[dict, dict, list[float]]:
    """Best local and best Ray run of `repeats` alternated pairs, and every Ray start-up."""
    runs = take_turns({kind: (lambda kind=kind: measure_apart(args, key, kind)) for kind in ("local", "ray")}, args.repeats)
    local, ray = runs["local"], runs["ray"]
    return min(local, key=lambda r: r["seconds"]), min(ray, key=lambda r: r["seconds"]), [r["startup"] for r in ray]



# -- the three workloads ------------------------------------------------------------------


def benchmark_cell(tmp: Path, episodes: int, workers: int):
    methods = tuple(m for m in default_methods() if m != ORACLE)
    config = BenchmarkConfig(methods=methods, counts=(40,), episodes=episodes, oracle_episodes=0)

    def run(executor):
        out = tmp / f"bench-{executor.kind if executor else 'local'}"
        shutil.rmtree(out, ignore_errors=True)
        run_benchmark(config, out, workers=workers, progress=False, executor=executor)

    return run, len(config.jobs()), f"benchmark, 40 bottles ({len(methods)} methods x {episodes} tasks)"


def collection(tmp: Path, episodes: int, workers: int):
    request = CollectRequest(scene=BOTTLES4.to_dict(), policy="backstep", episodes=episodes, seed=0)

    def run(executor):
        root = tmp / f"collect-{executor.kind if executor else 'local'}"
        shutil.rmtree(root, ignore_errors=True)
        collect(root, request, workers=workers, progress=False, executor=executor)

    return run, episodes, f"collection, 4 bottles ({episodes} episodes)"


def refinement(tmp: Path, resims: int, workers: int):
    """A round of `resims` re-simulations on a fresh copy of bottles-4 (`prepare` makes the source;
    the copy is not timed)."""
    source = tmp / "bottles-4"
    config = replace(ROUND, samples=max(1, resims // ROUND.branches))
    jobs = config.samples * config.branches

    def run(executor):
        root = tmp / f"refine-{executor.kind if executor else 'local'}"
        refine(root, "bottles4-hold10-initial", config, workers=workers, progress=False, executor=executor)

    def before() -> None:
        for kind in ("local", "ray"):
            shutil.rmtree(tmp / f"refine-{kind}", ignore_errors=True)
            shutil.copytree(source, tmp / f"refine-{kind}")

    run.before = before
    return run, jobs, f"refinement round ({jobs} re-simulations, the driver's selection included)"


def selection_seconds(tmp: Path) -> float:
    """The driver's serial part of a round: scoring every sample of bottles-4 and choosing."""
    barrier, _ = load_refining_barrier("bottles4-hold10-initial")
    version = open_dataset(tmp / "bottles-4")
    started = time.perf_counter()
    select_samples(version, barrier, ROUND)
    return time.perf_counter() - started


# -- the driver's writes ----------------------------------------------------------------------


def driver_writes(tmp: Path, episodes: int = 100) -> dict[str, float]:
    """Seconds per episode of what only the driver does with Ray: staging an episode, and at the
    end loading every staged one and committing the part; appending a benchmark row."""
    records = [run_episode(BOTTLES4, episode_seed(0, k), make_controller("backstep", BOTTLES4))[1] for k in range(episodes)]
    staged = tmp / "staged"
    staged.mkdir()
    started = time.perf_counter()
    for k, record in enumerate(records):
        stage_record(staged / f"episode_{k:06d}.npz", record)
    stage = (time.perf_counter() - started) / episodes
    started = time.perf_counter()
    loaded = [load_staged(staged / f"episode_{k:06d}.npz")[0] for k in range(episodes)]
    root = tmp / "committed"
    with writer_lock(root):
        commit_part(root, episodes_to_arrays(loaded), kind="base", producer={"type": "timing"}, config=BOTTLES4)
    commit = (time.perf_counter() - started) / episodes
    row = {"method": "ours:x", "objects": 40, "seed": 10000, "reached": True, "safe": True, "final_distance": 0.01,
           "max_tilt_deg": 3.2, "stalled": False, "path_length": 1.2, "steps": 150, "barrier": None,
           "control_period": 0.04, "step_latency_ms": 0.9, "wall_s": 1.1}
    with open(tmp / "results.jsonl", "a") as handle:
        started = time.perf_counter()
        for _ in range(2000):
            handle.write(json.dumps(row) + "\n")
            handle.flush()
        append = (time.perf_counter() - started) / 2000
    stage_bytes = sum(p.stat().st_size for p in staged.iterdir()) / episodes
    return {"stage": stage, "commit": commit, "append": append, "stage_bytes": stage_bytes}


# -- scaling on paper -------------------------------------------------------------------------


def estimate(jobs: int, core_seconds: float, intake: float, cores: int, serial: float) -> tuple[float, str]:
    """Wall seconds for `jobs` rollouts of `core_seconds` each on `cores` workers, whose results
    one driver (on a core of its own) takes in at `intake` seconds each, plus `serial` seconds
    that only the driver does before or after them; and which term is the largest."""
    terms = {"rollouts": jobs * core_seconds / cores, "driver intake": jobs * intake, "driver's serial work": serial}
    return max(terms["rollouts"], terms["driver intake"]) + serial, max(terms, key=terms.get)


def minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


WORKLOADS = {
    "bench": (lambda tmp, a: benchmark_cell(tmp, a.bench_episodes, a.workers), 0.85),
    "collect": (lambda tmp, a: collection(tmp, a.collect_episodes, a.workers), 0.85),
    "refine": (lambda tmp, a: refinement(tmp, a.resims, a.workers), None),
}


def measure(args: argparse.Namespace) -> None:
    """The child's part: one workload on one executor; one JSON line."""
    key, kind = args.measure
    run, _, _ = WORKLOADS[key][0](args.tmp, args)
    getattr(run, "before", lambda: None)()
    print(json.dumps(timed(run, RAY if kind == "ray" else None, args.workers)))


@suite.command(
    "ray",
    arg("--bench-episodes", type=int, default=4, help="seeded 40-bottle tasks per method"),
    arg("--collect-episodes", type=int, default=300, help="4-bottle episodes collected"),
    arg("--resims", type=int, default=480, help="re-simulations in the timed refinement round (480: one of the loops' batches)"),
    arg("--workers", type=int, default=2),
    arg("--repeats", type=int, default=3),
    arg(
        "--finetune-s", type=float, default=45.0,
        help="serial seconds per refinement batch for fine-tuning and measuring (not timed here; "
        "the README's loop table: rounds of 64-75 s wall with 2 workers, of which the re-simulations take ~20 s)",
    ),
    arg("--measure", nargs=2, metavar=("WORKLOAD", "EXECUTOR"), help=argparse.SUPPRESS),
    arg("--tmp", type=Path, help=argparse.SUPPRESS),
)
def ray_throughput(args) -> None:
    """Rollouts through Ray against the local pool, the driver's write rate, and scaling on paper.

Prints, each measured in this run on this machine's cores:
  1. Ray's start-up (a new local instance with --workers CPUs), apart from what follows;
  2. episodes per second through the local pool and through Ray, side by side, for
       - the benchmark's 40-bottle cell (every default method but the slow oracle,
         --bench-episodes seeded tasks each; target Ray / local >= 0.85),
       - 4-bottle collection (bottles-4's scene, back-stepping, --collect-episodes episodes;
         target >= 0.85),
       - a refinement round (bottles-4's newest version copied, bottles4-hold10-initial,
         --resims one-step re-simulations labelled by the 10-step hold, 480 being one batch of
         the zoo's loops; no target);
     each run in a process of its own, as a command runs it. A Ray run starts its own local
     instance, whose workers begin by importing what the driver has loaded (as forked local
     workers inherit it): that start-up, until every worker has answered, is reported apart.
     Local and Ray runs alternate and each keeps its best of --repeats (the machine is shared);
  3. what the driver alone does per episode: its CPU seconds in the Ray runs (waiting,
     receiving, staging, committing), staging one 4-bottle episode, loading and committing a
     part, appending a benchmark row; the manifest is written once per part, not per episode;
  4. from the measured per-episode costs, how long the paper's 1,200 trajectories and 47
     refinement batches would take on 2, 16 and 128 cores, and what limits each.

    python benchmarks/throughput.py ray [--bench-episodes 4] [--collect-episodes 300] [--resims 480] [--repeats 3]
"""
    if args.measure:
        return measure(args)
    with tempfile.TemporaryDirectory() as tmp:
        args.tmp = Path(tmp)
        shutil.copytree(REPO / "datasets" / "bottles-4", args.tmp / "bottles-4")
        writes = driver_writes(args.tmp)
        select = selection_seconds(args.tmp)
        rows, costs, startups = [], {}, []
        for key, (make, target) in WORKLOADS.items():
            _, jobs, label = make(args.tmp, args)
            serial = select if key == "refine" else 0.0
            local, ray, starts = best_of_turns(args, key)
            startups += starts
            rows.append((label, jobs / local["seconds"], jobs / ray["seconds"], target))
            # a rollout's cost in core-seconds, the driver's serial selection taken out
            costs[key] = {"core_s": args.workers * (local["seconds"] - serial) / jobs, "driver_cpu": ray["driver_cpu"] / jobs}
    ray_report(args, rows, costs, startups, writes, select)


def ray_report(args, rows, costs, startups, writes, select) -> None:
    print(f"1. Ray start-up, a new local instance with {args.workers} CPUs until each worker answers: "
          f"{min(startups):.1f}-{max(startups):.1f} s ({len(startups)} starts; not counted below)")
    print(f"\n2. episodes per second on {args.workers} workers (best of {args.repeats} alternated runs each)\n")
    print("| workload | local pool (episodes/s) | Ray (episodes/s) | Ray / local | target |")
    print("|---|---|---|---|---|")
    for label, local_rate, ray_rate, target in rows:
        met = "–" if target is None else f"≥ {target} ({'met' if ray_rate / local_rate >= target else 'not met'})"
        print(f"| {label} | {local_rate:.2f} | {ray_rate:.2f} | {ray_rate / local_rate:.2f} | {met} |")

    print("\n3. the driver's own work per episode\n")
    print(f"- CPU of the driver process in the Ray runs, all told (waiting, receiving, staging, the final commit): "
          f"collection {1e3 * costs['collect']['driver_cpu']:.2f} ms, benchmark {1e3 * costs['bench']['driver_cpu']:.2f} ms, "
          f"refinement {1e3 * costs['refine']['driver_cpu']:.2f} ms (its selection included)")
    print(f"- staging a 4-bottle episode ({writes['stage_bytes'] / 1e3:.0f} kB npz): {1e3 * writes['stage']:.2f} ms "
          f"({1 / writes['stage']:,.0f} episodes/s, {writes['stage_bytes'] / writes['stage'] / 1e6:.0f} MB/s)")
    print(f"- at the end, loading the staged episodes and committing the part (Zarr, hashes, the manifest once): "
          f"{1e3 * writes['commit']:.2f} ms per episode ({1 / writes['commit']:,.0f} episodes/s)")
    print(f"- appending a benchmark row to results.jsonl: {1e6 * writes['append']:.0f} µs")
    print("- the manifest is written once per committed part (once per command), never per episode")

    start, intake = max(startups), max(costs["collect"]["driver_cpu"] - writes["commit"], writes["stage"])
    batch = ROUND.samples * ROUND.branches
    print("\n4. on paper: one driver on a core of its own, Ray's start-up once; per rollout "
          f"{costs['collect']['core_s']:.3f} core-s (collection), {costs['refine']['core_s']:.3f} core-s (re-simulation); "
          f"driver intake {1e3 * intake:.2f} ms per result; per batch the driver also selects ({select:.1f} s) and "
          f"fine-tunes and measures ({args.finetune_s:.0f} s, --finetune-s)\n")
    print("| work | " + " | ".join(f"{n} cores" for n in CORES) + " |")
    print("|---|" + "---|" * len(CORES))
    cells = []
    for n in CORES:
        wall, limit = estimate(PAPER_TRAJECTORIES, costs["collect"]["core_s"], intake, n, serial=PAPER_TRAJECTORIES * writes["commit"])
        cells.append(f"{minutes(start + wall)} ({limit})")
    print(f"| {PAPER_TRAJECTORIES:,} trajectories (4 bottles) | " + " | ".join(cells) + " |")
    cells = []
    for n in CORES:
        serial = select + args.finetune_s + batch * writes["commit"]
        wall, limit = estimate(batch, costs["refine"]["core_s"], intake, n, serial=serial)
        cells.append(f"{minutes(start + PAPER_BATCHES * wall)} ({limit})")
    print(f"| {PAPER_BATCHES} refinement batches ({batch} re-simulations each) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    sys.exit(suite.main())
