"""The filter's lead for the Panda on validation tasks: safe-and-reach per lead, the sphere beside.

    python benchmarks/panda_lead.py [--leads 0 0.25 0.5 0.75] [--objects 4 10 20 40] [--episodes 20]
                                    [--contact-feedforward 0.5] [--workers 2]

Do Nothing behind the recommended barrier, pushed by the Panda with each candidate `lead`
(FilterConfig.lead: the filter judges u as the move (1 + lead) u) and by the sphere with the
paper's f (lead 0), on the validation tasks 20000+ (`dcbf calibrate`'s; the benchmark's start at
10000, so nothing here sees them). The best lead is the one with the most safe-and-reach episodes
over every count; ties go to the smallest. `--contact-feedforward` sets the share of the contact
torques the Panda's servos compensate (`dcbf_zoo.sim.panda.world.CONTACT_FEEDFORWARD`, 0.5 as
shipped; 1 makes the arm stiff against what it pushes).
"""

from __future__ import annotations

import argparse
import warnings

import torch

from dcbf_zoo.evaluation.calibrate import CALIBRATION_SEED
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, published_barrier, scene_filter, scene_for
from dcbf_zoo.jobs import run_jobs
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim.panda import world as panda_world

BARRIER = "bottles4-hold10-refined-s0.01"


def episode(job: tuple[str, float, int, int, float]) -> tuple[str, float, int, bool]:
    robot, lead, n, seed, contact_feedforward = job
    torch.set_num_threads(1)
    panda_world.CONTACT_FEEDFORWARD = contact_feedforward  # read when a world is made, in this worker
    config = scene_for(n)
    controller = filtered_nominal(scene_filter(published_barrier(BARRIER), config, lead=lead), config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the envelope's notes on a robot it did not see are the point here
        result, _ = run_episode(config, seed, controller, record_states=False, robot=robot)
    return robot, lead, n, bool(result.safe and result.reached)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leads", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75])
    parser.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--contact-feedforward", type=float, default=panda_world.CONTACT_FEEDFORWARD)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    settings = [("sphere", 0.0)] + [("panda", lead) for lead in args.leads]
    jobs = [
        (robot, lead, n, CALIBRATION_SEED + k, args.contact_feedforward) for n in args.objects for k in range(args.episodes) for robot, lead in settings
    ]
    tally: dict[tuple[str, float, int], int] = {}
    for robot, lead, n, ok in run_jobs(episode, jobs, args.workers, desc="panda lead"):
        tally[(robot, lead, n)] = tally.get((robot, lead, n), 0) + ok
    print(
        f"\nDo Nothing behind {BARRIER}: safe-and-reach of {args.episodes} validation tasks (seeds {CALIBRATION_SEED}+) per count; "
        f"the Panda's servos compensate {args.contact_feedforward:g} of the contact torques\n"
    )
    print("| robot | lead | " + " | ".join(f"@{n}" for n in args.objects) + " | total | Panda / sphere |")
    print("|---|---|" + "---|" * len(args.objects) + "---|---|")
    sphere = sum(tally[("sphere", 0.0, n)] for n in args.objects)
    best = None
    for robot, lead in settings:
        counts = [tally[(robot, lead, n)] for n in args.objects]
        total = sum(counts)
        ratio = f"{total / sphere:.2f}" if robot == "panda" and sphere else "–"
        print(f"| {robot} | {lead:g} | " + " | ".join(map(str, counts)) + f" | {total} | {ratio} |")
        if robot == "panda" and (best is None or total > best[1]):
            best = (lead, total)
    print(f"\nbest lead for the Panda: {best[0]:g} ({best[1]} of {args.episodes * len(args.objects)} safe and reached; sphere {sphere})")


if __name__ == "__main__":
    main()
