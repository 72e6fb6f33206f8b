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

    python benchmarks/heading_physics.py [--objects 10] [--episodes 30] [--headings 0 22.5 45 90 180]
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim import SceneConfig
from dcbf_zoo.sim.config import FRICTION_CONES
from dcbf_zoo.sim.probes import push_single_bottle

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--headings", type=float, nargs="+", default=[0.0, 22.5, 45.0, 90.0, 180.0], help="degrees; the first is the reference")
    args = parser.parse_args()
    started = time.perf_counter()
    probe_table(args.headings)
    closed_loop_table(args.objects, args.episodes, args.headings)
    print(f"\n{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
