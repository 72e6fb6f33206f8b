"""How much the robot's move decides the label, one step ahead and by the hold rule.

From stored states of datasets/bottles-4 where a bottle leans 8-14 degrees, restore the full
state, move the end effector 1 cm towards the bottle or 1 cm away for one control step, and
compare the bottle's tilt afterwards, at the dataset's control period and at longer ones.
If the two moves barely differ, a one-step label (unsafe iff tilt at t+1 >= 15 deg) carries
little information about the action, and a barrier trained on it can ignore the robot. The
hold label (`dcbf relabel --hold H`: the peak tilt while standing still for H steps after the
move) is measured beside it.

    python benchmarks/label_sensitivity.py [--states 150] [--substeps 20 50] [--hold 10]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np

import dcbf_zoo
from dcbf_zoo.sim import ClutterWorld


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=150)
    parser.add_argument("--substeps", type=int, nargs="+", default=[20, 50])
    parser.add_argument("--hold", type=int, default=10, help="stand-still steps of the hold label")
    args = parser.parse_args()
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
    main()
