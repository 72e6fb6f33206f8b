"""What MuJoCo does with a pushed bottle: the tipping criterion, turned tasks, and what a move changes in the label.

    python benchmarks/physics.py COMMAND [options]      # -h lists the commands; COMMAND -h tells what each measures
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim import ClutterWorld, SceneConfig
from dcbf_zoo.sim.config import FRICTION_CONES
from dcbf_zoo.sim.probes import push_single_bottle

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script from the repository root
from harness import Suite, arg  # noqa: E402

suite = Suite(__doc__)


# -- tipping -----------------------------------------------------------------------------------------

FRICTIONS = (0.2, 0.3, 0.45, 0.55, 0.7, 0.9)
HEIGHTS = (0.05, 0.08, 0.10, 0.12, 0.15, 0.18)


@suite.command("tipping")
def tipping_table(args) -> None:
    """The tipping table: one bottle pushed slowly at several heights and frictions.

Prints, per case, the quasi-static prediction (tip iff mu > r / h) beside what MuJoCo did.

    python benchmarks/physics.py tipping
"""
    print("| mu | push height (m) | r/h | predicted | observed | max tilt (deg) | base slide (m) |")
    print("|---|---|---|---|---|---|---|")
    agree = total = 0
    for h in HEIGHTS:
        for mu in FRICTIONS:
            o = push_single_bottle(mu, h)
            total += 1
            agree += o.observed == o.predicted
            near = " (near boundary)" if abs(mu - o.critical_friction) < 0.1 else ""
            print(
                f"| {mu:.2f} | {h:.2f} | {o.critical_friction:.2f} | {o.predicted}{near} | {o.observed} | "
                f"{o.max_tilt_deg:.1f} | {o.slide:.3f} |"
            )
    print(f"\nagreement: {agree}/{total}")


# -- headings ----------------------------------------------------------------------------------------

PROBE_CASES = [(0.60, 0.15), (0.50, 0.18), (0.90, 0.10), (0.55, 0.12), (0.20, 0.15), (0.30, 0.12), (0.45, 0.08), (0.70, 0.06), (0.30, 0.05)]
"""(friction, push height) of the tipping test: r / h from 0.28 to 1.0, each 0.1 or more from mu = r / h."""


def probe_table(headings: list[float]) -> None:
    print("| cone | friction | push height (m) | predicted | " + " | ".join(f"{h:g}°" for h in headings) + " |")
    print("|---|---|---|---|" + "---|" * len(headings))
    agree = {cone: 0 for cone in FRICTION_CONES}
    for cone in FRICTION_CONES:
        config = SceneConfig(friction_cone=cone)
        for friction, height in PROBE_CASES:
            outcomes = [push_single_bottle(friction, height, config=config, heading=math.radians(h)) for h in headings]
            agree[cone] += sum(o.observed == o.predicted for o in outcomes)
            print(f"| {cone} | {friction} | {height} | {outcomes[0].predicted} | " + " | ".join(o.observed for o in outcomes) + " |")
    total = len(PROBE_CASES) * len(headings)
    print("\nagreement with the criterion: " + ", ".join(f"{cone} {agree[cone]}/{total}" for cone in FRICTION_CONES) + "\n")


def closed_loop_table(objects: int, episodes: int, headings: list[float]) -> None:
    print(f"Do Nothing, {objects} bottles, {episodes} tasks (seeds 10000+): episodes that tip something; in brackets, tasks whose tipped set differs from heading 0's")
    print("| cone | " + " | ".join(f"{h:g}°" for h in headings) + " |")
    print("|---|" + "---|" * len(headings))
    for cone in FRICTION_CONES:
        base = replace(scene_for(objects), friction_cone=cone)
        tipped = {}
        for h in headings:
            config = replace(base, heading=(h, h))
            tipped[h] = [run_episode(config, 10_000 + k, DoNothing(config.max_step), record_states=False)[0].max_tilt_deg >= 15 for k in range(episodes)]
        reference = tipped[headings[0]]
        cells = [f"{sum(t.any() for t in tipped[h])}/{episodes} ({sum(not np.array_equal(a, b) for a, b in zip(tipped[h], reference))})" for h in headings]
        print(f"| {cone} | " + " | ".join(cells) + " |")


@suite.command(
    "headings",
    arg("--objects", type=int, default=10),
    arg("--episodes", type=int, default=30),
    arg("--headings", type=float, nargs="+", default=[0.0, 22.5, 45.0, 90.0, 180.0], help="degrees; the first is the reference"),
)
def heading_physics(args) -> None:
    """Does a turned task have the same physics? MuJoCo's friction cone, measured at several headings.

A task at heading h is the heading-0 task with the whole world turned (`dcbf_zoo.sim.heading`).
On a real table that changes nothing; in MuJoCo the contacts with the table keep tangent axes
fixed in the world, and the default (pyramidal) friction cone has its edges along them, so a
bottle sliding along a diagonal drags with about 1/sqrt(2) of its friction. Two measurements,
for the pyramidal cone (every shipped dataset's) and the elliptic one (`--friction-cone elliptic`):

1. the quasi-static probe of `tests/sim/test_tipping.py` (one bottle pushed slowly at height h
   tips iff mu > r / h) with the push turned to each heading;
2. Do Nothing on the same seeded tasks at each heading: how many episodes tip something, and in
   how many the set of tipped objects differs from heading 0's (at 90 deg, where the pyramid is
   symmetric, that is the chaos floor of contacts' float order).

    python benchmarks/physics.py headings [--objects 10] [--episodes 30] [--headings 0 22.5 45 90 180]
"""
    started = time.perf_counter()
    probe_table(args.headings)
    closed_loop_table(args.objects, args.episodes, args.headings)
    print(f"\n{time.perf_counter() - started:.0f} s")


# -- labels ------------------------------------------------------------------------------------------


@suite.command(
    "labels",
    arg("--states", type=int, default=150),
    arg("--substeps", type=int, nargs="+", default=[20, 50]),
    arg("--hold", type=int, default=10, help="stand-still steps of the hold label"),
)
def label_sensitivity(args) -> None:
    """How much the robot's move decides the label, one step ahead and by the hold rule.

From stored states of datasets/bottles-4 where a bottle leans 8-14 degrees, restore the full
state, move the end effector 1 cm towards the bottle or 1 cm away for one control step, and
compare the bottle's tilt afterwards, at the dataset's control period and at longer ones.
If the two moves barely differ, a one-step label (unsafe iff tilt at t+1 >= 15 deg) carries
little information about the action, and a barrier trained on it can ignore the robot. The
hold label (`dcbf relabel --hold H`: the peak tilt while standing still for H steps after the
move) is measured beside it.

    python benchmarks/physics.py labels [--states 150] [--substeps 20 50] [--hold 10]
"""
    part = dcbf_zoo.open_dataset("datasets/bottles-4", "base").part("base")
    objects, robot = part.read("steps/objects"), part.read("steps/robot")
    tilt = np.degrees(objects[:, :, 3])
    leaning = np.argwhere((tilt >= 8) & (tilt <= 14))
    chosen = leaning[np.random.default_rng(0).permutation(len(leaning))[: args.states]]
    for substeps in args.substeps:
        differences, flips, hold_flips = [], 0, 0
        for row, i in chosen:
            episode = part.episode_of_row(int(row))
            world = ClutterWorld(part.scene_spec(episode), replace(part.scene_config, substeps=substeps))
            towards = objects[row, i, :2] - robot[row]
            towards = 0.01 * towards / np.linalg.norm(towards)
            after, peaks = [], []
            for move in (towards, -towards):
                world.set_state(part.sim_state(int(row)))
                world.step(move)
                after.append(math.degrees(world.tilts()[i]))
                peak = after[-1]
                for _ in range(args.hold):
                    world.step(np.zeros(2))
                    peak = max(peak, math.degrees(world.tilts()[i]))
                peaks.append(peak)
            differences.append(after[0] - after[1])
            flips += (after[0] >= 15) != (after[1] >= 15)
            hold_flips += (peaks[0] >= 15) != (peaks[1] >= 15)
        period = substeps * part.scene_config.timestep
        print(
            f"control period {period:.2f} s: {len(chosen)} leaning states; tilt after pushing minus after retreating "
            f"{np.mean(differences):.2f} deg on average; the one-step label differs in {flips / len(chosen):.0%}, "
            f"the {args.hold}-step hold label in {hold_flips / len(chosen):.0%}"
        )


if __name__ == "__main__":
    sys.exit(suite.main())
