"""A barrier on scenes written outside the package, turned and seen through noise (issues 23, 24).

    python benchmarks/user_scenes.py --barrier mixed-refined [--tasks 6] [--seed 50000]
        [--families thin-tall-bottles four-sizes ...] [--headings +x,+y,45,-x,random]
        [--noise none 2mm 5mm 1cm] [--noise-families four-sizes] [--delay 0] [--workers 2]

The scenes are `dcbf_zoo.evaluation.user_scenes`: raw MJCF (objects `item*`, a 2.5 cm mocap
sphere `pusher`, 40 ms control period, 1 cm waypoints), Do Nothing behind `MujocoSafetyFilter`.
Tasks are seeded `--seed`, `--seed` + 1, ... (default 50000+, apart from the benchmark's 10000+);
the same seeds at every heading, so a column is the same layouts turned ("random": a heading
drawn per task from its seed).

Two tables, each cell the safe-and-reach count over the tasks, with how many froze (ended far
from the goal, hardly moving) and how many tipped something:
1. families x headings, with Do Nothing (no filter) along +x beside them;
2. noise on the object states the filter reads (`--noise` levels: `dcbf_zoo.runtime.Perception`'s
   Gaussian noise on x, y, z and on the tilt, per object per step, plus `--delay` whole steps),
   travel along +x, each cell with the mean final and start distances to the goal.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from typing import Any

import numpy as np

from dcbf_zoo._version import describe, stack_versions
from dcbf_zoo.evaluation.user_scenes import FAMILIES, HEADINGS, run_user_scenes
from dcbf_zoo.runtime.perception import Perception

NOISE = {"none": (0.0, 0.0), "2mm": (0.002, 0.5), "5mm": (0.005, 1.5), "1cm": (0.01, 3.0)}
"""Noise levels: (position standard deviation in m, tilt standard deviation in degrees)."""


def perception(noise_pos: float, noise_tilt_deg: float, delay_steps: int) -> Perception | None:
    """The runtime's perception model at a noise level (reseeded per task from its seed); None when exact."""
    if noise_pos == 0 and noise_tilt_deg == 0 and delay_steps == 0:
        return None
    return Perception(noise_pos=noise_pos, noise_tilt_deg=noise_tilt_deg, delay_steps=delay_steps)


def cell(rows: list[dict[str, Any]], distances: bool = False) -> str:
    """'5/6' safe and reached, with the frozen and tipping counts where there are any."""
    text = f"{sum(r['safe_and_reach'] for r in rows)}/{len(rows)}"
    notes = []
    if frozen := sum(r["frozen"] for r in rows):
        notes.append(f"{frozen} frozen")
    if tipped := sum(not r["safe"] for r in rows):
        notes.append(f"{tipped} tipped")
    if distances:
        notes.append(f"ends {np.mean([r['final_distance'] for r in rows]):.2f} m from a goal {np.mean([r['start_distance'] for r in rows]):.2f} m away")
    return text + (f" ({', '.join(notes)})" if notes else "")


def heading_table(args, families: dict[str, Any], log) -> None:
    headings = [HEADINGS.get(h, h) for h in args.headings]
    baseline = run_user_scenes(None, list(families.values()), [0.0], args.seeds, workers=args.workers, max_steps=args.max_steps)
    rows = run_user_scenes(args.barrier, list(families.values()), headings, args.seeds, workers=args.workers, max_steps=args.max_steps)
    log(f"\n{args.barrier} on user scenes, {len(args.seeds)} tasks a cell (seeds {args.seeds[0]}-{args.seeds[-1]}): safe & reach\n")
    log("| scene | objects | Do Nothing, +x | " + " | ".join(f"{args.barrier}, {h}" for h in args.headings) + " |")
    log("|---|---|---|" + "---|" * len(headings))
    for name, fam in families.items():
        line = [cell([r for r in baseline if r["family"] == name])]
        line += [cell([r for r in rows if r["family"] == name and r["heading"] == h]) for h in headings]
        log(f"| {name} | {fam.n_objects} | " + " | ".join(line) + " |")


def noise_table(args, families: dict[str, Any], log) -> None:
    names = args.noise_families
    log(f"\n{args.barrier}, travel along +x, noise on the object states the filter reads"
        f"{f' and {args.delay} step(s) of delay' if args.delay else ''}: safe & reach of {len(args.seeds)} tasks\n")
    log("| noise per object state, per step | " + " | ".join(names) + " |")
    log("|---|" + "---|" * len(names))
    for level in args.noise:
        pos, tilt = NOISE[level]
        seen = perception(pos, tilt, args.delay if level != "none" else 0)
        row = run_user_scenes(args.barrier, [families[n] for n in names], [0.0], args.seeds, perception=seen, workers=args.workers, max_steps=args.max_steps)
        label = "none" if level == "none" else f"{pos * 1e3:g} mm, {tilt:g}°" + (f", {args.delay} step late" if args.delay else "")
        log(f"| {label} | " + " | ".join(cell([r for r in row if r["family"] == n], distances=True) for n in names) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="mixed-refined", help="a published barrier's name")
    parser.add_argument("--tasks", type=int, default=6, help="seeded tasks per cell")
    parser.add_argument("--seed", type=int, default=50_000, help="the first task's seed (tasks are seed, seed + 1, ...)")
    parser.add_argument("--families", nargs="+", default=list(FAMILIES), choices=list(FAMILIES), help="families of the heading table")
    parser.add_argument(
        "--headings", default=",".join(HEADINGS), help="comma-separated: +x, +y, 45, -x, random or degrees (write --headings=-x,... when the first starts with -; empty: no heading table)"
    )
    parser.add_argument("--noise", nargs="*", default=list(NOISE), choices=list(NOISE), help="noise levels of the noise table (none: no table)")
    parser.add_argument("--noise-families", nargs="+", default=["four-sizes"], choices=list(FAMILIES))
    parser.add_argument("--delay", type=int, default=0, help="steps of delay added to every noisy level")
    parser.add_argument("--objects", type=int, default=None, help="objects per scene instead of each family's own (quick runs)")
    parser.add_argument("--max-steps", type=int, default=None, help="control steps per task (default: 2.5 x the straight path + 50)")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    args.seeds = list(range(args.seed, args.seed + args.tasks))
    args.headings = [h.strip() for h in args.headings.split(",") if h.strip()]
    families = {n: f if args.objects is None else replace(f, n_objects=args.objects) for n, f in FAMILIES.items()}
    started = time.perf_counter()
    if args.headings:
        heading_table(args, {n: families[n] for n in args.families}, print)
    if args.noise:
        noise_table(args, families, print)
    print(f"\nMade with {describe(stack_versions())}, in {time.perf_counter() - started:.0f} s.")


if __name__ == "__main__":
    main()
