"""The learned filter inside a 1 kHz control loop: closed-loop episodes on the sphere scene at a 1 ms period.

The scene is the benchmark's (`scene_for`), simulated at a 1 ms MuJoCo timestep with one step per
control step, and Do Nothing moves at the zoo's speed (1 cm per 40 ms: 0.25 mm a step). The filter
is told nothing of the period: it measures it from the time stamps it is given and adapts (it keeps
its histories at the barrier's own 40 ms and judges each move as 40 ms of travel at the commanded
speed, `SafetyFilter`), so the loop is what a 1 kHz arm controller would run. Every filter step is
timed; the backends run the same seeded tasks one after the other and must take the same moves.

    python benchmarks/kilohertz_loop.py [--barrier recommended] [--objects 40] [--seeds 10000 10001] [--backends torch onnxruntime]

Target (issue 26): the filter's p99 inside the 1 ms period.
"""

from __future__ import annotations

import argparse
import importlib.util
import time
import warnings
from dataclasses import replace

import numpy as np

import dcbf_zoo
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, scene_for
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.runtime.envelope import EnvelopeWarning

ZOO_SPEED = 0.01 / 0.04
"""m/s: the zoo's data moved at most 1 cm per 40 ms control step."""
_clock = time.perf_counter  # the step's own `time` argument shadows the module inside `step`


class TimedFilter:
    """A SafetyFilter whose every step is timed and given its time stamp (the loop's clock)."""

    def __init__(self, safety: SafetyFilter, period: float) -> None:
        self.safety, self.period = safety, period
        self.times: list[float] = []
        self.moves: list[np.ndarray] = []
        self.rejected = 0

    def reset(self) -> None:
        self.safety.reset()
        self._step = 0

    def step(self, robot, objects, u_nom, time=None, sizes=None, push_height=None, **extra):
        stamp = self._step * self.period
        self._step += 1
        started = _clock()
        u, info = self.safety.step(robot, objects, u_nom, time=stamp, sizes=sizes, push_height=push_height, **extra)
        self.times.append(_clock() - started)
        self.moves.append(u)
        self.rejected += not info["nominal_kept"]
        return u, info


def kilohertz_scene(n_objects: int, period: float):
    scene = scene_for(n_objects)
    return replace(scene, timestep=period, substeps=1, max_step=ZOO_SPEED * period)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="recommended")
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--seeds", type=int, nargs="+", default=[10000, 10001])
    parser.add_argument("--period", type=float, default=0.001, help="control period and MuJoCo timestep, s")
    parser.add_argument("--max-steps", type=int, default=None, help="steps per episode (default: the task's budget)")
    parser.add_argument("--backends", nargs="+", default=None, help="default: torch and, when installed, onnxruntime")
    args = parser.parse_args()
    backends = args.backends or ["torch"] + (["onnxruntime"] if importlib.util.find_spec("onnxruntime") else [])
    barrier = dcbf_zoo.load_barrier(args.barrier)
    config = kilohertz_scene(args.objects, args.period)
    print(f"barrier {barrier.record.name}; {args.objects} bottles, sphere pusher, control period {1e3 * args.period:g} ms "
          f"(MuJoCo timestep {1e3 * config.timestep:g} ms), Do Nothing at {ZOO_SPEED:g} m/s; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    print("| backend | seed | steps | nominal rejected | safe | reached | filter median (ms) | p99 (ms) | max (ms) | steps over the period |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    moves: dict[int, dict[str, np.ndarray]] = {}
    summary: dict[str, list[float]] = {}
    for seed in args.seeds:
        for backend in backends:
            timed = TimedFilter(SafetyFilter(barrier, backend=backend), args.period)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", EnvelopeWarning)  # the period is outside the card's: adapted, as intended
                result, _ = run_episode(config, seed, filtered_nominal(timed, config), max_steps=args.max_steps, record_states=False)
            t = 1e3 * np.array(timed.times)
            over = int(np.sum(t > 1e3 * args.period))
            summary.setdefault(backend, []).extend(t.tolist())
            moves.setdefault(seed, {})[backend] = np.array(timed.moves)
            print(f"| {backend} | {seed} | {len(t)} | {timed.rejected} | {bool(result.safe)} | {bool(result.reached)} | "
                  f"{np.median(t):.3f} | {np.percentile(t, 99):.3f} | {t.max():.3f} | {over} ({100 * over / len(t):.1f}%) |")
    for backend, values in summary.items():
        t = np.array(values)
        inside = np.percentile(t, 99) <= 1e3 * args.period
        print(f"{backend}, every step: median {np.median(t):.3f} ms, p99 {np.percentile(t, 99):.3f} ms, max {t.max():.3f} ms; "
              f"p99 {'inside' if inside else 'outside'} the {1e3 * args.period:g} ms period")
    if len(backends) > 1:
        for seed, by in moves.items():
            a, b = (by[k] for k in backends[:2])
            same = len(a) == len(b) and bool(np.all(np.abs(a - b) <= 1e-12))
            print(f"seed {seed}: {backends[0]} and {backends[1]} took the same moves: {same}")


if __name__ == "__main__":
    main()
