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

    python benchmarks/render_speed.py [--rounds 5] [--core 0] [--objects 40] [--frames 0]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--core", type=int, default=0, help="the one core to run on (-1: any)")
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--frames", type=int, default=0, help="states drawn per round (0: the whole episode)")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--no-video", action="store_true", help="skip contender 5 (it runs the filter's episode too)")
    args = parser.parse_args()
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
    rates: dict[str, list[float]] = {name: [] for name in contenders}
    for _ in range(args.rounds):
        for name, draw in contenders.items():
            started = time.perf_counter()
            for state in states:
                draw(state)
            rates[name].append(len(states) / (time.perf_counter() - started))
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


if __name__ == "__main__":
    main()
